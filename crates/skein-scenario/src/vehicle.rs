//! # `[vehicle]`: what flies the formation
//!
//! The section that chooses each agent's dynamics (docs/vehicles.md):
//! `model = "point"` (the double integrator, the default: the run is
//! unchanged bit for bit) or `"quadrotor"` (the rigid body of
//! [`skein_core::vehicle::quadrotor`], flown by its attitude loop), for
//! every agent or per agent (`[[agents]] vehicle`). A quadrotor's
//! parameters come from a named preset (`crazyflie`, `x500`), each
//! overridable key by key; the formation controller and the attitude loop
//! run at their own rates. With a quadrotor in the swarm the run's
//! integrator is the core's [`Fleet`] (`sim.integrator` and `sim.dt` are
//! then not used).

use serde::{Deserialize, Serialize};
use skein_core::integrate::{Fleet, FleetConfig};
use skein_core::vehicle::{AttitudeGains, Quadrotor, VehicleModel, YawMode};

use crate::scenario::KeyProblem;
use crate::schema::{Bound, Field, Kind, opt};

/// `model` of `[vehicle]` and `vehicle` of `[[agents]]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum VehicleModelKey {
    /// The double integrator.
    #[default]
    Point,
    /// The rigid-body quadrotor.
    Quadrotor,
}

impl From<VehicleModelKey> for VehicleModel {
    fn from(k: VehicleModelKey) -> Self {
        match k {
            VehicleModelKey::Point => VehicleModel::Point,
            VehicleModelKey::Quadrotor => VehicleModel::Quadrotor,
        }
    }
}

/// `yaw` of `[vehicle]`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum YawKey {
    /// Held at 0.
    #[default]
    Hold,
    /// Along the horizontal velocity.
    Velocity,
}

/// `[vehicle]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleSection {
    /// `point` | `quadrotor`, for every agent without its own `vehicle`.
    pub model: VehicleModelKey,
    /// The quadrotor's parameters by name: `crazyflie` | `x500`.
    pub preset: String,
    /// Formation controller rate (Hz).
    pub formation_rate: f64,
    /// Attitude loop rate (Hz), a whole multiple of `formation_rate`.
    pub attitude_rate: f64,
    /// Desired yaw: `hold` | `velocity`.
    pub yaw: YawKey,
    /// Mass (kg; default: the preset's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mass: Option<f64>,
    /// Principal moments of inertia (kg m²).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inertia: Option<Vec<f64>>,
    /// Centre to rotor (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub arm: Option<f64>,
    /// `k_f` (N/(rad/s)²).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub thrust_coefficient: Option<f64>,
    /// `k_m` (N m/(rad/s)²).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub torque_coefficient: Option<f64>,
    /// `τ_m` (s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub motor_time_constant: Option<f64>,
    /// `Ω_min` (rad/s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_speed_min: Option<f64>,
    /// `Ω_max` (rad/s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_speed_max: Option<f64>,
    /// Linear drag per world axis (N/(m/s)).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub drag: Option<Vec<f64>>,
    /// Gravity (m/s²).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gravity: Option<f64>,
    /// Attitude gain `k_R` (1/s²).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub k_r: Option<f64>,
    /// Body-rate gain `k_ω` (1/s).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub k_omega: Option<f64>,
    /// Largest tilt asked for (degrees).
    pub max_tilt: f64,
    /// Largest body rate asked for (degrees per second).
    pub max_rate: f64,
}

impl Default for VehicleSection {
    fn default() -> Self {
        Self {
            model: VehicleModelKey::Point,
            preset: "crazyflie".into(),
            formation_rate: 50.0,
            attitude_rate: 500.0,
            yaw: YawKey::Hold,
            mass: None,
            inertia: None,
            arm: None,
            thrust_coefficient: None,
            torque_coefficient: None,
            motor_time_constant: None,
            rotor_speed_min: None,
            rotor_speed_max: None,
            drag: None,
            gravity: None,
            k_r: None,
            k_omega: None,
            max_tilt: 45.0,
            max_rate: skein_core::vehicle::quadrotor::DEFAULT_MAX_RATE_DEG,
        }
    }
}

const POS: Kind = Kind::Num(Bound::Positive);
const NONNEG: Kind = Kind::Num(Bound::NonNegative);

