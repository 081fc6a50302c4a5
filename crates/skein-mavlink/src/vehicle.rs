//! # The vehicle: threads, sequences, failsafes
//!
//! [`MavlinkVehicle::connect`] opens the link and starts a reader thread
//! (keeps the latest HEARTBEAT, LOCAL_POSITION_NED, ATTITUDE,
//! GLOBAL_POSITION_INT of the autopilot and the COMMAND_ACKs) and a
//! heartbeat thread (HEARTBEAT at 1 Hz, MAV_TYPE_ONBOARD_CONTROLLER,
//! MAV_AUTOPILOT_INVALID), waits for the autopilot's heartbeat, asks for
//! the telemetry rates (MAV_CMD_SET_MESSAGE_INTERVAL) and starts the
//! streaming thread (SET_POSITION_TARGET_LOCAL_NED at the setpoint rate,
//! once there is something to stream).
//!
//! Failsafes, checked by the streaming thread at every setpoint:
//! autopilot heartbeat older than `heartbeat_timeout_s` → hold
//! ([`HoldReason::HeartbeatLost`]); the vehicle outside the geofence →
//! hold, latched ([`HoldReason::Geofence`]); no `command()` for
//! `command_timeout_s` → hold ([`HoldReason::CommandTimeout`]). A hold is a
//! position setpoint at the local position where the hold began with zero
//! velocity, so no stale velocity command stays active. `stop()` and drop
//! stream the hold for `stop_hold_s`, then end every thread; the
//! autopilot's own loss failsafe takes over (docs/autopilots.md).

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use mavlink::dialects::common::{
    ATTITUDE_DATA, COMMAND_ACK_DATA, COMMAND_LONG_DATA, GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA,
    LOCAL_POSITION_NED_DATA, MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, MavState, MavType,
    PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::error::MessageReadError;
use mavlink::{Connectable, Connection, MavConnection, MavHeader};

use crate::command::{AckVerdict, command_name, match_ack, result_name};
use crate::config::{Autopilot, MavlinkConfig, SetpointKind};
use crate::error::MavlinkError;
use crate::frame::{Origin, enu_to_ned, finite3, ned_to_enu};
use crate::setpoint::{Setpoint, accel_setpoint, hold_setpoint};

/// Position and velocity in the swarm frame (ENU; m, m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState3 {
    /// Position (m).
    pub position: [f64; 3],
    /// Velocity (m/s).
    pub velocity: [f64; 3],
}

/// Why the back end is holding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HoldReason {
    /// `hold()` was called, or `start()` holds before the first command.
    Requested,
    /// The autopilot's heartbeat stopped.
    HeartbeatLost,
    /// The vehicle left the geofence (latched until [`MavlinkVehicle::clear_geofence_hold`]).
    Geofence,
    /// No `command()` within `command_timeout_s`.
    CommandTimeout,
    /// `stop()` or drop.
    Stopped,
}

/// What became of a `command()`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandOutcome {
    /// It is streaming.
    Applied,
    /// A failsafe hold is in force and the command was not applied.
    Held(HoldReason),
}

/// The back end's status, for telemetry.
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    /// The autopilot's system and component ids, once heard.
    pub autopilot_id: Option<(u8, u8)>,
    /// HEARTBEAT custom_mode.
    pub custom_mode: u32,
    /// The mode's name (PX4 main/sub mode or ArduPilot Copter mode).
    pub mode: String,
    /// Whether the autopilot reports itself armed.
    pub armed: bool,
    /// Seconds since the autopilot's last heartbeat.
    pub heartbeat_age_s: Option<f64>,
    /// Whether the heartbeat is lost.
    pub heartbeat_lost: bool,
    /// Holding, and why.
    pub holding: Option<HoldReason>,
    /// Whether the vehicle is (or was, latched) outside the geofence.
    pub geofence_breach: bool,
    /// Setpoints sent so far.
    pub setpoints_sent: u64,
    /// Messages dropped as malformed, non-finite or from another sender.
    pub bad_messages: u64,
}

