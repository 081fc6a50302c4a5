//! # Fleet: the vehicles in place of the integrator
//!
//! The formation layer sees a swarm as the state `y = [x; v]` that an
//! [`Integrator`] advances under `ẏ = [v; u(t, y)]`. A [`Fleet`] is such an
//! integrator whose agents are vehicles: it samples the formation
//! controller `u` at the formation rate and holds it, runs each
//! quadrotor's attitude loop ([`Quadrotor::rotor_command`]) at the
//! attitude rate and holds its rotor command, and integrates the rigid
//! bodies between those instants with classical Runge–Kutta steps, the
//! quaternion renormalised after each ([`crate::vehicle`]). The driver's events, communication
//! instants and `r_s` crossings end steps as with any integrator (a step
//! never passes a tick of the inner loop or a `t_stop`), so the formation
//! layer's event handling is unchanged; the controller reads what the
//! events and messages changed at its next tick, as on a vehicle.
//!
//! Per agent ([`VehicleModel`]):
//!
//! - **quadrotor**: the 17-number state of [`crate::vehicle::quadrotor`];
//! - **point**: a double integrator under the held command, integrated
//!   exactly (`x += v h + ½ u h²`, `v += u h`): the sampled-data point
//!   mass. (A swarm of point agents only runs the ordinary integrators, for
//!   which `u` is continuous in time.)
//!
//! A failed agent (its `ẋ` is zero where `v` is not: [`crate::model::Dynamics`])
//! stays where it is. Dense output is the cubic Hermite interpolant of
//! `(x, v)` and `(v, v̇)` at the ends of the step, exact for the point
//! agents. The vehicle's telemetry ([`Telemetry`]) is kept over the run.
//!
//! The formation period must be a whole number of attitude periods; tick
//! `k` is at `k·h_a` exactly, the formation ticks every `m`-th.
//!
//! **Planar formations** (`D = 2`): the formation lives in the horizontal
//! plane and the vehicles fly in 3-D. Each quadrotor's commanded
//! acceleration is the formation's `(u_x, u_y)` with an altitude hold,
//! `a_z = −k_z (z − z₀) − k_vz v_z` with `k_z = 4 s⁻², k_vz = 4 s⁻¹`
//! (critically damped at 2 rad/s) and `z₀` the altitude it started at
//! (0), evaluated at each attitude tick; the formation layer sees `(x, y)`
//! and `(v_x, v_y)`.

use super::{IntegrateError, Integrator, OdeSystem, Stats};
#[cfg(feature = "parallel")]
use crate::parallel::PARALLEL_MIN_AGENTS;
use crate::vehicle::quadrotor::{AttitudeGains, Quadrotor, STATE_LEN, State, at};
use crate::vehicle::{VehicleModel, YawMode};

/// Altitude hold of a planar formation (module docs): `k_z` (1/s²) and `k_vz` (1/s).
const ALTITUDE_GAINS: (f64, f64) = (4.0, 4.0);

/// Speed below which [`YawMode::Velocity`] holds the last yaw (m/s).
const YAW_MIN_SPEED: f64 = 0.1;

/// The inner loop's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetConfig {
    /// Each agent's dynamics.
    pub models: Vec<VehicleModel>,
    /// The quadrotors' parameters.
    pub vehicle: Quadrotor,
    /// The attitude loop's gains.
    pub gains: AttitudeGains,
    /// Desired yaw.
    pub yaw: YawMode,
    /// Formation controller rate (Hz).
    pub formation_rate: f64,
    /// Attitude loop rate (Hz), a whole multiple of the formation rate.
    pub attitude_rate: f64,
}

