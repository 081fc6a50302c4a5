//! # Classical Runge–Kutta (RK4)
//!
//! The fixed-step method of Kutta (1901):
//!
//! ```text
//! k1 = f(t_n, y_n)
//! k2 = f(t_n + h/2, y_n + h/2 k1)
//! k3 = f(t_n + h/2, y_n + h/2 k2)
//! k4 = f(t_n + h,   y_n + h k3)
//! y_n+1 = y_n + h (k1 + 2 k2 + 2 k3 + k4) / 6
//! ```
//!
//! Four evaluations per step, global error `O(h⁴)`.
//!
//! **Dense output.** The continuous extension of order 3,
//! `u(t_n + θh) = y_n + h (b1(θ) k1 + b2(θ) (k2 + k3) + b4(θ) k4)` with
//! `b1 = θ − 3θ²/2 + 2θ³/3`, `b2 = b3 = θ² − 2θ³/3`, `b4 = −θ²/2 + 2θ³/3`
//! (at `θ = 1` these are the weights 1/6, 1/3, 1/3, 1/6).
//!
//! ## References
//! - W. Kutta, "Beitrag zur näherungsweisen Integration totaler
//!   Differentialgleichungen", Z. Math. Phys. 46 (1901) 435–453.
//! - E. Hairer, S. P. Nørsett, G. Wanner, *Solving Ordinary Differential
//!   Equations I*, 2nd ed., Springer 1993, §II.1 (the method) and §II.6
//!   (continuous Runge–Kutta methods, the extension of RK4),
//!   doi:10.1007/978-3-540-78862-1.

use super::{IntegrateError, Integrator, OdeSystem, Stats};

/// Relative size below which the remainder to `t_stop` after a full step is
/// absorbed into that step.
const ABSORB: f64 = 1e-9;

/// The classical 4th-order Runge–Kutta method with fixed step `dt` (`rk4`).
///
/// Each [`Integrator::step`] takes `h = min(dt, t_stop − t)`; when a full step
/// would leave less than `1e-9 dt` before `t_stop`, it takes the whole
/// remainder instead. A step that reaches `t_stop` ends with `t == t_stop`
/// exactly. `t_stop <= t` (or NaN) does nothing. A `dt` that is not larger than
/// `16 ε |t|` (including a zero, negative or NaN `dt`) gives
/// [`IntegrateError::StepTooSmall`] instead of a step that would not move `t`.
/// A non-finite stage gives [`IntegrateError::NonFinite`] and leaves the
/// integrator as it was. All work vectors are allocated in [`Rk4::new`].
#[derive(Debug, Clone)]
pub struct Rk4 {
    dt: f64,
    n: usize,
    t: f64,
    t_prev: f64,
    h_last: f64,
    y: Vec<f64>,
    y_prev: Vec<f64>,
    /// Stage argument, then the new state of a trial.
    y_tmp: Vec<f64>,
    /// Stages of the last step (also those of a failed trial: the dense
    /// output is then invalid, but `t` and `y` are kept and a failed step
    /// ends the run anyway). Seven vectors in all keep RK4 at 224 bytes per
    /// 2-D agent.
    k: [Vec<f64>; 4],
    stats: Stats,
}

impl Rk4 {
    /// An integrator for systems of `n` components with step `dt > 0`, at
    /// `t = 0`, `y = 0` until [`Integrator::reset`] is called.
    pub fn new(n: usize, dt: f64) -> Rk4 {
        let v = || vec![0.0; n];
        Rk4 {
            dt,
            n,
            t: 0.0,
            t_prev: 0.0,
            h_last: 0.0,
            y: v(),
            y_prev: v(),
            y_tmp: v(),
            k: [v(), v(), v(), v()],
            stats: Stats::default(),
        }
    }

