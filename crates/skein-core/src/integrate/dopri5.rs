//! # Dormand–Prince 5(4)
//!
//! The explicit embedded Runge–Kutta pair of Dormand and Prince with the
//! coefficients of Hairer's DOPRI5 (seven stages, the last one at the new
//! point):
//!
//! ```text
//! k_i   = f(t_n + c_i h, y_n + h Σ_{j<i} a_ij k_j),   i = 1..7
//! y_n+1 = y_n + h Σ b_i k_i          (5th order, local extrapolation)
//! err   = h Σ e_i k_i                (5th minus embedded 4th order)
//! ```
//!
//! Since `b_i = a_7i`, stage 7 is `f(t_n+1, y_n+1)`, which is stage 1 of the
//! next step (FSAL): an accepted step costs 6 evaluations of the right-hand
//! side, except the first after [`Integrator::reset`] (7).
//!
//! **Error control.** With `sc_i = atol + rtol · max(|y_n,i|, |y_n+1,i|)`,
//! `‖err‖ = sqrt(mean_i (err_i / sc_i)²)`; the step is accepted when
//! `‖err‖ ≤ 1`, and the next step size is `h · clamp(safety · ‖err‖^{−1/5},
//! fac_min, fac_max)` (no growth on the step that follows a rejection).
//! The first step size comes from Hairer's starting-step heuristic (§II.4)
//! unless [`Dopri5Options::h_init`] is given.
//!
//! **Dense output.** Hairer's continuous extension of order 4:
//! `u(θ) = y_n + θ(Δ + (1−θ)(h k_1 − Δ + θ(2Δ − h(k_1 + k_7) + (1−θ) h Σ d_i k_i)))`
//! with `Δ = y_n+1 − y_n` and `θ = (t − t_n)/h`; it matches the step ends and
//! their derivatives.
//!
//! ## References
//! - J. R. Dormand, P. J. Prince, "A family of embedded Runge–Kutta formulae",
//!   J. Comput. Appl. Math. 6 (1980) 19–26, doi:10.1016/0771-050X(80)90013-3.
//! - E. Hairer, S. P. Nørsett, G. Wanner, *Solving Ordinary Differential
//!   Equations I*, 2nd ed., Springer 1993: §II.4 (step-size control and the
//!   starting step), §II.5 (Table 5.2, the DOPRI5 coefficients), §II.6 (dense
//!   output), and the Fortran code `DOPRI5` (the dense coefficients `d_i`).
//! - L. F. Shampine, "Some practical Runge–Kutta formulas", Math. Comp. 46
//!   (1986) 135–150, doi:10.2307/2008219 (continuous extension).

use super::{IntegrateError, Integrator, OdeSystem, Stats};

// Nodes.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;

// Coupling coefficients a_ij.
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
// 5th-order weights b_i = a_7i (b2 = b7 = 0).
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;

// Error weights e_i = b_i − b̂_i (e2 = 0).
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

// Dense-output coefficients of DOPRI5 (d2 = 0).
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

/// Settings of [`Dopri5`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dopri5Options {
    /// Relative tolerance (default `1e-6`).
    pub rtol: f64,
    /// Absolute tolerance (default `1e-9`).
    pub atol: f64,
    /// First step size; `None` (the default) runs Hairer's starting-step
    /// heuristic, which costs one extra evaluation. A value that is not finite
    /// and positive counts as `None`.
    pub h_init: Option<f64>,
    /// Largest step size (default `f64::INFINITY`).
    pub h_max: f64,
    /// Smallest step size the error control may ask for before giving up with
    /// [`IntegrateError::StepTooSmall`] (default `0.0`; the floor is never
    /// below `16 ε |t|`). A step shortened to land on `t_stop` is exempt.
    pub h_min: f64,
    /// Safety factor of the step-size proposal (default `0.9`).
    pub safety: f64,
    /// Smallest factor by which one step may shrink the step size (default `0.2`).
    pub fac_min: f64,
    /// Largest factor by which one step may grow the step size (default `10.0`).
    pub fac_max: f64,
}

impl Default for Dopri5Options {
    fn default() -> Self {
        Self {
            rtol: 1e-6,
            atol: 1e-9,
            h_init: None,
            h_max: f64::INFINITY,
            h_min: 0.0,
            safety: 0.9,
            fac_min: 0.2,
            fac_max: 10.0,
        }
    }
}

/// Stage vectors of one trial step.
#[derive(Debug, Clone)]
struct Work {
    /// `k[0]` is `f(t, y)` at the current point (the FSAL value); `k[1..7]`
    /// are stages 2..7 of the last trial.
    k: [Vec<f64>; 7],
    /// Argument of the stage being evaluated.
    y_stage: Vec<f64>,
    /// 5th-order solution of the last trial.
    y_new: Vec<f64>,
}

