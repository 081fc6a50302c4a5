//! The potential part of `u_i` is exactly `−∇_{x_i}(V_a + V_l)` (docs/model.md §8):
//! checked against central finite differences of the energy.

use skein_core::Model;
use skein_core::control::BetweenAlliances;
use skein_core::potential::LeaderPotentialKind;
use skein_core::test_models::formation::{random_formation, shape_alliances};

fn check<const D: usize>(mut model: Model<D>, mut y: Vec<f64>) {
    let n = model.n();
    let nd = n * D;
    // Zero velocities and a resting leader leave only the potential terms in u.
    y[nd..].iter_mut().for_each(|v| *v = 0.0);
    let zero = skein_core::Vector::<D>::zeros();
    model.leader = skein_core::leader::Leader::constant(model.leader.state(0.0).x, zero, zero);
    model.resample_topology(&y);
    let t = 0.0;
    let mut u = vec![0.0; nd];
    model.controls(t, &y, &mut u);
    let potential = |y: &[f64]| {
        let e = model.energy(t, y);
        e.v_a + e.v_l
    };
    let h = 1e-6;
    for c in 0..nd {
        let mut yp = y.clone();
        let mut ym = y.clone();
        yp[c] += h;
        ym[c] -= h;
        let fd = -(potential(&yp) - potential(&ym)) / (2.0 * h);
        let tol = 1e-6 * (1.0 + u[c].abs());
        assert!((fd - u[c]).abs() < tol, "component {c}: u = {}, −∇V = {fd}", u[c]);
    }
}

#[test]
fn potential_force_is_minus_energy_gradient_2d() {
    for seed in 0..6 {
        for leader in [LeaderPotentialKind::Sigma, LeaderPotentialKind::Quadratic] {
            let (m, y) = random_formation::<2>(seed, 9, 3, false, false, leader);
            check(m, y);
        }
    }
}

#[test]
fn potential_force_is_minus_energy_gradient_3d_and_full_between_alliances() {
    for seed in 0..4 {
        let (mut m, y) = random_formation::<3>(seed, 8, 2, true, false, LeaderPotentialKind::Sigma);
        check(m.clone(), y.clone());
        m.law.between_alliances = BetweenAlliances::Full;
        check(m, y);
    }
}

#[test]
fn shape_springs_are_minus_the_gradient_of_their_potential() {
    // Every shape (line, column, wedge, diamond, circle, custom), in 2-D and
    // 3-D, fixed and proximity graphs, lattice alliances beside shaped ones.
    for seed in 0..6 {
        let (mut m, y) = random_formation::<2>(seed, 10, 3, seed % 2 == 1, false, LeaderPotentialKind::Quadratic);
        shape_alliances(&mut m, seed as usize);
        check(m, y);
        let (mut m, y) = random_formation::<3>(seed, 8, 2, false, false, LeaderPotentialKind::Sigma);
        shape_alliances(&mut m, seed as usize + 3);
        m.structure.set_slots(1, None).unwrap();
        check(m, y);
    }
}
