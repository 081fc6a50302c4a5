//! # Obstacles
//!
//! docs/model.md §9 (the paper's §5.4). An obstacle has a detection ring `r_det`
//! (outer) and a critical ring `r_crit` (inner), both measured from its
//! *reference point* `q(x)`, the point of the obstacle an agent at `x` is
//! measured from:
//!
//! - a **point** or **round** body (circle in 2-D, sphere in 3-D) of radius
//!   `R`: `q = c`, its centre, and `R ≤ r_crit < r_det` (a point has `R = 0`);
//! - a **wall**, a segment `[a, b]` (2-D) or a plane through `p` with unit
//!   normal `n` (3-D): `q(x)` is the nearest point of the wall,
//!
//!   ```text
//!   segment: q = a + clamp((x − a)·(b − a) / |b − a|², 0, 1) (b − a)
//!   plane:   q = x − ((x − p)·n) n
//!   ```
//!
//!   so for a wall the rings are distances from the wall itself (a wall has
//!   no body radius: `0 ≤ r_crit < r_det`).
//!
//! Two readings of the force (a **\[choice\]**, `obstacle_model`):
//!
//! - **rings** (default): φ_a's shape on the obstacle's own rings, with
//!   `z = ‖x_i − q‖_σ`, `z_c = ‖r_crit‖_σ`, `z_d = ‖r_det‖_σ`,
//!
//!   ```text
//!   φ_o'(z) = k_o ( 1/(z_d − z_c)² − 1/(z − z_c)² )   z_c < z < z_d,   0 for z ≥ z_d
//!   φ_o(z)  = k_o ( (z − z_d)/(z_d − z_c)² + 1/(z − z_c) − 1/(z_d − z_c) )   (φ_o(z_d) = 0)
//!   ```
//!
//!   and force `φ_o'(z) σ_ε(q − x_i) = −∇_x φ_o(‖x − q(x)‖_σ)` (the distance
//!   to a convex set has gradient `(x − q)/|x − q|`): repulsive only, zero at
//!   the detection ring, a barrier at the critical ring. Like the pair
//!   potential it is capped: for `z ≤ z_cap = z_c + ε (z_d − z_c)` the gain
//!   is `φ_o'(z_cap)` (finite), and φ_o continues linearly, so an agent at or
//!   past a critical ring is pushed out with a large finite force, never NaN.
//! - **literal**: the paper's reuse of φ_a (unclipped) on the σ-norm of the
//!   distance to the surface, `‖ |x_i − q| − R ‖_σ`, acting only inside the
//!   detection ring, with gain `k_obstacle`, in the direction `σ_ε(q − x_i)`.
//!
//! Obstacles are not in the energy J: static obstacles break its monotonicity.
//! An agent reaching a critical ring (clearance `|x − q| − r_crit ≤ 0`) is an
//! *obstacle collision*, recorded by [`ObstacleContacts`].

use crate::error::ModelError;
use crate::math::{Vector, vector_at};
use crate::potential::PairPotential;
use crate::sigma::{sigma_grad, sigma_norm_of_length};

/// Which obstacle force (docs/model.md §9, a **\[choice\]**).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ObstacleModel {
    /// Barrier on the obstacle's own rings (default).
    #[default]
    Rings,
    /// The paper's φ_a on the distance to the surface, gated by the detection ring.
    Literal,
}

/// The geometry of an obstacle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape<const D: usize> {
    /// A point (`radius = 0`) or a round body, circle in 2-D and sphere in 3-D.
    Round {
        /// Centre `c`.
        center: Vector<D>,
        /// Body radius `R ≥ 0`.
        radius: f64,
    },
    /// A wall segment from `a` to `b` (`a ≠ b`; the 2-D wall).
    Segment {
        /// One end.
        a: Vector<D>,
        /// The other end.
        b: Vector<D>,
    },
    /// An infinite plane wall through `point` with unit `normal` (the 3-D wall).
    Plane {
        /// A point of the plane.
        point: Vector<D>,
        /// Unit normal.
        normal: Vector<D>,
    },
}

/// One obstacle: its shape and its two rings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle<const D: usize> {
    /// Point, round body or wall.
    pub shape: Shape<D>,
    /// Detection radius `r_det`, from the centre (round) or from the wall.
    pub detect: f64,
    /// Critical radius `r_crit < r_det`, from the centre (`≥ R`) or from the wall.
    pub critical: f64,
}