impl Work {
    /// Stages 2..7 of a step of size `h` from `(t0, y0)` with `k[0] = f(t0, y0)`,
    /// ending at `t_end` (`t0 + h`, or exactly `t_stop` when landing). Returns
    /// the scaled error norm, or the first index of `y_new` (or of `k_7`) that
    /// is not finite.
    fn trial(
        &mut self,
        sys: &dyn OdeSystem,
        opts: &Dopri5Options,
        t0: f64,
        h: f64,
        t_end: f64,
        y0: &[f64],
    ) -> Result<f64, usize> {
        let n = y0.len();
        let [k1, k2, k3, k4, k5, k6, k7] = &mut self.k;
        let ys = &mut self.y_stage;
        for i in 0..n {
            ys[i] = y0[i] + h * (A21 * k1[i]);
        }
        sys.rhs(t0 + C2 * h, ys, k2);
        for i in 0..n {
            ys[i] = y0[i] + h * (A31 * k1[i] + A32 * k2[i]);
        }
        sys.rhs(t0 + C3 * h, ys, k3);
        for i in 0..n {
            ys[i] = y0[i] + h * (A41 * k1[i] + A42 * k2[i] + A43 * k3[i]);
        }
        sys.rhs(t0 + C4 * h, ys, k4);
        for i in 0..n {
            ys[i] = y0[i] + h * (A51 * k1[i] + A52 * k2[i] + A53 * k3[i] + A54 * k4[i]);
        }
        sys.rhs(t0 + C5 * h, ys, k5);
        for i in 0..n {
            ys[i] = y0[i] + h * (A61 * k1[i] + A62 * k2[i] + A63 * k3[i] + A64 * k4[i] + A65 * k5[i]);
        }
        sys.rhs(t_end, ys, k6);
        let y_new = &mut self.y_new;
        for i in 0..n {
            y_new[i] = y0[i] + h * (A71 * k1[i] + A73 * k3[i] + A74 * k4[i] + A75 * k5[i] + A76 * k6[i]);
        }
        sys.rhs(t_end, y_new, k7);

        let mut sum = 0.0;
        let mut bad = None;
        for i in 0..n {
            if bad.is_none() && !(y_new[i].is_finite() && k7[i].is_finite()) {
                bad = Some(i);
            }
            let e = h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
            let sc = opts.atol + opts.rtol * y0[i].abs().max(y_new[i].abs());
            // 0/0 (a constant component with atol = 0) contributes nothing.
            let r = if e == 0.0 { 0.0 } else { e / sc };
            sum += r * r;
        }
        match bad {
            Some(i) => Err(i),
            None if n == 0 => Ok(0.0),
            None => Ok((sum / n as f64).sqrt()),
        }
    }
}

/// The adaptive Dormand–Prince 5(4) integrator ("ode45", `dopri5`).
///
/// Hairer's DOPRI5 coefficients, advancing with the 5th-order solution; the
/// last stage `f(t_n+1, y_n+1)` is reused as the first stage of the next step
/// (FSAL: 6 evaluations per step, 7 for the first after a reset or redo). A
/// step is accepted when `sqrt(mean_i (err_i / sc_i)²) ≤ 1` with
/// `sc_i = atol + rtol · max(|y_n,i|, |y_n+1,i|)`; the next step size is
/// `h · clamp(safety · err^{−1/5}, fac_min, fac_max)`, with no growth right
/// after a rejection. Dense output is Hairer's 4th-order continuous extension.
/// All work vectors are allocated in [`Dopri5::new`]; a step allocates
/// nothing.
///
/// Conventions beyond [`Integrator`]:
/// - it integrates forward only: [`Integrator::step`] with `t_stop <= t` (or
///   a NaN `t_stop`) does nothing and returns `Ok(())`;
/// - a step that would end beyond `t_stop`, or within `0.01 h` short of it
///   (and `t_stop − t <= h_max`), is replaced by the step `t_stop − t` and
///   then ends with `t == t_stop` exactly; a rejected trial may shrink it so that it ends short of `t_stop`;
/// - a trial with a non-finite stage is rejected and retried with the step
///   shrunk by `fac_min`; [`IntegrateError::NonFinite`] is returned when
///   `f(t, y)` at the current point is not finite, or when the step size
///   reaches its floor while the trials are still non-finite (otherwise the
///   floor gives [`IntegrateError::StepTooSmall`]);
/// - on error the integrator is left as it was before the call;
/// - the step-size proposal survives [`Integrator::reset`]: the starting-step
///   heuristic (or `h_init`) is used only when there is no proposal yet.
#[derive(Debug, Clone)]
pub struct Dopri5 {
    opts: Dopri5Options,
    n: usize,
    t: f64,
    t_prev: f64,
    /// Size of the last accepted (or redone) step; 0 after a reset.
    h_last: f64,
    /// Proposal for the next step, `None` until the first step.
    h_next: Option<f64>,
    /// Whether `work.k[0]` holds `f(t, y)`.
    fsal_valid: bool,
    y: Vec<f64>,
    y_prev: Vec<f64>,
    /// `f(t_prev, y_prev)`.
    f_prev: Vec<f64>,
    /// `h Σ d_i k_i` of the last step.
    dense: Vec<f64>,
    work: Work,
    stats: Stats,
}

impl Dopri5 {
    /// An integrator for systems of `n` components, at `t = 0`, `y = 0` until
    /// [`Integrator::reset`] is called.
    pub fn new(n: usize, opts: Dopri5Options) -> Dopri5 {
        let v = || vec![0.0; n];
        Dopri5 {
            opts,
            n,
            t: 0.0,
            t_prev: 0.0,
            h_last: 0.0,
            h_next: None,
            fsal_valid: false,
            y: v(),
            y_prev: v(),
            f_prev: v(),
            dense: v(),
            work: Work { k: [v(), v(), v(), v(), v(), v(), v()], y_stage: v(), y_new: v() },
            stats: Stats::default(),
        }
    }

    /// The settings it was created with.
    pub fn options(&self) -> &Dopri5Options {
        &self.opts
    }

