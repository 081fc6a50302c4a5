//! Leader missions (docs/model.md §4, `leader` module): the analytic state is
//! consistent (`v = dx/dt`, `u = dv/dt`), waypoint paths keep `|u_l| ≤
//! a_max` and the cruise speed, pass each interior waypoint at the arc's
//! offset, are continuous at their breakpoints, and the driver stops on
//! them; the feed-forward lets agents follow any mission.

use std::f64::consts::PI;
use std::ops::ControlFlow;

use skein_core::Vector;
use skein_core::integrate::{Dopri5, Dopri5Options};
use skein_core::leader::{Direction, Leader, Mission};
use skein_core::simulate::{Observer, RunSettings, Sample, StepInfo, simulate};
use skein_core::test_models::formation::{lone_aa, lone_aa_error};

fn v2(x: f64, y: f64) -> Vector<2> {
    Vector::<2>::new(x, y)
}

fn v3(x: f64, y: f64, z: f64) -> Vector<3> {
    Vector::<3>::new(x, y, z)
}

/// A zig-zag of four turns (90°, 135°, 135°, 68°) at V = 2, a_max = 1.5 (R = 8/3);
/// no leg passes nearer to another waypoint than that waypoint's own arc.
fn zigzag() -> Mission<2> {
    Mission::Waypoints {
        points: vec![v2(0.0, 0.0), v2(20.0, 0.0), v2(20.0, 20.0), v2(5.0, 5.0), v2(5.0, 30.0), v2(30.0, 40.0)],
        speed: 2.0,
        max_acceleration: 1.5,
    }
}

/// A climbing path in 3-D.
fn climb() -> Mission<3> {
    Mission::Waypoints {
        points: vec![v3(0.0, 0.0, 10.0), v3(15.0, 0.0, 12.0), v3(15.0, 15.0, 20.0), v3(-5.0, 10.0, 20.0)],
        speed: 1.5,
        max_acceleration: 0.8,
    }
}

/// Leaders by name.
type Named<const D: usize> = Vec<(&'static str, Leader<D>)>;

/// Every mission, in 2-D and 3-D, as built leaders.
fn leaders() -> (Named<2>, Named<3>) {
    let two = vec![
        (
            "constant",
            Leader::new(
                v2(1.0, -2.0),
                &Mission::Constant { velocity: Some(v2(1.0, 0.5)), acceleration: v2(0.2, -0.1) },
            )
            .unwrap(),
        ),
        ("waypoints", Leader::new(v2(0.0, 0.0), &zigzag()).unwrap()),
        (
            "circle ccw",
            Leader::new(
                v2(7.0, 3.0),
                &Mission::Circle { center: v2(2.0, 1.0), speed: 1.3, direction: Direction::Counterclockwise },
            )
            .unwrap(),
        ),
        (
            "circle cw",
            Leader::new(
                v2(0.0, 5.0),
                &Mission::Circle { center: v2(0.0, 0.0), speed: 2.0, direction: Direction::Clockwise },
            )
            .unwrap(),
        ),
        ("lemniscate", Leader::new(v2(3.0, 4.0), &Mission::Lemniscate { size: 6.0, period: 20.0 }).unwrap()),
    ];
    let three = vec![
        ("waypoints 3-D", Leader::new(v3(0.0, 0.0, 10.0), &climb()).unwrap()),
        (
            "circle 3-D",
            Leader::new(
                v3(4.0, 0.0, 7.0),
                &Mission::Circle { center: v3(0.0, 0.0, 0.0), speed: 1.0, direction: Direction::Counterclockwise },
            )
            .unwrap(),
        ),
        ("lemniscate 3-D", Leader::new(v3(0.0, 0.0, 5.0), &Mission::Lemniscate { size: 8.0, period: 30.0 }).unwrap()),
    ];
    (two, three)
}

/// Central differences of `x` and `v` match `v` and `u` at times away from
/// breakpoints (a difference across one would see the jump of `u`).
fn check_derivatives<const D: usize>(name: &str, l: &Leader<D>) {
    let h = 1e-5;
    let breaks: Vec<f64> = l.breakpoints().collect();
    let mut checked = 0;
    for k in 0..400 {
        let t = 0.137 + 0.25 * k as f64;
        if breaks.iter().any(|b| (b - t).abs() <= 2.0 * h) {
            continue;
        }
        let (a, s, b) = (l.state(t - h), l.state(t), l.state(t + h));
        let dx = (b.x - a.x) / (2.0 * h);
        let dv = (b.v - a.v) / (2.0 * h);
        let scale = 1.0 + s.v.norm() + s.u.norm();
        assert!((dx - s.v).norm() < 1e-7 * scale, "{name} at t = {t}: dx/dt {dx} vs v {}", s.v);
        assert!((dv - s.u).norm() < 1e-7 * scale, "{name} at t = {t}: dv/dt {dv} vs u {}", s.u);
        checked += 1;
    }
    assert!(checked > 390, "{name}: {checked} times checked");
}

#[test]
fn velocity_and_acceleration_are_the_derivatives_for_every_mission() {
    let (two, three) = leaders();
    for (name, l) in &two {
        check_derivatives(name, l);
    }
    for (name, l) in &three {
        check_derivatives(name, l);
    }
}

#[test]
fn curves_in_3d_stay_at_the_start_altitude() {
    let (_, three) = leaders();
    for (name, l) in three.iter().skip(1) {
        let z0 = l.state(0.0).x[2];
        for k in 0..200 {
            let s = l.state(0.3 * k as f64);
            assert_eq!((s.x[2], s.v[2], s.u[2]), (z0, 0.0, 0.0), "{name}");
        }
    }
}

/// Dense samples of a waypoint leader up to `t_end`.
fn samples<const D: usize>(l: &Leader<D>, t_end: f64) -> impl Iterator<Item = skein_core::leader::LeaderState<D>> + '_ {
    let n = 200_000;
    (0..=n).map(move |k| l.state(t_end * k as f64 / n as f64))
}