impl FleetConfig {
    /// Attitude ticks per formation tick, if the rates are valid.
    pub fn ticks_per_formation(&self) -> Result<u64, String> {
        let (f, a) = (self.formation_rate, self.attitude_rate);
        if !(f.is_finite() && f > 0.0 && a.is_finite() && a > 0.0) {
            return Err(format!("the rates must be finite and > 0 Hz, got formation {f}, attitude {a}"));
        }
        let m = (a / f).round();
        if m < 1.0 || (m - a / f).abs() > 1e-9 * (a / f) {
            return Err(format!(
                "attitude_rate {a} Hz must be a whole multiple of formation_rate {f} Hz (the formation controller runs every m-th attitude tick)"
            ));
        }
        if m > 1e6 {
            return Err(format!("attitude_rate / formation_rate = {m} is too large (at most 10⁶)"));
        }
        Ok(m as u64)
    }
}

/// What the vehicles did over the run (quadrotors only).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Telemetry {
    /// Largest tilt seen at the end of a step (rad).
    pub max_tilt: f64,
    /// Time during which some rotor of some vehicle was saturated (s).
    pub saturated_time: f64,
    /// Largest `|u − v̇|` between the formation's command and the
    /// achieved acceleration at the end of a step (m/s²).
    pub max_acceleration_gap: f64,
}

/// Agent `i`'s part of an attitude tick: its command (3), rotor command (4),
/// saturation flag and desired yaw.
type TickSlots<'a> = (usize, (((&'a mut [f64], &'a mut [f64]), &'a mut bool), &'a mut f64));

/// Agent `i`'s part of a step: its body (17), acceleration (`D`), position and velocity in `y` (`D` each).
type StepSlots<'a> = (usize, (((&'a mut [f64], &'a mut [f64]), &'a mut [f64]), &'a mut [f64]));

/// What one step did to the vehicles, folded over agents by the largest (an
/// order-free reduction: the same for any thread count).
#[derive(Debug, Clone, Copy, Default)]
struct Flown {
    tilt: f64,
    gap: f64,
    saturated: bool,
}

impl Flown {
    fn max(self, other: Self) -> Self {
        Self {
            tilt: self.tilt.max(other.tilt),
            gap: self.gap.max(other.gap),
            saturated: self.saturated || other.saturated,
        }
    }
}

/// `|a − b|` of two accelerations.
fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}

/// Everything one step changes, kept to retake the step ([`Integrator::redo`]).
#[derive(Debug, Clone)]
struct Snapshot {
    t: f64,
    y: Vec<f64>,
    body: Vec<f64>,
    accel: Vec<f64>,
    /// The formation controller's held output (`D` per agent).
    formation: Vec<f64>,
    /// The acceleration each vehicle flies (3 per agent; with the altitude hold in 2-D).
    command: Vec<f64>,
    rotor_command: Vec<f64>,
    saturated: Vec<bool>,
    desired_yaw: Vec<f64>,
    failed: Vec<bool>,
    next_tick: u64,
    telemetry: Telemetry,
}

/// Vehicles flying the formation controller (module docs).
#[derive(Debug, Clone)]
pub struct Fleet {
    config: FleetConfig,
    n: usize,
    dim: usize,
    per_formation: u64,
    h_attitude: f64,
    started: bool,
    /// Each vehicle's altitude at the start, `z₀` of a planar formation's hold.
    altitude: Vec<f64>,
    /// The current step's state (`now`) and the one at its start (`prev`).
    now: Snapshot,
    prev: Snapshot,
    rhs: Vec<f64>,
    stats: Stats,
}

/// Remainders below this fraction of an attitude period are absorbed into the step.
const ABSORB: f64 = 1e-9;

