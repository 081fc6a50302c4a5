//! # Quadrotor: rigid body, rotors and attitude loop
//!
//! docs/vehicles.md. The state of one vehicle, 17 numbers in the world
//! frame (ENU, `z` up) and the body frame (`x` forward, `z` along the
//! rotor axes):
//!
//! ```text
//! s = [x (3), v (3), q = (w, x, y, z) (4), ω (3, body), Ω (4, rotor speeds)]
//!
//! ẋ = v
//! m v̇ = R(q) e₃ Σ_k f_k − m g e₃ − c_D ∘ v        f_k = k_f Ω_k²
//! q̇ = ½ q ⊗ (0, ω)
//! J ω̇ = τ − ω × J ω                               τ = B f   (the mixer)
//! Ω̇_k = (Ω_cmd,k − Ω_k) / τ_m                     Ω_cmd,k ∈ [Ω_min, Ω_max]
//! ```
//!
//! with `J = diag(J_x, J_y, J_z)`, linear drag `c_D` in the world frame,
//! and four rotors in the X configuration at `ℓ (±1, ±1, 0)/√2`: rotor 1 at
//! `(+, +)`, 2 at `(+, −)`, 3 at `(−, −)`, 4 at `(−, +)`, their reaction
//! torques about `z` of signs `(+, −, +, −)`, so that
//!
//! ```text
//! T   = f₁ + f₂ + f₃ + f₄
//! τ_x = a (f₁ − f₂ − f₃ + f₄)        a = ℓ/√2
//! τ_y = a (−f₁ − f₂ + f₃ + f₄)
//! τ_z = κ (f₁ − f₂ + f₃ − f₄)        κ = k_m / k_f
//! ```
//!
//! The rows of this matrix are orthogonal, so its inverse is its transpose
//! scaled row by row ([`Quadrotor::rotor_forces`]).
//!
//! **The inner loop** ([`Quadrotor::rotor_command`]) turns a commanded
//! acceleration `a` into rotor speeds, the geometric controller on SO(3)
//! of Lee, Leok and McClamroch (2010):
//!
//! ```text
//! F   = m (a + g e₃) + c_D ∘ v                 desired force, limited (below)
//! b₃d = F / |F|,  b₁c = (cos ψ_d, sin ψ_d, 0),  b₂d = b₃d × b₁c / |·|,  b₁d = b₂d × b₃d
//! e_R = ½ (R_dᵀ R − Rᵀ R_d)^∨,   e_ω = ω            (desired body rates zero)
//! τ   = J (−K_ω (ω − ω_d)) + ω × J ω       ω_d = −K_ω⁻¹ K_R e_R, |ω_d| ≤ ω_max
//! T   = F · R e₃
//! ```
//!
//! which is `J (−K_R e_R − K_ω e_ω) + ω × J ω` while the rate asked for,
//! `ω_d`, stays below `ω_max` (default 220°/s, PX4's rate limit): a large
//! attitude error is then turned at that rate instead of with a torque the
//! rotors cannot give.
//!
//! with `K_R = diag(k_R, k_R, ¼ k_R)`, `K_ω = diag(k_ω, k_ω, ½ k_ω)`: the
//! gains are per unit inertia, so that `√k_R` is the roll and pitch loop's
//! natural frequency whatever the vehicle, and yaw, whose torque (rotor
//! drag) is the weakest, runs at half of it. The mixer gives way yaw first
//! ([`Quadrotor::allocate`]). Limits: the vertical part of
//! `F` is kept in `[T_min, T_max]` (`T = 4 k_f Ω²` at `Ω_min`, `Ω_max`), its
//! horizontal part within `F_z tan θ_max` and `√(T_max² − F_z²)`; `θ_max` is
//! the smaller of the configured tilt and `acos(m g / T_max)`, the largest
//! tilt at which the vehicle still holds its height. Each rotor's force is
//! clipped to `[k_f Ω_min², k_f Ω_max²]` (a *saturated* rotor).
//!
//! ## References
//! - T. Lee, M. Leok, N. H. McClamroch, "Geometric tracking control of a
//!   quadrotor UAV on SE(3)", 49th IEEE CDC (2010) 5420–5425,
//!   doi:10.1109/CDC.2010.5717652.
//! - J. Förster, *System identification of the Crazyflie 2.0 nano
//!   quadrocopter*, BSc thesis, ETH Zürich (2015): the Crazyflie's mass,
//!   inertia and rotor coefficients, as RotorPy's `crazyflie_params.py`
//!   carries them.
//! - S. Folk, J. Paulos, V. Kumar, "RotorPy: a Python-based multirotor
//!   simulator with aerodynamics for education and research", RSS workshop
//!   (2023), arXiv:2306.04485.

