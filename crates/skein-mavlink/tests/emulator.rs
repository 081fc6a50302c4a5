//! Flights against a pymavlink vehicle emulator (tests/python/emulator.py),
//! directly and through MAVProxy as a router. They need
//! `SKEIN_MAVLINK_PYTHON` (a Python with pymavlink 2.4.50 and MAVProxy
//! 1.8.75; scripts/ci-mavlink makes one); without it each test prints a
//! notice and returns.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use skein_mavlink::mavlink::dialects::common::MavCmd;
use skein_mavlink::{
    Autopilot, CommandOutcome, GeoReference, Geofence, HoldReason, MavlinkConfig, MavlinkError, MavlinkVehicle, Origin,
};

/// One flight at a time: the machine has two cores and the emulator is timed.
static SERIAL: Mutex<()> = Mutex::new(());

fn python() -> Option<String> {
    match std::env::var("SKEIN_MAVLINK_PYTHON") {
        Ok(p) if !p.is_empty() => Some(p),
        _ => {
            eprintln!(
                "SKEIN_MAVLINK_PYTHON is unset: skipping (scripts/ci-mavlink runs these tests with pymavlink and MAVProxy)"
            );
            None
        }
    }
}

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

struct Proc {
    child: Child,
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

struct Emu {
    _proc: Proc,
    log: PathBuf,
    port: u16,
    dir: tempfile::TempDir,
}

impl Emu {
    fn spawn(py: &str, args: &[&str]) -> Emu {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("emu.jsonl");
        let port = free_udp_port();
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python/emulator.py");
        let mut child = Command::new(py)
            .arg(script)
            .arg(format!("--url=udpin:127.0.0.1:{port}"))
            .arg(format!("--log={}", log.display()))
            .args(args)
            .stdout(Stdio::piped())
            .spawn()
            .expect("start the emulator");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        assert!(line.contains("ready"), "emulator said {line:?}");
        Emu { _proc: Proc { child }, log, port, dir }
    }

    fn url(&self) -> String {
        format!("udpout:127.0.0.1:{}", self.port)
    }

    fn events(&self) -> Vec<serde_json::Value> {
        std::fs::read_to_string(&self.log)
            .unwrap_or_default()
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect()
    }

    fn of_kind(&self, kind: &str) -> Vec<serde_json::Value> {
        self.events().into_iter().filter(|e| e["kind"] == kind).collect()
    }