impl Fleet {
    /// A fleet of `config.models.len()` agents whose formation has `dim`
    /// dimensions, 2 or 3 (the state has `2·dim·N` numbers). Errors: rates
    /// that do not fit ([`FleetConfig::ticks_per_formation`]) or a vehicle
    /// that cannot fly ([`Quadrotor::problem`]).
    pub fn new(config: FleetConfig, dim: usize) -> Result<Self, String> {
        if dim != 2 && dim != 3 {
            return Err(format!("a fleet flies a formation of 2 or 3 dimensions, not {dim}"));
        }
        let per_formation = config.ticks_per_formation()?;
        if config.models.contains(&VehicleModel::Quadrotor)
            && let Some(p) = config.vehicle.problem()
        {
            return Err(format!("{}: {}", p.0, p.1));
        }
        let g = &config.gains;
        if !(g.k_r.is_finite() && g.k_r > 0.0 && g.k_omega.is_finite() && g.k_omega > 0.0) {
            return Err(format!("the attitude gains must be finite and > 0, got k_R {}, k_ω {}", g.k_r, g.k_omega));
        }
        if !(g.max_tilt > 0.0 && g.max_tilt < std::f64::consts::FRAC_PI_2) {
            return Err(format!("max_tilt must be in (0°, 90°), got {}°", g.max_tilt.to_degrees()));
        }
        let n = config.models.len();
        let snapshot = Snapshot {
            t: 0.0,
            y: vec![0.0; 2 * dim * n],
            body: vec![0.0; STATE_LEN * n],
            accel: vec![0.0; dim * n],
            formation: vec![0.0; dim * n],
            command: vec![0.0; 3 * n],
            rotor_command: vec![0.0; 4 * n],
            saturated: vec![false; n],
            desired_yaw: vec![0.0; n],
            failed: vec![false; n],
            next_tick: 0,
            telemetry: Telemetry::default(),
        };
        Ok(Self {
            h_attitude: 1.0 / config.attitude_rate,
            per_formation,
            config,
            n,
            dim,
            started: false,
            altitude: vec![0.0; n],
            prev: snapshot.clone(),
            now: snapshot,
            rhs: vec![0.0; 2 * dim * n],
            stats: Stats::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &FleetConfig {
        &self.config
    }

    /// Agent `i`'s full state (a point agent's attitude stays level).
    pub fn state(&self, i: usize) -> &State {
        self.now.body[i * STATE_LEN..(i + 1) * STATE_LEN].try_into().expect("17 numbers")
    }

    /// The acceleration agent `i` flies: the held formation command `u_i`
    /// (with the altitude hold in a planar formation).
    pub fn command(&self, i: usize) -> [f64; 3] {
        std::array::from_fn(|k| self.now.command[3 * i + k])
    }

    /// Agent `i`'s acceleration `v̇_i` at the end of the last step, in 3-D.
    pub fn acceleration(&self, i: usize) -> [f64; 3] {
        match self.config.models[i] {
            _ if self.now.failed[i] => [0.0; 3],
            VehicleModel::Point => self.command(i),
            VehicleModel::Quadrotor => self.config.vehicle.acceleration(self.state(i)),
        }
    }

    /// Agent `i`'s tracking error `|u_i − v̇_i|`: the acceleration asked
    /// for against the one achieved at the end of the last step.
    pub fn tracking_error(&self, i: usize) -> f64 {
        distance(&self.command(i), &self.acceleration(i))
    }

    /// Whether agent `i`'s last rotor command saturated.
    pub fn saturated(&self, i: usize) -> bool {
        self.now.saturated[i]
    }

    /// The vehicles' telemetry so far.
    pub fn telemetry(&self) -> Telemetry {
        self.now.telemetry
    }

    fn tick_time(&self, k: u64) -> f64 {
        k as f64 * self.h_attitude
    }

    /// Copies `y = [x; v]` into the bodies' positions and velocities (a
    /// planar formation keeps each body's altitude).
    fn load(&mut self, y: &[f64]) {
        let (n, d) = (self.n, self.dim);
        for i in 0..n {
            let s = &mut self.now.body[i * STATE_LEN..(i + 1) * STATE_LEN];
            s[at::X..at::X + d].copy_from_slice(&y[d * i..d * i + d]);
            s[at::V..at::V + d].copy_from_slice(&y[d * (n + i)..d * (n + i) + d]);
        }
        self.now.y.copy_from_slice(y);
    }

    /// Recomputes the achieved accelerations from the bodies.
    fn refresh_acceleration(&mut self) {
        let d = self.dim;
        for i in 0..self.n {
            let a = self.acceleration(i);
            self.now.accel[d * i..d * i + d].copy_from_slice(&a[..d]);
        }
    }

    /// The ticks due at the start of a step: the formation controller
    /// (every `m`-th) and the attitude loops.
    fn run_ticks(&mut self, sys: &dyn OdeSystem) {
        let t = self.now.t;
        let k = self.now.next_tick;
        if t < self.tick_time(k) - ABSORB * self.h_attitude {
            return;
        }
        let (n, d) = (self.n, self.dim);
        if k.is_multiple_of(self.per_formation) {
            sys.rhs(t, &self.now.y, &mut self.rhs);
            self.stats.rhs_evaluations += 1;
            self.now.formation.copy_from_slice(&self.rhs[d * n..]);
            for i in 0..n {
                // Dynamics gives ẋ_i = 0 for a failed agent, v_i otherwise (bit for bit).
                self.now.failed[i] = self.rhs[d * i..d * i + d] != self.now.y[d * (n + i)..d * (n + i) + d];
            }
        }
        let (config, now) = (&self.config, &mut self.now);
        let (formation, failed, body, altitude) = (&now.formation, &now.failed, &now.body, &self.altitude);
        // Agent i's attitude loop: its command, its rotor speeds, its yaw.
        let tick = |(i, (((command, rotors), saturated), yaw)): TickSlots<'_>| {
            let s: &State = body[i * STATE_LEN..(i + 1) * STATE_LEN].try_into().expect("17 numbers");
            let quad = config.models[i] == VehicleModel::Quadrotor;
            let mut a = [0.0; 3];
            a[..d].copy_from_slice(&formation[d * i..d * i + d]);
            if d == 2 && quad {
                let (kz, kv) = ALTITUDE_GAINS;
                a[2] = -kz * (s[at::X + 2] - altitude[i]) - kv * s[at::V + 2];
            }
            command.copy_from_slice(&a);
            if !quad || failed[i] {
                return;
            }
            if config.yaw == YawMode::Velocity && s[at::V].hypot(s[at::V + 1]) > YAW_MIN_SPEED {
                *yaw = s[at::V + 1].atan2(s[at::V]);
            }
            let (cmd, sat) = config.vehicle.rotor_command(&config.gains, s, &a, *yaw);
            rotors.copy_from_slice(&cmd);
            *saturated = sat;
        };
        #[cfg(feature = "parallel")]
        if n >= PARALLEL_MIN_AGENTS {
            use rayon::prelude::*;
            now.command
                .par_chunks_mut(3)
                .zip(now.rotor_command.par_chunks_mut(4))
                .zip(now.saturated.par_iter_mut())
                .zip(now.desired_yaw.par_iter_mut())
                .enumerate()
                .for_each(tick);
            now.next_tick = k + 1;
            return;
        }
        now.command
            .chunks_mut(3)
            .zip(now.rotor_command.chunks_mut(4))
            .zip(now.saturated.iter_mut())
            .zip(now.desired_yaw.iter_mut())
            .enumerate()
            .for_each(tick);
        // The first tick after t (t is on tick k, or within the absorbed remainder past it).
        self.now.next_tick = k + 1;
    }

    /// Integrates every agent over `h` with the commands held.
    fn advance(&mut self, h: f64) -> Result<(), usize> {
        let (n, d) = (self.n, self.dim);
        let (config, now) = (&self.config, &mut self.now);
        let (command, rotor_command, failed, saturated) =
            (&now.command, &now.rotor_command, &now.failed, &now.saturated);
        let (xs, vs) = now.y.split_at_mut(d * n);
        // Agent i over h: its largest tilt, its command-to-achieved gap, whether a rotor saturated.
        let step = |(i, (((s, acc), x), v)): StepSlots<'_>| {
            let u: [f64; 3] = command[3 * i..3 * i + 3].try_into().expect("3 numbers");
            if failed[i] {
                acc.fill(0.0);
                return Flown::default();
            }
            let mut flown = Flown::default();
            let a = match config.models[i] {
                VehicleModel::Point => {
                    for k in 0..d {
                        s[at::X + k] += h * s[at::V + k] + 0.5 * h * h * u[k];
                        s[at::V + k] += h * u[k];
                    }
                    u
                }
                VehicleModel::Quadrotor => {
                    let cmd: &[f64; 4] = rotor_command[4 * i..4 * i + 4].try_into().expect("4 rotors");
                    let state: &State = (&*s).try_into().expect("17 numbers");
                    let next = config.vehicle.rk4_step(state, cmd, h);
                    s.copy_from_slice(&next);
                    let a = config.vehicle.acceleration(&next);
                    flown.tilt = crate::vehicle::quadrotor::tilt(&crate::vehicle::quadrotor::attitude(&next));
                    flown.gap = distance(&a, &u);
                    flown.saturated = saturated[i];
                    a
                }
            };
            acc.copy_from_slice(&a[..d]);
            x.copy_from_slice(&s[at::X..at::X + d]);
            v.copy_from_slice(&s[at::V..at::V + d]);
            flown
        };
        // Every agent over h, in parallel from PARALLEL_MIN_AGENTS on (the fold is order-free).
        // The closure holds the parallel branch's early return; without the
        // feature it is called where it is declared.
        #[cfg_attr(not(feature = "parallel"), allow(clippy::redundant_closure_call))]
        let flown = (|| {
            #[cfg(feature = "parallel")]
            if n >= PARALLEL_MIN_AGENTS {
                use rayon::prelude::*;
                return now
                    .body
                    .par_chunks_mut(STATE_LEN)
                    .zip(now.accel.par_chunks_mut(d))
                    .zip(xs.par_chunks_mut(d))
                    .zip(vs.par_chunks_mut(d))
                    .enumerate()
                    .map(step)
                    .reduce(Flown::default, Flown::max);
            }
            now.body
                .chunks_mut(STATE_LEN)
                .zip(now.accel.chunks_mut(d))
                .zip(xs.chunks_mut(d))
                .zip(vs.chunks_mut(d))
                .enumerate()
                .map(step)
                .fold(Flown::default(), Flown::max)
        })();
        if let Some(index) = now.y.iter().position(|c| !c.is_finite()) {
            return Err(index);
        }
        let tm = &mut now.telemetry;
        tm.max_tilt = tm.max_tilt.max(flown.tilt);
        tm.max_acceleration_gap = tm.max_acceleration_gap.max(flown.gap);
        if flown.saturated {
            tm.saturated_time += h;
        }
        Ok(())
    }

    /// One step from `now` to at most `t_stop` (`now.t < t_stop`).
    fn take_step(&mut self, sys: &dyn OdeSystem, t_stop: f64) -> Result<(), IntegrateError> {
        let t = self.now.t;
        self.prev.clone_from(&self.now);
        self.run_ticks(sys);
        let tick = self.tick_time(self.now.next_tick);
        let end = if t_stop <= tick || t_stop - tick < ABSORB * self.h_attitude { t_stop } else { tick };
        let h = end - t;
        if let Err(index) = self.advance(h) {
            std::mem::swap(&mut self.now, &mut self.prev);
            self.prev.clone_from(&self.now);
            return Err(IntegrateError::NonFinite { t, index });
        }
        self.now.t = end;
        Ok(())
    }
}

impl Integrator for Fleet {
    fn name(&self) -> &'static str {
        "fleet-rk4"
    }