/// The mode name of a HEARTBEAT custom_mode: PX4's main mode in bits 16–23
/// and sub mode in 24–31; ArduPilot Copter's mode number.
pub fn mode_name(autopilot: Autopilot, custom_mode: u32) -> String {
    match autopilot {
        Autopilot::Px4 => {
            let main = (custom_mode >> 16) & 0xff;
            let sub = custom_mode >> 24;
            let m = ["?", "MANUAL", "ALTCTL", "POSCTL", "AUTO", "ACRO", "OFFBOARD", "STABILIZED", "RATTITUDE"];
            let name = m.get(main as usize).copied().unwrap_or("?");
            if main == 4 {
                let s = ["?", "READY", "TAKEOFF", "LOITER", "MISSION", "RTL", "LAND"];
                format!("AUTO.{}", s.get(sub as usize).copied().unwrap_or("?"))
            } else {
                name.to_string()
            }
        }
        Autopilot::ArduPilot => match custom_mode {
            0 => "STABILIZE",
            2 => "ALT_HOLD",
            3 => "AUTO",
            4 => "GUIDED",
            5 => "LOITER",
            6 => "RTL",
            9 => "LAND",
            16 => "POSHOLD",
            17 => "BRAKE",
            _ => "?",
        }
        .to_string(),
    }
}

#[derive(Debug, Clone, Copy)]
enum Intent {
    Idle,
    Accel { u: [f64; 3], at: Instant, p0: [f64; 3], v0: [f64; 3] },
    Hold { local_ned: [f64; 3] },
}

struct Inner {
    autopilot_id: Option<(u8, u8)>,
    last_heartbeat: Option<Instant>,
    custom_mode: u32,
    armed: bool,
    local: Option<(Instant, LOCAL_POSITION_NED_DATA)>,
    global: Option<(Instant, GLOBAL_POSITION_INT_DATA)>,
    attitude: Option<(Instant, ATTITUDE_DATA)>,
    intent: Intent,
    hold_reason: Option<HoldReason>,
    geofence_breach: bool,
    heartbeat_lost: bool,
    streaming: bool,
    setpoints_sent: u64,
}