    /// Step size the next [`Integrator::step`] will try first (before it is
    /// cut to land on `t_stop`); `None` before the first step.
    pub fn step_size_proposal(&self) -> Option<f64> {
        self.h_next
    }

    /// Size of the last accepted (or redone) step, `t − t_prev` up to rounding;
    /// 0 after a reset.
    pub fn last_step_size(&self) -> f64 {
        self.h_last
    }

    /// Step-size floor at the current time: `max(h_min, 16 ε |t|)`, and never
    /// below `f64::MIN_POSITIVE` (so that a run starting at `t = 0` cannot
    /// shrink its step forever).
    fn floor(&self) -> f64 {
        self.opts.h_min.max(16.0 * f64::EPSILON * self.t.abs()).max(f64::MIN_POSITIVE)
    }

    /// Makes `work.k[0] = f(t, y)` if the FSAL value is stale.
    fn ensure_f(&mut self, sys: &dyn OdeSystem) -> Result<(), IntegrateError> {
        if self.fsal_valid {
            return Ok(());
        }
        if let Some(index) = first_non_finite(&self.y) {
            return Err(IntegrateError::NonFinite { t: self.t, index });
        }
        sys.rhs(self.t, &self.y, &mut self.work.k[0]);
        self.stats.rhs_evaluations += 1;
        if let Some(index) = first_non_finite(&self.work.k[0]) {
            return Err(IntegrateError::NonFinite { t: self.t, index });
        }
        self.fsal_valid = true;
        Ok(())
    }

    /// Hairer's starting step (§II.4, code `HINIT`, with RMS norms), with the
    /// probe point kept within `max_probe` of `t`. One evaluation.
    fn initial_step(&mut self, sys: &dyn OdeSystem, max_probe: f64) -> f64 {
        let o = self.opts;
        let n = self.n;
        let Work { k, y_stage, .. } = &mut self.work;
        let (f0, rest) = k.split_at_mut(1);
        let (f0, f1) = (&f0[0], &mut rest[0]);
        let y0 = &self.y;
        let sc = |i: usize| o.atol + o.rtol * y0[i].abs();
        let rms = |g: &dyn Fn(usize) -> f64| {
            if n == 0 { 0.0 } else { ((0..n).map(|i| g(i) * g(i)).sum::<f64>() / n as f64).sqrt() }
        };
        let d0 = rms(&|i| y0[i] / sc(i));
        let d1 = rms(&|i| f0[i] / sc(i));
        let mut h0 = if d0 < 1e-5 || d1 < 1e-5 { 1e-6 } else { 0.01 * d0 / d1 };
        h0 = h0.min(o.h_max).min(max_probe);
        for i in 0..n {
            y_stage[i] = y0[i] + h0 * f0[i];
        }
        sys.rhs(self.t + h0, y_stage, f1);
        self.stats.rhs_evaluations += 1;
        let d2 = rms(&|i| (f1[i] - f0[i]) / sc(i)) / h0;
        if !d2.is_finite() {
            // The probe failed: start small and let the error control work.
            return h0;
        }
        let d12 = d1.max(d2);
        let h1 = if d12 <= 1e-15 { (h0 * 1e-3).max(1e-6) } else { (0.01 / d12).powf(0.2) };
        (100.0 * h0).min(h1).min(o.h_max)
    }

    /// Accepts the trial in `work` as the step `t_prev → t_new` of size `h`.
    /// `from_prev`: the trial started from `y_prev` (a redo), not from `y`.
    fn commit(&mut self, t_new: f64, h: f64, from_prev: bool) {
        let [k1, _, k3, k4, k5, k6, k7] = &self.work.k;
        for i in 0..self.n {
            self.dense[i] = h * (D1 * k1[i] + D3 * k3[i] + D4 * k4[i] + D5 * k5[i] + D6 * k6[i] + D7 * k7[i]);
        }
        if !from_prev {
            std::mem::swap(&mut self.y_prev, &mut self.y);
            self.t_prev = self.t;
        }
        std::mem::swap(&mut self.y, &mut self.work.y_new);
        // f_prev ← k1 = f(t_prev, y_prev); k[0] ← k7 = f(t_new, y_new).
        std::mem::swap(&mut self.f_prev, &mut self.work.k[0]);
        let (k0, rest) = self.work.k.split_at_mut(6);
        std::mem::swap(&mut k0[0], &mut rest[0]);
        self.fsal_valid = true;
        self.t = t_new;
        self.h_last = h;
    }
}

/// First index of `v` that is not finite.
fn first_non_finite(v: &[f64]) -> Option<usize> {
    v.iter().position(|x| !x.is_finite())
}

