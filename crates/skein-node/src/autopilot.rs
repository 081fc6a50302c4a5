//! # Autopilots: a node flying a MAVLink vehicle
//!
//! What `skein-node agent --vehicle mavlink:<url> --autopilot px4|ardupilot`
//! flies. [`VehicleSpec`] is the choice of back end parsed from the command
//! line (or from a line of a launch's vehicles file, [`parse_vehicles_file`]);
//! [`Autopilot`] is skein-node's [`Vehicle`] over
//! [`skein_mavlink::MavlinkVehicle`] (docs/autopilots.md); [`build_vehicle`]
//! makes agent `i`'s vehicle of either kind.
//!
//! **Dimensions.** The MAVLink back end is 3-D (ENU). A 3-D swarm flies it
//! directly. A 2-D swarm flies at a constant altitude `z*`, the takeoff
//! altitude in the swarm frame: the adapter drops `z` from the state it
//! reports and adds the vertical command itself,
//!
//! `u_z = k_p (z* − z) − k_d v_z`, with `k_p` = [`ALT_KP`] = 1 s⁻² and
//! `k_d` = [`ALT_KD`] = 2 s⁻¹
//!
//! (critically damped, natural frequency 1 rad/s: an altitude step settles
//! in about 5 s without overshoot).
//!
//! **Limits.** The scenario's `[limits]` of the agent (`max_speed`,
//! `max_acceleration`, [`skein_core::Model::limits_of`]) become the back
//! end's [`skein_mavlink::Limits`], which clamp every setpoint; a limit the
//! scenario leaves unset keeps the back end's default (5 m/s, 3 m/s²).
//!
//! **Holds.** A command the back end does not apply because a failsafe hold
//! is in force (heartbeat lost, geofence) is not an error: the node flies
//! on, and the hold is logged once per change of its reason.
//!
//! ## References
//! - docs/autopilots.md (the back end, the autopilots' parameters, the procedure).
//! - docs/model.md §Control law (the acceleration a node commands).

use std::collections::BTreeMap;

use skein_mavlink::{
    Autopilot as AutopilotKind, CommandOutcome, GeoReference, HoldReason, MavlinkConfig, MavlinkVehicle, Origin,
};
use skein_scenario::scenario::BuiltModel;

use crate::vehicle::{SimVehicle, Vehicle, VehicleError, VehicleState};

/// `k_p` of the 2-D altitude hold (s⁻²): 1, with [`ALT_KD`] a critically
/// damped loop of natural frequency 1 rad/s.
pub const ALT_KP: f64 = 1.0;

/// `k_d` of the 2-D altitude hold (s⁻¹): 2 = 2·sqrt([`ALT_KP`]).
pub const ALT_KD: f64 = 2.0;

/// The takeoff altitude of a 2-D swarm's vehicles when none is given (m above the local origin): 10.
pub const DEFAULT_TAKEOFF_ALT: f64 = 10.0;

/// Input that does not say which vehicle to fly: the flag or line, the value and what is expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{what} {value:?}: {expected}")]
pub struct SpecError {
    /// The flag (`--vehicle`) or the place (`vehicles.txt:3`).
    pub what: String,
    /// The value as given.
    pub value: String,
    /// What is expected instead.
    pub expected: String,
}

fn spec_error(what: &str, value: &str, expected: impl Into<String>) -> SpecError {
    SpecError { what: what.to_string(), value: value.to_string(), expected: expected.into() }
}

/// Which vehicle a node flies.
#[derive(Debug, Clone, PartialEq)]
pub enum VehicleSpec {
    /// The simulated double integrator ([`SimVehicle`]) at the scenario's initial state.
    Sim,
    /// An autopilot over MAVLink, with every option of the back end.
    Mavlink(Box<MavlinkConfig>),
}