struct Shared {
    cfg: MavlinkConfig,
    conn: Connection<MavMessage>,
    inner: Mutex<Inner>,
    acks: Mutex<VecDeque<(MavHeader, COMMAND_ACK_DATA)>>,
    ack_cv: Condvar,
    stop: AtomicBool,
    bad: AtomicU64,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Inner> {
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn header(&self) -> MavHeader {
        MavHeader { system_id: u32::from(self.cfg.system_id), component_id: self.cfg.component_id, sequence: 0 }
    }

    fn send(&self, what: &'static str, msg: &MavMessage) -> Result<(), MavlinkError> {
        self.conn.send(&self.header(), msg).map(|_| ()).map_err(|e| MavlinkError::Send { what, reason: e.to_string() })
    }

    fn handle(&self, h: MavHeader, msg: MavMessage) {
        let now = Instant::now();
        let mut inner = self.lock();
        let from_autopilot = |inner: &Inner| inner.autopilot_id.is_some_and(|(s, _)| u32::from(s) == h.system_id);
        match msg {
            MavMessage::HEARTBEAT(hb) => {
                if hb.mavtype == MavType::MAV_TYPE_GCS || hb.autopilot == MavAutopilot::MAV_AUTOPILOT_INVALID {
                    return;
                }
                let Ok(sys) = u8::try_from(h.system_id) else { return };
                if self.cfg.target_system.is_some_and(|t| t != sys) {
                    return;
                }
                if inner.autopilot_id.is_some_and(|(s, _)| s != sys) {
                    return;
                }
                inner.autopilot_id = Some((sys, h.component_id));
                inner.last_heartbeat = Some(now);
                inner.custom_mode = hb.custom_mode;
                inner.armed = hb.base_mode.contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
            }
            MavMessage::LOCAL_POSITION_NED(p) if from_autopilot(&inner) => {
                let ok = [p.x, p.y, p.z, p.vx, p.vy, p.vz].iter().all(|x| x.is_finite());
                if ok {
                    inner.local = Some((now, p));
                } else {
                    self.bad.fetch_add(1, Ordering::Relaxed);
                }
            }
            MavMessage::GLOBAL_POSITION_INT(g) if from_autopilot(&inner) => {
                if g.lat.abs() <= 900_000_000 && g.lon.abs() <= 1_800_000_000 {
                    inner.global = Some((now, g));
                } else {
                    self.bad.fetch_add(1, Ordering::Relaxed);
                }
            }
            MavMessage::ATTITUDE(a) if from_autopilot(&inner) => inner.attitude = Some((now, a)),
            MavMessage::COMMAND_ACK(a) => {
                drop(inner);
                let mut q = self.acks.lock().unwrap_or_else(|e| e.into_inner());
                q.push_back((h, a));
                while q.len() > 64 {
                    q.pop_front();
                }
                self.ack_cv.notify_all();
            }
            _ => {}
        }
    }

    /// The vehicle's state in its local frame with ENU axes (position, velocity).
    fn local_enu(inner: &Inner) -> Option<([f64; 3], [f64; 3])> {
        let (_, p) = inner.local.as_ref()?;
        let pos = ned_to_enu([f64::from(p.x), f64::from(p.y), f64::from(p.z)]);
        let vel = ned_to_enu([f64::from(p.vx), f64::from(p.vy), f64::from(p.vz)]);
        Some((pos, vel))
    }

    /// The swarm-frame state and the age of the message it came from.
    fn swarm_state(&self, inner: &Inner) -> Option<(VehicleState3, f64)> {
        match self.cfg.origin {
            Origin::LocalOffset(o) => {
                let (at, p) = inner.local.as_ref()?;
                let position = Origin::local_to_swarm(o, [f64::from(p.x), f64::from(p.y), f64::from(p.z)]);
                let velocity = ned_to_enu([f64::from(p.vx), f64::from(p.vy), f64::from(p.vz)]);
                Some((VehicleState3 { position, velocity }, at.elapsed().as_secs_f64()))
            }
            Origin::Global(r) => {
                let (at, g) = inner.global.as_ref()?;
                let (position, velocity) = r.global_int_to_enu(g.lat, g.lon, g.alt, [g.vx, g.vy, g.vz]);
                Some((VehicleState3 { position, velocity }, at.elapsed().as_secs_f64()))
            }
        }
    }

    fn set_hold(&self, inner: &mut Inner, reason: HoldReason) {
        if let Intent::Hold { .. } = inner.intent {
            // Keep the position held first; a stronger reason replaces a weaker one.
            if inner.hold_reason != Some(HoldReason::Geofence) {
                inner.hold_reason = Some(reason);
            }
            return;
        }
        if let Some((p, _)) = Self::local_enu(inner) {
            inner.intent = Intent::Hold { local_ned: enu_to_ned(p) };
            inner.hold_reason = Some(reason);
        }
    }

    fn heartbeat_age(inner: &Inner) -> Option<f64> {
        inner.last_heartbeat.map(|t| t.elapsed().as_secs_f64())
    }

    /// One streaming tick: failsafes, then the setpoint of the intent.
    fn stream_tick(&self) -> Option<Setpoint> {
        let mut inner = self.lock();
        let lost = Self::heartbeat_age(&inner).is_none_or(|a| a > self.cfg.heartbeat_timeout_s);
        if lost && !inner.heartbeat_lost && inner.autopilot_id.is_some() {
            inner.heartbeat_lost = true;
            self.set_hold(&mut inner, HoldReason::HeartbeatLost);
        } else if !lost {
            inner.heartbeat_lost = false;
        }
        if let Some(g) = self.cfg.geofence
            && let Some((s, _)) = self.swarm_state(&inner)
            && !g.contains(s.position)
        {
            inner.geofence_breach = true;
            self.set_hold(&mut inner, HoldReason::Geofence);
        }
        if let Intent::Accel { at, .. } = inner.intent
            && at.elapsed().as_secs_f64() > self.cfg.command_timeout_s
        {
            self.set_hold(&mut inner, HoldReason::CommandTimeout);
        }
        if !inner.streaming {
            return None;
        }
        match inner.intent {
            Intent::Idle => None,
            Intent::Hold { local_ned } => Some(hold_setpoint(local_ned)),
            Intent::Accel { u, at, p0, v0 } => {
                let dt = at.elapsed().as_secs_f64().min(self.cfg.command_timeout_s);
                let with_p = self.cfg.setpoint_kind == SetpointKind::PositionVelocityAccel;
                Some(accel_setpoint(&self.cfg.limits, with_p, p0, v0, u, dt))
            }
        }
    }

    fn send_setpoint(&self, s: &Setpoint, t0: Instant) -> Result<(), MavlinkError> {
        let (ts, tc) = self.lock().autopilot_id.unwrap_or((0, 0));
        let f = |v: f64| v as f32;
        let msg = MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: (t0.elapsed().as_millis() & 0xffff_ffff) as u32,
            x: f(s.position[0]),
            y: f(s.position[1]),
            z: f(s.position[2]),
            vx: f(s.velocity[0]),
            vy: f(s.velocity[1]),
            vz: f(s.velocity[2]),
            afx: f(s.accel[0]),
            afy: f(s.accel[1]),
            afz: f(s.accel[2]),
            yaw: 0.0,
            yaw_rate: 0.0,
            type_mask: PositionTargetTypemask::from_bits_truncate(s.type_mask),
            target_system: ts,
            target_component: tc,
            coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        });
        self.send("SET_POSITION_TARGET_LOCAL_NED", &msg)?;
        self.lock().setpoints_sent += 1;
        Ok(())
    }
}

