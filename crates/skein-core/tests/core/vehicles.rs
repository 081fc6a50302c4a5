//! The vehicle layer ([`skein_core::vehicle`]) against what is known
//! without it: the closed form of the sampled double integrator, the
//! point-mass run it must approach as the inner loop gets fast, a lone AA
//! flown level by a quadrotor, and a retaken step.

use skein_core::control::Limits;
use skein_core::integrate::{Dopri5, Dopri5Options, Integrator, OdeSystem};
use skein_core::integrate::{Fleet, FleetConfig};
use skein_core::simulation::Simulation;
use skein_core::test_models::formation::{lone_aa, lone_aa_error, paper_fig4};
use skein_core::vehicle::{AttitudeGains, Quadrotor, VehicleModel, YawMode};
use skein_core::{Model, Vector};

fn config(models: Vec<VehicleModel>, vehicle: Quadrotor, formation_rate: f64, attitude_rate: f64) -> FleetConfig {
    FleetConfig {
        models,
        gains: AttitudeGains::for_vehicle(&vehicle),
        vehicle,
        yaw: YawMode::Hold,
        formation_rate,
        attitude_rate,
    }
}

/// `ẏ = [v; u]` with `u` a constant.
struct Constant(Vec<f64>);

impl OdeSystem for Constant {
    fn len(&self) -> usize {
        2 * self.0.len()
    }
    fn rhs(&self, _t: f64, y: &[f64], dydt: &mut [f64]) {
        let n = self.0.len();
        dydt[..n].copy_from_slice(&y[n..]);
        dydt[n..].copy_from_slice(&self.0);
    }
}

#[test]
fn point_agents_of_a_fleet_follow_the_held_command_exactly() {
    let u = vec![0.3, -1.2, 0.7];
    let sys = Constant(u.clone());
    let mut fleet = Fleet::new(config(vec![VehicleModel::Point], Quadrotor::crazyflie(), 50.0, 500.0), 3).unwrap();
    let (x0, v0) = ([1.0, 2.0, 3.0], [0.5, 0.0, -0.25]);
    let y0: Vec<f64> = x0.iter().chain(&v0).copied().collect();
    fleet.reset(&sys, 0.0, &y0);
    // Stops off the attitude grid as the driver makes them (events, messages).
    for t_stop in [0.0013, 0.5, 0.73, 1.0, 2.0] {
        while fleet.t() < t_stop {
            fleet.step(&sys, t_stop).unwrap();
        }
        assert_eq!(fleet.t(), t_stop);
        for k in 0..3 {
            let x = x0[k] + v0[k] * t_stop + 0.5 * u[k] * t_stop * t_stop;
            let v = v0[k] + u[k] * t_stop;
            assert!((fleet.y()[k] - x).abs() < 1e-12, "x[{k}] at {t_stop}: {} against {x}", fleet.y()[k]);
            assert!((fleet.y()[3 + k] - v).abs() < 1e-12);
        }
    }
    // One formation tick every 10 attitude ticks before t = 2: t = 0, 0.02, …, 1.98.
    assert_eq!(fleet.stats().rhs_evaluations, 100, "{:?}", fleet.stats());
}

#[test]
fn a_retaken_step_equals_a_step_that_stopped_there() {
    let (model, y0) = lone_aa::<3>(
        Vector::<3>::new(3.0, -2.0, 1.0),
        Vector::<3>::new(0.5, 0.0, 0.0),
        Vector::<3>::new(1.0, 0.5, 0.0),
        Vector::<3>::zeros(),
    );
    let make = || {
        let mut f = Fleet::new(config(vec![VehicleModel::Quadrotor], Quadrotor::crazyflie(), 50.0, 500.0), 3).unwrap();
        f.reset(&model, 0.0, &y0);
        for _ in 0..37 {
            f.step(&model, f64::INFINITY).unwrap();
        }
        f
    };
    let (mut a, mut b) = (make(), make());
    let t_mid = a.t() + 0.0007;
    a.step(&model, f64::INFINITY).unwrap();
    a.redo(&model, t_mid).unwrap();
    b.step(&model, t_mid).unwrap();
    assert_eq!(a.t(), b.t());
    assert_eq!(a.y(), b.y());
    assert_eq!(a.state(0), b.state(0));
}