use nalgebra::{Matrix3, Vector3};

/// Numbers in one vehicle's state.
pub const STATE_LEN: usize = 17;

/// One vehicle's state `[x, v, q, ω, Ω]` (module docs).
pub type State = [f64; STATE_LEN];

/// Offsets of the parts of a [`State`].
pub mod at {
    /// Position (world).
    pub const X: usize = 0;
    /// Velocity (world).
    pub const V: usize = 3;
    /// Attitude quaternion `(w, x, y, z)`, body to world.
    pub const Q: usize = 6;
    /// Body rates.
    pub const W: usize = 10;
    /// Rotor speeds (rad/s).
    pub const ROTOR: usize = 13;
}

/// Sign of each rotor's position `(x, y)` over `ℓ/√2`, and of its reaction torque.
const ROTOR_X: [f64; 4] = [1.0, 1.0, -1.0, -1.0];
const ROTOR_Y: [f64; 4] = [1.0, -1.0, -1.0, 1.0];
const ROTOR_TURN: [f64; 4] = [1.0, -1.0, 1.0, -1.0];

/// The physical parameters of a quadrotor (SI units, module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quadrotor {
    /// Mass `m` (kg).
    pub mass: f64,
    /// Principal moments of inertia `(J_x, J_y, J_z)` (kg m²).
    pub inertia: [f64; 3],
    /// Distance `ℓ` from the centre to each rotor (m).
    pub arm: f64,
    /// Thrust coefficient `k_f` (N/(rad/s)²).
    pub thrust_coefficient: f64,
    /// Reaction-torque coefficient `k_m` (N m/(rad/s)²).
    pub torque_coefficient: f64,
    /// Motor time constant `τ_m` (s).
    pub motor_time_constant: f64,
    /// Slowest rotor speed `Ω_min` (rad/s).
    pub rotor_speed_min: f64,
    /// Fastest rotor speed `Ω_max` (rad/s).
    pub rotor_speed_max: f64,
    /// Linear drag `c_D` per world axis (N/(m/s)).
    pub drag: [f64; 3],
    /// Gravity `g` (m/s²).
    pub gravity: f64,
}

/// The yaw loop's natural frequency over that of roll and pitch.
pub const YAW_GAIN: f64 = 0.5;

/// Standard gravity (m/s²).
pub const STANDARD_GRAVITY: f64 = 9.80665;

impl Quadrotor {
    /// A Crazyflie 2.x: Förster's identified mass, inertia and rotor
    /// coefficients with the motor limits and time constant of RotorPy's
    /// `crazyflie_params.py` (mass 0.03 kg, `J = (1.43, 1.43, 2.89)·10⁻⁵`,
    /// arm 0.043 m, `k_f = 2.3·10⁻⁸`, `k_m = 7.8·10⁻¹⁰`, `Ω ∈ [0, 2500]`,
    /// `τ_m = 0.072 s`); thrust to weight 1.95. Its small linear drag (10⁻³
    /// N/(m/s) horizontally) is this crate's assumption.
    pub fn crazyflie() -> Self {
        Self {
            mass: 0.03,
            inertia: [1.43e-5, 1.43e-5, 2.89e-5],
            arm: 0.043,
            thrust_coefficient: 2.3e-8,
            torque_coefficient: 7.8e-10,
            motor_time_constant: 0.072,
            rotor_speed_min: 0.0,
            rotor_speed_max: 2500.0,
            drag: [1e-3, 1e-3, 2e-3],
            gravity: STANDARD_GRAVITY,
        }
    }

    /// A 1.5 kg quadrotor with the rotors and geometry of PX4's `x500`
    /// simulation airframe (`k_f = 8.54858·10⁻⁶`, moment constant 0.016 m,
    /// `Ω_max = 1000 rad/s`, rotors at `(±0.174, ±0.174)` m, motor time
    /// constants 0.0125 s up and 0.025 s down, here 0.02 s both ways), its
    /// inertia scaled from the airframe's 2 kg to 1.5 kg; thrust to weight
    /// 2.32. Linear drag 0.1 N/(m/s) horizontally is this crate's assumption.
    pub fn x500() -> Self {
        let k_f = 8.54858e-6;
        Self {
            mass: 1.5,
            inertia: [0.02166666666666667 * 0.75, 0.02166666666666667 * 0.75, 0.04 * 0.75],
            arm: 0.174 * std::f64::consts::SQRT_2,
            thrust_coefficient: k_f,
            torque_coefficient: 0.016 * k_f,
            motor_time_constant: 0.02,
            rotor_speed_min: 0.0,
            rotor_speed_max: 1000.0,
            drag: [0.1, 0.1, 0.2],
            gravity: STANDARD_GRAVITY,
        }
    }

