//! # Semi-implicit (symplectic) Euler
//!
//! For second-order systems `q̇ = p, ṗ = a(t, q, p)` stored as `y = [q; p]`
//! (the first half of `y` holds the positions, the second half the
//! velocities):
//!
//! ```text
//! p_n+1 = p_n + h a(t_n, q_n, p_n)
//! q_n+1 = q_n + h p_n+1
//! ```
//!
//! One evaluation of the right-hand side per step, of which only the second
//! half (`a`) is used: the first half is assumed to be `p` and is never read.
//! First order; for a separable Hamiltonian (`a` independent of `p`) it is
//! symplectic, so the energy error stays bounded over long times instead of
//! drifting.
//!
//! **Dense output.** Linear interpolation between the ends of the step.
//!
//! ## References
//! - E. Hairer, C. Lubich, G. Wanner, *Geometric Numerical Integration*,
//!   2nd ed., Springer 2006, §I.1.2 (symplectic Euler) and §VI.3,
//!   doi:10.1007/3-540-30666-8.

use super::{IntegrateError, Integrator, OdeSystem, Stats};

/// Relative size below which the remainder to `t_stop` after a full step is
/// absorbed into that step.
const ABSORB: f64 = 1e-9;

/// States with at least this many positions are updated in parallel
/// (feature `parallel`), in chunks of [`UPDATE_CHUNK`]: the same operations
/// on every component, so the same bits.
const PARALLEL_UPDATE_MIN: usize = 1 << 15;

/// Positions per parallel task of the update, and numbers per chunk of
/// the test for a non-finite one.
const UPDATE_CHUNK: usize = 1 << 13;

/// `p ← p0 + h p` (`p` holds the acceleration `a`), then `q ← q0 + h p`.
fn advance(h: f64, q: &mut [f64], p: &mut [f64], q0: &[f64], p0: &[f64]) {
    for ((q, p), (q0, p0)) in q.iter_mut().zip(p).zip(q0.iter().zip(p0)) {
        *p = p0 + h * *p;
        *q = q0 + h * *p;
    }
}

/// [`advance`] in chunks of [`UPDATE_CHUNK`] positions on rayon's threads.
#[cfg(feature = "parallel")]
fn advance_in_parallel(h: f64, q: &mut [f64], p: &mut [f64], q0: &[f64], p0: &[f64]) {
    use rayon::prelude::*;
    let c = UPDATE_CHUNK;
    (q.par_chunks_mut(c), p.par_chunks_mut(c))
        .into_par_iter()
        .zip((q0.par_chunks(c), p0.par_chunks(c)))
        .for_each(|((q, p), (q0, p0))| advance(h, q, p, q0, p0));
}

#[cfg(not(feature = "parallel"))]
fn advance_in_parallel(h: f64, q: &mut [f64], p: &mut [f64], q0: &[f64], p0: &[f64]) {
    advance(h, q, p, q0, p0);
}

/// The first index of `y` that is not finite: the first chunk of
/// [`UPDATE_CHUNK`] with one (all chunks tested in parallel if `parallel`,
/// each without a branch per number), then its first.
fn first_non_finite(y: &[f64], parallel: bool) -> Option<usize> {
    let finite = |c: &[f64]| c.iter().fold(true, |all, x| all & x.is_finite());
    #[cfg(feature = "parallel")]
    let chunk = if parallel {
        use rayon::prelude::*;
        y.par_chunks(UPDATE_CHUNK).position_first(|c| !finite(c))
    } else {
        y.chunks(UPDATE_CHUNK).position(|c| !finite(c))
    };
    #[cfg(not(feature = "parallel"))]
    let chunk = {
        let _ = parallel;
        y.chunks(UPDATE_CHUNK).position(|c| !finite(c))
    };
    let start = chunk? * UPDATE_CHUNK;
    y[start..].iter().position(|x| !x.is_finite()).map(|i| start + i)
}