#[test]
fn a_lone_aa_flown_level_by_a_quadrotor_follows_the_closed_form() {
    // The x500's 25 rad/s attitude loop is fast beside the AA's modes (b = k_l = 10: 1.1 and 8.9 rad/s).
    // Starting at the leader's velocity 0.36 m off: the command, k_l e ≤ 3.6 m/s², stays inside the
    // vehicle's envelope (g tan 45°), where the closed form holds.
    let v_l = Vector::<2>::new(1.0, 0.5);
    let (model, y0) = lone_aa::<2>(Vector::<2>::new(0.3, -0.2), v_l, v_l, Vector::<2>::zeros());
    let fleet = Fleet::new(config(vec![VehicleModel::Quadrotor], Quadrotor::x500(), 100.0, 1000.0), 2).unwrap();
    let mut sim = Simulation::new(&model, Box::new(fleet), &y0).unwrap();
    let mut worst_altitude: f64 = 0.0;
    let mut worst_error: f64 = 0.0;
    for k in 1..=80 {
        let t = 0.1 * k as f64;
        sim.advance_to(t).unwrap();
        let fleet = sim.integrator().fleet().unwrap();
        worst_altitude = worst_altitude.max(fleet.state(0)[2].abs());
        let l = model.leader.state(t);
        let e = l.x - model.position(sim.y(), 0);
        let exact = lone_aa_error::<2>(t, Vector::<2>::new(-0.3, 0.2), Vector::<2>::zeros());
        worst_error = worst_error.max((e - exact).norm());
    }
    let final_error = (model.leader.state(8.0).x - model.position(sim.y(), 0)).norm();
    println!("lone AA by an x500: largest gap to the closed form {worst_error:.3e} m, altitude {worst_altitude:.3e} m");
    assert!(final_error < 1e-3, "the AA reaches the leader: {final_error}");
    assert!(worst_error < 0.02, "within 2 cm of the point mass's closed form: {worst_error}");
    assert!(worst_altitude < 0.03, "the altitude hold keeps the plane: {worst_altitude}");
}

/// The largest position gap over 6 s between paper-fig4 flown by point
/// masses (dopri5, tight) and by x500s whose attitude dynamics run `β`
/// times faster: motor time constant `τ_m/β`, inertia `J/β²`, attitude
/// loop at `β ω_n` and its rate limit `β ω_max` (so that the torque it asks for, `J k_R e_R`, keeps its
/// size against what the rotors give), the formation controller at `50 β` Hz
/// and the attitude loop at `500 β` Hz.
pub fn gap_to_the_point_masses(model: &Model<2>, y0: &[f64], reference: &[Vec<f64>], beta: f64) -> f64 {
    let mut vehicle = Quadrotor::x500();
    vehicle.motor_time_constant /= beta;
    vehicle.inertia = vehicle.inertia.map(|j| j / (beta * beta));
    let mut c = config(vec![VehicleModel::Quadrotor; 4], vehicle, 50.0 * beta, 500.0 * beta);
    let base = AttitudeGains::for_vehicle(&Quadrotor::x500());
    c.gains.k_r = base.k_r * beta * beta;
    c.gains.k_omega = base.k_omega * beta;
    c.gains.max_rate = base.max_rate * beta;
    let mut sim = Simulation::new(model, Box::new(Fleet::new(c, 2).unwrap()), y0).unwrap();
    let mut gap: f64 = 0.0;
    for (k, yr) in reference.iter().enumerate() {
        sim.advance_to(0.1 * (k + 1) as f64).unwrap();
        let n = 4 * 2;
        gap = gap.max((0..n).map(|c| (sim.y()[c] - yr[c]).abs()).fold(0.0, f64::max));
    }
    gap
}

#[test]
fn a_faster_inner_loop_flies_closer_to_the_point_masses() {
    // |u| ≤ 4 m/s² for both: inside the x500's envelope (g tan 45°), so that the quadrotors can fly it.
    let (mut model, y0) = paper_fig4();
    model.limits = vec![Limits { max_acceleration: 4.0, ..Limits::NONE }; 4];
    let mut point = Simulation::new(
        &model,
        Box::new(Dopri5::new(y0.len(), Dopri5Options { rtol: 1e-10, atol: 1e-12, ..Default::default() })),
        &y0,
    )
    .unwrap();
    let reference: Vec<Vec<f64>> = (1..=60)
        .map(|k| {
            point.advance_to(0.1 * k as f64).unwrap();
            point.y().to_vec()
        })
        .collect();
    let betas = [1.0, 2.0, 4.0, 8.0, 16.0, 32.0];
    let gaps: Vec<f64> = betas.iter().map(|&b| gap_to_the_point_masses(&model, &y0, &reference, b)).collect();
    for (b, g) in betas.iter().zip(&gaps) {
        println!("inner loop ×{b}: largest position gap {g:.3e} m");
    }
    for w in gaps.windows(2) {
        assert!(w[1] < 0.7 * w[0], "each doubling of the bandwidth closes the gap: {gaps:?}");
    }
    assert!(gaps[gaps.len() - 1] < 0.25, "{gaps:?}");
}

#[test]
fn a_fleet_flies_the_same_on_any_number_of_threads() {
    use skein_core::potential::LeaderPotentialKind;
    use skein_core::test_models::formation::random_formation;
    // Above the parallel threshold (512 agents), so that the vehicles' loops split across threads.
    let (model, y0) = random_formation::<3>(7, 600, 6, false, false, LeaderPotentialKind::Quadratic);
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let models = vec![VehicleModel::Quadrotor; 600];
            let mut sim = Simulation::new(
                &model,
                Box::new(Fleet::new(config(models, Quadrotor::x500(), 50.0, 500.0), 3).unwrap()),
                &y0,
            )
            .unwrap();
            sim.advance_to(0.2).unwrap();
            let f = sim.integrator().fleet().unwrap();
            (sim.y().to_vec(), f.telemetry(), (0..600).map(|i| *f.state(i)).collect::<Vec<_>>())
        })
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(one.0, two.0);
    assert_eq!(one.1, two.1);
    assert_eq!(one.2, two.2);
}
