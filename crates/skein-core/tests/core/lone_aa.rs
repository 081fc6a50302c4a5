//! A lone AA with the quadratic leader potential is a damped oscillator in
//! its error `e = x_l − x`: `ë + b ė + k_l e = 0` (the feed-forward `u_l`
//! cancels the leader's acceleration). Every integrator must reproduce the
//! closed form.

use std::ops::ControlFlow;

use skein_core::Vector;
use skein_core::integrate::{Dopri5, Dopri5Options, Integrator, Rk4, SemiImplicitEuler};
use skein_core::simulate::{Observer, RunSettings, Sample, simulate};
use skein_core::test_models::formation::{lone_aa, lone_aa_error};

struct MaxError {
    e0: Vector<2>,
    de0: Vector<2>,
    max: f64,
}

impl Observer<2> for MaxError {
    fn sample(&mut self, s: &Sample<'_, 2>) -> ControlFlow<()> {
        let l = s.model.leader.state(s.t);
        let e = l.x - s.model.position(s.y, 0);
        let exact = lone_aa_error(s.t, self.e0, self.de0);
        self.max = self.max.max((e - exact).norm());
        ControlFlow::Continue(())
    }
}

fn max_error(integ: Box<dyn Integrator>) -> f64 {
    let x0 = Vector::<2>::new(3.0, -2.0);
    let v0 = Vector::<2>::new(0.5, 0.25);
    let v_l = Vector::<2>::new(1.0, 1.0);
    let u_l = Vector::<2>::new(0.3, -0.2);
    let (m, y0) = lone_aa(x0, v0, v_l, u_l);
    let mut obs = MaxError { e0: -x0, de0: v_l - v0, max: 0.0 };
    simulate(&m, integ, &y0, RunSettings { t_end: 5.0, output_dt: 0.01 }, &mut obs).unwrap();
    obs.max
}

#[test]
fn every_integrator_matches_the_closed_form() {
    let dopri = max_error(Box::new(Dopri5::new(4, Dopri5Options { rtol: 1e-10, atol: 1e-12, ..Default::default() })));
    assert!(dopri < 1e-8, "dopri5 {dopri:e}");
    let rk4 = max_error(Box::new(Rk4::new(4, 0.001)));
    assert!(rk4 < 1e-8, "rk4 {rk4:e}");
    let euler = max_error(Box::new(SemiImplicitEuler::new(4, 0.001)));
    assert!(euler < 1e-2, "semi-implicit euler {euler:e}");
    // First order: halving the step roughly halves the error.
    let euler_half = max_error(Box::new(SemiImplicitEuler::new(4, 0.0005)));
    let ratio = euler / euler_half;
    assert!((1.7..2.3).contains(&ratio), "order-1 ratio {ratio}");
}
