//! # Progress bar and observer composition
//!
//! [`Progress`] is an [`Observer`] that only looks at accepted steps: it
//! draws an `indicatif` bar on stderr with the simulated time `t / t_end`,
//! the speed relative to real time `t / wall` ("×"), and the ETA
//! `(t_end − t) · wall / t`. It redraws at most every 100 ms, so the hot
//! loop pays one clock read per step. [`Progress::new`] gives a hidden bar
//! when stderr is not a terminal or the user asked for `--quiet`.
//!
//! [`Tee`] hands every sample and step to two observers in turn (the file
//! writer and the bar in `skein run`); the run stops when either asks.

use std::io::IsTerminal;
use std::ops::ControlFlow;
use std::time::{Duration, Instant};

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use skein_core::simulate::{Observer, Sample, StepInfo};

/// Ticks of the bar over `[0, t_end]`.
const TICKS: u64 = 1000;

/// Least time between two redraws.
const REDRAW: Duration = Duration::from_millis(100);

/// Two observers in turn: `A` then `B`.
pub struct Tee<A, B>(pub A, pub B);

impl<const D: usize, A: Observer<D>, B: Observer<D>> Observer<D> for Tee<A, B> {
    fn sample(&mut self, s: &Sample<'_, D>) -> ControlFlow<()> {
        let a = self.0.sample(s);
        let b = self.1.sample(s);
        if a.is_break() || b.is_break() { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
    }

    fn step(&mut self, s: &StepInfo<'_, D>) -> ControlFlow<()> {
        let a = self.0.step(s);
        let b = self.1.step(s);
        if a.is_break() || b.is_break() { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
    }
}

/// The progress bar of a run (see the module docs).
pub struct Progress {
    bar: ProgressBar,
    t_end: f64,
    start: Instant,
    last_draw: Instant,
}

impl Progress {
    /// A bar for a run to `t_end`; hidden when `quiet` or when stderr is
    /// not a terminal.
    pub fn new(t_end: f64, quiet: bool) -> Self {
        let visible = !quiet && std::io::stderr().is_terminal();
        let target = if visible { ProgressDrawTarget::stderr() } else { ProgressDrawTarget::hidden() };
        let bar = ProgressBar::with_draw_target(Some(TICKS), target);
        bar.set_style(
            ProgressStyle::with_template("{bar:30.cyan/blue} {msg}")
                .expect("a fixed, valid template")
                .progress_chars("=> "),
        );
        let now = Instant::now();
        Self { bar, t_end, start: now, last_draw: now }
    }

    /// Whether the bar is drawn at all.
    pub fn is_visible(&self) -> bool {
        !self.bar.is_hidden()
    }

    /// The bar's text at simulated time `t` after `wall` seconds:
    /// `t = 12.30 / 50 s, 41.2× real time, ETA 0.9 s`.
    pub fn message(t: f64, t_end: f64, wall: f64) -> String {
        let speed = if wall > 0.0 { t / wall } else { f64::INFINITY };
        let eta = if t > 0.0 { (t_end - t).max(0.0) * wall / t } else { f64::NAN };
        let eta = if eta.is_finite() { format!("{eta:.1} s") } else { "?".to_string() };
        format!("t = {t:.2} / {t_end} s, {speed:.1}× real time, ETA {eta}")
    }

    /// Removes the bar from the terminal.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl<const D: usize> Observer<D> for Progress {
    fn sample(&mut self, _s: &Sample<'_, D>) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }

    fn step(&mut self, s: &StepInfo<'_, D>) -> ControlFlow<()> {
        if self.bar.is_hidden() {
            return ControlFlow::Continue(());
        }
        let now = Instant::now();
        if now.duration_since(self.last_draw) >= REDRAW {
            self.last_draw = now;
            let wall = now.duration_since(self.start).as_secs_f64();
            self.bar.set_position(((s.t / self.t_end).clamp(0.0, 1.0) * TICKS as f64) as u64);
            self.bar.set_message(Self::message(s.t, self.t_end, wall));
        }
        ControlFlow::Continue(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn message_gives_speed_and_eta() {
        // 10 s simulated in 2 s of wall time: 5× real time, 40 s left → 8 s.
        assert_eq!(Progress::message(10.0, 50.0, 2.0), "t = 10.00 / 50 s, 5.0× real time, ETA 8.0 s");
        assert_eq!(Progress::message(0.0, 50.0, 0.0), "t = 0.00 / 50 s, inf× real time, ETA ?");
    }

    #[test]
    fn quiet_bar_is_hidden() {
        assert!(!Progress::new(1.0, true).is_visible());
    }

    struct Count(usize, usize, Option<usize>);
    impl Observer<2> for Count {
        fn sample(&mut self, _: &Sample<'_, 2>) -> ControlFlow<()> {
            self.0 += 1;
            if Some(self.0) == self.2 { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
        }
        fn step(&mut self, _: &StepInfo<'_, 2>) -> ControlFlow<()> {
            self.1 += 1;
            ControlFlow::Continue(())
        }
    }

    #[test]
    fn tee_feeds_both_and_stops_when_one_asks() {
        use skein_core::integrate::Rk4;
        use skein_core::simulate::{Outcome, RunSettings, simulate};
        let s = crate::scenario::Scenario::parse(crate::presets::find("paper-fig4").unwrap().toml, "t").unwrap();
        let b = s.build::<2>().unwrap();
        let (model, y0) = (b.model, b.y0);
        let settings = RunSettings { t_end: 1.0, output_dt: 0.1 };
        let mut tee = Tee(Count(0, 0, None), Count(0, 0, None));
        let (r, _) = simulate(&model, Box::new(Rk4::new(y0.len(), 0.01)), &y0, settings, &mut tee).unwrap();
        assert_eq!(r.outcome, Outcome::Completed);
        // 11 samples (t = 0, 0.1, …, 1) and 100 steps of 0.01 to both.
        assert_eq!((tee.0.0, tee.0.1), (11, 100));
        assert_eq!((tee.1.0, tee.1.1), (11, 100));
        let mut tee = Tee(Count(0, 0, None), Count(0, 0, Some(3)));
        let (r, _) = simulate(&model, Box::new(Rk4::new(y0.len(), 0.01)), &y0, settings, &mut tee).unwrap();
        assert_eq!(r.outcome, Outcome::Stopped);
        assert_eq!(tee.0.0, 3);
    }
}
