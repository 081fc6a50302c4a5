//! # Reference problems
//!
//! Small ODE systems with known answers, used by the tests, examples and
//! benches of the integrators:
//!
//! - [`HarmonicOscillator`]: `q̇ = p, ṗ = −ω² q`, state `[q, p]`, exact
//!   solution `q(t) = q₀ cos ωt + (p₀/ω) sin ωt`,
//!   `p(t) = −q₀ ω sin ωt + p₀ cos ωt`;
//! - [`Arenstorf`]: the periodic Arenstorf orbit of the restricted three-body
//!   problem (Earth, Moon and a satellite in the rotating frame), state
//!   `[x, y, ẋ, ẏ]` (positions first, then velocities), with
//!   `ẍ = x + 2ẏ − μ'(x + μ)/D₁ − μ(x − μ')/D₂`,
//!   `ÿ = y − 2ẋ − μ' y/D₁ − μ y/D₂`,
//!   `D₁ = ((x + μ)² + y²)^{3/2}`, `D₂ = ((x − μ')² + y²)^{3/2}`, `μ' = 1 − μ`;
//!   it returns to its initial state after [`Arenstorf::PERIOD`];
//! - [`Exponential`]: `ẏ = λ y`, exact `y(t) = y₀ e^{λt}`;
//! - [`formation`]: formation models with known behaviour (the paper's
//!   5-agent case [`paper_fig4`], a lone AA with a closed form, seeded
//!   random swarms whose energy never increases);
//! - [`BlowUp`]: `ẏ = y²`, exact `y(t) = y₀ / (1 − y₀ t)`, singular at
//!   `t = 1/y₀` (a finite-time blow-up, for the error paths).
//!
//! The oscillator and the Arenstorf orbit both store positions before
//! velocities, so that [`SemiImplicitEuler`](crate::integrate::SemiImplicitEuler)
//! can run them.
//!
//! ## References
//! - E. Hairer, S. P. Nørsett, G. Wanner, *Solving Ordinary Differential
//!   Equations I*, 2nd ed., Springer 1993, §II.0 (the Arenstorf orbit,
//!   eq. (0.1), initial values (0.2)), doi:10.1007/978-3-540-78862-1.
//! - R. F. Arenstorf, "Periodic solutions of the restricted three body problem
//!   representing analytic continuations of Keplerian elliptic motions",
//!   Amer. J. Math. 85 (1963) 27–35, doi:10.2307/2373181.

pub mod formation;

pub use formation::paper_fig4;

use crate::integrate::OdeSystem;

/// The harmonic oscillator `q̇ = p, ṗ = −ω² q`, state `[q, p]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HarmonicOscillator {
    /// Angular frequency `ω` (rad per unit time), `> 0`.
    pub omega: f64,
}

impl HarmonicOscillator {
    /// The oscillator of angular frequency `omega`.
    pub fn new(omega: f64) -> Self {
        Self { omega }
    }

    /// Period `2π/ω`.
    pub fn period(&self) -> f64 {
        std::f64::consts::TAU / self.omega
    }

    /// Exact state `[q(t), p(t)]` from `[q0, p0]` at time 0.
    pub fn exact(&self, t: f64, q0: f64, p0: f64) -> [f64; 2] {
        let w = self.omega;
        let (s, c) = (w * t).sin_cos();
        [q0 * c + p0 / w * s, -q0 * w * s + p0 * c]
    }

    /// Energy `(p² + ω² q²)/2`, a first integral.
    pub fn energy(&self, y: &[f64]) -> f64 {
        0.5 * (y[1] * y[1] + self.omega * self.omega * y[0] * y[0])
    }
}

impl OdeSystem for HarmonicOscillator {
    fn len(&self) -> usize {
        2
    }

    fn rhs(&self, _t: f64, y: &[f64], dydt: &mut [f64]) {
        dydt[0] = y[1];
        dydt[1] = -self.omega * self.omega * y[0];
    }
}

/// The Arenstorf orbit of the restricted three-body problem, state
/// `[x, y, ẋ, ẏ]`.
///
/// Started from [`Arenstorf::INITIAL_STATE`] it is periodic with period
/// [`Arenstorf::PERIOD`]. A hard non-stiff test: the satellite passes close to
/// the Moon twice per period, where the step size must drop by orders of
/// magnitude.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Arenstorf;

impl Arenstorf {
    /// Mass ratio `μ` of the Moon to Earth plus Moon.
    pub const MU: f64 = 0.012277471;

    /// Period of the orbit started from [`Arenstorf::INITIAL_STATE`] (digits as
    /// published).
    #[allow(clippy::excessive_precision)]
    pub const PERIOD: f64 = 17.065_216_560_157_962_558_891_720_624_9;

    /// Initial state `[x, y, ẋ, ẏ]` of the periodic orbit (digits as published
    /// by Hairer, Nørsett and Wanner).
    #[allow(clippy::excessive_precision)]
    pub const INITIAL_STATE: [f64; 4] = [0.994, 0.0, 0.0, -2.001_585_106_379_082_522_405_378_622_24];
}