fn check_rings(radius: f64, critical: f64, detect: f64) -> Result<(), ModelError> {
    for (name, value) in [("obstacle radius", radius), ("obstacle critical", critical), ("obstacle detect", detect)] {
        if !value.is_finite() {
            return Err(ModelError::NotFinite { name, value });
        }
    }
    if !(0.0 <= radius && radius <= critical && critical < detect) {
        return Err(ModelError::Order {
            expected: "0 <= radius <= critical < detect",
            found: format!("radius = {radius}, critical = {critical}, detect = {detect}"),
        });
    }
    Ok(())
}

fn check_point<const D: usize>(p: &Vector<D>, name: &'static str) -> Result<(), ModelError> {
    match p.iter().find(|x| !x.is_finite()) {
        Some(&value) => Err(ModelError::NotFinite { name, value }),
        None => Ok(()),
    }
}

impl<const D: usize> Obstacle<D> {
    /// A point (`radius = 0`) or round obstacle; needs `0 ≤ radius ≤ critical < detect`.
    pub fn round(center: Vector<D>, radius: f64, detect: f64, critical: f64) -> Result<Self, ModelError> {
        check_point(&center, "obstacle center")?;
        check_rings(radius, critical, detect)?;
        Ok(Self { shape: Shape::Round { center, radius }, detect, critical })
    }

    /// A wall segment from `a` to `b`; needs `a ≠ b` and `0 ≤ critical < detect`.
    pub fn segment(a: Vector<D>, b: Vector<D>, detect: f64, critical: f64) -> Result<Self, ModelError> {
        check_point(&a, "wall from")?;
        check_point(&b, "wall to")?;
        check_rings(0.0, critical, detect)?;
        let length = (b - a).norm();
        if length == 0.0 {
            return Err(ModelError::OutOfRange { name: "wall length |to − from|", value: length, expected: "> 0" });
        }
        Ok(Self { shape: Shape::Segment { a, b }, detect, critical })
    }

    /// A plane wall through `point` with normal `normal` (any non-zero
    /// length; it is normalised); needs `0 ≤ critical < detect`.
    pub fn plane(point: Vector<D>, normal: Vector<D>, detect: f64, critical: f64) -> Result<Self, ModelError> {
        check_point(&point, "wall point")?;
        check_point(&normal, "wall normal")?;
        check_rings(0.0, critical, detect)?;
        let length = normal.norm();
        if length == 0.0 {
            return Err(ModelError::OutOfRange { name: "wall normal length", value: length, expected: "> 0" });
        }
        Ok(Self { shape: Shape::Plane { point, normal: normal / length }, detect, critical })
    }