impl Integrator for Dopri5 {
    fn name(&self) -> &'static str {
        "dopri5"
    }

    /// # Panics
    /// If `y.len()` differs from the `n` given to [`Dopri5::new`].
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
        self.fsal_valid = false;
    }

    fn step(&mut self, sys: &dyn OdeSystem, t_stop: f64) -> Result<(), IntegrateError> {
        if t_stop <= self.t || t_stop.is_nan() {
            return Ok(());
        }
        self.ensure_f(sys)?;
        let o = self.opts;
        let t = self.t;
        let mut h = match self.h_next {
            Some(h) => h,
            None => match o.h_init.filter(|h| h.is_finite() && *h > 0.0) {
                Some(h) => h,
                None => self.initial_step(sys, t_stop - t),
            },
        };
        h = h.min(o.h_max);
        let floor = self.floor();
        let mut rejected = false;
        let mut non_finite: Option<usize> = None;
        loop {
            // Land on t_stop when the step reaches it, or would leave less
            // than 1% of itself (stretching by at most that, within h_max).
            let landing = t + h >= t_stop || (t_stop - (t + h) < 0.01 * h && t_stop - t <= o.h_max);
            if !landing && (h < floor || h.is_nan()) {
                return Err(match non_finite {
                    Some(index) => IntegrateError::NonFinite { t, index },
                    None => IntegrateError::StepTooSmall { t, h, h_min: floor },
                });
            }
            let (h_try, t_end) = if landing { (t_stop - t, t_stop) } else { (h, t + h) };
            match self.work.trial(sys, &o, t, h_try, t_end, &self.y) {
                Err(index) => {
                    self.stats.steps_rejected += 1;
                    self.stats.rhs_evaluations += 6;
                    rejected = true;
                    non_finite = Some(index);
                    h = h_try * o.fac_min;
                }
                Ok(err) if err <= 1.0 => {
                    self.stats.rhs_evaluations += 6;
                    self.stats.steps_accepted += 1;
                    let mut fac =
                        if err == 0.0 { o.fac_max } else { (o.safety * err.powf(-0.2)).clamp(o.fac_min, o.fac_max) };
                    if rejected {
                        fac = fac.min(1.0);
                    }
                    let mut h_next = h_try * fac;
                    if landing && fac >= 1.0 {
                        // A step cut short to land says nothing against the
                        // step size proposed before the cut.
                        h_next = h_next.max(h);
                    }
                    self.h_next = Some(h_next.min(o.h_max));
                    self.commit(t_end, h_try, false);
                    return Ok(());
                }
                Ok(err) => {
                    self.stats.steps_rejected += 1;
                    self.stats.rhs_evaluations += 6;
                    rejected = true;
                    non_finite = None;
                    // err > 1 (or +inf): shrink by at most fac_min.
                    h = h_try * (o.safety * err.powf(-0.2)).max(o.fac_min);
                }
            }
        }
    }

    /// Retakes the last step from `t_prev` to `t_new` with one step of the
    /// pair and no error control (7 evaluations: `f(t_prev, y_prev)` is
    /// recomputed, and stage 7 becomes the FSAL value of the next step). The
    /// step-size proposal is kept. `t_new > t` is treated as `t`; `t_new <=
    /// t_prev` (or NaN, or a call right after a reset) does nothing.
    fn redo(&mut self, sys: &dyn OdeSystem, t_new: f64) -> Result<(), IntegrateError> {
        if t_new <= self.t_prev || t_new.is_nan() {
            return Ok(());
        }
        let t_new = t_new.min(self.t);
        let t0 = self.t_prev;
        let h = t_new - t0;
        // Fresh f(t_prev, y_prev) into the (scratch) stage-7 vector first, so
        // that a failure leaves everything as it was.
        sys.rhs(t0, &self.y_prev, &mut self.work.k[6]);
        self.stats.rhs_evaluations += 1;
        if let Some(index) = first_non_finite(&self.work.k[6]) {
            return Err(IntegrateError::NonFinite { t: t0, index });
        }
        // k[0] ← f(t_prev, y_prev); f(t, y) waits in f_prev.
        std::mem::swap(&mut self.f_prev, &mut self.work.k[0]);
        let (k0, rest) = self.work.k.split_at_mut(6);
        std::mem::swap(&mut k0[0], &mut rest[0]);
        self.stats.rhs_evaluations += 6;
        match self.work.trial(sys, &self.opts, t0, h, t_new, &self.y_prev) {
            Ok(_) => {
                self.commit(t_new, h, true);
                Ok(())
            }
            Err(index) => {
                // Back to f_prev = f(t_prev, y_prev), k[0] = f(t, y).
                std::mem::swap(&mut self.f_prev, &mut self.work.k[0]);
                Err(IntegrateError::NonFinite { t: t0, index })
            }
        }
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

    /// 4th-order dense output on `[t_prev, t]` (exact at both ends); outside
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
        let th1 = 1.0 - th;
        let f1 = &self.f_prev;
        let f7 = &self.work.k[0];
        for (o, i) in out.iter_mut().zip(range) {
            let y0 = self.y_prev[i];
            let dy = self.y[i] - y0;
            let bspl = h * f1[i] - dy;
            let c4 = dy - h * f7[i] - bspl;
            *o = y0 + th * (dy + th1 * (bspl + th * (c4 + th1 * self.dense[i])));
        }
    }

    fn workspace_bytes(&self) -> usize {
        let w = &self.work;
        let k: usize = w.k.iter().map(Vec::capacity).sum();
        8 * (k
            + w.y_stage.capacity()
            + w.y_new.capacity()
            + self.y.capacity()
            + self.y_prev.capacity()
            + self.f_prev.capacity()
            + self.dense.capacity())
    }

    fn stats(&self) -> Stats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_models::{Arenstorf, BlowUp, Exponential, HarmonicOscillator};
    use proptest::prelude::*;

    fn opts(rtol: f64, atol: f64) -> Dopri5Options {
        Dopri5Options { rtol, atol, ..Dopri5Options::default() }
    }

    /// Steps until `t == t_end`; returns the max error against `exact` at the
    /// step ends.
    fn run_max_err(integ: &mut Dopri5, sys: &dyn OdeSystem, t_end: f64, exact: impl Fn(f64) -> Vec<f64>) -> f64 {
        let mut max_err: f64 = 0.0;
        let mut guard = 0;
        while integ.t() < t_end {
            integ.step(sys, t_end).unwrap();
            let ex = exact(integ.t());
            for (a, b) in integ.y().iter().zip(&ex) {
                max_err = max_err.max((a - b).abs());
            }
            guard += 1;
            assert!(guard < 1_000_000, "runaway loop");
        }
        assert_eq!(integ.t(), t_end);
        max_err
    }

    #[test]
    fn oscillator_100_periods() {
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = Dopri5::new(2, opts(1e-10, 1e-12));
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        let t_end = 100.0 * sys.period();
        let err = run_max_err(&mut integ, &sys, t_end, |t| sys.exact(t, 1.0, 0.0).to_vec());
        assert!(err < 1e-7, "max error {err:e}");
        // Smooth problem: rejections are rare.
        let s = integ.stats();
        assert!(s.steps_rejected * 20 < s.steps_accepted, "{s:?}");
    }

    #[test]
    fn arenstorf_one_period() {
        let sys = Arenstorf;
        let mut integ = Dopri5::new(4, opts(1e-10, 1e-12));
        let y0 = Arenstorf::INITIAL_STATE;
        integ.reset(&sys, 0.0, &y0);
        while integ.t() < Arenstorf::PERIOD {
            integ.step(&sys, Arenstorf::PERIOD).unwrap();
        }
        assert_eq!(integ.t(), Arenstorf::PERIOD);
        let err = integ.y().iter().zip(&y0).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        assert!(err < 1e-5, "return error {err:e}");
    }

    #[test]
    fn dense_output_matches_exact_solution() {
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = Dopri5::new(2, opts(1e-8, 1e-10));
        integ.reset(&sys, 0.0, &[1.0, 0.5]);
        let mut out = [0.0; 2];
        let mut max_err: f64 = 0.0;
        let mut max_step_err: f64 = 0.0;
        while integ.t() < 20.0 {
            integ.step(&sys, 20.0).unwrap();
            let (a, b) = (integ.t_prev(), integ.t());
            // Ends are reproduced bit for bit.
            integ.interpolate(b, &mut out);
            assert_eq!(out, [integ.y()[0], integ.y()[1]]);
            integ.interpolate(a, &mut out);
            assert_eq!(out.as_slice(), integ.y_prev.as_slice());
            for j in 1..10 {
                let s = a + (b - a) * j as f64 / 10.0;
                integ.interpolate(s, &mut out);
                let ex = sys.exact(s, 1.0, 0.5);
                max_err = max_err.max((out[0] - ex[0]).abs()).max((out[1] - ex[1]).abs());
            }
            let ex = sys.exact(b, 1.0, 0.5);
            max_step_err = max_step_err.max((integ.y()[0] - ex[0]).abs()).max((integ.y()[1] - ex[1]).abs());
        }
        // Interior points are about as accurate as the step ends.
        assert!(max_err < 1e-6, "dense error {max_err:e}");
        assert!(max_err < 10.0 * max_step_err + 1e-8, "{max_err:e} vs {max_step_err:e}");
    }

    #[test]
    fn dense_output_is_fourth_order() {
        // One step of size h from the same point: the interpolation error at
        // mid-step must fall like h^5 (local error of a 4th-order extension).
        let sys = HarmonicOscillator::new(1.0);
        let mut errs = vec![];
        for &h in &[0.4, 0.2, 0.1] {
            let mut integ =
                Dopri5::new(2, Dopri5Options { h_init: Some(h), rtol: 1.0, atol: 1.0, ..Dopri5Options::default() });
            integ.reset(&sys, 0.0, &[1.0, 0.0]);
            integ.step(&sys, h).unwrap();
            let mut out = [0.0; 2];
            integ.interpolate(0.37 * h, &mut out);
            let ex = sys.exact(0.37 * h, 1.0, 0.0);
            errs.push((out[0] - ex[0]).abs().max((out[1] - ex[1]).abs()));
        }
        for w in errs.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!(order > 4.5, "local order {order} from {errs:?}");
        }
    }

    #[test]
    fn lands_exactly_on_stops() {
        let sys = HarmonicOscillator::new(1.3);
        let mut integ = Dopri5::new(2, Dopri5Options::default());
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        let mut stops: Vec<f64> = (1..=30).map(|i| i as f64 * 0.1).collect();
        stops.extend([3.0 + 1e-13, 3.0 + 2e-13, 3.7345, 3.7345 + 1e-9, 10.0, 10.0 + 1e-15, 17.3]);
        for &stop in &stops {
            let mut guard = 0;
            while integ.t() < stop {
                integ.step(&sys, stop).unwrap();
                assert!(integ.t() <= stop);
                guard += 1;
                assert!(guard < 10_000);
            }
            assert_eq!(integ.t(), stop);
            let ex = sys.exact(stop, 1.0, 0.0);
            assert!((integ.y()[0] - ex[0]).abs() < 1e-4);
        }
        // A stop at or behind t is a no-op.
        let before = integ.stats();
        integ.step(&sys, 17.3).unwrap();
        integ.step(&sys, 1.0).unwrap();
        integ.step(&sys, f64::NAN).unwrap();
        assert_eq!(integ.t(), 17.3);
        assert_eq!(integ.stats(), before);
    }

    #[test]
    fn redo_ends_on_the_crossing() {
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = Dopri5::new(2, opts(1e-10, 1e-12));
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        integ.step(&sys, 10.0).unwrap();
        integ.step(&sys, 10.0).unwrap();
        let (t0, t1) = (integ.t_prev(), integ.t());
        assert!(t1 > t0);
        let proposal = integ.step_size_proposal();
        let before = integ.stats();
        let t_mid = t0 + 0.3 * (t1 - t0);
        let mut dense = [0.0; 2];
        integ.interpolate(t_mid, &mut dense);
        integ.redo(&sys, t_mid).unwrap();
        assert_eq!(integ.t(), t_mid);
        assert_eq!(integ.t_prev(), t0);
        assert_eq!(integ.step_size_proposal(), proposal);
        let after = integ.stats();
        assert_eq!(after.steps_accepted, before.steps_accepted);
        assert_eq!(after.rhs_evaluations, before.rhs_evaluations + 7);
        let ex = sys.exact(t_mid, 1.0, 0.0);
        for i in 0..2 {
            assert!((integ.y()[i] - ex[i]).abs() < 1e-9);
            assert!((integ.y()[i] - dense[i]).abs() < 1e-9);
        }
        // Dense output now covers [t0, t_mid].
        let mut out = [0.0; 2];
        integ.interpolate(t0, &mut out);
        assert_eq!(out.as_slice(), integ.y_prev.as_slice());
        let s = 0.5 * (t0 + t_mid);
        integ.interpolate(s, &mut out);
        let ex = sys.exact(s, 1.0, 0.0);
        assert!((out[0] - ex[0]).abs() < 1e-9 && (out[1] - ex[1]).abs() < 1e-9);
        // The next step continues from t_mid with the FSAL value of the redo.
        let before = integ.stats();
        integ.step(&sys, 10.0).unwrap();
        assert_eq!(integ.t_prev(), t_mid);
        let after = integ.stats();
        assert_eq!(
            after.rhs_evaluations - before.rhs_evaluations,
            6 * (after.steps_accepted + after.steps_rejected - before.steps_accepted - before.steps_rejected)
        );
        while integ.t() < 10.0 {
            integ.step(&sys, 10.0).unwrap();
        }
        let ex = sys.exact(10.0, 1.0, 0.0);
        assert!((integ.y()[0] - ex[0]).abs() < 1e-8);
        assert!((integ.y()[1] - ex[1]).abs() < 1e-8);
    }

    #[test]
    fn redo_edge_cases() {
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = Dopri5::new(2, Dopri5Options::default());
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        // Right after a reset there is no step to redo.
        integ.redo(&sys, 0.5).unwrap();
        assert_eq!((integ.t(), integ.y()), (0.0, [1.0, 0.0].as_slice()));
        integ.step(&sys, 1.0).unwrap();
        let (t0, t1, y1) = (integ.t_prev(), integ.t(), integ.y().to_vec());
        // t_new <= t_prev: no-op; t_new > t: clamped to t.
        integ.redo(&sys, t0).unwrap();
        assert_eq!((integ.t(), integ.y()), (t1, y1.as_slice()));
        integ.redo(&sys, t1 + 1.0).unwrap();
        assert_eq!(integ.t(), t1);
        for i in 0..2 {
            assert!((integ.y()[i] - y1[i]).abs() < 1e-15);
        }
    }

    /// The oscillator, turned NaN on demand (to test failure paths).
    struct Poisonable(std::cell::Cell<bool>);
    impl OdeSystem for Poisonable {
        fn len(&self) -> usize {
            2
        }
        fn rhs(&self, t: f64, y: &[f64], dydt: &mut [f64]) {
            HarmonicOscillator::new(1.0).rhs(t, y, dydt);
            if self.0.get() {
                dydt[1] = f64::NAN;
            }
        }
    }

    #[test]
    fn failed_redo_leaves_the_step_intact() {
        let sys = Poisonable(std::cell::Cell::new(false));
        let mut integ = Dopri5::new(2, Dopri5Options::default());
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        integ.step(&sys, 5.0).unwrap();
        integ.step(&sys, 5.0).unwrap();
        let (t0, t1, y1) = (integ.t_prev(), integ.t(), integ.y().to_vec());
        let mid = 0.5 * (t0 + t1);
        let mut before = [0.0; 2];
        integ.interpolate(mid, &mut before);
        sys.0.set(true);
        assert_eq!(integ.redo(&sys, mid), Err(IntegrateError::NonFinite { t: t0, index: 1 }));
        assert_eq!((integ.t_prev(), integ.t(), integ.y()), (t0, t1, y1.as_slice()));
        let mut after = [0.0; 2];
        integ.interpolate(mid, &mut after);
        assert_eq!(before, after);
        // The FSAL value is still good: stepping on works once healed.
        sys.0.set(false);
        integ.redo(&sys, mid).unwrap();
        assert_eq!(integ.t(), mid);
        for i in 0..2 {
            assert!((integ.y()[i] - before[i]).abs() < 1e-6);
        }
        integ.step(&sys, 5.0).unwrap();
        assert_eq!(integ.t_prev(), mid);
    }

    #[test]
    fn fsal_evaluation_count() {
        let sys = HarmonicOscillator::new(1.0);
        // Capped steps: an accepted-only run.
        let capped = Dopri5Options { h_max: 0.1, ..opts(1e-6, 1e-9) };
        // Heuristic start: 1 (f at the start) + 1 (probe) + 6 for the step.
        let mut integ = Dopri5::new(2, capped);
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        integ.step(&sys, 100.0).unwrap();
        assert_eq!(integ.stats().rhs_evaluations, 8);
        // Then 6 per accepted step (stage 7 is stage 1 of the next step).
        while integ.t() < 10.0 {
            let before = integ.stats().rhs_evaluations;
            integ.step(&sys, 10.0).unwrap();
            assert_eq!(integ.stats().rhs_evaluations, before + 6);
        }
        let s = integ.stats();
        assert_eq!(s.steps_rejected, 0, "{s:?}");
        assert_eq!(s.rhs_evaluations, 2 + 6 * s.steps_accepted);
        // After a reset the FSAL value is recomputed: 7 for the first step
        // (the step-size proposal is kept, so no probe).
        integ.reset(&sys, 10.0, &[0.0, 1.0]);
        integ.step(&sys, 20.0).unwrap();
        assert_eq!(integ.stats().rhs_evaluations, s.rhs_evaluations + 7);
        integ.step(&sys, 20.0).unwrap();
        assert_eq!(integ.stats().rhs_evaluations, s.rhs_evaluations + 13);
        // With h_init there is no probe.
        let mut integ = Dopri5::new(2, Dopri5Options { h_init: Some(0.01), ..capped });
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        integ.step(&sys, 1.0).unwrap();
        assert_eq!(integ.stats().rhs_evaluations, 7);
        integ.step(&sys, 1.0).unwrap();
        assert_eq!(integ.stats().rhs_evaluations, 13);
        // Uncapped, with rejections: every trial after the first costs 6.
        let mut integ = Dopri5::new(2, opts(1e-6, 1e-9));
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        while integ.t() < 10.0 {
            integ.step(&sys, 10.0).unwrap();
        }
        let s = integ.stats();
        assert_eq!(s.rhs_evaluations, 2 + 6 * (s.steps_accepted + s.steps_rejected));
    }

    #[test]
    fn rejections_cost_six_and_do_not_grow_the_step() {
        // A far too large first step must be rejected, then accepted with no
        // growth on the step that follows the rejection.
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = Dopri5::new(2, Dopri5Options { h_init: Some(5.0), ..opts(1e-8, 1e-10) });
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        integ.step(&sys, 100.0).unwrap();
        let s = integ.stats();
        assert!(s.steps_rejected >= 1);
        assert_eq!(s.steps_accepted, 1);
        assert_eq!(s.rhs_evaluations, 1 + 6 * (s.steps_accepted + s.steps_rejected));
        assert!(integ.step_size_proposal().unwrap() <= integ.last_step_size());
    }

    #[test]
    fn error_falls_with_tolerance() {
        let sys = HarmonicOscillator::new(1.0);
        let err_at = |rtol: f64| {
            let mut integ = Dopri5::new(2, opts(rtol, rtol * 1e-3));
            integ.reset(&sys, 0.0, &[1.0, 0.0]);
            run_max_err(&mut integ, &sys, 20.0, |t| sys.exact(t, 1.0, 0.0).to_vec())
        };
        let (e6, e9, e12) = (err_at(1e-6), err_at(1e-9), err_at(1e-12));
        assert!(e9 * 10.0 < e6, "{e6:e} {e9:e}");
        assert!(e12 * 10.0 < e9, "{e9:e} {e12:e}");
        assert!(e6 < 1e-4);
    }

    #[test]
    fn exponential_decay() {
        let sys = Exponential { lambda: -2.0 };
        let mut integ = Dopri5::new(1, opts(1e-9, 1e-12));
        integ.reset(&sys, 0.0, &[3.0]);
        let err = run_max_err(&mut integ, &sys, 5.0, |t| vec![sys.exact(t, 3.0)]);
        assert!(err < 1e-8, "{err:e}");
    }

    struct NanRhs;
    impl OdeSystem for NanRhs {
        fn len(&self) -> usize {
            2
        }
        fn rhs(&self, _t: f64, _y: &[f64], dydt: &mut [f64]) {
            dydt[0] = 1.0;
            dydt[1] = f64::NAN;
        }
    }

    #[test]
    fn nan_rhs_is_non_finite() {
        let mut integ = Dopri5::new(2, Dopri5Options::default());
        integ.reset(&NanRhs, 0.5, &[0.0, 0.0]);
        assert_eq!(integ.step(&NanRhs, 1.0), Err(IntegrateError::NonFinite { t: 0.5, index: 1 }));
        assert_eq!(integ.t(), 0.5);
        // A non-finite initial state too.
        let sys = HarmonicOscillator::new(1.0);
        integ.reset(&sys, 0.0, &[1.0, f64::INFINITY]);
        assert_eq!(integ.step(&sys, 1.0), Err(IntegrateError::NonFinite { t: 0.0, index: 1 }));
    }

    /// `ẏ = 1` on `y < 1`, undefined (NaN) beyond.
    struct Wall;
    impl OdeSystem for Wall {
        fn len(&self) -> usize {
            1
        }
        fn rhs(&self, _t: f64, y: &[f64], dydt: &mut [f64]) {
            dydt[0] = if y[0] < 1.0 { 1.0 } else { f64::NAN };
        }
    }

    #[test]
    fn non_finite_trial_is_rejected_until_the_floor() {
        let mut integ = Dopri5::new(1, Dopri5Options::default());
        integ.reset(&Wall, 0.0, &[0.0]);
        let mut guard = 0;
        let err = loop {
            match integ.step(&Wall, 5.0) {
                Ok(()) => {}
                Err(e) => break e,
            }
            guard += 1;
            assert!(guard < 100_000);
        };
        match err {
            IntegrateError::NonFinite { t, index } => {
                assert_eq!(index, 0);
                assert!((t - 1.0).abs() < 1e-9, "t = {t}");
            }
            e => panic!("{e:?}"),
        }
        assert!(integ.y()[0] < 1.0);
    }

    /// `ẏ = −y`, but NaN far from the solution: a too-large trial recovers.
    struct Fragile;
    impl OdeSystem for Fragile {
        fn len(&self) -> usize {
            1
        }
        fn rhs(&self, _t: f64, y: &[f64], dydt: &mut [f64]) {
            dydt[0] = if y[0].abs() < 1e3 { -y[0] } else { f64::NAN };
        }
    }

    #[test]
    fn non_finite_trial_recovers_with_smaller_steps() {
        let mut integ = Dopri5::new(1, Dopri5Options { h_init: Some(1e6), ..opts(1e-9, 1e-12) });
        integ.reset(&Fragile, 0.0, &[1.0]);
        while integ.t() < 2.0 {
            integ.step(&Fragile, 2.0).unwrap();
        }
        assert!(integ.stats().steps_rejected > 0);
        assert!((integ.y()[0] - (-2.0f64).exp()).abs() < 1e-8);
    }

    #[test]
    fn blow_up_gives_step_too_small() {
        let mut integ = Dopri5::new(1, Dopri5Options::default());
        integ.reset(&BlowUp, 0.0, &[1.0]);
        let mut guard = 0;
        let err = loop {
            if let Err(e) = integ.step(&BlowUp, 2.0) {
                break e;
            }
            guard += 1;
            assert!(guard < 100_000, "runaway loop");
        };
        match err {
            IntegrateError::StepTooSmall { t, h, h_min } => {
                // The numerical solution blows up within about rtol of t = 1.
                assert!((t - 1.0).abs() < 1e-5, "t = {t}");
                assert!(h < h_min);
                assert_eq!(h_min, 16.0 * f64::EPSILON * t);
            }
            e => panic!("{e:?}"),
        }
        assert!(integ.y()[0] > 1e10 && integ.y()[0].is_finite());
        assert!(integ.stats().rhs_evaluations < 10_000);
    }

    #[test]
    fn h_min_is_honoured() {
        let mut integ = Dopri5::new(1, Dopri5Options { h_min: 1e-4, ..Dopri5Options::default() });
        integ.reset(&BlowUp, 0.0, &[1.0]);
        let err = loop {
            if let Err(e) = integ.step(&BlowUp, 2.0) {
                break e;
            }
        };
        assert!(matches!(err, IntegrateError::StepTooSmall { h_min, .. } if h_min == 1e-4));
        assert!(integ.t() < 1.0 && integ.t() > 0.99);
    }

    #[test]
    fn h_max_caps_steps() {
        let sys = HarmonicOscillator::new(1.0);
        let mut integ = Dopri5::new(2, Dopri5Options { h_max: 0.05, ..Dopri5Options::default() });
        integ.reset(&sys, 0.0, &[1.0, 0.0]);
        while integ.t() < 1.0 {
            integ.step(&sys, 1.0).unwrap();
            assert!(integ.t() - integ.t_prev() <= 0.05 * (1.0 + 1e-12));
        }
        assert!(integ.stats().steps_accepted >= 20);
    }

    #[test]
    fn empty_system() {
        struct Empty;
        impl OdeSystem for Empty {
            fn len(&self) -> usize {
                0
            }
            fn rhs(&self, _t: f64, _y: &[f64], _dydt: &mut [f64]) {}
        }
        let mut integ = Dopri5::new(0, Dopri5Options::default());
        integ.reset(&Empty, 0.0, &[]);
        while integ.t() < 3.0 {
            integ.step(&Empty, 3.0).unwrap();
        }
        assert_eq!(integ.t(), 3.0);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(128))]
        #[test]
        fn lands_exactly_and_stays_accurate(
            omega in 0.2f64..5.0,
            q0 in -2.0f64..2.0,
            p0 in -2.0f64..2.0,
            gaps in proptest::collection::vec(1e-7f64..2.0, 1..25),
        ) {
            let sys = HarmonicOscillator::new(omega);
            let rtol = 1e-8;
            let mut integ = Dopri5::new(2, opts(rtol, 1e-10));
            integ.reset(&sys, 0.0, &[q0, p0]);
            let mut stop = 0.0;
            let amp = (q0 * q0 + p0 * p0 / (omega * omega)).sqrt() * omega.max(1.0);
            for gap in gaps {
                stop += gap;
                let mut guard = 0;
                while integ.t() < stop {
                    integ.step(&sys, stop).unwrap();
                    prop_assert!(integ.t() <= stop);
                    guard += 1;
                    prop_assert!(guard < 100_000);
                }
                prop_assert_eq!(integ.t(), stop);
                let ex = sys.exact(stop, q0, p0);
                // Global error grows about linearly with the phase ω t.
                let bound = 10.0 * rtol * (amp + 1e-2) * (1.0 + omega * stop);
                for i in 0..2 {
                    prop_assert!((integ.y()[i] - ex[i]).abs() < bound,
                        "err {} bound {}", (integ.y()[i] - ex[i]).abs(), bound);
                }
            }
        }
    }
}