    /// The preset called `name` (`crazyflie`, `x500`).
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "crazyflie" => Some(Self::crazyflie()),
            "x500" => Some(Self::x500()),
            _ => None,
        }
    }

    /// Names of the presets.
    pub const PRESETS: [&'static str; 2] = ["crazyflie", "x500"];

    /// The total thrust `T = k_f Σ Ω_k²` of state `s` (N).
    pub fn thrust(&self, s: &State) -> f64 {
        (0..4).map(|k| self.thrust_coefficient * s[at::ROTOR + k] * s[at::ROTOR + k]).sum()
    }

    /// Largest total thrust `T_max = 4 k_f Ω_max²` (N).
    pub fn max_thrust(&self) -> f64 {
        4.0 * self.thrust_coefficient * self.rotor_speed_max * self.rotor_speed_max
    }

    /// Smallest total thrust `T_min = 4 k_f Ω_min²` (N).
    pub fn min_thrust(&self) -> f64 {
        4.0 * self.thrust_coefficient * self.rotor_speed_min * self.rotor_speed_min
    }

    /// The rotor speed of hover, `√(m g / (4 k_f))`.
    pub fn hover_rotor_speed(&self) -> f64 {
        (self.mass * self.gravity / (4.0 * self.thrust_coefficient)).sqrt()
    }

    /// Why these parameters cannot fly, if they cannot: the parameter to
    /// change and what is wrong with it (a non-positive or non-finite
    /// quantity, `Ω_min ≥ Ω_max`, or thrust that cannot hover: `T_max ≤ m g`
    /// or `T_min ≥ m g`).
    pub fn problem(&self) -> Option<(&'static str, String)> {
        let positive = [
            ("mass", self.mass),
            ("inertia", self.inertia[0]),
            ("inertia", self.inertia[1]),
            ("inertia", self.inertia[2]),
            ("arm", self.arm),
            ("thrust_coefficient", self.thrust_coefficient),
            ("torque_coefficient", self.torque_coefficient),
            ("motor_time_constant", self.motor_time_constant),
            ("rotor_speed_max", self.rotor_speed_max),
        ];
        if let Some((key, v)) = positive.into_iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
            return Some((key, format!("expected a finite number > 0, found {v}")));
        }
        let nonnegative = [
            ("rotor_speed_min", self.rotor_speed_min),
            ("gravity", self.gravity),
            ("drag", self.drag[0]),
            ("drag", self.drag[1]),
            ("drag", self.drag[2]),
        ];
        if let Some((key, v)) = nonnegative.into_iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
            return Some((key, format!("expected a finite number ≥ 0, found {v}")));
        }
        if self.rotor_speed_min >= self.rotor_speed_max {
            let message =
                format!("found {}, expected below rotor_speed_max {}", self.rotor_speed_min, self.rotor_speed_max);
            return Some(("rotor_speed_min", message));
        }
        let weight = self.mass * self.gravity;
        if self.max_thrust() <= weight {
            let message = format!(
                "the rotors' largest thrust 4·k_f·Ω_max² = {:.4} N does not lift the weight m·g = {weight:.4} N",
                self.max_thrust()
            );
            return Some(("rotor_speed_max", message));
        }
        if self.min_thrust() >= weight {
            let message = format!(
                "the rotors' smallest thrust 4·k_f·Ω_min² = {:.4} N exceeds the weight m·g = {weight:.4} N",
                self.min_thrust()
            );
            return Some(("rotor_speed_min", message));
        }
        None
    }

    /// The state of hover at `x` with velocity `v`: level, yaw 0, no body
    /// rates, every rotor at [`Quadrotor::hover_rotor_speed`].
    pub fn hover(&self, x: [f64; 3], v: [f64; 3]) -> State {
        let mut s = [0.0; STATE_LEN];
        s[at::X..at::X + 3].copy_from_slice(&x);
        s[at::V..at::V + 3].copy_from_slice(&v);
        s[at::Q] = 1.0;
        s[at::ROTOR..at::ROTOR + 4].fill(self.hover_rotor_speed());
        s
    }

    /// The body torque and total thrust `(T, τ)` of rotor forces `f`
    /// (the mixer, module docs).
    pub fn wrench(&self, f: &[f64; 4]) -> (f64, Vector3<f64>) {
        let a = self.arm * std::f64::consts::FRAC_1_SQRT_2;
        let kappa = self.torque_coefficient / self.thrust_coefficient;
        let mut t = 0.0;
        let mut tau = Vector3::zeros();
        for k in 0..4 {
            t += f[k];
            tau.x += a * ROTOR_Y[k] * f[k];
            tau.y -= a * ROTOR_X[k] * f[k];
            tau.z += kappa * ROTOR_TURN[k] * f[k];
        }
        (t, tau)
    }

    /// The rotor forces that give thrust `T` and torque `τ`: the mixer's
    /// inverse, `f_k = T/4 + (s_xk τ_x + s_yk τ_y)/(4a) + s_zk τ_z/(4κ)`.
    pub fn rotor_forces(&self, t: f64, tau: &Vector3<f64>) -> [f64; 4] {
        let a = self.arm * std::f64::consts::FRAC_1_SQRT_2;
        let kappa = self.torque_coefficient / self.thrust_coefficient;
        std::array::from_fn(|k| {
            0.25 * t + 0.25 * (ROTOR_Y[k] * tau.x - ROTOR_X[k] * tau.y) / a + 0.25 * ROTOR_TURN[k] * tau.z / kappa
        })
    }

    /// `ṡ = f(s, Ω_cmd)`, the equations of motion (module docs).
    pub fn derivative(&self, s: &State, rotor_command: &[f64; 4]) -> State {
        let mut d = [0.0; STATE_LEN];
        let q = [s[at::Q], s[at::Q + 1], s[at::Q + 2], s[at::Q + 3]];
        let w = Vector3::new(s[at::W], s[at::W + 1], s[at::W + 2]);
        let f: [f64; 4] = std::array::from_fn(|k| self.thrust_coefficient * s[at::ROTOR + k] * s[at::ROTOR + k]);
        let (_, tau) = self.wrench(&f);
        let a = self.acceleration(s);
        d[at::X..at::X + 3].copy_from_slice(&s[at::V..at::V + 3]);
        d[at::V..at::V + 3].copy_from_slice(&a);
        let [qw, qx, qy, qz] = q;
        d[at::Q] = 0.5 * (-qx * w.x - qy * w.y - qz * w.z);
        d[at::Q + 1] = 0.5 * (qw * w.x + qy * w.z - qz * w.y);
        d[at::Q + 2] = 0.5 * (qw * w.y - qx * w.z + qz * w.x);
        d[at::Q + 3] = 0.5 * (qw * w.z + qx * w.y - qy * w.x);
        let j = Vector3::from(self.inertia);
        let gyro = w.cross(&j.component_mul(&w));
        for i in 0..3 {
            d[at::W + i] = (tau[i] - gyro[i]) / self.inertia[i];
        }
        for k in 0..4 {
            d[at::ROTOR + k] = (rotor_command[k] - s[at::ROTOR + k]) / self.motor_time_constant;
        }
        d
    }

    /// The acceleration `v̇ = (R e₃ T − c_D ∘ v)/m − g e₃` of state `s` (it
    /// does not depend on the command).
    pub fn acceleration(&self, s: &State) -> [f64; 3] {
        let (b3, thrust) = (body_z(&attitude(s)), self.thrust(s));
        let mut a: [f64; 3] = std::array::from_fn(|i| (b3[i] * thrust - self.drag[i] * s[at::V + i]) / self.mass);
        a[2] -= self.gravity;
        a
    }

    /// One classical Runge–Kutta step of length `h` with the rotor command
    /// held, the quaternion renormalised after it.
    pub fn rk4_step(&self, s: &State, rotor_command: &[f64; 4], h: f64) -> State {
        let add = |a: &State, k: &State, c: f64| -> State { std::array::from_fn(|i| a[i] + c * k[i]) };
        let k1 = self.derivative(s, rotor_command);
        let k2 = self.derivative(&add(s, &k1, 0.5 * h), rotor_command);
        let k3 = self.derivative(&add(s, &k2, 0.5 * h), rotor_command);
        let k4 = self.derivative(&add(s, &k3, h), rotor_command);
        let h6 = h / 6.0;
        let mut out: State = std::array::from_fn(|i| s[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]));
        normalize_quaternion(&mut out);
        out
    }

    /// The inner loop: the rotor speeds that fly acceleration `a` with yaw
    /// `ψ_d` from state `s` (module docs), and whether a rotor saturated.
    pub fn rotor_command(&self, gains: &AttitudeGains, s: &State, a: &[f64; 3], yaw: f64) -> ([f64; 4], bool) {
        let m = self.mass;
        let mut force = Vector3::new(
            m * a[0] + self.drag[0] * s[at::V],
            m * a[1] + self.drag[1] * s[at::V + 1],
            m * (a[2] + self.gravity) + self.drag[2] * s[at::V + 2],
        );
        let t_max = self.max_thrust();
        force.z = force.z.clamp(self.min_thrust(), t_max);
        let horizontal = force.x.hypot(force.y);
        let tilt = self.tilt_limit(gains);
        let allowed = (force.z * tilt.tan()).min((t_max * t_max - force.z * force.z).max(0.0).sqrt());
        if horizontal > allowed {
            let scale = allowed / horizontal;
            force.x *= scale;
            force.y *= scale;
        }
        let norm = force.norm();
        let b3d = if norm > 0.0 { force / norm } else { Vector3::z() };
        let b1c = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
        let b2d = b3d.cross(&b1c);
        let b2d = if b2d.norm() > 1e-9 { b2d.normalize() } else { Vector3::y() };
        let b1d = b2d.cross(&b3d);
        let rd = Matrix3::from_columns(&[b1d, b2d, b3d]);
        let q = [s[at::Q], s[at::Q + 1], s[at::Q + 2], s[at::Q + 3]];
        let r = rotation(&q);
        let e = 0.5 * (rd.transpose() * r - r.transpose() * rd);
        let e_r = Vector3::new(e[(2, 1)], e[(0, 2)], e[(1, 0)]);
        let w = Vector3::new(s[at::W], s[at::W + 1], s[at::W + 2]);
        let j = Vector3::from(self.inertia);
        // Yaw at half the bandwidth of roll and pitch (its torque, from drag, is the weakest).
        let k_r = Vector3::new(gains.k_r, gains.k_r, YAW_GAIN * YAW_GAIN * gains.k_r);
        let k_w = Vector3::new(gains.k_omega, gains.k_omega, YAW_GAIN * gains.k_omega);
        // −K_R e_R − K_ω ω = −K_ω (ω − ω_d) with ω_d = −K_ω⁻¹ K_R e_R, the rate asked for, limited.
        let mut w_d = -k_r.component_div(&k_w).component_mul(&e_r);
        let rate = w_d.norm();
        if rate > gains.max_rate {
            w_d *= gains.max_rate / rate;
        }
        let tau = j.component_mul(&(-k_w.component_mul(&(w - w_d)))) + w.cross(&j.component_mul(&w));
        let thrust = force.dot(&r.column(2)).max(0.0);
        let (f, saturated) = self.allocate(thrust, &tau);
        (f.map(|fk| (fk / self.thrust_coefficient).sqrt()), saturated)
    }

    /// Rotor forces for thrust `T` and torque `τ` within `[k_f Ω_min², k_f Ω_max²]`,
    /// giving way in the order yaw, then roll and pitch, then thrust: the
    /// largest `λ_z ∈ [0, 1]` of `τ_z` that fits on top of `T` and the full
    /// `τ_x, τ_y`; if those do not fit, `τ_z = 0` and the largest `λ_xy` of
    /// `τ_x, τ_y`; then a clip. Returns the forces and whether any part gave way.
    pub fn allocate(&self, thrust: f64, tau: &Vector3<f64>) -> ([f64; 4], bool) {
        let lo = self.thrust_coefficient * self.rotor_speed_min * self.rotor_speed_min;
        let hi = self.thrust_coefficient * self.rotor_speed_max * self.rotor_speed_max;
        let base = self.rotor_forces(thrust, &Vector3::zeros());
        let tilt = self.rotor_forces(0.0, &Vector3::new(tau.x, tau.y, 0.0));
        let turn = self.rotor_forces(0.0, &Vector3::new(0.0, 0.0, tau.z));
        // The largest λ ∈ [0, 1] with lo ≤ from_k + λ by_k ≤ hi for every k (from within bounds).
        let fit = |from: &[f64; 4], by: &[f64; 4]| {
            let mut lambda: f64 = 1.0;
            for k in 0..4 {
                if by[k] > 0.0 {
                    lambda = lambda.min((hi - from[k]) / by[k]);
                } else if by[k] < 0.0 {
                    lambda = lambda.min((lo - from[k]) / by[k]);
                }
            }
            lambda.max(0.0)
        };
        let within = |f: &[f64; 4]| f.iter().all(|x| (lo..=hi).contains(x));
        let shaped: [f64; 4] = std::array::from_fn(|k| base[k] + tilt[k]);
        let (f, gave_way) = if within(&shaped) {
            let lambda = fit(&shaped, &turn);
            (std::array::from_fn(|k| shaped[k] + lambda * turn[k]), lambda < 1.0)
        } else {
            let base_in = base.map(|x| x.clamp(lo, hi));
            let lambda = fit(&base_in, &tilt);
            (std::array::from_fn(|k| base_in[k] + lambda * tilt[k]), true)
        };
        (f.map(|x| x.clamp(lo, hi)), gave_way)
    }

    /// `θ_max`: the smaller of the configured tilt and `acos(m g / T_max)`.
    pub fn tilt_limit(&self, gains: &AttitudeGains) -> f64 {
        gains.max_tilt.min((self.mass * self.gravity / self.max_thrust()).acos())
    }
}

