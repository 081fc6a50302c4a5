//! skein-node flying MAVLink autopilots: launched runs and single agents
//! whose vehicles are skein-mavlink's pymavlink vehicle emulator
//! (crates/skein-mavlink/tests/python/emulator.py), one emulator per
//! vehicle on a free UDP port, started where the scenario's agent starts.
//! The flights need `SKEIN_MAVLINK_PYTHON` (a Python with pymavlink 2.4.50;
//! scripts/ci-mavlink makes one); without it they print a notice and
//! return. The refused vehicles files need no Python. Flights go one at a
//! time (the emulators are timed, the machine has two cores).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use skein_node::launch::load_scenario;
use skein_scenario::scenario::BuiltModel;

const EXE: &str = env!("CARGO_BIN_EXE_skein-node");

/// PX4's OFFBOARD and AUTO.LOITER custom modes as the emulator reports them.
const PX4_OFFBOARD: i64 = 6 << 16;
const PX4_LOITER: i64 = (4 << 16) | (3 << 24);
/// ArduPilot Copter GUIDED.
const AP_GUIDED: i64 = 4;

/// One flight at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn python() -> Option<String> {
    match std::env::var("SKEIN_MAVLINK_PYTHON") {
        Ok(p) if !p.is_empty() => Some(p),
        _ => {
            eprintln!(
                "SKEIN_MAVLINK_PYTHON is unset: skipping the flight (scripts/ci-mavlink runs these tests with pymavlink)"
            );
            None
        }
    }
}

fn scenario() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/scenarios/paper-fig4-mavlink.toml")
}

/// The scenario cut to `t_end`, written into `dir`.
fn cut(dir: &Path, t_end: f64) -> PathBuf {
    let text = std::fs::read_to_string(scenario()).unwrap();
    let lines: Vec<String> = text
        .lines()
        .map(|l| if l.starts_with("t_end =") { format!("t_end = {t_end:?}") } else { l.to_string() })
        .collect();
    let p = dir.join("fig4-mavlink.toml");
    std::fs::write(&p, lines.join("\n")).unwrap();
    p
}

/// The initial positions (ENU, 2-D) of the scenario's agents.
fn starts(path: &Path) -> Vec<[f64; 2]> {
    let (_, built) = load_scenario(path).unwrap();
    let BuiltModel::D2(b) = built else { panic!("a 2-D scenario") };
    let n = b.y0.len() / 4;
    (0..n).map(|i| [b.y0[2 * i], b.y0[2 * i + 1]]).collect()
}

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A child process, killed (by its pid) when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

/// One emulated autopilot and its JSON-lines log.
struct Emu {
    _proc: Proc,
    log: PathBuf,
    port: u16,
    /// When it said it was ready (its clock's zero, within milliseconds).
    ready: Instant,
    /// The same as a UNIX time (s).
    ready_unix: f64,
}

impl Emu {
    /// An emulator of `autopilot` starting at local NED `start`.
    fn spawn(py: &str, dir: &Path, name: &str, autopilot: &str, start_ned: [f64; 3]) -> Emu {
        let log = dir.join(format!("{name}.jsonl"));
        let port = free_udp_port();
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../skein-mavlink/tests/python/emulator.py");
        let mut child = Command::new(py)
            .arg(script)
            .arg(format!("--url=udpin:127.0.0.1:{port}"))
            .arg(format!("--log={}", log.display()))
            .arg(format!("--autopilot={autopilot}"))
            .arg(format!("--start={},{},{}", start_ned[0], start_ned[1], start_ned[2]))
            .arg("--duration=150")
            .stdout(Stdio::piped())
            .spawn()
            .expect("start the emulator");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap()).read_line(&mut line).unwrap();
        assert!(line.contains("ready"), "emulator said {line:?}");
        Emu { _proc: Proc(child), log, port, ready: Instant::now(), ready_unix: skein_node::realtime::unix_now() }
    }

    fn url(&self) -> String {
        format!("mavlink:udpout:127.0.0.1:{}", self.port)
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

    /// The times (emulator clock) of the velocity + acceleration setpoints (type_mask 1031): the flight.
    fn flight_setpoints(&self) -> Vec<f64> {
        self.of_kind("setpoint").iter().filter(|e| e["type_mask"] == 1031).map(t_of).collect()
    }

    /// The logged state nearest `t` (emulator clock).
    fn state_at(&self, t: f64) -> serde_json::Value {
        self.of_kind("state")
            .into_iter()
            .min_by(|a, b| (t_of(a) - t).abs().total_cmp(&(t_of(b) - t).abs()))
            .expect("a state line")
    }
}