/// The semi-implicit Euler method with fixed step `dt` (`semi-implicit-euler`).
///
/// `p_n+1 = p_n + h a(t_n, q_n, p_n)`, then `q_n+1 = q_n + h p_n+1`: one
/// evaluation per step, first order, symplectic for `a` independent of `p`;
/// linear dense output.
///
/// The state must be `[q; p]`: the first half of `y` holds the positions `q`,
/// the second half the velocities `p`, and the first half of the right-hand
/// side is taken to be `p` (it is never read; only the second half, `a`, is
/// used). The length `n` must be even; an odd `n` is a
/// programmer error, caught by a `debug_assert!` in [`SemiImplicitEuler::new`];
/// in release builds the last (unpaired) component is advanced with explicit
/// Euler, `y_n+1 = y_n + h f(t_n, y_n)`, instead of panicking.
///
/// Step sizes, landing on `t_stop`, no-ops and errors follow the same rules as
/// [`Rk4`](super::Rk4): `h = min(dt, t_stop − t)`, a remainder below `1e-9 dt`
/// is absorbed, a step that reaches `t_stop` ends with `t == t_stop` exactly,
/// `t_stop <= t` does nothing, and a failed step leaves the integrator as it
/// was. All work vectors are allocated in [`SemiImplicitEuler::new`].
#[derive(Debug, Clone)]
pub struct SemiImplicitEuler {
    dt: f64,
    n: usize,
    t: f64,
    t_prev: f64,
    y: Vec<f64>,
    y_prev: Vec<f64>,
    /// The right-hand side, turned into the step's new state in place.
    f: Vec<f64>,
    stats: Stats,
}

impl SemiImplicitEuler {
    /// An integrator for `[q; p]` systems of `n` components (even) with step
    /// `dt > 0` (otherwise [`Integrator::step`] fails with [`IntegrateError::StepTooSmall`]), at `t = 0`, `y = 0` until [`Integrator::reset`] is called.
    pub fn new(n: usize, dt: f64) -> SemiImplicitEuler {
        debug_assert!(n.is_multiple_of(2), "semi-implicit Euler needs a [q; p] state of even length, got {n}");
        let v = || vec![0.0; n];
        SemiImplicitEuler { dt, n, t: 0.0, t_prev: 0.0, y: v(), y_prev: v(), f: v(), stats: Stats::default() }
    }

    /// The fixed step size.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// One step of size `h` from `(t0, y0)`: the right-hand side into `f`,
    /// then the new state over it in place (`p_n+1` over `a`, `q_n+1` over
    /// the first half, which is never read), so the step needs no third
    /// state vector; the first non-finite index of the new state on failure.
    fn trial(sys: &dyn OdeSystem, t0: f64, h: f64, y0: &[f64], f: &mut [f64]) -> Result<(), usize> {
        let n = y0.len();
        let m = n / 2;
        sys.rhs(t0, y0, f);
        let (q, p) = f.split_at_mut(m);
        let (q0, p0) = (&y0[..m], &y0[m..2 * m]);
        let parallel = cfg!(feature = "parallel") && m >= PARALLEL_UPDATE_MIN;
        if parallel {
            advance_in_parallel(h, q, &mut p[..m], q0, p0);
        } else {
            advance(h, q, &mut p[..m], q0, p0);
        }
        // Unpaired last component of an odd-length state: explicit Euler.
        for i in 2 * m..n {
            f[i] = y0[i] + h * f[i];
        }
        first_non_finite(f, parallel).map_or(Ok(()), Err)
    }
}