impl VehicleSpec {
    /// The vehicle named by the command line: `vehicle` is `sim` or
    /// `mavlink:<url>` (`udpin:HOST:PORT`, `udpout:HOST:PORT`,
    /// `tcpout:HOST:PORT`); with mavlink, `autopilot` (`px4` or
    /// `ardupilot`) is required and at most one of `origin` (`E,N,U`, m:
    /// the vehicle's local origin in the swarm frame, mode (a)) and
    /// `geo_ref` (`LAT,LON,ALT`, deg, deg, m AMSL: the swarm frame's origin,
    /// mode (b)) may be given; with sim, none of them. The default origin is
    /// mode (a) at `0,0,0`.
    pub fn parse(
        vehicle: &str,
        autopilot: Option<&str>,
        origin: Option<&str>,
        geo_ref: Option<&str>,
    ) -> Result<VehicleSpec, SpecError> {
        if vehicle == "sim" {
            for (flag, v) in [("--autopilot", autopilot), ("--origin", origin), ("--geo-ref", geo_ref)] {
                if let Some(v) = v {
                    return Err(spec_error(
                        flag,
                        v,
                        "only with --vehicle mavlink:<url> (the simulated vehicle has none)",
                    ));
                }
            }
            return Ok(VehicleSpec::Sim);
        }
        let Some(url) = vehicle.strip_prefix("mavlink:") else {
            return Err(spec_error(
                "--vehicle",
                vehicle,
                "expected sim or mavlink:<url> (udpin:HOST:PORT, udpout:HOST:PORT or tcpout:HOST:PORT)",
            ));
        };
        let Some(ap) = autopilot else {
            return Err(spec_error("--vehicle", vehicle, "a MAVLink vehicle needs --autopilot px4 or ardupilot"));
        };
        let kind = parse_autopilot("--autopilot", ap)?;
        let mut cfg = MavlinkConfig::new(url, kind);
        cfg.origin = match (origin, geo_ref) {
            (Some(o), Some(_)) => {
                return Err(spec_error("--origin", o, "give either --origin (mode a) or --geo-ref (mode b), not both"));
            }
            (Some(o), None) => Origin::LocalOffset(parse_triple("--origin", o, "E,N,U in metres, e.g. 5,0,0")?),
            (None, Some(g)) => {
                let [lat_deg, lon_deg, alt_m] =
                    parse_triple("--geo-ref", g, "LAT,LON,ALT (degrees, degrees, metres AMSL)")?;
                if lat_deg.abs() > 90.0 || lon_deg.abs() > 180.0 {
                    return Err(spec_error("--geo-ref", g, "latitude in [-90, 90], longitude in [-180, 180]"));
                }
                Origin::Global(GeoReference { lat_deg, lon_deg, alt_m })
            }
            (None, None) => Origin::LocalOffset([0.0; 3]),
        };
        cfg.validate().map_err(|e| spec_error("--vehicle", vehicle, e.to_string()))?;
        Ok(VehicleSpec::Mavlink(Box::new(cfg)))
    }
}

/// `px4` or `ardupilot` (also `arducopter`), for `what`.
fn parse_autopilot(what: &str, s: &str) -> Result<AutopilotKind, SpecError> {
    s.parse::<AutopilotKind>().map_err(|_| spec_error(what, s, "expected px4 or ardupilot"))
}

/// Three finite comma-separated numbers, for `what`.
fn parse_triple(what: &str, s: &str, expected: &str) -> Result<[f64; 3], SpecError> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let mut out = [0.0; 3];
    if parts.len() != 3 {
        return Err(spec_error(what, s, format!("expected {expected}")));
    }
    for (o, p) in out.iter_mut().zip(&parts) {
        *o = p
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| spec_error(what, s, format!("expected {expected}")))?;
    }
    Ok(out)
}

/// One line of a launch's vehicles file: agent `id` flies the autopilot at `url`.
#[derive(Debug, Clone, PartialEq)]
pub struct VehicleLine {
    /// The line number in the file (1-based).
    pub line: usize,
    /// The link (`udpin:…`, `udpout:…`, `tcpout:…`), without `mavlink:`.
    pub url: String,
    /// `px4` or `ardupilot`, as written.
    pub autopilot: String,
    /// The vehicle's local origin in the swarm frame (`E,N,U`), as written; `None`: `0,0,0`.
    pub origin: Option<String>,
}

impl VehicleLine {
    /// The `skein-node agent` arguments that fly this vehicle.
    pub fn agent_args(&self) -> Vec<String> {
        let mut a =
            vec!["--vehicle".into(), format!("mavlink:{}", self.url), "--autopilot".into(), self.autopilot.clone()];
        if let Some(o) = &self.origin {
            a.push("--origin".into());
            a.push(o.clone());
        }
        a
    }
}