fn t_of(e: &serde_json::Value) -> f64 {
    e["t"].as_f64().unwrap()
}

fn vec3(v: &serde_json::Value) -> [f64; 3] {
    [v[0].as_f64().unwrap(), v[1].as_f64().unwrap(), v[2].as_f64().unwrap()]
}

/// Waits for `child` at most `secs`, then kills it; its output.
fn wait_output(child: Child, secs: u64) -> Output {
    let pid = child.id();
    let killer = std::thread::spawn(move || {
        let end = Instant::now() + Duration::from_secs(secs);
        while Instant::now() < end {
            std::thread::sleep(Duration::from_millis(200));
            if !Path::new(&format!("/proc/{pid}")).exists() {
                return;
            }
        }
        let _ = Command::new("kill").arg("-KILL").arg(pid.to_string()).status();
    });
    let out = child.wait_with_output().unwrap();
    let _ = killer.join();
    out
}

/// Four emulated PX4 vehicles where the scenario's agents start: agents 1
/// and 2 with their local origin at their start (`--origin E,N,0`, the
/// vehicle at its local 0), agents 3 and 4 with the origin at the swarm's
/// (the vehicle started away from its local 0); and the vehicles file.
fn px4_fleet(py: &str, dir: &Path, path: &Path) -> (Vec<Emu>, PathBuf) {
    let mut emus = Vec::new();
    let mut file = String::from("# agent  link  autopilot  [origin E,N,U]\n");
    for (i, [e, n]) in starts(path).into_iter().enumerate() {
        let id = i + 1;
        if id <= 2 {
            let emu = Emu::spawn(py, dir, &format!("agent-{id}"), "px4", [0.0; 3]);
            file += &format!("{id} {} px4 {e},{n},0\n", emu.url());
            emus.push(emu);
        } else {
            let emu = Emu::spawn(py, dir, &format!("agent-{id}"), "px4", [n, e, 0.0]);
            file += &format!("{id} {} px4\n", emu.url());
            emus.push(emu);
        }
    }
    let vehicles = dir.join("vehicles.txt");
    std::fs::write(&vehicles, file).unwrap();
    (emus, vehicles)
}

fn launch_cmd(path: &Path, vehicles: &Path, out: &Path) -> Command {
    let mut c = Command::new(EXE);
    c.args(["launch", "--speed", "1", "--quiet", "--vehicles"])
        .arg(vehicles)
        .arg("--out")
        .arg(out)
        .arg(path)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap()
}

#[test]
fn paper_fig4_through_four_px4_autopilots_converges() {
    let Some(py) = python() else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let path = scenario();
    let (emus, vehicles) = px4_fleet(&py, dir.path(), &path);
    eprintln!("flight folder: {}", dir.path().display());
    let out = dir.path().join("run");
    let t0 = Instant::now();
    let res = wait_output(launch_cmd(&path, &vehicles, &out).spawn().unwrap(), 180);
    let wall = t0.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert!(res.status.success(), "launch failed: {stderr}");
    assert!(!stderr.contains("lost during the run"), "{stderr}");
    let s = summary(&out);
    let (ev, ea) = (s["final_max_velocity_error"].as_f64().unwrap(), s["final_aa_position_error"].as_f64().unwrap());
    eprintln!(
        "paper-fig4-mavlink through 4 emulated PX4: final velocity error {ev:.4}, AA position error {ea:.4}, \
         formation error {}, min pair distance {}, t_reached {}, launch wall time {wall:.1} s",
        s["final_formation_error"], s["min_pair_distance"], s["t_reached"]
    );
    assert_eq!(s["status"], "ok");
    assert_eq!(s["t_reached"].as_f64().unwrap(), s["t_end"].as_f64().unwrap());
    if std::env::var_os("SKEIN_MAVLINK_KEEP").is_some() {
        let _ = dir.keep();
    }
    // A real-time flight against lagging vehicles: 0.019–0.102 m/s in five
    // flights (docs/autopilots.md), against 0.25–0.53 m/s for gains that
    // keep the vehicles swinging.
    assert!(ev < 0.15, "final velocity error {ev}");
    assert!(ea < 0.3, "final AA position error {ea}");
    for (i, emu) in emus.iter().enumerate() {
        let modes: Vec<i64> = emu.of_kind("mode").iter().map(|m| m["mode"].as_i64().unwrap()).collect();
        assert!(modes.contains(&PX4_OFFBOARD), "agent {}: modes {modes:?}", i + 1);
        assert!(!emu.of_kind("armed").is_empty(), "agent {}: never armed", i + 1);
        let flight = emu.flight_setpoints();
        assert!(flight.len() > 300, "agent {}: {} flight setpoints", i + 1, flight.len());
        // The 2-D swarm flew at the takeoff altitude (10 m: NED z = −10).
        let z = vec3(&emu.state_at(*flight.last().unwrap())["p"])[2];
        assert!((z + 10.0).abs() < 0.3, "agent {}: altitude {} at the end of the flight", i + 1, -z);
    }
}