    /// The fixed step size.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// One step of size `h` from `(t0, y0)` into `y_tmp`; the first non-finite
    /// index of the new state on failure.
    fn trial(
        sys: &dyn OdeSystem,
        t0: f64,
        h: f64,
        t_end: f64,
        y0: &[f64],
        y_tmp: &mut [f64],
        k: &mut [Vec<f64>; 4],
    ) -> Result<(), usize> {
        let n = y0.len();
        let [k1, k2, k3, k4] = k;
        let half = 0.5 * h;
        sys.rhs(t0, y0, k1);
        for i in 0..n {
            y_tmp[i] = y0[i] + half * k1[i];
        }
        sys.rhs(t0 + half, y_tmp, k2);
        for i in 0..n {
            y_tmp[i] = y0[i] + half * k2[i];
        }
        sys.rhs(t0 + half, y_tmp, k3);
        for i in 0..n {
            y_tmp[i] = y0[i] + h * k3[i];
        }
        sys.rhs(t_end, y_tmp, k4);
        let h6 = h / 6.0;
        for i in 0..n {
            y_tmp[i] = y0[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
        match y_tmp.iter().position(|x| !x.is_finite()) {
            Some(i) => Err(i),
            None => Ok(()),
        }
    }
}

impl Integrator for Rk4 {
    fn name(&self) -> &'static str {
        "rk4"
    }

    /// # Panics
    /// If `y.len()` differs from the `n` given to [`Rk4::new`].
    fn reset(&mut self, sys: &dyn OdeSystem, t: f64, y: &[f64]) {
        self.y.copy_from_slice(y);
        self.restart(sys, t);
    }

    fn restart(&mut self, sys: &dyn OdeSystem, t: f64) {
        debug_assert_eq!(sys.len(), self.n, "system length differs from the integrator's");
        self.y_prev.copy_from_slice(&self.y);
        self.t = t;
        self.t_prev = t;
        self.h_last = 0.0;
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
        self.stats.rhs_evaluations += 4;
        Self::trial(sys, t, h, t_end, &self.y, &mut self.y_tmp, &mut self.k)
            .map_err(|index| IntegrateError::NonFinite { t, index })?;
        std::mem::swap(&mut self.y_prev, &mut self.y);
        std::mem::swap(&mut self.y, &mut self.y_tmp);
        self.t_prev = t;
        self.t = t_end;
        self.h_last = h;
        self.stats.steps_accepted += 1;
        Ok(())
    }

    /// Retakes the last step from `t_prev` with the step `t_new − t_prev`
    /// (4 evaluations). `t_new > t` is treated as `t`; `t_new <= t_prev` (or
    /// NaN, or a call right after a reset) does nothing.
    fn redo(&mut self, sys: &dyn OdeSystem, t_new: f64) -> Result<(), IntegrateError> {
        let t0 = self.t_prev;
        if t_new <= t0 || t_new.is_nan() {
            return Ok(());
        }
        let t_new = t_new.min(self.t);
        let h = t_new - t0;
        self.stats.rhs_evaluations += 4;
        Self::trial(sys, t0, h, t_new, &self.y_prev, &mut self.y_tmp, &mut self.k)
            .map_err(|index| IntegrateError::NonFinite { t: t0, index })?;
        std::mem::swap(&mut self.y, &mut self.y_tmp);
        self.t = t_new;
        self.h_last = h;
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

    /// 3rd-order dense output on `[t_prev, t]` (exact at both ends); outside
    /// that interval the polynomial is extrapolated.
    ///
    /// # Panics
    /// If `out` is shorter than the system.
    fn interpolate_range(&self, t: f64, range: std::ops::Range<usize>, out: &mut [f64]) {
        if t == self.t || self.h_last == 0.0 {
            out.copy_from_slice(&self.y[range]);
            return;
        }
        if t == self.t_prev {
            out.copy_from_slice(&self.y_prev[range]);
            return;
        }
        let h = self.h_last;
        let th = (t - self.t_prev) / h;
        let (th2, th3) = (th * th, th * th * th);
        let b1 = h * (th - 1.5 * th2 + 2.0 / 3.0 * th3);
        let b23 = h * (th2 - 2.0 / 3.0 * th3);
        let b4 = h * (-0.5 * th2 + 2.0 / 3.0 * th3);
        let [k1, k2, k3, k4] = &self.k;
        for (o, i) in out.iter_mut().zip(range) {
            *o = self.y_prev[i] + b1 * k1[i] + b23 * (k2[i] + k3[i]) + b4 * k4[i];
        }
    }

    fn workspace_bytes(&self) -> usize {
        8 * (self.y.capacity()
            + self.y_prev.capacity()
            + self.y_tmp.capacity()
            + self.k.iter().map(Vec::capacity).sum::<usize>())
    }

    fn stats(&self) -> Stats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_models::{Arenstorf, HarmonicOscillator};

    /// Max-norm error at `t_end` on the oscillator `ω = 1` from `[1, 0]`.
    fn err_at(dt: f64, t_end: f64) -> f64 {
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = Rk4::new(2, dt);
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        while integ.t() < t_end {
            integ.step(&sys, t_end).unwrap();
        }
        assert_eq!(integ.t(), t_end);
        let ex = sys.exact(t_end, 1.0, 0.0);
        (integ.y()[0] - ex[0]).abs().max((integ.y()[1] - ex[1]).abs())
    }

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

    #[test]
    fn fourth_order_convergence() {
        let dts = [0.2, 0.1, 0.05, 0.025, 0.0125];
        let errs: Vec<f64> = dts.iter().map(|&dt| err_at(dt, 10.0)).collect();
        let p = fitted_order(&dts, &errs);
        assert!((3.8..=4.2).contains(&p), "order {p}, errors {errs:?}");
        assert!(errs[4] < 1e-7);
    }

    #[test]
    fn lands_exactly_on_stops() {
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = Rk4::new(2, 0.03);
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        let mut stops: Vec<f64> = (1..=30).map(|i| i as f64 * 0.1).collect();
        stops.extend([3.0 + 1e-13, 3.0 + 0.03 * (1.0 + 1e-10), 3.7345, 10.0, 10.0 + 1e-15]);
        for &stop in &stops {
            let mut steps = 0;
            while integ.t() < stop {
                integ.step(&sys, stop).unwrap();
                assert!(integ.t() <= stop);
                steps += 1;
            }
            assert_eq!(integ.t(), stop);
            assert!(steps <= 300);
        }
        let ex = sys.exact(integ.t(), 1.0, 0.0);
        assert!((integ.y()[0] - ex[0]).abs() < 1e-6);
        // A remainder of less than 1e-9 dt after a full step is absorbed.
        let mut integ = Rk4::new(2, 0.5);
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        integ.step(&sys, 0.5 + 1e-12).unwrap();
        assert_eq!(integ.t(), 0.5 + 1e-12);
        assert_eq!(integ.stats().steps_accepted, 1);
        // A stop behind t does nothing.
        integ.step(&sys, 0.1).unwrap();
        assert_eq!(integ.stats().steps_accepted, 1);
    }

    #[test]
    fn dense_output() {
        let sys = HarmonicOscillator::new(1.0);
        let dt = 0.05;
        let mut integ = Rk4::new(2, dt);
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        let mut out = [0.0; 2];
        let mut max_err: f64 = 0.0;
        while integ.t() < 5.0 {
            integ.step(&sys, 5.0).unwrap();
            let (a, b) = (integ.t_prev(), integ.t());
            integ.interpolate(b, &mut out);
            assert_eq!(out.as_slice(), integ.y());
            integ.interpolate(a, &mut out);
            assert_eq!(out.as_slice(), integ.y_prev.as_slice());
            for j in 1..8 {
                let s = a + (b - a) * j as f64 / 8.0;
                integ.interpolate(s, &mut out);
                let ex = sys.exact(s, 1.0, 0.0);
                max_err = max_err.max((out[0] - ex[0]).abs()).max((out[1] - ex[1]).abs());
            }
        }
        // Local error of the 3rd-order extension: O(dt⁴).
        assert!(max_err < dt.powi(4), "dense error {max_err:e}");
        // And the extension really is of order 3: error at mid-step of one
        // step falls like h⁴.
        let mut errs = vec![];
        for &h in &[0.4, 0.2, 0.1] {
            let mut integ = Rk4::new(2, h);
            integ.reset(&sys, 0.0, &[1.0, 0.0]);
            integ.step(&sys, 1.0).unwrap();
            integ.interpolate(0.3 * h, &mut out);
            let ex = sys.exact(0.3 * h, 1.0, 0.0);
            errs.push((out[0] - ex[0]).abs().max((out[1] - ex[1]).abs()));
        }
        for w in errs.windows(2) {
            let p = (w[0] / w[1]).log2();
            assert!(p > 3.6, "local order {p} from {errs:?}");
        }
    }

    #[test]
    fn redo_ends_on_the_crossing() {
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = Rk4::new(2, 0.01);
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        for _ in 0..10 {
            integ.step(&sys, 1.0).unwrap();
        }
        let (t0, t1) = (integ.t_prev(), integ.t());
        let t_mid = t0 + 0.37 * (t1 - t0);
        let accepted = integ.stats().steps_accepted;
        integ.redo(&sys, t_mid).unwrap();
        assert_eq!(integ.t(), t_mid);
        assert_eq!(integ.t_prev(), t0);
        assert_eq!(integ.stats().steps_accepted, accepted);
        let ex = sys.exact(t_mid, 1.0, 0.0);
        assert!((integ.y()[0] - ex[0]).abs() < 1e-10);
        assert!((integ.y()[1] - ex[1]).abs() < 1e-10);
        // Continues with full steps from the crossing.
        integ.step(&sys, 1.0).unwrap();
        assert_eq!(integ.t_prev(), t_mid);
        assert_eq!(integ.t(), t_mid + 0.01);
        while integ.t() < 1.0 {
            integ.step(&sys, 1.0).unwrap();
        }
        assert_eq!(integ.t(), 1.0);
        let ex = sys.exact(1.0, 1.0, 0.0);
        assert!((integ.y()[0] - ex[0]).abs() < 1e-9);
        // No-op and clamping.
        let y = integ.y().to_vec();
        integ.redo(&sys, integ.t_prev()).unwrap();
        assert_eq!(integ.y(), y.as_slice());
        integ.redo(&sys, 5.0).unwrap();
        assert_eq!(integ.t(), 1.0);
    }

    #[test]
    fn arenstorf_with_small_steps() {
        // Fixed steps cannot resolve the close approach cheaply, but with a
        // fine enough step the orbit still closes.
        let mut integ = Rk4::new(4, Arenstorf::PERIOD / 200_000.0);
        integ.reset(&Arenstorf, 0.0, &Arenstorf::INITIAL_STATE);
        while integ.t() < Arenstorf::PERIOD {
            integ.step(&Arenstorf, Arenstorf::PERIOD).unwrap();
        }
        assert_eq!(integ.t(), Arenstorf::PERIOD);
        for (a, b) in integ.y().iter().zip(&Arenstorf::INITIAL_STATE) {
            assert!((a - b).abs() < 1e-3, "{a} vs {b}");
        }
    }

    struct NanRhs;
    impl OdeSystem for NanRhs {
        fn len(&self) -> usize {
            3
        }
        fn rhs(&self, _t: f64, _y: &[f64], dydt: &mut [f64]) {
            dydt.copy_from_slice(&[0.0, 0.0, f64::NAN]);
        }
    }

    #[test]
    fn errors() {
        let mut integ = Rk4::new(3, 0.1);
        integ.reset(&NanRhs, 1.0, &[1.0, 2.0, 3.0]);
        assert_eq!(integ.step(&NanRhs, 2.0), Err(IntegrateError::NonFinite { t: 1.0, index: 2 }));
        assert_eq!(integ.t(), 1.0);
        assert_eq!(integ.y(), [1.0, 2.0, 3.0].as_slice());
        // A step too small to move t.
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = Rk4::new(2, 1e-20);
        integ.reset(&sys, 1e6, &[1.0, 0.0]);
        assert!(matches!(integ.step(&sys, 2e6), Err(IntegrateError::StepTooSmall { .. })));
        // A zero, negative or NaN dt is an error, not an endless loop.
        for dt in [0.0, -0.1, f64::NAN] {
            let mut integ = Rk4::new(2, dt);
            integ.reset(&sys, 0.0, &[1.0, 0.0]);
            assert!(matches!(integ.step(&sys, 1.0), Err(IntegrateError::StepTooSmall { .. })));
            assert_eq!(integ.t(), 0.0);
        }
    }
}