#[test]
fn waypoints_keep_the_speed_and_bound_the_acceleration() {
    let l = Leader::new(v2(0.0, 0.0), &zigzag()).unwrap();
    let mut max_u: f64 = 0.0;
    for s in samples(&l, 80.0) {
        assert!((s.v.norm() - 2.0).abs() < 1e-12, "speed {}", s.v.norm());
        assert!(s.u.norm() <= 1.5 * (1.0 + 1e-12), "|u| = {}", s.u.norm());
        max_u = max_u.max(s.u.norm());
    }
    // The bound is reached: the arcs fly at exactly a_max.
    assert!((max_u - 1.5).abs() < 1e-12, "{max_u}");
    let l = Leader::new(v3(0.0, 0.0, 10.0), &climb()).unwrap();
    for s in samples(&l, 60.0) {
        assert!((s.v.norm() - 1.5).abs() < 1e-12);
        assert!(s.u.norm() <= 0.8 * (1.0 + 1e-12), "|u| = {}", s.u.norm());
    }
}

/// The turn angle at `p[k]` and the arc's offset `R (1/cos(θ/2) − 1)` from it.
fn offsets<const D: usize>(p: &[Vector<D>], r: f64) -> Vec<(Vector<D>, f64)> {
    (1..p.len() - 1)
        .map(|k| {
            let (a, b) = ((p[k] - p[k - 1]).normalize(), (p[k + 1] - p[k]).normalize());
            let theta = a.dot(&b).clamp(-1.0, 1.0).acos();
            (p[k], r * (1.0 / (0.5 * theta).cos() - 1.0))
        })
        .collect()
}

fn closest_approach<const D: usize>(l: &Leader<D>, t_end: f64, p: &Vector<D>) -> f64 {
    samples(l, t_end).map(|s| (s.x - p).norm()).fold(f64::INFINITY, f64::min)
}

