//! # Integrators
//!
//! Time steppers for `ẏ = f(t, y)` behind one small trait, so that the model
//! never knows which method runs it (docs/model.md §14):
//!
//! - [`Dopri5`]: Dormand–Prince 5(4) ("ode45"), adaptive steps with error
//!   control per component, FSAL, and 4th-order dense output;
//! - [`Rk4`]: the classical fixed-step Runge–Kutta method, with its 3rd-order
//!   continuous extension as dense output;
//! - [`SemiImplicitEuler`]: the symplectic Euler method for second-order
//!   systems `q̇ = p, ṗ = a(t, q, p)`, with linear dense output;
//! - [`Fleet`]: vehicles in place of `ẏ = [v; u]` ([`crate::vehicle`]):
//!   `u` sampled at the formation rate, each quadrotor's rigid body
//!   integrated with RK4 steps at its attitude loop's rate.
//!
//! An integrator never steps past the `t_stop` it is given and lands on it
//! exactly (bit-for-bit `t == t_stop`), which is how the driver makes it stop
//! on dwell instants, events and the end time. After a discontinuity the
//! driver calls [`Integrator::reset`], which discards FSAL data. When the
//! driver has located a crossing inside the last step it calls
//! [`Integrator::redo`], which retakes that step from its start so that it
//! ends exactly on the crossing and no stage uses values from beyond it.
//!
//! ## References
//! - J. R. Dormand, P. J. Prince, "A family of embedded Runge–Kutta formulae",
//!   J. Comput. Appl. Math. 6 (1980) 19–26, doi:10.1016/0771-050X(80)90013-3.
//! - E. Hairer, S. P. Nørsett, G. Wanner, *Solving Ordinary Differential
//!   Equations I*, 2nd ed., Springer 1993, §II.4–II.6 (step-size control,
//!   starting step, dense output), doi:10.1007/978-3-540-78862-1.
//! - E. Hairer, C. Lubich, G. Wanner, *Geometric Numerical Integration*,
//!   2nd ed., Springer 2006, §I.1 (symplectic Euler).

mod dopri5;
pub mod fleet;
mod rk4;
mod symplectic;

pub use dopri5::{Dopri5, Dopri5Options};
pub use fleet::{Fleet, FleetConfig, Telemetry};
pub use rk4::Rk4;
pub use symplectic::SemiImplicitEuler;

/// A system of first-order ODEs `ẏ = f(t, y)` of fixed length.
pub trait OdeSystem {
    /// Number of components of `y`.
    fn len(&self) -> usize;

    /// Whether the system has no components.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Writes `f(t, y)` into `dydt` (both of length [`OdeSystem::len`]).
    fn rhs(&self, t: f64, y: &[f64], dydt: &mut [f64]);
}

/// Work counters of an integrator since it was created.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Steps accepted (a redone step counts once).
    pub steps_accepted: u64,
    /// Steps rejected by the error control.
    pub steps_rejected: u64,
    /// Calls of [`OdeSystem::rhs`].
    pub rhs_evaluations: u64,
}

/// Why an integrator could not take a step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntegrateError {
    /// The adaptive step size fell below its floor (a stiff or singular problem).
    #[error("step size {h:e} at t = {t} fell below its floor {h_min:e}")]
    StepTooSmall {
        /// Time of the step.
        t: f64,
        /// The step size that was asked for.
        h: f64,
        /// The floor: `16 ε |t|` or the configured minimum, whichever is larger.
        h_min: f64,
    },
    /// A stage produced a value that is not finite.
    #[error("non-finite state at t = {t} in component {index}")]
    NonFinite {
        /// Time at the start of the failing step.
        t: f64,
        /// First non-finite component of the state.
        index: usize,
    },
}

/// A one-step time integrator driven step by step.
///
/// Object safe: the driver holds a `Box<dyn Integrator>`. `Send`, so that
/// a simulation can move to another thread or sit behind a lock (as the
/// Python binding's does).
pub trait Integrator: Send {
    /// Short name as used in scenario files (`dopri5`, `rk4`, `semi-implicit-euler`).
    fn name(&self) -> &'static str;

    /// Starts (or restarts after a discontinuity) at `(t, y)`; discards FSAL data.
    fn reset(&mut self, sys: &dyn OdeSystem, t: f64, y: &[f64]);

    /// [`Integrator::reset`] at time `t` and the current state, `reset(sys,
    /// t, y())`, without a copy of the state from outside: the restart after
    /// a graph switch, which leaves the state as it is.
    fn restart(&mut self, sys: &dyn OdeSystem, t: f64) {
        let y = self.y().to_vec();
        self.reset(sys, t, &y);
    }