    fn last_state(&self) -> serde_json::Value {
        self.of_kind("state").pop().expect("a state line")
    }
}

fn vec3(v: &serde_json::Value) -> [f64; 3] {
    [v[0].as_f64().unwrap(), v[1].as_f64().unwrap(), v[2].as_f64().unwrap()]
}

fn cfg(url: String, ap: Autopilot) -> MavlinkConfig {
    let mut c = MavlinkConfig::new(url, ap);
    c.ack_timeout_s = 2.0;
    c.connect_timeout_s = 15.0;
    c
}

/// Runs `u` for `secs` at a 10 Hz control tick.
fn fly(v: &mut MavlinkVehicle, u: [f64; 3], secs: f64) -> CommandOutcome {
    let end = Instant::now() + Duration::from_secs_f64(secs);
    let mut last = CommandOutcome::Applied;
    while Instant::now() < end {
        last = v.command(0.0, u).unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    last
}

fn px4_flight(emu: &Emu, url: String) {
    let mut v = MavlinkVehicle::connect(cfg(url, Autopilot::Px4)).unwrap();
    assert!(matches!(v.command(0.0, [0.0; 3]), Err(MavlinkError::NotStarted)));
    v.start(Some(2.0)).unwrap();
    let st = v.status();
    assert_eq!(st.mode, "OFFBOARD", "{st:?}");
    assert!(st.armed);
    assert!((v.state(0.0).unwrap().position[2] - 2.0).abs() < 0.5);
    assert!(matches!(v.command(0.0, [f64::NAN, 0.0, 0.0]), Err(MavlinkError::NonFinite { .. })));
    // 1 m/s² east for 1.5 s, then 1 m/s² west for 1.5 s: the speed rises to about 1.5 m/s and falls back.
    fly(&mut v, [1.0, 0.0, 0.0], 1.5);
    let mid = v.state(0.0).unwrap();
    let emu_mid = vec3(&emu.last_state()["v"]);
    fly(&mut v, [-1.0, 0.0, 0.0], 1.5);
    let end = v.state(0.0).unwrap();
    assert!((mid.velocity[0] - 1.5).abs() < 0.45, "east speed at the turn {mid:?}");
    assert!((emu_mid[1] - 1.5).abs() < 0.45, "the emulator's east speed {emu_mid:?}");
    assert!(end.velocity[0].abs() < 0.45, "back to rest {end:?}");
    assert!(mid.velocity[1].abs() < 0.2 && mid.velocity[2].abs() < 0.3, "{mid:?}");
    v.hold(0.0).unwrap();
    assert_eq!(v.status().holding, Some(HoldReason::Requested));
    std::thread::sleep(Duration::from_millis(1500));
    assert!(v.state(0.0).unwrap().velocity.iter().all(|x| x.abs() < 0.3));
    v.stop();
    assert!(matches!(v.state(0.0), Err(MavlinkError::Stopped)));
    // The emulator saw the rates asked, OFFBOARD before ARM, and setpoints at >= 15 Hz.
    let cmds: Vec<i64> = emu.of_kind("command").iter().map(|e| e["command"].as_i64().unwrap()).collect();
    let iset = cmds.iter().position(|&c| c == 176).unwrap();
    let iarm = cmds.iter().position(|&c| c == 400).unwrap();
    assert!(iset < iarm, "{cmds:?}");
    assert!(emu.of_kind("interval").iter().any(|e| e["msg"] == 32));
    let sp: Vec<f64> = emu.of_kind("setpoint").iter().map(|e| e["t"].as_f64().unwrap()).collect();
    let rate = (sp.len() - 1) as f64 / (sp[sp.len() - 1] - sp[0]);
    eprintln!("setpoints: {} at {rate:.1} Hz", sp.len());
    assert!(rate > 15.0, "{rate}");
}

#[test]
fn px4_sequence_and_acceleration_profile() {
    let Some(py) = python() else { return };
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // Foreign ACKs (DENIED, aimed at system 99) come before each real one: matching must skip them.
    let emu = Emu::spawn(&py, &["--autopilot=px4", "--foreign-acks"]);
    px4_flight(&emu, emu.url());
}

#[test]
fn px4_offboard_refused_without_setpoints() {
    let Some(py) = python() else { return };
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let emu = Emu::spawn(&py, &["--autopilot=px4"]);
    let v = MavlinkVehicle::connect(cfg(emu.url(), Autopilot::Px4)).unwrap();
    let e = v.set_mode(6, 0).unwrap_err().to_string();
    assert!(e.contains("MAV_CMD_DO_SET_MODE") && e.contains("MAV_RESULT_TEMPORARILY_REJECTED"), "{e}");
}

#[test]
fn ardupilot_guided_arm_takeoff_then_setpoints() {
    let Some(py) = python() else { return };
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let emu = Emu::spawn(&py, &["--autopilot=ardupilot"]);
    let mut v = MavlinkVehicle::connect(cfg(emu.url(), Autopilot::ArduPilot)).unwrap();
    assert!(matches!(v.start(None), Err(MavlinkError::BadOption { .. })));
    v.start(Some(3.0)).unwrap();
    let st = v.status();
    assert_eq!(st.mode, "GUIDED");
    assert!(st.armed);
    assert!((v.state(0.0).unwrap().position[2] - 3.0).abs() < 0.5);
    fly(&mut v, [0.0, 1.0, 0.0], 1.0);
    let s = v.state(0.0).unwrap();
    assert!(s.velocity[1] > 0.6, "flies north {s:?}");
    v.stop();
    let cmds: Vec<i64> = emu.of_kind("command").iter().map(|e| e["command"].as_i64().unwrap()).collect();
    let seq: Vec<i64> = cmds.into_iter().filter(|c| [176, 400, 22].contains(c)).collect();
    assert_eq!(seq, vec![176, 400, 22]);
    assert_eq!(emu.of_kind("takeoff_done").len(), 1);
}

#[test]
fn a_refused_command_names_command_and_result() {
    let Some(py) = python() else { return };
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let emu = Emu::spawn(&py, &["--autopilot=ardupilot", "--reject=400:4"]);
    let mut v = MavlinkVehicle::connect(cfg(emu.url(), Autopilot::ArduPilot)).unwrap();
    let e = v.start(Some(3.0)).unwrap_err().to_string();
    assert!(e.contains("MAV_CMD_COMPONENT_ARM_DISARM") && e.contains("MAV_RESULT_FAILED"), "{e}");
}

#[test]
fn no_ack_times_out_with_retries() {
    let Some(py) = python() else { return };
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let emu = Emu::spawn(&py, &["--autopilot=px4", "--no-ack=31010"]);
    let mut c = cfg(emu.url(), Autopilot::Px4);
    c.ack_timeout_s = 0.5;
    c.ack_retries = 1;
    let v = MavlinkVehicle::connect(c).unwrap();
    let t = Instant::now();
    let e = v.send_command(MavCmd::MAV_CMD_USER_1, [0.0; 7]).unwrap_err().to_string();
    assert!(
        e.contains("MAV_CMD_USER_1") && e.contains("no COMMAND_ACK within 0.5 s") && e.contains("2 attempts"),
        "{e}"
    );
    assert!(t.elapsed() < Duration::from_secs(3));
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(emu.of_kind("command").iter().filter(|e| e["command"] == 31010).count(), 2);
}

#[test]
fn no_heartbeat_fails_in_bounded_time() {
    let Some(py) = python() else { return };
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let emu = Emu::spawn(&py, &["--autopilot=px4", "--no-heartbeat"]);
    let mut c = cfg(emu.url(), Autopilot::Px4);
    c.connect_timeout_s = 1.5;
    let t = Instant::now();
    let e = MavlinkVehicle::connect(c).err().expect("no heartbeat must fail");
    assert!(matches!(e, MavlinkError::NoHeartbeat { .. }), "{e}");
    assert!(t.elapsed() < Duration::from_secs(4), "{:?}", t.elapsed());
}

#[test]
fn bad_urls_and_options_are_errors() {
    let e = MavlinkVehicle::connect(MavlinkConfig::new("udpin:nowhere", Autopilot::Px4)).err().unwrap();
    assert!(matches!(e, MavlinkError::BadUrl { .. }), "{e}");
    let mut c = MavlinkConfig::new("udpin:127.0.0.1:1", Autopilot::Px4);
    c.setpoint_rate_hz = -1.0;
    assert!(matches!(MavlinkVehicle::connect(c).err().unwrap(), MavlinkError::BadOption { .. }));
}

/// The emulator flies NED velocity (1, 2, −0.5) from local (10, 20, −5); the state read is checked in both origin modes.
fn known_path(py: &str, origin: Origin, expected: impl Fn([f64; 3]) -> [f64; 3]) {
    let emu = Emu::spawn(py, &["--autopilot=px4", "--path=1,2,-0.5", "--start=10,20,-5", "--garbage"]);
    let mut c = cfg(emu.url(), Autopilot::Px4);
    c.origin = origin;
    let mut v = MavlinkVehicle::connect(c).unwrap();
    for _ in 0..3 {
        std::thread::sleep(Duration::from_millis(500));
        let s = v.state(0.0).unwrap();
        let p_ned = vec3(&emu.last_state()["p"]);
        let want = expected(p_ned);
        for k in 0..3 {
            // The emulator's log and the telemetry are up to ~0.1 s apart at 2.3 m/s.
            assert!((s.position[k] - want[k]).abs() < 0.5, "{s:?} vs {want:?}");
        }
        let vel = [2.0, 1.0, 0.5];
        for k in 0..3 {
            assert!((s.velocity[k] - vel[k]).abs() < 0.05, "{s:?}");
        }
    }
}

#[test]
fn frames_origin_offset_mode() {
    let Some(py) = python() else { return };
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    known_path(&py, Origin::LocalOffset([100.0, 200.0, 0.0]), |p| [100.0 + p[1], 200.0 + p[0], -p[2]]);
}

#[test]
fn frames_global_position_mode() {
    let Some(py) = python() else { return };
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // The swarm origin 100 m west and 200 m south of the vehicle's home (the emulator's default home).
    let home = GeoReference { lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488.0 };
    let (lat, lon, alt) = home.to_geodetic([-100.0, -200.0, 0.0]);
    let r = GeoReference { lat_deg: lat, lon_deg: lon, alt_m: alt };
    known_path(&py, Origin::Global(r), |p| [100.0 + p[1], 200.0 + p[0], -p[2]]);
}

#[test]
fn geofence_holds_and_reports() {
    let Some(py) = python() else { return };
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let emu = Emu::spawn(&py, &["--autopilot=px4"]);
    let mut c = cfg(emu.url(), Autopilot::Px4);
    c.geofence = Some(Geofence { min: [-3.0, -3.0, -1.0], max: [3.0, 3.0, 10.0] });
    let mut v = MavlinkVehicle::connect(c).unwrap();
    v.start(None).unwrap();
    let t = Instant::now();
    let mut outcome = CommandOutcome::Applied;
    while t.elapsed() < Duration::from_secs(10) && outcome == CommandOutcome::Applied {
        outcome = v.command(0.0, [2.0, 0.0, 0.0]).unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    assert_eq!(outcome, CommandOutcome::Held(HoldReason::Geofence));
    let st = v.status();
    assert!(st.geofence_breach && st.holding == Some(HoldReason::Geofence), "{st:?}");
    std::thread::sleep(Duration::from_millis(2500));
    let s = v.state(0.0).unwrap();
    assert!(s.velocity[0].abs() < 0.3, "stopped {s:?}");
    assert!(s.position[0] < 6.0, "{s:?}");
    let last = emu.of_kind("setpoint").pop().unwrap();
    assert_eq!(last["type_mask"], 1472);
}

#[test]
fn dropping_the_back_end_leaves_the_vehicle_holding() {
    let Some(py) = python() else { return };
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let emu = Emu::spawn(&py, &["--autopilot=px4", "--of-loss-t=0.5"]);
    let mut v = MavlinkVehicle::connect(cfg(emu.url(), Autopilot::Px4)).unwrap();
    v.start(None).unwrap();
    fly(&mut v, [1.0, 0.0, 0.0], 1.0);
    drop(v); // no stop(): Drop holds, then the setpoints end
    std::thread::sleep(Duration::from_millis(2500));
    let modes = emu.of_kind("mode");
    assert!(modes.iter().any(|m| m["why"] == "offboard_loss"), "{modes:?}");
    let s = emu.last_state();
    assert_eq!(s["mode"], (4 << 16) | (3 << 24));
    assert!(vec3(&s["v"]).iter().all(|x| x.abs() < 0.3), "{s:?}");
}

#[test]
fn through_mavproxy_px4_sequence_and_flight() {
    let Some(py) = python() else { return };
    let _g = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let emu = Emu::spawn(&py, &["--autopilot=px4"]);
    let node_port = free_udp_port();
    let mavproxy = PathBuf::from(&py).with_file_name("mavproxy.py");
    let proxy = Proc {
        child: Command::new(&py)
            .arg(mavproxy)
            .arg(format!("--master=udpout:127.0.0.1:{}", emu.port))
            .arg(format!("--out=udpout:127.0.0.1:{node_port}"))
            .args(["--daemon", "--non-interactive", "--default-modules=", "--nowait"])
            .current_dir(emu.dir.path())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start MAVProxy"),
    };
    px4_flight(&emu, format!("udpin:127.0.0.1:{node_port}"));
    drop(proxy);
}