#[test]
fn the_path_passes_each_interior_waypoint_at_the_arcs_offset() {
    let Mission::Waypoints { points, speed, max_acceleration } = zigzag() else { unreachable!() };
    let l = Leader::new(points[0], &zigzag()).unwrap();
    let r = speed * speed / max_acceleration;
    for (p, offset) in offsets(&points, r) {
        let d = closest_approach(&l, 80.0, &p);
        // Sampled every 0.4 mm of path: within 1e-6 of the offset, never below it.
        assert!(d <= offset + 1e-6 && d >= offset - 1e-9, "waypoint {p}: closest {d}, offset {offset}");
    }
    let Mission::Waypoints { points, speed, max_acceleration } = climb() else { unreachable!() };
    let l = Leader::new(points[0], &climb()).unwrap();
    for (p, offset) in offsets(&points, speed * speed / max_acceleration) {
        let d = closest_approach(&l, 60.0, &p);
        assert!(d <= offset + 1e-6 && d >= offset - 1e-9, "waypoint {p}: closest {d}, offset {offset}");
    }
}

#[test]
fn position_and_velocity_are_continuous_at_every_breakpoint() {
    let mut l = Leader::new(v2(0.0, 0.0), &zigzag()).unwrap();
    // And at two mission changes: to a circle at 50 s, to a constant climb-out at 70 s.
    l.change(50.0, &Mission::Circle { center: v2(0.0, 0.0), speed: 2.0, direction: Direction::Clockwise })
        .unwrap_or_else(|e| panic!("{e}"));
    l.change(70.0, &Mission::Constant { velocity: None, acceleration: v2(0.1, 0.0) }).unwrap();
    let breaks: Vec<f64> = l.breakpoints().collect();
    assert_eq!(breaks.len(), 10, "{breaks:?}");
    let mut jumps = 0;
    for &b in &breaks {
        let (before, at) = (l.state(b - 1e-9), l.state(b));
        // Across 1 ns the position moves by v·1 ns, the velocity by u·1 ns.
        assert!((at.x - (before.x + before.v * 1e-9)).norm() < 1e-9, "x jumps at {b}");
        // The velocity is continuous except where the circle mission starts
        // (it flies at its own speed and heading from there).
        if b != 50.0 {
            assert!((at.v - before.v).norm() < 1e-8, "v jumps at {b}: {} vs {}", before.v, at.v);
        }
        if (at.u - before.u).norm() > 1e-3 {
            jumps += 1;
        }
        assert_eq!(l.next_breakpoint(b - 1e-9), b);
    }
    // u jumps at every arc end and at both changes.
    assert_eq!(jumps, breaks.len(), "{breaks:?}");
    assert_eq!(l.next_breakpoint(70.0), f64::INFINITY);
}

/// Records the maximal deviation from the lone AA's closed form at every
/// sample and every accepted step end; counts the steps ending on a breakpoint.
struct LoneAaCheck {
    e0: Vector<2>,
    de0: Vector<2>,
    max: f64,
    breaks: Vec<f64>,
    on_breaks: usize,
}

impl LoneAaCheck {
    fn record(&mut self, l: &Leader<2>, t: f64, y: &[f64]) {
        let e = l.state(t).x - Vector::<2>::new(y[0], y[1]);
        self.max = self.max.max((e - lone_aa_error(t, self.e0, self.de0)).norm());
    }
}

impl Observer<2> for LoneAaCheck {
    fn sample(&mut self, s: &Sample<'_, 2>) -> ControlFlow<()> {
        self.record(&s.model.leader, s.t, s.y);
        ControlFlow::Continue(())
    }

    fn step(&mut self, s: &StepInfo<'_, 2>) -> ControlFlow<()> {
        self.record(&s.model.leader, s.t, s.y);
        self.on_breaks += self.breaks.contains(&s.t) as usize;
        ControlFlow::Continue(())
    }
}