#[test]
fn a_killed_node_leaves_its_vehicle_holding() {
    let Some(py) = python() else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let path = cut(dir.path(), 16.0);
    let (emus, vehicles) = px4_fleet(&py, dir.path(), &path);
    let out = dir.path().join("run");
    let launch = launch_cmd(&path, &vehicles, &out).spawn().unwrap();
    let launcher = launch.id();
    // The flight has begun when agent 2's vehicle gets velocity setpoints.
    let end = Instant::now() + Duration::from_secs(90);
    while emus[1].flight_setpoints().is_empty() {
        assert!(Instant::now() < end, "agent 2 never flew");
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_secs(4));
    let pid = agent_pid(launcher, 2).expect("agent 2's process");
    let killed = Instant::now();
    assert!(Command::new("kill").arg("-KILL").arg(pid.to_string()).status().unwrap().success());
    let res = wait_output(launch, 120);
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert!(res.status.success(), "launch failed: {stderr}");
    assert!(stderr.contains("lost during the run") && stderr.contains("agent 2"), "{stderr}");

    // Agent 2's vehicle: setpoints stopped at the kill, and the autopilot's own
    // offboard loss failsafe (COM_OF_LOSS_T 0.5 s) switched it to AUTO.LOITER.
    let e2 = &emus[1];
    let kill_t = (killed - e2.ready).as_secs_f64();
    let last_sp = e2.of_kind("setpoint").iter().map(t_of).fold(f64::NEG_INFINITY, f64::max);
    assert!((last_sp - kill_t).abs() < 0.5, "last setpoint at {last_sp:.2} s, killed at {kill_t:.2} s");
    let loss = e2.of_kind("mode").into_iter().find(|m| m["why"] == "offboard_loss").expect("an offboard loss");
    assert_eq!(loss["mode"].as_i64().unwrap(), PX4_LOITER);
    let dt = t_of(&loss) - last_sp;
    assert!((0.45..1.5).contains(&dt), "loss failsafe {dt:.2} s after the last setpoint");
    // It holds: at rest where it was within a few seconds, while the others flew on.
    let held = e2.state_at(t_of(&loss) + 3.0);
    let fin = e2.of_kind("state").pop().unwrap();
    let (p3, pf) = (vec3(&held["p"]), vec3(&fin["p"]));
    let drift = ((pf[0] - p3[0]).powi(2) + (pf[1] - p3[1]).powi(2) + (pf[2] - p3[2]).powi(2)).sqrt();
    assert!(drift < 0.3, "agent 2 drifted {drift:.2} m while holding");
    assert_eq!(fin["mode"].as_i64().unwrap(), PX4_LOITER);
    let e1 = &emus[0];
    let others_last = e1.flight_setpoints().last().copied().unwrap();
    let loss_wall = e2.ready + Duration::from_secs_f64(t_of(&loss));
    let others_last_wall = e1.ready + Duration::from_secs_f64(others_last);
    assert!(others_last_wall > loss_wall + Duration::from_secs(3), "agent 1 stopped flying with agent 2");
    eprintln!(
        "killed agent 2's node at {kill_t:.2} s (emulator clock): last setpoint {last_sp:.2} s, AUTO.LOITER at {:.2} s, \
         drift {drift:.3} m while holding",
        t_of(&loss)
    );
}