impl OdeSystem for Arenstorf {
    fn len(&self) -> usize {
        4
    }

    fn rhs(&self, _t: f64, y: &[f64], dydt: &mut [f64]) {
        let mu = Self::MU;
        let mu1 = 1.0 - mu;
        let (x, yy, vx, vy) = (y[0], y[1], y[2], y[3]);
        let r1sq = (x + mu) * (x + mu) + yy * yy;
        let r2sq = (x - mu1) * (x - mu1) + yy * yy;
        let d1 = r1sq * r1sq.sqrt();
        let d2 = r2sq * r2sq.sqrt();
        dydt[0] = vx;
        dydt[1] = vy;
        dydt[2] = x + 2.0 * vy - mu1 * (x + mu) / d1 - mu * (x - mu1) / d2;
        dydt[3] = yy - 2.0 * vx - mu1 * yy / d1 - mu * yy / d2;
    }
}

/// The scalar linear problem `ẏ = λ y`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exponential {
    /// Rate `λ` (negative: decay).
    pub lambda: f64,
}

impl Exponential {
    /// Exact `y(t) = y0 e^{λt}`.
    pub fn exact(&self, t: f64, y0: f64) -> f64 {
        y0 * (self.lambda * t).exp()
    }
}

impl OdeSystem for Exponential {
    fn len(&self) -> usize {
        1
    }

    fn rhs(&self, _t: f64, y: &[f64], dydt: &mut [f64]) {
        dydt[0] = self.lambda * y[0];
    }
}

/// The scalar problem `ẏ = y²`, which blows up at `t = 1/y₀` when `y₀ > 0`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BlowUp;

impl BlowUp {
    /// Exact `y(t) = y0 / (1 − y0 t)` (for `t < 1/y0` when `y0 > 0`).
    pub fn exact(&self, t: f64, y0: f64) -> f64 {
        y0 / (1.0 - y0 * t)
    }
}

impl OdeSystem for BlowUp {
    fn len(&self) -> usize {
        1
    }

    fn rhs(&self, _t: f64, y: &[f64], dydt: &mut [f64]) {
        dydt[0] = y[0] * y[0];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Central difference of an exact solution against the right-hand side.
    fn check_derivative(sys: &dyn OdeSystem, exact: impl Fn(f64) -> Vec<f64>, t: f64) {
        let h = 1e-5;
        let (yp, ym) = (exact(t + h), exact(t - h));
        let y = exact(t);
        let mut f = vec![0.0; sys.len()];
        sys.rhs(t, &y, &mut f);
        for i in 0..sys.len() {
            let fd = (yp[i] - ym[i]) / (2.0 * h);
            assert_relative_eq!(fd, f[i], epsilon = 1e-8, max_relative = 1e-8);
        }
    }

    #[test]
    fn oscillator_exact_solves_the_ode() {
        let sys = HarmonicOscillator::new(2.5);
        for &t in &[0.0, 0.3, 1.7, 10.0] {
            check_derivative(&sys, |t| sys.exact(t, 0.7, -1.3).to_vec(), t);
        }
        assert_eq!(sys.exact(0.0, 0.7, -1.3), [0.7, -1.3]);
        let y = sys.exact(sys.period(), 0.7, -1.3);
        assert_relative_eq!(y[0], 0.7, epsilon = 1e-14);
        assert_relative_eq!(y[1], -1.3, epsilon = 1e-14);
        assert_relative_eq!(sys.energy(&sys.exact(3.1, 0.7, -1.3)), sys.energy(&[0.7, -1.3]), max_relative = 1e-14);
    }

    #[test]
    fn exponential_and_blow_up_exact_solve_the_ode() {
        let e = Exponential { lambda: -0.8 };
        check_derivative(&e, |t| vec![e.exact(t, 2.0)], 0.9);
        check_derivative(&BlowUp, |t| vec![BlowUp.exact(t, 1.0)], 0.5);
        assert!(!e.is_empty());
    }

    #[test]
    fn arenstorf_rhs_at_start() {
        // At the initial state: ẋ = 0, so ẍ = x + 2ẏ − μ'(x+μ)/|x+μ|³ − μ(x−μ')/|x−μ'|³.
        let y = Arenstorf::INITIAL_STATE;
        let mut f = [0.0; 4];
        Arenstorf.rhs(0.0, &y, &mut f);
        let mu = Arenstorf::MU;
        let mu1 = 1.0 - mu;
        let ax = y[0] + 2.0 * y[3] - mu1 / (y[0] + mu).powi(2) - mu * (y[0] - mu1) / (y[0] - mu1).abs().powi(3);
        assert_eq!(f[0], 0.0);
        assert_eq!(f[1], y[3]);
        assert_relative_eq!(f[2], ax, max_relative = 1e-13);
        assert_eq!(f[3], 0.0);
    }
}