/// A lone AA with the quadratic leader potential has the error of a damped
/// oscillator whatever the leader does (the feed-forward cancels `u_l`), so
/// it follows a waypoint mission to the closed form: the driver stops on
/// each arc's ends.
#[test]
fn a_lone_aa_follows_waypoints_to_the_closed_form() {
    let x0 = v2(3.0, -2.0);
    let (mut m, y0) = lone_aa(x0, v2(0.0, 0.0), v2(0.0, 0.0), v2(0.0, 0.0));
    m.leader = Leader::new(v2(0.0, 0.0), &zigzag()).unwrap();
    let breaks: Vec<f64> = m.leader.breakpoints().filter(|&b| b < 60.0).collect();
    assert_eq!(breaks.len(), 8);
    let v_l0 = m.leader.state(0.0).v;
    let mut check = LoneAaCheck { e0: -x0, de0: v_l0, max: 0.0, breaks: breaks.clone(), on_breaks: 0 };
    let integ = Dopri5::new(4, Dopri5Options { rtol: 1e-8, atol: 1e-10, ..Default::default() });
    let settings = RunSettings { t_end: 60.0, output_dt: 0.05 };
    let (_, sim) = simulate(&m, Box::new(integ), &y0, settings, &mut check).unwrap();
    assert_eq!(check.on_breaks, breaks.len(), "a step ends on every breakpoint");
    // Measured 7.0e-9; 9.7e-8 with the stops on breakpoints taken out of the
    // driver (and 5.3e-7 against 1.4e-5 at rtol 1e-6).
    assert!(check.max < 2.5e-8, "deviation from the closed form {:e}", check.max);
    assert!(sim.stats().steps_accepted > 0);
}

/// A formation of four agents, AA 1, follows a circle mission: with the
/// feed-forward every agent can match `v_l(t)` exactly (a translated
/// formation has `v_i = v_l`, `u_i = u_l`), so the velocity error settles.
#[test]
fn a_formation_follows_a_circle_and_its_velocity_error_settles() {
    use skein_core::potential::LeaderPotentialKind;
    use skein_core::test_models::formation::paper_law;
    use skein_core::topology::Topology;
    use skein_core::{Model, structure::Alliance, structure::Structure};
    let structure =
        Structure::new(4, vec![Alliance { aa: 0, members: vec![0, 1, 2, 3], offset: Vector::<2>::zeros() }]).unwrap();
    let m = Model {
        law: paper_law(LeaderPotentialKind::Quadratic),
        structure,
        topology: Topology::fixed(4, &[[0, 1], [0, 2], [0, 3], [1, 3], [2, 3]]).unwrap(),
        leader: Leader::new(
            v2(10.0, 0.0),
            &Mission::Circle { center: v2(0.0, 0.0), speed: 1.0, direction: Direction::Counterclockwise },
        )
        .unwrap(),
        obstacles: skein_core::obstacle::Obstacles::none(1.0),
        neighbors: Default::default(),
        formation: Default::default(),
        limits: Vec::new(),
        events: Vec::new(),
        comm: None,
    };
    let y0 = vec![9.0, -1.0, 11.0, 0.5, 10.5, 1.5, 8.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let t_end = 2.0 * PI * 10.0;
    let integ = Dopri5::new(16, Dopri5Options { rtol: 1e-9, atol: 1e-12, ..Default::default() });
    let mut y = LastSample::default();
    let (report, _) = simulate(&m, Box::new(integ), &y0, RunSettings { t_end, output_dt: 0.5 }, &mut y).unwrap();
    assert_eq!(report.outcome, skein_core::simulate::Outcome::Completed);
    assert!(report.collisions.is_empty());
    let metrics = m.sample_metrics(t_end, &y.y);
    // One lap (62.8 s): measured velocity error 4.0e-12, AA error 1.1e-13.
    assert!(metrics.max_velocity_error < 1e-6, "velocity error {:e}", metrics.max_velocity_error);
    assert!(metrics.aa_position_error < 1e-6, "AA error {:e}", metrics.aa_position_error);
    // And it had settled long before: measured at most 5.8e-10 over the last half lap.
    assert!(y.max_late_velocity_error < 1e-6, "{:e}", y.max_late_velocity_error);
}

#[derive(Default)]
struct LastSample {
    y: Vec<f64>,
    max_late_velocity_error: f64,
}

impl Observer<2> for LastSample {
    fn sample(&mut self, s: &Sample<'_, 2>) -> ControlFlow<()> {
        if s.t >= 10.0 * PI {
            let e = s.model.sample_metrics(s.t, s.y).max_velocity_error;
            self.max_late_velocity_error = self.max_late_velocity_error.max(e);
        }
        self.y = s.y.to_vec();
        ControlFlow::Continue(())
    }
}