/// The vehicles file `text` (named `origin` in errors) of a swarm of
/// agents `1..=n`: one line per agent, `<id> mavlink:<url> px4|ardupilot
/// [E,N,U]`, blank lines and `#` comments ignored. Each line is checked as
/// the agent's command line would be ([`VehicleSpec::parse`]); an id
/// outside `1..=n`, an id listed twice or a bad line is refused, naming
/// the line. Returns the lines by agent id (agents not listed fly `sim`).
pub fn parse_vehicles_file(text: &str, origin: &str, n: usize) -> Result<BTreeMap<usize, VehicleLine>, SpecError> {
    let mut out: BTreeMap<usize, VehicleLine> = BTreeMap::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let body = raw.split('#').next().unwrap_or("").trim();
        if body.is_empty() {
            continue;
        }
        let here = format!("{origin}:{line}");
        let fields: Vec<&str> = body.split_whitespace().collect();
        if !(3..=4).contains(&fields.len()) {
            return Err(spec_error(&here, body, "expected `<id> mavlink:<url> px4|ardupilot [E,N,U]`"));
        }
        let id = match fields[0].parse::<usize>() {
            Ok(id) if (1..=n).contains(&id) => id,
            _ => return Err(spec_error(&here, fields[0], format!("expected an agent id of the scenario, 1..={n}"))),
        };
        if let Some(first) = out.get(&id) {
            return Err(spec_error(&here, fields[0], format!("agent {id} is already listed on line {}", first.line)));
        }
        if !fields[1].starts_with("mavlink:") {
            return Err(spec_error(&here, fields[1], "expected mavlink:<url> (agents not listed fly sim)"));
        }
        let origin = fields.get(3).copied();
        VehicleSpec::parse(fields[1], Some(fields[2]), origin, None)
            .map_err(|e| spec_error(&here, body, e.to_string()))?;
        out.insert(
            id,
            VehicleLine {
                line,
                url: fields[1]["mavlink:".len()..].to_string(),
                autopilot: fields[2].to_string(),
                origin: origin.map(str::to_string),
            },
        );
    }
    Ok(out)
}

/// skein-node's [`Vehicle`] in `D` = 2 or 3 dimensions over a started
/// [`MavlinkVehicle`] (module docs: the 2-D altitude hold, the holds).
pub struct Autopilot<const D: usize> {
    vehicle: MavlinkVehicle,
    /// The altitude `z*` a 2-D swarm flies at (swarm frame, m).
    altitude: f64,
    /// The reason of the hold last reported by `command` (None: applied).
    held: Option<HoldReason>,
    /// The agent's 1-based id, for the log.
    id: usize,
}

impl<const D: usize> Autopilot<D> {
    /// The adapter of agent `id` (1-based) over a started `vehicle`; a 2-D
    /// swarm holds the altitude `altitude` (swarm frame, m; unused in 3-D).
    /// Errors unless `D` is 2 or 3 and `altitude` is finite.
    pub fn new(vehicle: MavlinkVehicle, altitude: f64, id: usize) -> Result<Self, VehicleError> {
        if D != 2 && D != 3 {
            return Err(VehicleError(format!("a MAVLink vehicle flies a 2-D or 3-D swarm, not {D}-D")));
        }
        if !altitude.is_finite() {
            return Err(VehicleError(format!("altitude {altitude}: not finite")));
        }
        Ok(Self { vehicle, altitude, held: None, id })
    }

    /// The back end.
    pub fn mavlink(&self) -> &MavlinkVehicle {
        &self.vehicle
    }
}

fn mav_error(e: skein_mavlink::MavlinkError) -> VehicleError {
    VehicleError(format!("MAVLink: {e}"))
}

impl<const D: usize> Vehicle<D> for Autopilot<D> {
    /// The first `D` axes of the back end's swarm-frame state.
    fn state(&mut self, t: f64) -> Result<VehicleState<D>, VehicleError> {
        let s = self.vehicle.state(t).map_err(mav_error)?;
        let (mut position, mut velocity) = ([0.0; D], [0.0; D]);
        position.copy_from_slice(&s.position[..D]);
        velocity.copy_from_slice(&s.velocity[..D]);
        Ok(VehicleState { position, velocity })
    }