    /// The reference point `q(x)`: the centre of a round obstacle, the
    /// nearest point of a wall.
    #[inline]
    pub fn reference(&self, x: &Vector<D>) -> Vector<D> {
        match self.shape {
            Shape::Round { center, .. } => center,
            Shape::Segment { a, b } => {
                let ab = b - a;
                let s = ((x - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
                a + ab * s
            }
            Shape::Plane { point, normal } => x - normal * (x - point).dot(&normal),
        }
    }

    /// Body radius `R` (0 for a point or a wall).
    pub fn body_radius(&self) -> f64 {
        match self.shape {
            Shape::Round { radius, .. } => radius,
            Shape::Segment { .. } | Shape::Plane { .. } => 0.0,
        }
    }

    /// `|x − q(x)| − r_crit`: the distance to the critical ring, negative inside it.
    #[inline]
    pub fn clearance(&self, x: &Vector<D>) -> f64 {
        (self.reference(x) - x).norm() - self.critical
    }
}

/// All obstacles with the shared parameters of their force.
#[derive(Debug, Clone)]
pub struct Obstacles<const D: usize> {
    /// The obstacles.
    pub list: Vec<Obstacle<D>>,
    /// Which force.
    pub model: ObstacleModel,
    /// Gain `k_o` (`k_obstacle`, default the pair gain `k`).
    pub k: f64,
    /// σ of the σ-norm.
    pub sigma: f64,
    /// Collision-cap fraction ε (as for the pair potential; default 0.01).
    pub cap_epsilon: f64,
    /// The pair potential reused by the literal model, with gain `k_obstacle`.
    pub literal: Option<PairPotential>,
}

impl<const D: usize> Obstacles<D> {
    /// No obstacles.
    pub fn none(sigma: f64) -> Self {
        Self { list: Vec::new(), model: ObstacleModel::Rings, k: 0.0, sigma, cap_epsilon: 0.01, literal: None }
    }

    /// `(z_c, z_d, z_cap)` of an obstacle's rings in σ-norm.
    #[inline]
    fn rings(&self, o: &Obstacle<D>) -> (f64, f64, f64) {
        let zc = sigma_norm_of_length(o.critical, self.sigma);
        let zd = sigma_norm_of_length(o.detect, self.sigma);
        (zc, zd, zc + self.cap_epsilon * (zd - zc))
    }

    /// The rings model's `φ_o'(z)`, capped below `z_cap`.
    #[inline]
    fn rings_action(&self, o: &Obstacle<D>, z: f64) -> f64 {
        let (zc, zd, z_cap) = self.rings(o);
        if z >= zd {
            return 0.0;
        }
        let a = 1.0 / (zd - zc);
        let b = 1.0 / (z.max(z_cap) - zc);
        self.k * (a * a - b * b)
    }

    /// The obstacle force on an agent at `x`, summed over all obstacles.
    #[inline]
    pub fn force(&self, x: &Vector<D>) -> Vector<D> {
        let mut f = Vector::<D>::zeros();
        for o in &self.list {
            let to_ref = o.reference(x) - x;
            let dist = to_ref.norm();
            if dist >= o.detect {
                continue;
            }
            let gain = match self.model {
                ObstacleModel::Rings => self.rings_action(o, sigma_norm_of_length(dist, self.sigma)),
                ObstacleModel::Literal => {
                    let p = self.literal.as_ref().expect("literal obstacle model carries its potential");
                    p.action(sigma_norm_of_length((dist - o.body_radius()).max(0.0), self.sigma))
                }
            };
            f += sigma_grad(&to_ref, self.sigma) * gain;
        }
        f
    }

    /// The rings model's potential `Σ_o φ_o(‖x − q_o(x)‖_σ)` at `x`, whose
    /// negative gradient is [`Obstacles::force`] (with the cap, φ_o continues
    /// linearly below `z_cap`). Zero outside every detection ring. The
    /// literal model has no such potential (its force is not a gradient).
    pub fn potential(&self, x: &Vector<D>) -> f64 {
        let mut sum = 0.0;
        for o in &self.list {
            let (zc, zd, z_cap) = self.rings(o);
            let z = sigma_norm_of_length((o.reference(x) - x).norm(), self.sigma);
            if z >= zd {
                continue;
            }
            let a = 1.0 / (zd - zc);
            let phi = |s: f64| self.k * ((s - zd) * a * a + 1.0 / (s - zc) - a);
            sum += if z > z_cap { phi(z) } else { phi(z_cap) + self.rings_action(o, z_cap) * (z - z_cap) };
        }
        sum
    }

    /// The smallest clearance `|x − q| − r_crit` of a point over all obstacles
    /// (negative inside a critical ring), or infinity with no obstacles.
    pub fn clearance(&self, x: &Vector<D>) -> f64 {
        self.list.iter().map(|o| o.clearance(x)).fold(f64::INFINITY, f64::min)
    }
}

/// An agent that reached an obstacle's critical ring (an *obstacle collision*).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleContact {
    /// Time it was seen (the end of a step, or an output sample).
    pub t: f64,
    /// The agent (0-based).
    pub agent: usize,
    /// The obstacle's index in [`Obstacles::list`].
    pub obstacle: usize,
    /// Its clearance `|x − q| − r_crit ≤ 0` then.
    pub clearance: f64,
}

/// Records obstacle collisions, once per contact: an agent that stays at or
/// inside a critical ring is recorded again only after it has left it.
#[derive(Debug, Clone, Default)]
pub struct ObstacleContacts {
    /// Contacts in the order they began.
    pub contacts: Vec<ObstacleContact>,
    /// `(agent, obstacle)` pairs inside a critical ring at the last check, sorted.
    inside: Vec<(usize, usize)>,
    scratch: Vec<(usize, usize)>,
}

impl ObstacleContacts {
    /// Checks the positions `x` (flat `N·D`) of every agent at time `t`.
    pub fn check<const D: usize>(&mut self, obstacles: &Obstacles<D>, t: f64, x: &[f64]) {
        if obstacles.list.is_empty() {
            return;
        }
        self.scratch.clear();
        for i in 0..x.len() / D {
            let xi = vector_at::<D>(x, i);
            for (k, o) in obstacles.list.iter().enumerate() {
                let c = o.clearance(&xi);
                // A NaN position is past every ring too: it cannot be cleared.
                if c <= 0.0 || c.is_nan() {
                    self.scratch.push((i, k));
                    if self.inside.binary_search(&(i, k)).is_err() {
                        self.contacts.push(ObstacleContact { t, agent: i, obstacle: k, clearance: c });
                    }
                }
            }
        }
        std::mem::swap(&mut self.inside, &mut self.scratch);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn obstacles<const D: usize>(list: Vec<Obstacle<D>>, model: ObstacleModel) -> Obstacles<D> {
        let literal = (model == ObstacleModel::Literal)
            .then(|| PairPotential::new(10.0, 1.0, 0.2, 0.0, 1.0, 10.0, 0.01).expect("valid"));
        Obstacles { list, model, k: 10.0, sigma: 1.0, cap_epsilon: 0.01, literal }
    }

    #[test]
    fn rings_force_is_repulsive_and_vanishes_at_the_detection_ring() {
        let obs = obstacles(vec![Obstacle::round(Vector::<2>::zeros(), 0.0, 3.0, 1.0).unwrap()], ObstacleModel::Rings);
        // Just inside the detection ring the force is tiny and points away.
        let f = obs.force(&Vector::<2>::new(2.999, 0.0));
        assert!(f[0] > 0.0 && f[0] < 1e-2, "{f}");
        assert_eq!(obs.force(&Vector::<2>::new(3.0, 0.0)), Vector::<2>::zeros());
        // Near the critical ring it is large, still away from the centre.
        let f = obs.force(&Vector::<2>::new(0.0, -1.01));
        assert!(f[1] < -100.0, "{f}");
        assert!(obs.force(&Vector::<2>::new(0.0, -0.5))[1].is_finite());
        assert!((obs.clearance(&Vector::<2>::new(2.0, 0.0)) - 1.0).abs() < 1e-15);
    }

    #[test]
    fn nearest_points_of_walls_by_hand() {
        let seg = Obstacle::segment(Vector::<2>::new(0.0, 0.0), Vector::<2>::new(4.0, 0.0), 2.0, 0.5).unwrap();
        assert_eq!(seg.reference(&Vector::<2>::new(1.5, 3.0)), Vector::<2>::new(1.5, 0.0));
        assert_eq!(seg.reference(&Vector::<2>::new(-2.0, 1.0)), Vector::<2>::new(0.0, 0.0));
        assert_eq!(seg.reference(&Vector::<2>::new(7.0, -1.0)), Vector::<2>::new(4.0, 0.0));
        // Beyond an end the distance is to the end point: |(3, 4)| = 5.
        assert_relative_eq!(seg.clearance(&Vector::<2>::new(7.0, 4.0)), 5.0 - 0.5, max_relative = 1e-15);
        let plane =
            Obstacle::plane(Vector::<3>::new(0.0, 0.0, 2.0), Vector::<3>::new(0.0, 0.0, -5.0), 2.0, 0.5).unwrap();
        assert_eq!(plane.shape, Shape::Plane { point: Vector::<3>::new(0.0, 0.0, 2.0), normal: -Vector::<3>::z() });
        assert_eq!(plane.reference(&Vector::<3>::new(3.0, -1.0, 7.0)), Vector::<3>::new(3.0, -1.0, 2.0));
        assert_relative_eq!(plane.clearance(&Vector::<3>::new(3.0, -1.0, -1.0)), 2.5, max_relative = 1e-15);
    }

    #[test]
    fn impossible_walls_and_rings_are_errors() {
        let p = Vector::<2>::new(1.0, 1.0);
        assert!(matches!(Obstacle::segment(p, p, 2.0, 1.0), Err(ModelError::OutOfRange { .. })));
        let q = Vector::<3>::zeros();
        assert!(matches!(Obstacle::plane(q, q, 2.0, 1.0), Err(ModelError::OutOfRange { .. })));
        assert!(matches!(Obstacle::round(p, 2.0, 3.0, 1.0), Err(ModelError::Order { .. })));
        assert!(matches!(Obstacle::segment(p, -p, 1.0, 1.0), Err(ModelError::Order { .. })));
        assert!(matches!(Obstacle::round(p, 0.0, f64::NAN, 1.0), Err(ModelError::NotFinite { .. })));
    }

    #[test]
    fn wall_force_is_normal_to_the_wall_and_zero_at_the_detection_ring() {
        // Segment on the x axis, rings 0.5 (critical) and 2 (detect) from it.
        let obs = obstacles(
            vec![Obstacle::segment(Vector::<2>::new(-5.0, 0.0), Vector::<2>::new(5.0, 0.0), 2.0, 0.5).unwrap()],
            ObstacleModel::Rings,
        );
        // Above the middle: straight up, with the hand-computed gain.
        let x = Vector::<2>::new(1.0, 1.0);
        let f = obs.force(&x);
        let (zc, zd, z) = (1.25f64.sqrt() - 1.0, 5f64.sqrt() - 1.0, 2f64.sqrt() - 1.0);
        let gain = 10.0 * (1.0 / ((zd - zc) * (zd - zc)) - 1.0 / ((z - zc) * (z - zc)));
        assert_eq!(f[0], 0.0);
        assert_relative_eq!(f[1], -gain / 2f64.sqrt(), max_relative = 1e-14);
        assert!(f[1] > 0.0);
        // Below the wall: straight down. At and beyond the detection ring: zero.
        assert!(obs.force(&Vector::<2>::new(0.0, -1.0))[1] < 0.0);
        assert_eq!(obs.force(&Vector::<2>::new(0.0, 2.0)), Vector::<2>::zeros());
        assert_eq!(obs.force(&Vector::<2>::new(6.5, 1.5)), Vector::<2>::zeros()); // |(1.5, 1.5)| > 2
        // Past an end: away from the end point, along (x − b).
        let f = obs.force(&Vector::<2>::new(6.0, 1.0));
        assert!(f[0] > 0.0);
        assert_relative_eq!(f[0], f[1], max_relative = 1e-14);
        // Just inside the detection ring it is tiny.
        let f = obs.force(&Vector::<2>::new(0.0, 1.9999));
        assert!(f[1] > 0.0 && f[1] < 1e-2, "{f}");
        // The literal reading is φ_a on the distance to the wall: repulsive
        // nearer than d_a = 1, attractive beyond it (its known flaw, docs/model.md §9).
        let literal = obstacles(obs.list.clone(), ObstacleModel::Literal);
        let p = literal.literal.as_ref().unwrap();
        let f = literal.force(&Vector::<2>::new(0.0, 0.5));
        assert_relative_eq!(f[1], -p.action(1.25f64.sqrt() - 1.0) * 0.5 / 1.25f64.sqrt(), max_relative = 1e-14);
        assert!(f[1] > 0.0);
        assert!(literal.force(&Vector::<2>::new(0.0, 1.5))[1] < 0.0);
        assert_eq!(literal.force(&Vector::<2>::new(0.0, 2.0)), Vector::<2>::zeros());
    }

    /// Central differences of the potential, step `h`.
    fn gradient<const D: usize>(obs: &Obstacles<D>, x: &Vector<D>, h: f64) -> Vector<D> {
        Vector::<D>::from_fn(|k, _| {
            let mut e = Vector::<D>::zeros();
            e[k] = h;
            (obs.potential(&(x + e)) - obs.potential(&(x - e))) / (2.0 * h)
        })
    }

    #[test]
    fn rings_force_is_minus_the_gradient_of_its_potential() {
        // A circle, a segment (near its middle and past an end) and a plane.
        let circle =
            obstacles(vec![Obstacle::round(Vector::<2>::new(1.0, 2.0), 1.0, 4.0, 1.5).unwrap()], ObstacleModel::Rings);
        let seg = obstacles(
            vec![Obstacle::segment(Vector::<2>::new(0.0, 0.0), Vector::<2>::new(3.0, 1.0), 2.5, 0.5).unwrap()],
            ObstacleModel::Rings,
        );
        let plane = obstacles(
            vec![Obstacle::plane(Vector::<3>::new(0.0, 0.0, 1.0), Vector::<3>::new(1.0, 1.0, 1.0), 3.0, 1.0).unwrap()],
            ObstacleModel::Rings,
        );
        let h = 1e-6;
        let points2 = [
            (&circle, Vector::<2>::new(3.2, 3.1)),
            (&circle, Vector::<2>::new(1.0, 0.3)),
            (&seg, Vector::<2>::new(1.2, 1.9)),
            (&seg, Vector::<2>::new(4.1, 2.0)),
            (&seg, Vector::<2>::new(-0.7, -0.9)),
        ];
        for (obs, x) in points2 {
            let f = obs.force(&x);
            assert!(f.norm() > 1e-3, "inside the detection ring at {x}");
            let g = gradient(obs, &x, h);
            assert_relative_eq!(f, -g, epsilon = 1e-7 * (1.0 + f.norm()));
        }
        for x in [Vector::<3>::new(0.5, 0.2, 1.9), Vector::<3>::new(-1.0, 0.0, 0.5)] {
            let f = plane.force(&x);
            assert!(f.norm() > 1e-3);
            assert_relative_eq!(f, -gradient(&plane, &x, h), epsilon = 1e-7 * (1.0 + f.norm()));
        }
        // Zero potential and force outside every detection ring.
        assert_eq!(seg.potential(&Vector::<2>::new(1.0, 5.0)), 0.0);
        assert!(seg.potential(&Vector::<2>::new(1.0, 1.0)) > 0.0);
    }

    #[test]
    fn the_capped_force_is_finite_at_and_past_every_critical_ring() {
        let list2 = vec![
            Obstacle::round(Vector::<2>::new(0.0, 0.0), 0.0, 3.0, 1.0).unwrap(),
            Obstacle::segment(Vector::<2>::new(5.0, -1.0), Vector::<2>::new(5.0, 1.0), 2.0, 0.0).unwrap(),
        ];
        for model in [ObstacleModel::Rings, ObstacleModel::Literal] {
            let obs = obstacles(list2.clone(), model);
            // On the critical ring, inside it, at the centre, on the wall itself.
            for x in [[1.0, 0.0], [0.0, 0.3], [0.0, 0.0], [5.0, 0.5], [4.9999, 0.0], [5.0, 1.0]] {
                let f = obs.force(&Vector::<2>::from(x));
                assert!(f.iter().all(|c| c.is_finite()), "{model:?} at {x:?}: {f}");
            }
            // Inside the cap the gain is the cap's: the same magnitude anywhere in it.
            if model == ObstacleModel::Rings {
                let a = obs.force(&Vector::<2>::new(0.9, 0.0)).norm();
                let b = obs.force(&Vector::<2>::new(0.0, -0.6)).norm();
                // |σ_ε(z)| differs with |z|; the gain does not.
                let s = |d: f64| d / (1.0 + d * d).sqrt();
                assert_relative_eq!(a / s(0.9), b / s(0.6), max_relative = 1e-12);
                assert!(obs.potential(&Vector::<2>::new(0.0, 0.5)).is_finite());
            }
        }
    }

    #[test]
    fn contacts_are_recorded_once_per_entry() {
        let obs = obstacles(
            vec![
                Obstacle::round(Vector::<2>::zeros(), 0.0, 3.0, 1.0).unwrap(),
                Obstacle::segment(Vector::<2>::new(10.0, -1.0), Vector::<2>::new(10.0, 1.0), 2.0, 0.5).unwrap(),
            ],
            ObstacleModel::Rings,
        );
        let mut c = ObstacleContacts::default();
        // Agent 0 outside, agent 1 on the wall's critical ring (clearance 0).
        c.check(&obs, 0.0, &[2.0, 0.0, 9.5, 0.0]);
        assert_eq!(c.contacts, vec![ObstacleContact { t: 0.0, agent: 1, obstacle: 1, clearance: 0.0 }]);
        // Agent 0 enters the circle's ring; agent 1 stays: one new contact.
        c.check(&obs, 1.0, &[0.5, 0.0, 9.6, 0.0]);
        assert_eq!(c.contacts.len(), 2);
        assert_eq!((c.contacts[1].agent, c.contacts[1].obstacle), (0, 0));
        assert_relative_eq!(c.contacts[1].clearance, -0.5);
        // Agent 1 leaves and comes back: recorded again.
        c.check(&obs, 2.0, &[0.5, 0.0, 8.0, 0.0]);
        c.check(&obs, 3.0, &[0.5, 0.0, 9.9, 0.0]);
        assert_eq!(c.contacts.len(), 3);
        assert_eq!((c.contacts[2].t, c.contacts[2].agent), (3.0, 1));
    }
}