/// The pid of `skein-node agent --id <id>` among the children of `parent`.
fn agent_pid(parent: u32, id: usize) -> Option<u32> {
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<u32>() else { continue };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else { continue };
        // ppid is the second field after the parenthesised command name.
        let Some(ppid) = stat.rsplit_once(')').and_then(|(_, r)| r.split_whitespace().nth(1)) else { continue };
        if ppid.parse::<u32>().ok() != Some(parent) {
            continue;
        }
        let cmdline = std::fs::read(entry.path().join("cmdline")).unwrap_or_default();
        let args: Vec<&[u8]> = cmdline.split(|&b| b == 0).collect();
        let is_agent = args.get(1) == Some(&&b"agent"[..]);
        if is_agent && args.windows(2).any(|w| w[0] == b"--id" && w[1] == id.to_string().as_bytes()) {
            return Some(pid);
        }
    }
    None
}

#[test]
fn an_ardupilot_vehicle_takes_off_and_follows_the_leader() {
    let Some(py) = python() else { return };
    let _one = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let t_end = 15.0;
    let path = cut(dir.path(), t_end);
    let [e0, n0] = starts(&path)[0];
    let emu = Emu::spawn(&py, dir.path(), "agent-1", "ardupilot", [0.0; 3]);
    let (p_leader, p_agent) = (free_tcp_port(), free_tcp_port());
    // The takeoff (GUIDED, arm, NAV_TAKEOFF to 10 m) comes before the start.
    let start_at = skein_node::realtime::unix_now() + 12.0;
    let leader = Command::new(EXE)
        .args(["leader", "--rate", "20", "--scenario"])
        .arg(&path)
        .arg("--listen")
        .arg(format!("tcp/127.0.0.1:{p_leader}"))
        .arg("--start-at")
        .arg(start_at.to_string())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let _leader = Proc(leader);
    let agent = Command::new(EXE)
        .args(["agent", "--id", "1", "--realtime", "--scenario"])
        .arg(&path)
        .arg("--listen")
        .arg(format!("tcp/127.0.0.1:{p_agent}"))
        .arg("--connect")
        .arg(format!("tcp/127.0.0.1:{p_leader}"))
        .arg("--start-at")
        .arg(start_at.to_string())
        .args(["--vehicle", &emu.url(), "--autopilot", "ardupilot", "--origin", &format!("{e0},{n0},0")])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let res = wait_output(agent, 90);
    let stderr = String::from_utf8_lossy(&res.stderr);
    assert!(res.status.success(), "agent failed: {stderr}");
    assert!(!stderr.contains("warning"), "{stderr}");

    let modes: Vec<i64> = emu.of_kind("mode").iter().map(|m| m["mode"].as_i64().unwrap()).collect();
    assert!(modes.contains(&AP_GUIDED), "modes {modes:?}");
    assert_eq!(emu.of_kind("takeoff").len(), 1);
    assert_eq!(emu.of_kind("takeoff_done").len(), 1);
    let flight = emu.flight_setpoints();
    assert!(flight.len() > 200, "{} flight setpoints", flight.len());
    assert!(flight[0] > t_of(&emu.of_kind("takeoff_done")[0]), "setpoints before the takeoff ended");
    // At the end of the flight it flies with the leader at (1, 1) m/s (ENU;
    // NED (1, 1, 0)), at the takeoff altitude, on the leader's position.
    let t_last = *flight.last().unwrap();
    let st = emu.state_at(t_last);
    let (p, v) = (vec3(&st["p"]), vec3(&st["v"]));
    let (_, built) = load_scenario(&path).unwrap();
    let BuiltModel::D2(b) = built else { panic!("2-D") };
    let t_run = emu.ready_unix + t_of(&st) - start_at;
    let l = b.model.leader.state(t_run);
    let enu = [e0 + p[1], n0 + p[0]];
    let err = ((enu[0] - l.x[0]).powi(2) + (enu[1] - l.x[1]).powi(2)).sqrt();
    eprintln!(
        "ArduPilot vehicle at t = {:.2}: v (NED) {v:?}, altitude {:.2} m, {err:.3} m from the leader",
        t_run, -p[2]
    );
    assert!((v[0] - 1.0).abs() < 0.1 && (v[1] - 1.0).abs() < 0.1 && v[2].abs() < 0.1, "velocity {v:?}");
    assert!((p[2] + 10.0).abs() < 0.3, "altitude {}", -p[2]);
    assert!(err < 0.5, "{err} m from the leader");
}