    /// Takes `y`'s positions and velocities where they differ from the
    /// fleet's (the first reset sets every quadrotor in hover); keeps the
    /// attitudes, rotor speeds and held commands.
    fn reset(&mut self, sys: &dyn OdeSystem, t: f64, y: &[f64]) {
        let (n, d) = (self.n, self.dim);
        debug_assert_eq!(sys.len(), 2 * d * n, "the system's length differs from the fleet's");
        let fresh = !self.started;
        if fresh {
            self.started = true;
            let vehicle = self.config.vehicle;
            for i in 0..n {
                let x = std::array::from_fn(|k| if k < d { y[d * i + k] } else { 0.0 });
                let v = std::array::from_fn(|k| if k < d { y[d * (n + i) + k] } else { 0.0 });
                self.altitude[i] = x[2];
                let s = vehicle.hover(x, v);
                self.now.body[i * STATE_LEN..(i + 1) * STATE_LEN].copy_from_slice(&s);
                self.now.rotor_command[4 * i..4 * i + 4].copy_from_slice(&s[at::ROTOR..at::ROTOR + 4]);
            }
            // The first tick at or after t.
            self.now.next_tick = (t / self.h_attitude - ABSORB).ceil().max(0.0) as u64;
        }
        // The accelerations follow from the bodies: recomputed only when they changed.
        if fresh || self.now.y != y {
            self.load(y);
            self.refresh_acceleration();
        }
        self.now.t = t;
        self.prev.clone_from(&self.now);
    }