    /// Takes one accepted step from [`Integrator::t`] that ends no later than
    /// `t_stop`; a step that reaches `t_stop` ends on it exactly.
    fn step(&mut self, sys: &dyn OdeSystem, t_stop: f64) -> Result<(), IntegrateError>;

    /// Retakes the last step from [`Integrator::t_prev`] so that it ends at
    /// `t_new`, with `t_prev < t_new <= t`. Accepted without error control.
    fn redo(&mut self, sys: &dyn OdeSystem, t_new: f64) -> Result<(), IntegrateError>;

    /// Current time.
    fn t(&self) -> f64;

    /// Time at the start of the last step (equals [`Integrator::t`] after a reset).
    fn t_prev(&self) -> f64;

    /// Current state.
    fn y(&self) -> &[f64];

    /// Writes the dense-output state at `t ∈ [t_prev, t]` into `out`.
    fn interpolate(&self, t: f64, out: &mut [f64]) {
        let n = self.y().len();
        self.interpolate_range(t, 0..n, &mut out[..n]);
    }

    /// Writes the dense-output values of the components `range` at
    /// `t ∈ [t_prev, t]` into `out` (of length `range.len()`): what event
    /// location needs, without interpolating the whole state.
    fn interpolate_range(&self, t: f64, range: std::ops::Range<usize>, out: &mut [f64]);

    /// Work counters.
    fn stats(&self) -> Stats;

    /// Bytes of state and work vectors the integrator holds (its memory per
    /// agent is this over `N`).
    fn workspace_bytes(&self) -> usize;

    /// The vehicles, when the integrator is a [`Fleet`]
    /// (their attitudes, rotors and telemetry); `None` for the integrators
    /// of `ẏ = f(t, y)` alone.
    fn fleet(&self) -> Option<&Fleet> {
        None
    }

    /// Appends to `out` what the outside world reported during the last
    /// step, for an integrator that follows it rather than computes (the
    /// recorder of a distributed run); the driver applies each as an event
    /// at [`Integrator::t`]. Nothing, for every integrator that computes.
    fn take_reported(&mut self, _out: &mut Vec<crate::events::Reported>) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_models::HarmonicOscillator;

    /// `restart(t)` is `reset(t, y())`: the same time, state and dense
    /// output, and the same bits in the steps after it, for every method.
    #[test]
    fn restart_is_a_reset_at_the_current_state() {
        let sys = HarmonicOscillator::new(1.3);
        let methods: [fn() -> Box<dyn Integrator>; 3] = [
            || Box::new(SemiImplicitEuler::new(2, 0.1)),
            || Box::new(Rk4::new(2, 0.1)),
            || Box::new(Dopri5::new(2, Dopri5Options::default())),
        ];
        for make in methods {
            let (mut restarted, mut reset) = (make(), make());
            for i in [&mut restarted, &mut reset] {
                i.reset(&sys, 0.0, &[1.0, 0.2]);
                i.step(&sys, 1.0).unwrap();
                i.step(&sys, 1.0).unwrap();
            }
            let t = reset.t();
            let y = reset.y().to_vec();
            restarted.restart(&sys, t);
            reset.reset(&sys, t, &y);
            for _ in 0..5 {
                assert_eq!((restarted.t(), restarted.t_prev()), (reset.t(), reset.t_prev()), "{}", reset.name());
                assert_eq!(restarted.y(), reset.y(), "{}", reset.name());
                let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
                let mid = 0.5 * (reset.t_prev() + reset.t());
                restarted.interpolate(mid, &mut a);
                reset.interpolate(mid, &mut b);
                assert_eq!(a, b, "{}", reset.name());
                restarted.step(&sys, 3.0).unwrap();
                reset.step(&sys, 3.0).unwrap();
            }
            assert_eq!(restarted.stats(), reset.stats(), "{}", reset.name());
        }
    }

    /// README's bytes of state and workspace per agent of a 2-D swarm (4
    /// numbers of state each): 128 with semi-implicit Euler (`y`, `y_prev`
    /// and `f`), 256 with RK4, 448 with Dormand–Prince.
    #[test]
    fn state_and_workspace_bytes_per_agent_in_2d() {
        let agents = 1000;
        let n = 4 * agents;
        let per_agent = |i: &dyn Integrator| (8 * n + i.workspace_bytes()) / agents;
        assert_eq!(per_agent(&SemiImplicitEuler::new(n, 0.01)), 128);
        assert_eq!(per_agent(&Rk4::new(n, 0.01)), 256);
        assert_eq!(per_agent(&Dopri5::new(n, Dopri5Options::default())), 448);
    }
}