/// `skein-node launch` with `args` and the vehicles file `text`: refused, and its stderr.
fn refused(dir: &Path, text: &str, args: &[&str]) -> String {
    let vehicles = dir.join("vehicles.txt");
    std::fs::write(&vehicles, text).unwrap();
    let out = dir.join("never");
    let t0 = Instant::now();
    let res = Command::new(EXE)
        .arg("launch")
        .args(args)
        .arg("--vehicles")
        .arg(&vehicles)
        .arg("--out")
        .arg(&out)
        .arg(scenario())
        .output()
        .unwrap();
    assert!(!res.status.success(), "{text:?} was accepted");
    assert!(!out.exists(), "an output folder was made");
    assert!(t0.elapsed() < Duration::from_secs(10), "refused only after {:?}", t0.elapsed());
    String::from_utf8_lossy(&res.stderr).into_owned()
}

#[test]
fn bad_vehicles_files_are_refused_before_any_process_starts() {
    let dir = tempfile::tempdir().unwrap();
    let ok = "1 mavlink:udpout:127.0.0.1:14541 px4\n";
    for (text, needle) in [
        ("1 mavlink:udpout:127.0.0.1:14541 px4\n# a comment\n7 mavlink:udpout:127.0.0.1:14547 px4\n", ":3"),
        ("7 mavlink:udpout:127.0.0.1:14547 px4\n", "1..=4"),
        ("2 mavlink:udpout:127.0.0.1:1 px4\n2 mavlink:udpout:127.0.0.1:2 px4\n", "already listed on line 1"),
        ("\n3 mavlink:udpout:127.0.0.1:14543\n", ":2"),
        ("3 mavlink:udpout:127.0.0.1:14543 px5\n", "px4 or ardupilot"),
        ("3 mavlink:serial:/dev/ttyACM0:57600 px4\n", "serial"),
        ("3 mavlink:udpout:127.0.0.1:14543 px4 1,2\n", "E,N,U"),
        ("3 gazebo px4\n", "mavlink:<url>"),
    ] {
        let e = refused(dir.path(), text, &["--quiet"]);
        assert!(e.contains("vehicles.txt") && e.contains(needle), "{text:?}: {e}");
    }
    let e = refused(dir.path(), ok, &["--lockstep", "--quiet"]);
    assert!(e.contains("--vehicles") && e.contains("real time"), "{e}");
    let e = refused(dir.path(), ok, &["--speed", "4", "--quiet"]);
    assert!(e.contains("--speed") && e.contains("real time"), "{e}");
    let res = Command::new(EXE)
        .args(["launch", "--quiet", "--vehicles", "/nonexistent/vehicles.txt"])
        .arg(scenario())
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&res.stderr);
    assert!(!res.status.success() && e.contains("--vehicles") && e.contains("/nonexistent"), "{e}");
}

#[test]
fn an_agent_flies_an_autopilot_only_in_real_time() {
    let agent = |extra: &[&str]| {
        let res =
            Command::new(EXE).args(["agent", "--id", "1", "--scenario"]).arg(scenario()).args(extra).output().unwrap();
        assert!(!res.status.success(), "{extra:?} was accepted");
        String::from_utf8_lossy(&res.stderr).into_owned()
    };
    let url = "mavlink:udpout:127.0.0.1:14541";
    let e = agent(&["--vehicle", url, "--autopilot", "px4"]);
    assert!(e.contains("--realtime"), "{e}");
    let e = agent(&["--realtime", "--vehicle", url]);
    assert!(e.contains("--autopilot"), "{e}");
    let e = agent(&["--realtime", "--vehicle", url, "--autopilot", "px4", "--speed", "2"]);
    assert!(e.contains("--speed"), "{e}");
    let e = agent(&["--realtime", "--vehicle", "sim", "--origin", "1,2,3"]);
    assert!(e.contains("--origin"), "{e}");
    let e = agent(&["--realtime", "--vehicle", url, "--autopilot", "px4", "--takeoff-alt", "-3"]);
    assert!(e.contains("--takeoff-alt"), "{e}");
}