    fn step(&mut self, sys: &dyn OdeSystem, t_stop: f64) -> Result<(), IntegrateError> {
        if t_stop <= self.now.t || t_stop.is_nan() {
            return Ok(());
        }
        self.take_step(sys, t_stop)?;
        self.stats.steps_accepted += 1;
        Ok(())
    }

    /// Retakes the last step from its start so that it ends at `t_new`
    /// (the same ticks run at its start, with the same inputs).
    fn redo(&mut self, sys: &dyn OdeSystem, t_new: f64) -> Result<(), IntegrateError> {
        let t0 = self.prev.t;
        if t_new <= t0 || t_new.is_nan() || t0 == self.now.t {
            return Ok(());
        }
        let t_new = t_new.min(self.now.t);
        std::mem::swap(&mut self.now, &mut self.prev);
        let rhs_before = self.stats.rhs_evaluations;
        self.take_step(sys, t_new)?;
        // The formation controller is evaluated again on the same state: count it once.
        self.stats.rhs_evaluations = rhs_before;
        Ok(())
    }

    fn t(&self) -> f64 {
        self.now.t
    }

    fn t_prev(&self) -> f64 {
        self.prev.t
    }

    fn y(&self) -> &[f64] {
        &self.now.y
    }

    /// Cubic Hermite interpolation of `(x, v)` and `(v, v̇)` between the
    /// ends of the step (module docs).
    fn interpolate_range(&self, t: f64, range: std::ops::Range<usize>, out: &mut [f64]) {
        let (t0, t1) = (self.prev.t, self.now.t);
        let h = t1 - t0;
        let d = self.dim;
        let nd = d * self.n;
        if h <= 0.0 {
            out.copy_from_slice(&self.now.y[range]);
            return;
        }
        let s = ((t - t0) / h).clamp(0.0, 1.0);
        let (s2, s3) = (s * s, s * s * s);
        let h00 = 2.0 * s3 - 3.0 * s2 + 1.0;
        let h10 = s3 - 2.0 * s2 + s;
        let h01 = -2.0 * s3 + 3.0 * s2;
        let h11 = s3 - s2;
        for (o, c) in out.iter_mut().zip(range) {
            let (p0, p1) = (self.prev.y[c], self.now.y[c]);
            let (m0, m1) = if c < nd {
                if self.now.failed[c / d] { (0.0, 0.0) } else { (self.prev.y[nd + c], self.now.y[nd + c]) }
            } else {
                (self.prev.accel[c - nd], self.now.accel[c - nd])
            };
            *o = h00 * p0 + h10 * h * m0 + h01 * p1 + h11 * h * m1;
        }
    }

    fn stats(&self) -> Stats {
        self.stats
    }

    fn workspace_bytes(&self) -> usize {
        let per = |s: &Snapshot| {
            8 * (s.y.len()
                + s.body.len()
                + s.accel.len()
                + s.formation.len()
                + s.command.len()
                + s.rotor_command.len()
                + s.desired_yaw.len())
                + s.saturated.len()
                + s.failed.len()
        };
        per(&self.now) + per(&self.prev) + 8 * (self.rhs.len() + self.altitude.len())
    }

    fn fleet(&self) -> Option<&Fleet> {
        Some(self)
    }
}