/// The keys of `[vehicle]`.
pub const VEHICLE: &[Field] = &[
    opt(
        "model",
        Kind::Choice(&["point", "quadrotor"]),
        "\"point\"",
        "Every agent's dynamics (an agent's own `vehicle` overrides it): the double integrator or the rigid-body quadrotor (a 2-D formation flies level, its altitude held).",
    ),
    opt(
        "preset",
        Kind::Choice(&Quadrotor::PRESETS),
        "\"crazyflie\"",
        "The quadrotor's parameters: a Crazyflie 2.x (30 g) or a 1.5 kg vehicle with PX4 x500 rotors; the keys below override them.",
    ),
    opt("formation_rate", POS, "50.0", "Rate of the formation controller (Hz); its command is held between ticks."),
    opt("attitude_rate", POS, "500.0", "Rate of the attitude loop (Hz), a whole multiple of formation_rate."),
    opt(
        "yaw",
        Kind::Choice(&["hold", "velocity"]),
        "\"hold\"",
        "Desired yaw: held at 0, or along the horizontal velocity.",
    ),
    opt("mass", POS, "the preset's", "Mass (kg)."),
    opt("inertia", Kind::Triple, "the preset's", "Principal moments of inertia J_x, J_y, J_z (kg m²)."),
    opt("arm", POS, "the preset's", "Distance from the centre to each rotor (m)."),
    opt("thrust_coefficient", POS, "the preset's", "k_f: a rotor's thrust is k_f Ω² (N/(rad/s)²)."),
    opt("torque_coefficient", POS, "the preset's", "k_m: a rotor's reaction torque is k_m Ω² (N m/(rad/s)²)."),
    opt("motor_time_constant", POS, "the preset's", "τ_m of the first-order motor lag (s)."),
    opt("rotor_speed_min", NONNEG, "the preset's", "Slowest rotor speed (rad/s)."),
    opt("rotor_speed_max", POS, "the preset's", "Fastest rotor speed (rad/s)."),
    opt("drag", Kind::Triple, "the preset's", "Linear drag per world axis (N/(m/s))."),
    opt("gravity", NONNEG, "the preset's (9.80665)", "Gravity (m/s²), along −z."),
    opt(
        "k_r",
        POS,
        "(0.5/τ_m, at most 25)²",
        "Attitude gain k_R per unit inertia (1/s²): √k_R is the loop's natural frequency.",
    ),
    opt("k_omega", POS, "1.8 √k_R", "Body-rate gain k_ω per unit inertia (1/s)."),
    opt("max_tilt", POS, "45.0", "Largest tilt (degrees, below 90), further limited to acos(m g / T_max)."),
    opt("max_rate", POS, "220.0", "Largest body rate the attitude loop asks for (degrees per second; PX4's default)."),
];

fn three(v: &Option<Vec<f64>>, default: [f64; 3], key: &str) -> Result<[f64; 3], KeyProblem> {
    match v {
        None => Ok(default),
        Some(v) if v.len() == 3 => Ok([v[0], v[1], v[2]]),
        Some(v) => Err(KeyProblem::new(key, format!("found {} numbers, expected 3", v.len()))),
    }
}

impl VehicleSection {
    /// The quadrotor these keys describe: the preset with each key set over it.
    pub fn quadrotor(&self) -> Result<Quadrotor, KeyProblem> {
        let base = Quadrotor::preset(&self.preset).ok_or_else(|| {
            KeyProblem::new(
                "vehicle.preset",
                format!("found \"{}\", expected one of {}", self.preset, Quadrotor::PRESETS.join(", ")),
            )
        })?;
        let q = Quadrotor {
            mass: self.mass.unwrap_or(base.mass),
            inertia: three(&self.inertia, base.inertia, "vehicle.inertia")?,
            arm: self.arm.unwrap_or(base.arm),
            thrust_coefficient: self.thrust_coefficient.unwrap_or(base.thrust_coefficient),
            torque_coefficient: self.torque_coefficient.unwrap_or(base.torque_coefficient),
            motor_time_constant: self.motor_time_constant.unwrap_or(base.motor_time_constant),
            rotor_speed_min: self.rotor_speed_min.unwrap_or(base.rotor_speed_min),
            rotor_speed_max: self.rotor_speed_max.unwrap_or(base.rotor_speed_max),
            drag: three(&self.drag, base.drag, "vehicle.drag")?,
            gravity: self.gravity.unwrap_or(base.gravity),
        };
        if let Some((key, message)) = q.problem() {
            return Err(KeyProblem::new(format!("vehicle.{key}"), message));
        }
        Ok(q)
    }

    /// The fleet's configuration for agents of `models`.
    pub fn fleet_config(&self, models: Vec<VehicleModel>) -> Result<FleetConfig, KeyProblem> {
        let vehicle = self.quadrotor()?;
        let mut gains = AttitudeGains::for_vehicle(&vehicle);
        if let Some(k) = self.k_r {
            gains.k_r = k;
            if self.k_omega.is_none() {
                gains.k_omega = 1.8 * k.sqrt();
            }
        }
        if let Some(k) = self.k_omega {
            gains.k_omega = k;
        }
        if !(self.max_tilt > 0.0 && self.max_tilt < 90.0) {
            return Err(KeyProblem::new(
                "vehicle.max_tilt",
                format!("found {}, expected degrees in (0, 90)", self.max_tilt),
            ));
        }
        gains.max_tilt = self.max_tilt.to_radians();
        if !(self.max_rate.is_finite() && self.max_rate > 0.0) {
            return Err(KeyProblem::new(
                "vehicle.max_rate",
                format!("found {}, expected degrees per second > 0", self.max_rate),
            ));
        }
        gains.max_rate = self.max_rate.to_radians();
        let config = FleetConfig {
            models,
            vehicle,
            gains,
            yaw: match self.yaw {
                YawKey::Hold => YawMode::Hold,
                YawKey::Velocity => YawMode::Velocity,
            },
            formation_rate: self.formation_rate,
            attitude_rate: self.attitude_rate,
        };
        config.ticks_per_formation().map_err(|m| KeyProblem::new("vehicle.attitude_rate", m))?;
        Ok(config)
    }

    /// The fleet that flies agents of `models` in a formation of `dim`
    /// dimensions (the integrator of a run with a quadrotor).
    pub fn fleet(&self, models: Vec<VehicleModel>, dim: usize) -> Result<Fleet, KeyProblem> {
        Fleet::new(self.fleet_config(models)?, dim).map_err(|m| KeyProblem::new("vehicle", m))
    }
}