    /// `u` in 3-D; in 2-D `(u_x, u_y, k_p (z* − z) − k_d v_z)` (module docs).
    fn command(&mut self, t: f64, u: [f64; D]) -> Result<(), VehicleError> {
        let mut u3 = [0.0; 3];
        u3[..D].copy_from_slice(&u);
        if D == 2 {
            let s = self.vehicle.state(t).map_err(mav_error)?;
            u3[2] = ALT_KP * (self.altitude - s.position[2]) - ALT_KD * s.velocity[2];
        }
        let outcome = self.vehicle.command(t, u3).map_err(mav_error)?;
        let held = match outcome {
            CommandOutcome::Applied => None,
            CommandOutcome::Held(r) => Some(r),
        };
        if held != self.held {
            match held {
                Some(r) => eprintln!(
                    "skein-node: agent-{}: t = {t:.3}: the autopilot holds ({r:?}): command not applied",
                    self.id
                ),
                None => eprintln!("skein-node: agent-{}: t = {t:.3}: commands applied again", self.id),
            }
            self.held = held;
        }
        Ok(())
    }

    fn hold(&mut self, t: f64) -> Result<(), VehicleError> {
        self.vehicle.hold(t).map_err(mav_error)
    }
}

/// Agent `agent`'s (0-based) vehicle in either dimension.
pub enum AgentVehicle {
    /// A 2-D swarm's.
    D2(Box<dyn Vehicle<2>>),
    /// A 3-D swarm's.
    D3(Box<dyn Vehicle<3>>),
}

/// Agent `agent`'s (0-based) vehicle of the scenario `built` as `spec` says:
/// [`SimVehicle::from_state`] at the initial state, or for MAVLink the
/// back end with the agent's `[limits]`, connected and started
/// ([`MavlinkVehicle::start`]) to `takeoff_alt` (m above the local origin;
/// default: [`DEFAULT_TAKEOFF_ALT`] in 2-D, in 3-D the agent's initial `z`
/// less the origin's `U` in mode (a), its initial `z` in mode (b)), then
/// wrapped in [`Autopilot`]. A 2-D swarm holds the takeoff altitude in the
/// swarm frame (`U + takeoff_alt` in mode (a); in mode (b) the altitude
/// measured once the takeoff ended).
pub fn build_vehicle(
    spec: &VehicleSpec,
    built: &BuiltModel,
    agent: usize,
    takeoff_alt: Option<f64>,
) -> Result<AgentVehicle, VehicleError> {
    match built {
        BuiltModel::D2(b) => Ok(AgentVehicle::D2(build_dim::<2>(spec, &b.model, &b.y0, agent, takeoff_alt)?)),
        BuiltModel::D3(b) => Ok(AgentVehicle::D3(build_dim::<3>(spec, &b.model, &b.y0, agent, takeoff_alt)?)),
    }
}