fn reader_loop(sh: Arc<Shared>) {
    while !sh.stop.load(Ordering::Relaxed) {
        match sh.conn.recv() {
            Ok((h, m)) => sh.handle(h, m),
            Err(MessageReadError::Io(e)) => match e.kind() {
                std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted => {}
                // A closed TCP peer or an unreachable UDP port: wait, the heartbeat timeout tells the rest.
                _ => std::thread::sleep(Duration::from_millis(50)),
            },
            Err(MessageReadError::Parse(_)) => {
                sh.bad.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

fn heartbeat_loop(sh: Arc<Shared>) {
    let msg = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let mut next = Instant::now();
    while !sh.stop.load(Ordering::Relaxed) {
        // A `udpin:` link drops it until the peer is heard (the crate has no destination yet).
        let _ = sh.send("HEARTBEAT", &msg);
        next += Duration::from_secs(1);
        while !sh.stop.load(Ordering::Relaxed) && Instant::now() < next {
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

fn stream_loop(sh: Arc<Shared>) {
    let period = Duration::from_secs_f64(1.0 / sh.cfg.setpoint_rate_hz);
    let t0 = Instant::now();
    let mut next = Instant::now();
    while !sh.stop.load(Ordering::Relaxed) {
        if let Some(s) = sh.stream_tick() {
            let _ = sh.send_setpoint(&s, t0);
        }
        next += period;
        let now = Instant::now();
        if next > now {
            std::thread::sleep(next - now);
        } else if now - next > period * 5 {
            next = now; // overloaded: no burst to catch up
        }
    }
}

/// A vehicle flown through a MAVLink autopilot (see the module doc).
pub struct MavlinkVehicle {
    sh: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
    stopped: bool,
}

impl MavlinkVehicle {
    /// Opens the link, waits for the autopilot's heartbeat, asks for the
    /// telemetry rates and waits for the first positions; the vehicle then
    /// streams nothing until [`MavlinkVehicle::start`] or [`MavlinkVehicle::hold`].
    pub fn connect(cfg: MavlinkConfig) -> Result<MavlinkVehicle, MavlinkError> {
        let url = cfg.validate()?;
        let conn = url
            .address(Duration::from_millis(100))
            .connect::<MavMessage>()
            .map_err(|source| MavlinkError::Connect { url: cfg.url.clone(), source })?;
        let sh = Arc::new(Shared {
            cfg,
            conn,
            inner: Mutex::new(Inner {
                autopilot_id: None,
                last_heartbeat: None,
                custom_mode: 0,
                armed: false,
                local: None,
                global: None,
                attitude: None,
                intent: Intent::Idle,
                hold_reason: None,
                geofence_breach: false,
                heartbeat_lost: false,
                streaming: false,
                setpoints_sent: 0,
            }),
            acks: Mutex::new(VecDeque::new()),
            ack_cv: Condvar::new(),
            stop: AtomicBool::new(false),
            bad: AtomicU64::new(0),
        });
        let spawn = |name: &str, f: fn(Arc<Shared>), sh: &Arc<Shared>| {
            let sh = sh.clone();
            std::thread::Builder::new().name(name.to_string()).spawn(move || f(sh))
        };
        let mut threads = Vec::new();
        for (name, f) in [("mavlink-reader", reader_loop as fn(Arc<Shared>)), ("mavlink-heartbeat", heartbeat_loop)] {
            threads
                .push(spawn(name, f, &sh).map_err(|e| MavlinkError::Send { what: "thread", reason: e.to_string() })?);
        }
        let mut v = MavlinkVehicle { sh, threads, stopped: false };
        let timeout = v.sh.cfg.connect_timeout_s;
        if !v.wait_for(timeout, |i| i.autopilot_id.is_some()) {
            let url = v.sh.cfg.url.clone();
            v.shutdown();
            return Err(MavlinkError::NoHeartbeat { url, seconds: timeout });
        }
        let us = 1e6 / v.sh.cfg.telemetry_rate_hz;
        let global = matches!(v.sh.cfg.origin, Origin::Global(_));
        let mut ids = vec![32.0, 30.0]; // LOCAL_POSITION_NED, ATTITUDE
        if global {
            ids.push(33.0); // GLOBAL_POSITION_INT
        }
        for id in ids {
            if let Err(e) =
                v.send_command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, [id, us as f32, 0.0, 0.0, 0.0, 0.0, 0.0])
            {
                v.shutdown();
                return Err(e);
            }
        }
        let need: (&'static str, fn(&Inner) -> bool) = if global {
            ("GLOBAL_POSITION_INT and LOCAL_POSITION_NED", |i| i.global.is_some() && i.local.is_some())
        } else {
            ("LOCAL_POSITION_NED", |i| i.local.is_some())
        };
        if !v.wait_for(timeout, need.1) {
            v.shutdown();
            return Err(MavlinkError::NoTelemetry { what: need.0, seconds: timeout });
        }
        match spawn("mavlink-setpoints", stream_loop, &v.sh) {
            Ok(t) => v.threads.push(t),
            Err(e) => {
                v.shutdown();
                return Err(MavlinkError::Send { what: "thread", reason: e.to_string() });
            }
        }
        Ok(v)
    }

    fn wait_for(&self, seconds: f64, f: impl Fn(&Inner) -> bool) -> bool {
        let end = Instant::now() + Duration::from_secs_f64(seconds);
        while Instant::now() < end {
            if f(&self.sh.lock()) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        f(&self.sh.lock())
    }

    /// Sends `command` (COMMAND_LONG, params 1–7) to the autopilot and waits
    /// for its COMMAND_ACK (matched on command and target, see
    /// [`crate::command`]), `ack_timeout_s` per attempt, `ack_retries` resends
    /// (confirmation 1, 2, …). Ok on MAV_RESULT_ACCEPTED; otherwise the
    /// command and the result named, or "no COMMAND_ACK within X s".
    pub fn send_command(&self, command: MavCmd, params: [f32; 7]) -> Result<(), MavlinkError> {
        if params.iter().any(|p| p.is_nan()) {
            return Err(MavlinkError::NonFinite {
                what: "command parameters",
                value: [f64::from(params[0]), f64::from(params[1]), f64::from(params[6])],
            });
        }
        let Some((ts, tc)) = self.sh.lock().autopilot_id else {
            return Err(MavlinkError::NoHeartbeat { url: self.sh.cfg.url.clone(), seconds: 0.0 });
        };
        let attempts = self.sh.cfg.ack_retries + 1;
        let wait = Duration::from_secs_f64(self.sh.cfg.ack_timeout_s);
        for attempt in 0..attempts {
            self.sh.acks.lock().unwrap_or_else(|e| e.into_inner()).clear();
            let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: params[0],
                param2: params[1],
                param3: params[2],
                param4: params[3],
                param5: params[4],
                param6: params[5],
                param7: params[6],
                command,
                target_system: ts,
                target_component: tc,
                confirmation: attempt.min(255) as u8,
            });
            self.sh.send("COMMAND_LONG", &msg)?;
            let end = Instant::now() + wait;
            let mut q = self.sh.acks.lock().unwrap_or_else(|e| e.into_inner());
            loop {
                while let Some((h, a)) = q.pop_front() {
                    match match_ack(&h, &a, command, ts, self.sh.cfg.system_id, self.sh.cfg.component_id) {
                        AckVerdict::NotOurs => {}
                        AckVerdict::InProgress => {}
                        AckVerdict::Final(MavResult::MAV_RESULT_ACCEPTED) => return Ok(()),
                        AckVerdict::Final(r) => {
                            return Err(MavlinkError::CommandRejected {
                                command: command_name(command),
                                result: result_name(r),
                            });
                        }
                    }
                }
                let now = Instant::now();
                if now >= end {
                    break;
                }
                q = self.sh.ack_cv.wait_timeout(q, end - now).unwrap_or_else(|e| e.into_inner()).0;
            }
        }
        Err(MavlinkError::NoAck { command: command_name(command), seconds: self.sh.cfg.ack_timeout_s, attempts })
    }

    /// MAV_CMD_DO_SET_MODE with param1 = 1 (custom mode enabled), param2 =
    /// the custom main mode (PX4: 6 OFFBOARD; ArduPilot Copter: 4 GUIDED), param3 = the sub mode.
    pub fn set_mode(&self, custom_main: u32, custom_sub: u32) -> Result<(), MavlinkError> {
        self.send_command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, custom_main as f32, custom_sub as f32, 0.0, 0.0, 0.0, 0.0])
    }

    /// MAV_CMD_COMPONENT_ARM_DISARM, param1 = 1 to arm, 0 to disarm.
    pub fn arm(&self, arm: bool) -> Result<(), MavlinkError> {
        self.send_command(
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            [if arm { 1.0 } else { 0.0 }, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        )
    }

    fn altitude(&self) -> f64 {
        Shared::local_enu(&self.sh.lock()).map_or(f64::NAN, |(p, _)| p[2])
    }

    fn wait_altitude(&self, altitude: f64) -> Result<(), MavlinkError> {
        let secs = self.sh.cfg.takeoff_timeout_s;
        let near = (0.05 * altitude).max(0.3);
        // Near it and no longer climbing: a command's zero acceleration would keep a climb going.
        let settled =
            |i: &Inner| Shared::local_enu(i).is_some_and(|(p, v)| (p[2] - altitude).abs() < near && v[2].abs() < 0.2);
        if self.wait_for(secs, settled) {
            Ok(())
        } else {
            Err(MavlinkError::TakeoffTimeout { altitude, seconds: secs, reached: self.altitude() })
        }
    }

    /// The autopilot's sequence, then a hold until the first command:
    /// PX4 — hold setpoints stream for `prestream_s` (> 1 s at the setpoint
    /// rate), DO_SET_MODE OFFBOARD (1, 6), arm, and with `takeoff_altitude`
    /// a position setpoint that climbs to it (m above the local origin);
    /// ArduPilot Copter — DO_SET_MODE GUIDED (1, 4), arm, MAV_CMD_NAV_TAKEOFF
    /// to `takeoff_altitude` (param7; required), wait until within 5 % (at
    /// least 0.3 m) of it with under 0.2 m/s of climb, then hold setpoints stream.
    pub fn start(&mut self, takeoff_altitude: Option<f64>) -> Result<(), MavlinkError> {
        if self.stopped {
            return Err(MavlinkError::Stopped);
        }
        if let Some(h) = takeoff_altitude
            && !(h.is_finite() && h > 0.0)
        {
            return Err(MavlinkError::BadOption {
                name: "takeoff_altitude",
                value: h.to_string(),
                reason: "must be finite and > 0",
            });
        }
        match self.sh.cfg.autopilot {
            Autopilot::Px4 => {
                self.hold_now(HoldReason::Requested);
                std::thread::sleep(Duration::from_secs_f64(self.sh.cfg.prestream_s));
                self.set_mode(6, 0)?;
                self.arm(true)?;
                if let Some(h) = takeoff_altitude {
                    let mut inner = self.sh.lock();
                    if let Some((p, _)) = Shared::local_enu(&inner) {
                        inner.intent = Intent::Hold { local_ned: enu_to_ned([p[0], p[1], h]) };
                    }
                    drop(inner);
                    self.wait_altitude(h)?;
                    self.hold_now(HoldReason::Requested);
                }
            }
            Autopilot::ArduPilot => {
                let Some(h) = takeoff_altitude else {
                    return Err(MavlinkError::BadOption {
                        name: "takeoff_altitude",
                        value: "none".into(),
                        reason: "ArduPilot Copter flies guided setpoints only after MAV_CMD_NAV_TAKEOFF: give an altitude",
                    });
                };
                self.set_mode(4, 0)?;
                self.arm(true)?;
                self.send_command(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, h as f32])?;
                self.wait_altitude(h)?;
                self.hold_now(HoldReason::Requested);
            }
        }
        Ok(())
    }

    fn hold_now(&self, reason: HoldReason) {
        let mut inner = self.sh.lock();
        inner.intent = Intent::Idle;
        self.sh.set_hold(&mut inner, reason);
        inner.streaming = true;
    }

    /// The vehicle's position and velocity in the swarm frame at `t` (the
    /// latest telemetry; `t` is the node's clock, unused). Errors: heartbeat
    /// lost, no or stale position (older than the heartbeat timeout), non-finite numbers.
    pub fn state(&mut self, _t: f64) -> Result<VehicleState3, MavlinkError> {
        if self.stopped {
            return Err(MavlinkError::Stopped);
        }
        let inner = self.sh.lock();
        let timeout = self.sh.cfg.heartbeat_timeout_s;
        let age = Shared::heartbeat_age(&inner).unwrap_or(f64::INFINITY);
        if age > timeout {
            return Err(MavlinkError::HeartbeatLost { age, timeout });
        }
        let what =
            if matches!(self.sh.cfg.origin, Origin::Global(_)) { "GLOBAL_POSITION_INT" } else { "LOCAL_POSITION_NED" };
        let (s, age) = self.sh.swarm_state(&inner).ok_or(MavlinkError::NoTelemetry { what, seconds: 0.0 })?;
        if age > timeout {
            return Err(MavlinkError::StaleState { what, age });
        }
        if !finite3(s.position) || !finite3(s.velocity) {
            return Err(MavlinkError::NonFinite { what: "vehicle position", value: s.position });
        }
        Ok(s)
    }

    /// Commands the acceleration `u` (m/s², swarm ENU) from now on: the
    /// streaming thread sends `v_meas(now) + u (t − now)` with `u` as
    /// feed-forward (see [`crate::setpoint`]), clamped by the limits. NaN is
    /// refused. Under a geofence hold, or while the heartbeat is lost, the
    /// command is not applied and the outcome says why.
    pub fn command(&mut self, _t: f64, u: [f64; 3]) -> Result<CommandOutcome, MavlinkError> {
        if self.stopped {
            return Err(MavlinkError::Stopped);
        }
        if !finite3(u) {
            return Err(MavlinkError::NonFinite { what: "acceleration command", value: u });
        }
        let mut inner = self.sh.lock();
        if !inner.streaming {
            return Err(MavlinkError::NotStarted);
        }
        if inner.hold_reason == Some(HoldReason::Geofence) {
            return Ok(CommandOutcome::Held(HoldReason::Geofence));
        }
        if inner.heartbeat_lost {
            return Ok(CommandOutcome::Held(HoldReason::HeartbeatLost));
        }
        let Some((p0, v0)) = Shared::local_enu(&inner) else {
            return Err(MavlinkError::NoTelemetry { what: "LOCAL_POSITION_NED", seconds: 0.0 });
        };
        inner.intent = Intent::Accel { u, at: Instant::now(), p0, v0 };
        inner.hold_reason = None;
        Ok(CommandOutcome::Applied)
    }

    /// Holds at the current position until the next command: a position
    /// setpoint there with zero velocity. Calling it again keeps the first position.
    pub fn hold(&mut self, _t: f64) -> Result<(), MavlinkError> {
        if self.stopped {
            return Err(MavlinkError::Stopped);
        }
        let mut inner = self.sh.lock();
        if inner.local.is_none() {
            return Err(MavlinkError::NoTelemetry { what: "LOCAL_POSITION_NED", seconds: 0.0 });
        }
        self.sh.set_hold(&mut inner, HoldReason::Requested);
        inner.streaming = true;
        Ok(())
    }

    /// Ends a latched geofence hold (the vehicle then holds as requested until the next command).
    pub fn clear_geofence_hold(&mut self) {
        let mut inner = self.sh.lock();
        inner.geofence_breach = false;
        if inner.hold_reason == Some(HoldReason::Geofence) {
            inner.hold_reason = Some(HoldReason::Requested);
        }
    }

    /// The status for telemetry.
    pub fn status(&self) -> Status {
        let inner = self.sh.lock();
        Status {
            autopilot_id: inner.autopilot_id,
            custom_mode: inner.custom_mode,
            mode: mode_name(self.sh.cfg.autopilot, inner.custom_mode),
            armed: inner.armed,
            heartbeat_age_s: Shared::heartbeat_age(&inner),
            heartbeat_lost: inner.heartbeat_lost,
            holding: if matches!(inner.intent, Intent::Hold { .. }) { inner.hold_reason } else { None },
            geofence_breach: inner.geofence_breach,
            setpoints_sent: inner.setpoints_sent,
            bad_messages: self.sh.bad.load(Ordering::Relaxed),
        }
    }

    /// The latest ATTITUDE (roll, pitch, yaw in rad), if any.
    pub fn attitude(&self) -> Option<[f64; 3]> {
        self.sh.lock().attitude.as_ref().map(|(_, a)| [f64::from(a.roll), f64::from(a.pitch), f64::from(a.yaw)])
    }

    /// Commands a hold, streams it (and heartbeats) for `stop_hold_s`, then
    /// ends every thread; later calls return [`MavlinkError::Stopped`].
    pub fn stop(&mut self) {
        if self.stopped {
            return;
        }
        {
            let mut inner = self.sh.lock();
            if inner.streaming {
                self.sh.set_hold(&mut inner, HoldReason::Stopped);
                inner.hold_reason = Some(HoldReason::Stopped);
            }
        }
        std::thread::sleep(Duration::from_secs_f64(self.sh.cfg.stop_hold_s));
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stopped = true;
        self.sh.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

impl Drop for MavlinkVehicle {
    fn drop(&mut self) {
        self.stop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_names() {
        assert_eq!(mode_name(Autopilot::Px4, 6 << 16), "OFFBOARD");
        assert_eq!(mode_name(Autopilot::Px4, (4 << 16) | (3 << 24)), "AUTO.LOITER");
        assert_eq!(mode_name(Autopilot::Px4, 0xffff_ffff), "?");
        assert_eq!(mode_name(Autopilot::ArduPilot, 4), "GUIDED");
        assert_eq!(mode_name(Autopilot::ArduPilot, 12345), "?");
    }
}