/// Gains and limits of the attitude loop (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeGains {
    /// `k_R` (1/s², per unit inertia).
    pub k_r: f64,
    /// `k_ω` (1/s, per unit inertia).
    pub k_omega: f64,
    /// Largest tilt `θ_max` asked for (rad).
    pub max_tilt: f64,
    /// Largest body rate `|ω_d|` asked for (rad/s).
    pub max_rate: f64,
}

/// The default [`AttitudeGains::max_rate`]: 220°/s, PX4's default roll and
/// pitch rate limit (`MC_ROLLRATE_MAX`, `MC_PITCHRATE_MAX`).
pub const DEFAULT_MAX_RATE_DEG: f64 = 220.0;

impl AttitudeGains {
    /// Defaults for a vehicle with motor time constant `τ_m`: natural
    /// frequency `ω_n = 0.5/τ_m` capped at 25 rad/s, damping 0.9, tilt 45°,
    /// body rates up to [`DEFAULT_MAX_RATE_DEG`].
    pub fn for_vehicle(vehicle: &Quadrotor) -> Self {
        let wn = (0.5 / vehicle.motor_time_constant).min(25.0);
        Self {
            k_r: wn * wn,
            k_omega: 1.8 * wn,
            max_tilt: 45f64.to_radians(),
            max_rate: DEFAULT_MAX_RATE_DEG.to_radians(),
        }
    }
}