/// [`build_vehicle`] in `D` dimensions.
fn build_dim<const D: usize>(
    spec: &VehicleSpec,
    model: &skein_core::Model<D>,
    y0: &[f64],
    agent: usize,
    takeoff_alt: Option<f64>,
) -> Result<Box<dyn Vehicle<D>>, VehicleError> {
    let n = y0.len() / (2 * D);
    if agent >= n {
        return Err(VehicleError(format!("agent {}: the scenario has agents 1..={n}", agent + 1)));
    }
    let cfg = match spec {
        VehicleSpec::Sim => return Ok(Box::new(SimVehicle::<D>::from_state(y0, agent))),
        VehicleSpec::Mavlink(cfg) => cfg,
    };
    let mut cfg: MavlinkConfig = (**cfg).clone();
    let limits = model.limits_of(agent);
    if limits.max_speed.is_finite() && limits.max_speed > 0.0 {
        cfg.limits.max_speed = limits.max_speed;
    }
    if limits.max_acceleration.is_finite() && limits.max_acceleration > 0.0 {
        cfg.limits.max_accel = limits.max_acceleration;
    }
    let up = match cfg.origin {
        Origin::LocalOffset(o) => o[2],
        Origin::Global(_) => 0.0,
    };
    let takeoff = match takeoff_alt {
        Some(h) => h,
        None if D == 3 => y0[agent * D + 2] - up,
        None => DEFAULT_TAKEOFF_ALT,
    };
    if !(takeoff.is_finite() && takeoff > 0.0) {
        return Err(VehicleError(format!(
            "--takeoff-alt {takeoff}: the takeoff altitude (m above the vehicle's local origin) must be > 0"
        )));
    }
    let id = agent + 1;
    eprintln!("skein-node: agent-{id}: connecting to the {:?} autopilot at {}", cfg.autopilot, cfg.url);
    let mut v = MavlinkVehicle::connect(cfg.clone()).map_err(mav_error)?;
    eprintln!("skein-node: agent-{id}: taking off to {takeoff} m");
    v.start(Some(takeoff)).map_err(mav_error)?;
    let altitude = match cfg.origin {
        Origin::LocalOffset(o) => o[2] + takeoff,
        Origin::Global(_) => v.state(0.0).map_err(mav_error)?.position[2],
    };
    eprintln!("skein-node: agent-{id}: airborne, holding at {altitude} m (swarm frame)");
    Ok(Box::new(Autopilot::<D>::new(v, altitude, id)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn command_lines() {
        assert_eq!(VehicleSpec::parse("sim", None, None, None).unwrap(), VehicleSpec::Sim);
        let VehicleSpec::Mavlink(c) =
            VehicleSpec::parse("mavlink:udpin:0.0.0.0:14540", Some("px4"), Some("5,0,1"), None).unwrap()
        else {
            panic!("not mavlink")
        };
        assert_eq!(c.autopilot, AutopilotKind::Px4);
        assert_eq!(c.origin, Origin::LocalOffset([5.0, 0.0, 1.0]));
        let VehicleSpec::Mavlink(c) =
            VehicleSpec::parse("mavlink:tcpout:127.0.0.1:5760", Some("ardupilot"), None, Some("47.4,8.5,488")).unwrap()
        else {
            panic!("not mavlink")
        };
        assert!(matches!(c.origin, Origin::Global(_)));
        for (v, ap, o, g, needle) in [
            ("mavlink:udpin:0.0.0.0:14540", None, None, None, "--autopilot"),
            ("mavlink:udpin:0.0.0.0:14540", Some("px5"), None, None, "px4 or ardupilot"),
            ("mavlink:udpin:0.0.0.0:14540", Some("px4"), Some("1,2"), None, "E,N,U"),
            ("mavlink:udpin:0.0.0.0:14540", Some("px4"), Some("1,2,3"), Some("0,0,0"), "not both"),
            ("mavlink:udpin:0.0.0.0:14540", Some("px4"), None, Some("95,0,0"), "latitude"),
            ("mavlink:serial:/dev/ttyACM0:57600", Some("px4"), None, None, "serial"),
            ("sim", Some("px4"), None, None, "only with --vehicle mavlink"),
            ("gazebo", None, None, None, "sim or mavlink"),
        ] {
            let e = VehicleSpec::parse(v, ap, o, g).unwrap_err().to_string();
            assert!(e.contains(needle), "{v} {ap:?} {o:?} {g:?}: {e}");
        }
    }

    #[test]
    fn vehicles_files() {
        let text =
            "# the field\n1 mavlink:udpin:0.0.0.0:14541 px4 0,0,0\n\n3 mavlink:udpout:10.0.0.3:14550 ardupilot # far\n";
        let m = parse_vehicles_file(text, "v.txt", 4).unwrap();
        assert_eq!(m.len(), 2);
        assert_eq!(
            m[&1].agent_args(),
            ["--vehicle", "mavlink:udpin:0.0.0.0:14541", "--autopilot", "px4", "--origin", "0,0,0"]
        );
        assert_eq!(m[&3].line, 4);
        for (text, needle) in [
            ("5 mavlink:udpin:0.0.0.0:1 px4", "v.txt:1"),
            ("0 mavlink:udpin:0.0.0.0:1 px4", "1..=4"),
            ("1 mavlink:udpin:0.0.0.0:1 px4\n1 mavlink:udpin:0.0.0.0:2 px4", "already listed on line 1"),
            ("1 sim px4", "mavlink:<url>"),
            ("1 mavlink:udpin:0.0.0.0:1", "expected `<id>"),
            ("1 mavlink:udpin:0.0.0.0:1 px4 1,2", "E,N,U"),
            ("\n\n2 mavlink:nope px4", "v.txt:3"),
        ] {
            let e = parse_vehicles_file(text, "v.txt", 4).unwrap_err().to_string();
            assert!(e.contains(needle), "{text:?}: {e}");
        }
    }
}