impl Integrator for SemiImplicitEuler {
    fn name(&self) -> &'static str {
        "semi-implicit-euler"
    }

    /// # Panics
    /// If `y.len()` differs from the `n` given to [`SemiImplicitEuler::new`].
    fn reset(&mut self, sys: &dyn OdeSystem, t: f64, y: &[f64]) {
        self.y.copy_from_slice(y);
        self.restart(sys, t);
    }

    fn restart(&mut self, sys: &dyn OdeSystem, t: f64) {
        debug_assert_eq!(sys.len(), self.n, "system length differs from the integrator's");
        self.y_prev.copy_from_slice(&self.y);
        self.t = t;
        self.t_prev = t;
    }

    fn step(&mut self, sys: &dyn OdeSystem, t_stop: f64) -> Result<(), IntegrateError> {
        let t = self.t;
        if t_stop <= t || t_stop.is_nan() {
            return Ok(());
        }
        let dt = self.dt;
        let landing = t_stop - t <= dt || t_stop - (t + dt) < ABSORB * dt;
        let (h, t_end) = if landing {
            (t_stop - t, t_stop)
        } else {
            let floor = 16.0 * f64::EPSILON * t.abs();
            if dt <= floor || dt.is_nan() {
                return Err(IntegrateError::StepTooSmall { t, h: dt, h_min: floor });
            }
            (dt, t + dt)
        };
        self.stats.rhs_evaluations += 1;
        Self::trial(sys, t, h, &self.y, &mut self.f).map_err(|index| IntegrateError::NonFinite { t, index })?;
        // y_prev ← y, y ← the new state; the old y_prev is the next step's f.
        std::mem::swap(&mut self.y_prev, &mut self.y);
        std::mem::swap(&mut self.y, &mut self.f);
        self.t_prev = t;
        self.t = t_end;
        self.stats.steps_accepted += 1;
        Ok(())
    }

    /// Retakes the last step from `t_prev` with the step `t_new − t_prev`
    /// (1 evaluation). `t_new > t` is treated as `t`; `t_new <= t_prev` (or
    /// NaN, or a call right after a reset) does nothing.
    fn redo(&mut self, sys: &dyn OdeSystem, t_new: f64) -> Result<(), IntegrateError> {
        let t0 = self.t_prev;
        if t_new <= t0 || t_new.is_nan() {
            return Ok(());
        }
        let t_new = t_new.min(self.t);
        self.stats.rhs_evaluations += 1;
        Self::trial(sys, t0, t_new - t0, &self.y_prev, &mut self.f)
            .map_err(|index| IntegrateError::NonFinite { t: t0, index })?;
        std::mem::swap(&mut self.y, &mut self.f);
        self.t = t_new;
        Ok(())
    }

    fn t(&self) -> f64 {
        self.t
    }

    fn t_prev(&self) -> f64 {
        self.t_prev
    }

    fn y(&self) -> &[f64] {
        &self.y
    }

    /// Linear interpolation between `(t_prev, y_prev)` and `(t, y)` (exact at
    /// both ends); outside that interval it extrapolates the line.
    ///
    /// # Panics
    /// If `out` is shorter than the system.
    fn interpolate_range(&self, t: f64, range: std::ops::Range<usize>, out: &mut [f64]) {
        if t == self.t || self.t == self.t_prev {
            out.copy_from_slice(&self.y[range]);
            return;
        }
        if t == self.t_prev {
            out.copy_from_slice(&self.y_prev[range]);
            return;
        }
        let th = (t - self.t_prev) / (self.t - self.t_prev);
        for (o, i) in out.iter_mut().zip(range) {
            *o = self.y_prev[i] + th * (self.y[i] - self.y_prev[i]);
        }
    }

    fn workspace_bytes(&self) -> usize {
        8 * (self.y.capacity() + self.y_prev.capacity() + self.f.capacity())
    }

    fn stats(&self) -> Stats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_models::{Arenstorf, HarmonicOscillator};

    /// Least-squares slope of `log err` against `log dt`.
    fn fitted_order(dts: &[f64], errs: &[f64]) -> f64 {
        let xs: Vec<f64> = dts.iter().map(|d| d.ln()).collect();
        let ys: Vec<f64> = errs.iter().map(|e| e.ln()).collect();
        let n = xs.len() as f64;
        let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
        let sxy: f64 = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum();
        let sxx: f64 = xs.iter().map(|x| (x - mx) * (x - mx)).sum();
        sxy / sxx
    }

    fn run(integ: &mut SemiImplicitEuler, sys: &dyn OdeSystem, t_end: f64) {
        while integ.t() < t_end {
            integ.step(sys, t_end).unwrap();
        }
        assert_eq!(integ.t(), t_end);
    }

    #[test]
    fn first_order_convergence() {
        let sys = HarmonicOscillator::new(1.0);
        let dts = [0.01, 0.005, 0.0025, 0.00125];
        let errs: Vec<f64> = dts
            .iter()
            .map(|&dt| {
                let mut integ = SemiImplicitEuler::new(2, dt);
                integ.reset(&sys, 0.0, &[1.0, 0.0]);
                run(&mut integ, &sys, 10.0);
                let ex = sys.exact(10.0, 1.0, 0.0);
                (integ.y()[0] - ex[0]).abs().max((integ.y()[1] - ex[1]).abs())
            })
            .collect();
        let p = fitted_order(&dts, &errs);
        assert!((0.9..=1.1).contains(&p), "order {p}, errors {errs:?}");
    }

    #[test]
    fn follows_the_update_formula() {
        // One step by hand: p1 = p0 − h ω² q0, q1 = q0 + h p1.
        let sys = HarmonicOscillator::new(2.0);
        let mut integ = SemiImplicitEuler::new(2, 0.1);
        integ.reset(&sys, 0.0, &[1.0, 0.5]);
        integ.step(&sys, 1.0).unwrap();
        let p1 = 0.5 - 0.1 * 4.0 * 1.0;
        assert_eq!(integ.y(), [1.0 + 0.1 * p1, p1].as_slice());
        assert_eq!(integ.stats().rhs_evaluations, 1);
    }

    #[test]
    fn energy_stays_bounded() {
        // Symplectic: no drift of the energy over 1000 periods.
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = SemiImplicitEuler::new(2, 0.05);
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        let e0 = sys.energy(&[1.0, 0.0]);
        let t_end = 1000.0 * sys.period();
        let mut max_dev: f64 = 0.0;
        while integ.t() < t_end {
            integ.step(&sys, t_end).unwrap();
            max_dev = max_dev.max((sys.energy(integ.y()) - e0).abs());
        }
        assert!(max_dev < 0.05 * e0, "energy deviation {max_dev}");
    }

    #[test]
    fn lands_exactly_on_stops() {
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = SemiImplicitEuler::new(2, 0.03);
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        let mut stops: Vec<f64> = (1..=30).map(|i| i as f64 * 0.1).collect();
        stops.extend([3.0 + 1e-13, 3.0 + 0.03 * (1.0 + 1e-10), 3.7345, 10.0, 10.0 + 1e-15]);
        for &stop in &stops {
            while integ.t() < stop {
                integ.step(&sys, stop).unwrap();
                assert!(integ.t() <= stop);
            }
            assert_eq!(integ.t(), stop);
        }
        integ.step(&sys, 1.0).unwrap();
        assert_eq!(integ.t(), 10.0 + 1e-15);
    }

    #[test]
    fn dense_output_is_linear() {
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = SemiImplicitEuler::new(2, 0.1);
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        let mut out = [0.0; 2];
        integ.interpolate(0.0, &mut out);
        assert_eq!(out, [1.0, 0.0]);
        integ.step(&sys, 1.0).unwrap();
        integ.step(&sys, 1.0).unwrap();
        let (a, b) = (integ.t_prev(), integ.t());
        integ.interpolate(a, &mut out);
        assert_eq!(out.as_slice(), integ.y_prev.as_slice());
        integ.interpolate(b, &mut out);
        assert_eq!(out.as_slice(), integ.y());
        integ.interpolate(0.5 * (a + b), &mut out);
        for i in 0..2 {
            let mid = 0.5 * (integ.y_prev[i] + integ.y()[i]);
            assert!((out[i] - mid).abs() < 1e-15);
        }
    }

    #[test]
    fn redo_ends_on_the_crossing() {
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = SemiImplicitEuler::new(2, 0.01);
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        for _ in 0..5 {
            integ.step(&sys, 1.0).unwrap();
        }
        let (t0, t1, y0) = (integ.t_prev(), integ.t(), integ.y_prev.clone());
        let t_mid = t0 + 0.25 * (t1 - t0);
        integ.redo(&sys, t_mid).unwrap();
        assert_eq!(integ.t(), t_mid);
        assert_eq!(integ.t_prev(), t0);
        let h = t_mid - t0;
        let p = y0[1] - h * y0[0];
        assert_eq!(integ.y(), [y0[0] + h * p, p].as_slice());
        let ex = sys.exact(t_mid, 1.0, 0.0);
        assert!((integ.y()[0] - ex[0]).abs() < 1e-3);
        run(&mut integ, &sys, 1.0);
        // 5 steps, then ceil((1 − 0.0425) / 0.01) = 96 from the crossing.
        assert_eq!(integ.stats().steps_accepted, 5 + 96);
    }

    #[test]
    fn runs_arenstorf_layout() {
        // [x, y, vx, vy] is a [q; p] state; a velocity-dependent a is allowed.
        let mut integ = SemiImplicitEuler::new(4, 1e-5);
        integ.reset(&Arenstorf, 0.0, &Arenstorf::INITIAL_STATE);
        run(&mut integ, &Arenstorf, 1.0);
        let mut reference = crate::integrate::Dopri5::new(
            4,
            crate::integrate::Dopri5Options { rtol: 1e-10, atol: 1e-12, ..Default::default() },
        );
        reference.reset(&Arenstorf, 0.0, &Arenstorf::INITIAL_STATE);
        while reference.t() < 1.0 {
            reference.step(&Arenstorf, 1.0).unwrap();
        }
        for (a, b) in integ.y().iter().zip(reference.y()) {
            assert!((a - b).abs() < 1e-2, "{a} vs {b}");
        }
    }

    struct NanRhs;
    impl OdeSystem for NanRhs {
        fn len(&self) -> usize {
            2
        }
        fn rhs(&self, _t: f64, _y: &[f64], dydt: &mut [f64]) {
            dydt[0] = 0.0;
            dydt[1] = f64::NAN;
        }
    }

    #[test]
    fn nan_rhs_is_non_finite() {
        let mut integ = SemiImplicitEuler::new(2, 0.1);
        integ.reset(&NanRhs, 0.0, &[1.0, 1.0]);
        // p goes NaN first, and q with it: the first bad index is q's.
        assert_eq!(integ.step(&NanRhs, 1.0), Err(IntegrateError::NonFinite { t: 0.0, index: 0 }));
        assert_eq!(integ.y(), [1.0, 1.0].as_slice());
        assert_eq!(integ.t(), 0.0);
        // A zero dt is an error, not an endless loop.
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = SemiImplicitEuler::new(2, 0.0);
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        assert!(matches!(integ.step(&sys, 1.0), Err(IntegrateError::StepTooSmall { .. })));
    }

    /// `m` uncoupled oscillators `q̈_i = −ω_i² q_i` (`ω_i² = 1 + i mod 7`), and
    /// a NaN in the acceleration of oscillator `nan` if it is `Some`.
    struct Oscillators {
        m: usize,
        nan: Option<usize>,
    }
    impl OdeSystem for Oscillators {
        fn len(&self) -> usize {
            2 * self.m
        }
        fn rhs(&self, _t: f64, y: &[f64], dydt: &mut [f64]) {
            let m = self.m;
            for i in 0..m {
                dydt[i] = y[m + i];
                dydt[m + i] = -((1 + i % 7) as f64) * y[i];
            }
            if let Some(i) = self.nan {
                dydt[m + i] = f64::NAN;
            }
        }
    }

    #[test]
    fn a_large_state_follows_the_update_formula_in_parallel_chunks() {
        // Above PARALLEL_UPDATE_MIN, and not a multiple of the chunk: every
        // component has the bits of the formula by hand.
        let m = PARALLEL_UPDATE_MIN + 3 * 1000 + 7;
        let sys = Oscillators { m, nan: None };
        let h = 0.01;
        let y0: Vec<f64> = (0..2 * m).map(|k| ((k * 7919) % 1000) as f64 / 500.0 - 1.0).collect();
        let mut integ = SemiImplicitEuler::new(2 * m, h);
        integ.reset(&sys, 0.0, &y0);
        integ.step(&sys, 1.0).unwrap();
        for i in 0..m {
            let p1 = y0[m + i] + h * (-((1 + i % 7) as f64) * y0[i]);
            assert_eq!(integ.y()[m + i], p1, "p of oscillator {i}");
            assert_eq!(integ.y()[i], y0[i] + h * p1, "q of oscillator {i}");
        }
        assert_eq!(integ.workspace_bytes(), 3 * 8 * 2 * m);
    }

    #[test]
    fn a_large_state_names_its_first_non_finite_component() {
        let m = PARALLEL_UPDATE_MIN + 5;
        // At the start, across a chunk boundary and at the end: p_i goes NaN,
        // and q_i with it, so the first bad index is q_i's, i.
        for nan in [0, UPDATE_CHUNK - 1, UPDATE_CHUNK, m - 1] {
            let sys = Oscillators { m, nan: Some(nan) };
            let y0 = vec![0.5; 2 * m];
            let mut integ = SemiImplicitEuler::new(2 * m, 0.01);
            integ.reset(&sys, 0.0, &y0);
            assert_eq!(integ.step(&sys, 1.0), Err(IntegrateError::NonFinite { t: 0.0, index: nan }), "NaN at {nan}");
            assert_eq!(integ.y(), y0.as_slice());
            assert_eq!(integ.t(), 0.0);
        }
    }
}