/// The body `z` axis in the world frame, `R(q) e₃`.
#[inline]
pub fn body_z(q: &[f64; 4]) -> [f64; 3] {
    let [w, x, y, z] = *q;
    [2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)]
}

/// The rotation matrix `R(q)` of a unit quaternion `(w, x, y, z)`, body to world.
pub fn rotation(q: &[f64; 4]) -> Matrix3<f64> {
    let [w, x, y, z] = *q;
    Matrix3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// The tilt of `q`: the angle between the body `z` axis and the world's, `acos(R₃₃)`.
pub fn tilt(q: &[f64; 4]) -> f64 {
    body_z(q)[2].clamp(-1.0, 1.0).acos()
}

/// The yaw of `q`, `atan2(R₂₁, R₁₁)`.
pub fn yaw(q: &[f64; 4]) -> f64 {
    let [w, x, y, z] = *q;
    (2.0 * (x * y + w * z)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// Roll, pitch and yaw of `q` (Z-Y-X Euler angles, rad):
/// `φ = atan2(R₃₂, R₃₃)`, `θ = −asin(R₃₁)`, `ψ = atan2(R₂₁, R₁₁)`.
pub fn euler(q: &[f64; 4]) -> [f64; 3] {
    let [w, x, y, z] = *q;
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - x * z)).clamp(-1.0, 1.0).asin();
    [roll, pitch, yaw(q)]
}

/// The quaternion `(w, x, y, z)` of a state.
pub fn attitude(s: &State) -> [f64; 4] {
    [s[at::Q], s[at::Q + 1], s[at::Q + 2], s[at::Q + 3]]
}

/// Scales the quaternion of `s` to unit norm.
#[inline]
pub fn normalize_quaternion(s: &mut State) {
    let q = &mut s[at::Q..at::Q + 4];
    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    for c in q {
        *c /= norm;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn q_of(s: &State) -> [f64; 4] {
        [s[at::Q], s[at::Q + 1], s[at::Q + 2], s[at::Q + 3]]
    }

    #[test]
    fn hover_thrust_equals_the_weight_and_the_vehicle_stays() {
        for vehicle in [Quadrotor::crazyflie(), Quadrotor::x500()] {
            let gains = AttitudeGains::for_vehicle(&vehicle);
            let mut s = vehicle.hover([1.0, 2.0, 3.0], [0.0; 3]);
            let (command, saturated) = vehicle.rotor_command(&gains, &s, &[0.0; 3], 0.0);
            assert!(!saturated);
            let f = command.map(|w| vehicle.thrust_coefficient * w * w);
            let (thrust, tau) = vehicle.wrench(&f);
            let weight = vehicle.mass * vehicle.gravity;
            assert!((thrust - weight).abs() <= 1e-14 * weight, "{thrust} against {weight}");
            assert!(tau.norm() <= 1e-15 * weight);
            for _ in 0..1000 {
                let (command, _) = vehicle.rotor_command(&gains, &s, &[0.0; 3], 0.0);
                s = vehicle.rk4_step(&s, &command, 0.002);
            }
            let drift = ((s[0] - 1.0).powi(2) + (s[1] - 2.0).powi(2) + (s[2] - 3.0).powi(2)).sqrt();
            assert!(drift < 1e-9, "hover drifted {drift} m in 2 s");
        }
    }

    #[test]
    fn the_mixer_inverts() {
        let vehicle = Quadrotor::crazyflie();
        let tau = Vector3::new(1e-4, -2e-4, 3e-5);
        let f = vehicle.rotor_forces(0.3, &tau);
        let (t, back) = vehicle.wrench(&f);
        assert!((t - 0.3).abs() < 1e-15);
        assert!((back - tau).norm() < 1e-18);
    }

    #[test]
    fn a_step_in_acceleration_gives_the_tilt_the_mapping_predicts() {
        let mut vehicle = Quadrotor::crazyflie();
        vehicle.drag = [0.0; 3];
        let gains = AttitudeGains::for_vehicle(&vehicle);
        for ax in [0.5, 2.0, 4.0] {
            let a = [ax, 0.0, 0.0];
            let mut s = vehicle.hover([0.0; 3], [0.0; 3]);
            for _ in 0..3000 {
                let (command, _) = vehicle.rotor_command(&gains, &s, &a, 0.0);
                s = vehicle.rk4_step(&s, &command, 0.001);
            }
            let expected = (ax / vehicle.gravity).atan();
            let got = tilt(&q_of(&s));
            assert!((got - expected).abs() < 1e-6, "a = {ax}: tilt {got} against atan(a/g) = {expected}");
            let acc = vehicle.acceleration(&s);
            assert!((acc[0] - ax).abs() < 1e-5 && acc[2].abs() < 1e-5, "achieved {acc:?}");
        }
    }

    #[test]
    fn every_direction_and_yaw_is_flown() {
        let vehicle = Quadrotor::x500();
        let gains = AttitudeGains::for_vehicle(&vehicle);
        for (a, yaw_d) in
            [([0.0, 2.0, 0.0], 0.0), ([-1.5, 1.5, 0.5], 0.0), ([1.0, -2.0, -1.0], 0.7), ([0.0, 0.0, 0.0], -2.5)]
        {
            let mut s = vehicle.hover([0.0; 3], [0.0; 3]);
            for _ in 0..4000 {
                // The drag compensation needs the velocity: hold it at zero to isolate the attitude loop.
                s[at::V..at::V + 3].fill(0.0);
                let (command, _) = vehicle.rotor_command(&gains, &s, &a, yaw_d);
                s = vehicle.rk4_step(&s, &command, 0.001);
            }
            s[at::V..at::V + 3].fill(0.0);
            let got = vehicle.acceleration(&s);
            let err = (0..3).map(|k| (got[k] - a[k]).powi(2)).sum::<f64>().sqrt();
            assert!(err < 1e-6, "commanded {a:?} at yaw {yaw_d}, achieved {got:?}");
            // The body x axis lies in the plane of b₃ and b₁c = (cos ψ_d, sin ψ_d, 0) (b₁d's definition).
            let r = rotation(&q_of(&s));
            let (b1, b3) = (r.column(0).into_owned(), r.column(2).into_owned());
            let across = b3.cross(&Vector3::new(yaw_d.cos(), yaw_d.sin(), 0.0)).normalize();
            assert!(b1.dot(&across).abs() < 1e-6, "body x {b1:?} off the heading {yaw_d}");
            assert!(b1.dot(&Vector3::new(yaw_d.cos(), yaw_d.sin(), 0.0)) > 0.0);
        }
    }

    #[test]
    fn a_large_step_is_flown_at_the_rate_limit_without_flipping() {
        // The x500's roll torque saturates for a 45° step: the rate limit keeps the turn controlled.
        let mut vehicle = Quadrotor::x500();
        vehicle.drag = [0.0; 3];
        let gains = AttitudeGains::for_vehicle(&vehicle);
        let mut s = vehicle.hover([0.0; 3], [0.0; 3]);
        let mut worst: f64 = 0.0;
        for _ in 0..3000 {
            let (command, _) = vehicle.rotor_command(&gains, &s, &[0.0, 60.0, 0.0], 0.0);
            s = vehicle.rk4_step(&s, &command, 0.001);
            worst = worst.max(tilt(&q_of(&s)));
            let rate = Vector3::new(s[at::W], s[at::W + 1], s[at::W + 2]).norm();
            assert!(rate < 1.2 * gains.max_rate, "body rate {rate} against the limit {}", gains.max_rate);
        }
        assert!(worst < gains.max_tilt + 5f64.to_radians(), "largest tilt {}°", worst.to_degrees());
        assert!((tilt(&q_of(&s)) - gains.max_tilt).abs() < 1e-6, "settles at the tilt limit");
    }

    #[test]
    fn the_tilt_limit_holds_the_height() {
        let mut vehicle = Quadrotor::crazyflie();
        vehicle.drag = [0.0; 3];
        let gains = AttitudeGains::for_vehicle(&vehicle);
        let limit = vehicle.tilt_limit(&gains);
        assert_eq!(limit, 45f64.to_radians(), "T/W 1.95 allows acos(1/1.95) = 59°, capped at 45°");
        let mut s = vehicle.hover([0.0; 3], [0.0; 3]);
        for _ in 0..3000 {
            let (command, _) = vehicle.rotor_command(&gains, &s, &[50.0, 0.0, 0.0], 0.0);
            s = vehicle.rk4_step(&s, &command, 0.001);
        }
        assert!((tilt(&q_of(&s)) - limit).abs() < 1e-6);
        assert!(vehicle.acceleration(&s)[2].abs() < 1e-5);
    }

    #[test]
    fn the_free_rigid_body_keeps_its_energy_and_momentum() {
        let mut vehicle = Quadrotor::crazyflie();
        vehicle.gravity = 0.0;
        vehicle.drag = [0.0; 3];
        vehicle.inertia = [1.43e-5, 2.1e-5, 2.89e-5];
        let mut s = [0.0; STATE_LEN];
        s[at::Q] = 1.0;
        s[at::W..at::W + 3].copy_from_slice(&[3.0, -2.0, 1.0]);
        let j = Vector3::from(vehicle.inertia);
        let invariants = |s: &State| {
            let w = Vector3::new(s[at::W], s[at::W + 1], s[at::W + 2]);
            let energy = 0.5 * w.dot(&j.component_mul(&w));
            let momentum = rotation(&q_of(s)) * j.component_mul(&w);
            (energy, momentum)
        };
        let (e0, l0) = invariants(&s);
        let mut worst_norm: f64 = 0.0;
        for _ in 0..10_000 {
            s = vehicle.rk4_step(&s, &[0.0; 4], 1e-3);
            let norm = q_of(&s).iter().map(|c| c * c).sum::<f64>().sqrt();
            worst_norm = worst_norm.max((norm - 1.0).abs());
        }
        let (e1, l1) = invariants(&s);
        assert!(((e1 - e0) / e0).abs() < 1e-9, "energy {e0} → {e1}");
        assert!((l1 - l0).norm() / l0.norm() < 1e-9, "momentum {l0} → {l1}");
        assert!(worst_norm <= 1e-12, "quaternion norm off by {worst_norm}");
    }

    #[test]
    fn a_yaw_rate_step_follows_the_closed_form_motor_lag() {
        let mut vehicle = Quadrotor::crazyflie();
        vehicle.gravity = 0.0;
        let tau_m = vehicle.motor_time_constant;
        let w0 = 1500.0;
        let (ca, cb) = (1800.0, 1200.0);
        let mut s = [0.0; STATE_LEN];
        s[at::Q] = 1.0;
        s[at::ROTOR..at::ROTOR + 4].fill(w0);
        let command = [ca, cb, ca, cb];
        let h = 2.5e-4;
        // ∫₀ᵗ (c + d e^{−s/τ})² ds
        let integral = |c: f64, t: f64| {
            let d = w0 - c;
            c * c * t
                + 2.0 * c * d * tau_m * (1.0 - (-t / tau_m).exp())
                + d * d * tau_m / 2.0 * (1.0 - (-2.0 * t / tau_m).exp())
        };
        let mut worst: f64 = 0.0;
        for k in 1..=2000 {
            s = vehicle.rk4_step(&s, &command, h);
            let t = k as f64 * h;
            let omega = w0 - (w0 - ca) * (1.0 - (-t / tau_m).exp());
            assert!((s[at::ROTOR] - (ca + (w0 - ca) * (-t / tau_m).exp())).abs() < 1e-9 * omega);
            let expected = 2.0 * vehicle.torque_coefficient / vehicle.inertia[2] * (integral(ca, t) - integral(cb, t));
            worst = worst.max(((s[at::W + 2] - expected) / expected).abs());
            assert!(s[at::W].abs() < 1e-12 && s[at::W + 1].abs() < 1e-12);
        }
        assert!(worst < 1e-9, "yaw rate off the closed form by {worst} relative");
    }
}
