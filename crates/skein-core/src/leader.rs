//! # Virtual leader
//!
//! docs/model.md §4: the virtual leader is a reference point with second-order
//! motion `ẋ_l = v_l, v̇_l = u_l`. Its motion is a *mission*, known in closed
//! form, so it is not part of the integrated state: [`Leader::state`] gives
//! `x_l(t), v_l(t), u_l(t)` analytically, and `u_l` is fed forward to every
//! agent (eq. 13). The missions ([`Mission`]):
//!
//! - **constant** acceleration from the start state `(x_s, v_s)`:
//!
//!   ```text
//!   x_l = x_s + v_s τ + ½ u τ²,   v_l = v_s + u τ,   u_l = u          (τ = t − t_s)
//!   ```
//!
//! - **waypoints** flown at a cruise speed `V` with `|u_l| ≤ a_max`: straight
//!   legs joined by circular arcs of radius `R = V²/a_max` tangent to both
//!   legs. At an interior waypoint `P` where the path turns by `θ`, the arc
//!   starts and ends `T = R tan(θ/2)` before and after `P` and passes
//!   `R (1/cos(θ/2) − 1)` from it; on the arc `|u_l| = V²/R = a_max`, on a
//!   leg `u_l = 0`. The speed is `V` throughout and `x_l`, `v_l` are
//!   continuous; `u_l` jumps where an arc begins or ends. After the last
//!   waypoint the leader flies on straight at `V` (a **\[choice\]**: stopping
//!   would need a braking law of its own).
//! - **circle** about a centre `c` at speed `V`, counterclockwise or
//!   clockwise seen from above, radius the horizontal distance of the start
//!   from `c`:
//!
//!   ```text
//!   x_l = c + r (cos ωτ e₁ + sin ωτ e₂),   ω = V / r,   |u_l| = V²/r
//!   ```
//!
//! - **lemniscate**, Gerono's figure eight (a **\[choice\]** over
//!   Bernoulli's: its closed form is a pair of sines) of half-width `a` and
//!   period `P`, its crossing point at the start `x_s`, lobes along x:
//!
//!   ```text
//!   x_l = x_s + a sin θ e_x + (a/2) sin 2θ e_y,   θ = 2π τ / P
//!   v_l = a ω (cos θ e_x + cos 2θ e_y),           u_l = −a ω² (sin θ e_x + 2 sin 2θ e_y)
//!   ```
//!
//! In 3-D the circle and the lemniscate lie in the horizontal plane (`x, y`)
//! at the start altitude; waypoint paths follow their points in space.
//!
//! A mission can be replaced at any time `t` by [`Leader::change`]: the new
//! mission starts from the leader's position at `t` (and, for a constant
//! mission without a velocity of its own, from its velocity). The leader
//! keeps a list of timed pieces; [`Leader::next_breakpoint`] gives the next
//! time where `u_l` jumps (a piece boundary), which the driver stops on
//! (docs/model.md §14). The state at a boundary is that of the piece beginning
//! there.

use crate::error::ModelError;
use crate::math::Vector;
use std::f64::consts::PI;

/// Position, velocity and acceleration of the virtual leader at one time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderState<const D: usize> {
    /// `x_l(t)`.
    pub x: Vector<D>,
    /// `v_l(t)`.
    pub v: Vector<D>,
    /// `u_l(t)`, fed forward to every agent.
    pub u: Vector<D>,
}

/// Sense of a circle mission, seen from above (from +z in 3-D).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Direction {
    /// Counterclockwise (default).
    #[default]
    Counterclockwise,
    /// Clockwise.
    Clockwise,
}

/// What the leader does from the start of a mission on.
#[derive(Debug, Clone, PartialEq)]
pub enum Mission<const D: usize> {
    /// Constant acceleration.
    Constant {
        /// The velocity at the start; `None`: the velocity the leader has
        /// there (zero at `t = 0`).
        velocity: Option<Vector<D>>,
        /// Constant `u_l`.
        acceleration: Vector<D>,
    },
    /// Waypoints flown at `speed`, turns of radius `speed²/max_acceleration`.
    Waypoints {
        /// The points, in order. The path starts at the leader's position; a
        /// first point equal to it is that start.
        points: Vec<Vector<D>>,
        /// Cruise speed `V > 0`.
        speed: f64,
        /// Largest acceleration `a_max > 0` (on the arcs).
        max_acceleration: f64,
    },
    /// A circle about `center`, through the leader's position.
    Circle {
        /// Centre; in 3-D only its x, y count (the circle is at the start altitude).
        center: Vector<D>,
        /// Speed `V > 0`.
        speed: f64,
        /// Counterclockwise or clockwise.
        direction: Direction,
    },
    /// Gerono's lemniscate with its crossing point at the leader's position.
    Lemniscate {
        /// Half-width `a > 0` along x (the lobes are `a/2` high along y).
        size: f64,
        /// Period `P > 0` of one figure eight.
        period: f64,
    },
}

/// One analytic piece of the leader's motion, in `τ = t − t_start`.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Motion<const D: usize> {
    /// `x = x0 + v0 τ + ½ u τ²`.
    Uniform { x0: Vector<D>, v0: Vector<D>, u: Vector<D> },
    /// `x = c + r (cos ωτ e1 + sin ωτ e2)`, `e1 ⟂ e2` unit vectors.
    Arc { c: Vector<D>, e1: Vector<D>, e2: Vector<D>, r: f64, omega: f64 },
    /// `x = c + a sin ωτ e1 + (a/2) sin 2ωτ e2`.
    Gerono { c: Vector<D>, e1: Vector<D>, e2: Vector<D>, a: f64, omega: f64 },
}

impl<const D: usize> Motion<D> {
    fn state(&self, tau: f64) -> LeaderState<D> {
        match *self {
            Motion::Uniform { x0, v0, u } => {
                LeaderState { x: x0 + v0 * tau + u * (0.5 * tau * tau), v: v0 + u * tau, u }
            }
            Motion::Arc { c, e1, e2, r, omega } => {
                let (s, co) = (omega * tau).sin_cos();
                LeaderState {
                    x: c + (e1 * co + e2 * s) * r,
                    v: (e2 * co - e1 * s) * (r * omega),
                    u: (e1 * co + e2 * s) * (-r * omega * omega),
                }
            }
            Motion::Gerono { c, e1, e2, a, omega } => {
                let (s1, c1) = (omega * tau).sin_cos();
                let (s2, c2) = (2.0 * omega * tau).sin_cos();
                LeaderState {
                    x: c + e1 * (a * s1) + e2 * (0.5 * a * s2),
                    v: (e1 * c1 + e2 * c2) * (a * omega),
                    u: (e1 * s1 + e2 * (2.0 * s2)) * (-a * omega * omega),
                }
            }
        }
    }
}

/// A piece valid from `t_start` until the next piece's start.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece<const D: usize> {
    t_start: f64,
    motion: Motion<D>,
}

/// The virtual leader's motion: a list of analytic pieces from `t = 0` on.
#[derive(Debug, Clone, PartialEq)]
pub struct Leader<const D: usize> {
    /// Non-empty; `t_start` strictly increasing; the first piece extends to `−∞`.
    pieces: Vec<Piece<D>>,
}

/// The `k`-th unit axis.
fn axis<const D: usize>(k: usize) -> Vector<D> {
    let mut e = Vector::<D>::zeros();
    e[k] = 1.0;
    e
}

/// `v` with its altitude (z, in 3-D) set to zero.
fn horizontal<const D: usize>(v: &Vector<D>) -> Vector<D> {
    let mut h = *v;
    if D == 3 {
        h[2] = 0.0;
    }
    h
}

/// `v` turned by +90° about z (horizontal components only).
fn left_of<const D: usize>(v: &Vector<D>) -> Vector<D> {
    let mut w = Vector::<D>::zeros();
    w[0] = -v[1];
    w[1] = v[0];
    w
}

fn mission_error(waypoint: Option<usize>, message: String) -> ModelError {
    ModelError::Mission { waypoint, message }
}

fn positive(value: f64, name: &'static str) -> Result<f64, ModelError> {
    if !value.is_finite() {
        return Err(ModelError::NotFinite { name, value });
    }
    if value <= 0.0 {
        return Err(ModelError::OutOfRange { name, value, expected: "> 0" });
    }
    Ok(value)
}

fn finite<const D: usize>(v: &Vector<D>, name: &'static str) -> Result<(), ModelError> {
    match v.iter().find(|x| !x.is_finite()) {
        Some(&value) => Err(ModelError::NotFinite { name, value }),
        None => Ok(()),
    }
}

/// The pieces of `mission` started at `t_s` from position `x_s` and velocity `v_s`.
fn compile<const D: usize>(
    mission: &Mission<D>,
    t_s: f64,
    x_s: Vector<D>,
    v_s: Vector<D>,
) -> Result<Vec<Piece<D>>, ModelError> {
    if D < 2 && !matches!(mission, Mission::Constant { .. }) {
        return Err(mission_error(None, "curved missions need at least two dimensions".into()));
    }
    let one = |motion| Ok(vec![Piece { t_start: t_s, motion }]);
    match mission {
        Mission::Constant { velocity, acceleration } => {
            let v0 = velocity.unwrap_or(v_s);
            finite(&v0, "leader velocity")?;
            finite(acceleration, "leader acceleration")?;
            one(Motion::Uniform { x0: x_s, v0, u: *acceleration })
        }
        Mission::Circle { center, speed, direction } => {
            finite(center, "circle center")?;
            let speed = positive(*speed, "circle speed")?;
            let mut c = horizontal(center);
            if D == 3 {
                c[2] = x_s[2];
            }
            let radial = x_s - c;
            let r = radial.norm();
            if r <= 1e-9 * (1.0 + c.norm()) {
                return Err(mission_error(
                    None,
                    format!(
                        "the leader starts at the circle's centre (distance {r}): expected a start on a circle of radius > 0"
                    ),
                ));
            }
            let e1 = radial / r;
            let e2 = match direction {
                Direction::Counterclockwise => left_of(&e1),
                Direction::Clockwise => -left_of(&e1),
            };
            one(Motion::Arc { c, e1, e2, r, omega: speed / r })
        }
        Mission::Lemniscate { size, period } => {
            let a = positive(*size, "lemniscate size")?;
            let period = positive(*period, "lemniscate period")?;
            one(Motion::Gerono { c: x_s, e1: axis(0), e2: axis(1), a, omega: 2.0 * PI / period })
        }
        Mission::Waypoints { points, speed, max_acceleration } => {
            waypoint_pieces(points, *speed, *max_acceleration, t_s, x_s)
        }
    }
}

/// Legs joined by arcs of radius `V²/a_max` (see the module docs).
fn waypoint_pieces<const D: usize>(
    points: &[Vector<D>],
    speed: f64,
    max_acceleration: f64,
    t_s: f64,
    x_s: Vector<D>,
) -> Result<Vec<Piece<D>>, ModelError> {
    let v = positive(speed, "waypoint speed")?;
    let a_max = positive(max_acceleration, "waypoint max_acceleration")?;
    for p in points {
        finite(p, "waypoint")?;
    }
    // The path: the start, then the points (a first point at the start is the start).
    let same = |p: &Vector<D>, q: &Vector<D>| (p - q).norm() <= 1e-9 * (1.0 + q.norm());
    let skip = usize::from(points.first().is_some_and(|p| same(p, &x_s)));
    let mut path = vec![x_s];
    path.extend_from_slice(&points[skip..]);
    // Indices into `points` for errors.
    let index = |k: usize| k + skip - 1;
    if path.len() < 2 {
        return Err(mission_error(None, "expected at least one waypoint besides the start".into()));
    }
    let legs = path.len() - 1;
    let mut dir = Vec::with_capacity(legs);
    let mut len = Vec::with_capacity(legs);
    for k in 0..legs {
        let d = path[k + 1] - path[k];
        let l = d.norm();
        if same(&path[k + 1], &path[k]) {
            return Err(mission_error(
                Some(index(k + 1)),
                format!("waypoint {} repeats the point before it, expected a leg of length > 0", index(k + 1)),
            ));
        }
        dir.push(d / l);
        len.push(l);
    }
    let r = v * v / a_max;
    if !(r > 0.0 && r.is_finite()) {
        return Err(mission_error(
            None,
            format!("the turn radius speed²/max_acceleration = {r} is not a positive finite number"),
        ));
    }
    // Turn angle θ and tangent length T = R tan(θ/2) at each interior point.
    let mut turn = vec![0.0; path.len()];
    let mut tangent = vec![0.0; path.len()];
    for k in 1..legs {
        let c = dir[k - 1].dot(&dir[k]).clamp(-1.0, 1.0);
        if c <= -1.0 + 1e-12 {
            return Err(mission_error(
                Some(index(k)),
                format!("the path turns back on itself at waypoint {} (a 180° turn), which no arc can join", index(k)),
            ));
        }
        let theta = c.acos();
        turn[k] = theta;
        tangent[k] = r * (0.5 * theta).tan();
    }
    for k in 0..legs {
        let need = tangent[k] + tangent[k + 1];
        if need > len[k] * (1.0 + 1e-12) {
            return Err(mission_error(
                Some(index(k + 1)),
                format!(
                    "the leg to waypoint {} is {:.6} long, but its turns of radius speed²/max_acceleration = {r:.6} need {need:.6}: expected waypoints farther apart, a lower speed or a higher max_acceleration",
                    index(k + 1),
                    len[k]
                ),
            ));
        }
    }
    let mut pieces: Vec<Piece<D>> = Vec::with_capacity(2 * legs);
    // A leg left with no straight part (its two turns meet) is replaced by
    // the arc that starts at the same time.
    let mut push = |piece: Piece<D>| {
        if pieces.last().is_some_and(|p| p.t_start >= piece.t_start) {
            pieces.pop();
        }
        pieces.push(piece);
    };
    let mut t = t_s;
    for k in 0..legs {
        let start = path[k] + dir[k] * tangent[k];
        push(Piece { t_start: t, motion: Motion::Uniform { x0: start, v0: dir[k] * v, u: Vector::<D>::zeros() } });
        if k + 1 == legs {
            break;
        }
        t += (len[k] - tangent[k] - tangent[k + 1]).max(0.0) / v;
        if turn[k + 1] < 1e-12 {
            continue; // straight on: no arc
        }
        // The arc from A = P − T d_in, its centre R along n toward the inside of the turn.
        let (d_in, d_out) = (dir[k], dir[k + 1]);
        let n = (d_out - d_in * d_in.dot(&d_out)).normalize();
        let a = path[k + 1] - d_in * tangent[k + 1];
        push(Piece { t_start: t, motion: Motion::Arc { c: a + n * r, e1: -n, e2: d_in, r, omega: v / r } });
        t += r * turn[k + 1] / v;
    }
    Ok(pieces)
}

impl<const D: usize> Leader<D> {
    /// A leader at `x0` flying `mission` from `t = 0`.
    pub fn new(x0: Vector<D>, mission: &Mission<D>) -> Result<Self, ModelError> {
        finite(&x0, "leader position")?;
        Ok(Self { pieces: compile(mission, 0.0, x0, Vector::<D>::zeros())? })
    }

    /// Constant acceleration `u` from `x0`, `v0` (the paper's leader, `u = 0`).
    pub fn constant(x0: Vector<D>, v0: Vector<D>, u: Vector<D>) -> Self {
        Self { pieces: vec![Piece { t_start: 0.0, motion: Motion::Uniform { x0, v0, u } }] }
    }

    /// Index of the piece in effect at `t` (the last one starting at or before it).
    #[inline]
    fn piece_at(&self, t: f64) -> usize {
        self.pieces.partition_point(|p| p.t_start <= t).saturating_sub(1)
    }

    /// The leader's state at time `t`.
    #[inline]
    pub fn state(&self, t: f64) -> LeaderState<D> {
        let p = &self.pieces[self.piece_at(t)];
        p.motion.state(t - p.t_start)
    }

    /// The first time after `t` where `u_l` may jump (a piece boundary:
    /// the start or end of a waypoint arc, a mission change), or
    /// `f64::INFINITY` if there is none.
    pub fn next_breakpoint(&self, t: f64) -> f64 {
        let k = self.pieces.partition_point(|p| p.t_start <= t);
        self.pieces.get(k).map_or(f64::INFINITY, |p| p.t_start)
    }

    /// Replaces the motion from `t` on by `mission`, started from the
    /// leader's position at `t` (and velocity, for a constant mission
    /// without one). What was planned from `t` on is dropped. On an error
    /// the leader is unchanged.
    pub fn change(&mut self, t: f64, mission: &Mission<D>) -> Result<(), ModelError> {
        if !t.is_finite() {
            return Err(ModelError::NotFinite { name: "mission change time", value: t });
        }
        let now = self.state(t);
        let new = compile(mission, t, now.x, now.v)?;
        let keep = self.pieces.partition_point(|p| p.t_start < t).max(1);
        self.pieces.truncate(keep);
        if self.pieces[0].t_start >= t {
            // A change at (or before) the very start replaces everything.
            self.pieces.clear();
        }
        self.pieces.extend(new);
        Ok(())
    }

    /// The times where the pieces begin, after the first (every breakpoint).
    pub fn breakpoints(&self) -> impl Iterator<Item = f64> + '_ {
        self.pieces.iter().skip(1).map(|p| p.t_start)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn constant_acceleration_motion() {
        let l = Leader::constant(Vector::<2>::new(1.0, 2.0), Vector::<2>::new(1.0, -1.0), Vector::<2>::new(0.5, 0.0));
        let s = l.state(2.0);
        assert_eq!(s.x, Vector::<2>::new(1.0 + 2.0 + 1.0, 2.0 - 2.0));
        assert_eq!(s.v, Vector::<2>::new(2.0, -1.0));
        assert_eq!(l.next_breakpoint(0.0), f64::INFINITY);
    }

    #[test]
    fn a_right_angle_turn_by_hand() {
        // (0,0) → (10,0) → (10,10) at V = 2, a_max = 1: R = 4, θ = 90°, T = 4.
        let m = Mission::Waypoints {
            points: vec![Vector::<2>::new(0.0, 0.0), Vector::<2>::new(10.0, 0.0), Vector::<2>::new(10.0, 10.0)],
            speed: 2.0,
            max_acceleration: 1.0,
        };
        let l = Leader::new(Vector::<2>::zeros(), &m).unwrap();
        let b: Vec<f64> = l.breakpoints().collect();
        // The leg to (6,0) takes 3 s; the quarter arc 4·(π/2)/2 = π s.
        assert_eq!(b.len(), 2);
        assert_relative_eq!(b[0], 3.0, max_relative = 1e-15);
        assert_relative_eq!(b[1], 3.0 + PI, max_relative = 1e-15);
        // Mid-arc: on the circle about (6, 4) at 45°, |u| = a_max toward the centre.
        let s = l.state(3.0 + PI / 2.0);
        let h = 4.0 / 2f64.sqrt();
        assert_relative_eq!(s.x, Vector::<2>::new(6.0 + h, 4.0 - h), epsilon = 1e-12);
        assert_relative_eq!(s.u.norm(), 1.0, max_relative = 1e-14);
        assert_relative_eq!(s.u.dot(&(Vector::<2>::new(6.0, 4.0) - s.x)), 4.0, max_relative = 1e-13);
        // After the arc: straight up through (10, 10) and on.
        let s = l.state(3.0 + PI + 10.0);
        assert_relative_eq!(s.x, Vector::<2>::new(10.0, 24.0), epsilon = 1e-12);
        assert_relative_eq!(s.v, Vector::<2>::new(0.0, 2.0), epsilon = 1e-15);
        assert_eq!(s.u, Vector::<2>::zeros());
    }

    #[test]
    fn impossible_waypoints_are_errors_naming_the_point() {
        let p = |x: f64, y: f64| Vector::<2>::new(x, y);
        let err = |points: Vec<Vector<2>>| {
            Leader::new(p(0.0, 0.0), &Mission::Waypoints { points, speed: 2.0, max_acceleration: 1.0 }).unwrap_err()
        };
        // A turn of radius 4 needs 4 m on both sides of (10, 0); the next leg is 3 m.
        assert!(matches!(
            err(vec![p(0.0, 0.0), p(10.0, 0.0), p(10.0, 3.0)]),
            ModelError::Mission { waypoint: Some(2), .. }
        ));
        assert!(matches!(
            err(vec![p(0.0, 0.0), p(10.0, 0.0), p(10.0, 0.0)]),
            ModelError::Mission { waypoint: Some(2), .. }
        ));
        assert!(matches!(
            err(vec![p(0.0, 0.0), p(10.0, 0.0), p(5.0, 0.0)]),
            ModelError::Mission { waypoint: Some(1), .. }
        ));
        assert!(matches!(err(vec![p(0.0, 0.0)]), ModelError::Mission { waypoint: None, .. }));
        let circle = Mission::Circle { center: p(0.0, 0.0), speed: 1.0, direction: Direction::Clockwise };
        assert!(Leader::new(p(0.0, 0.0), &circle).is_err());
        assert!(Leader::new(p(0.0, 0.0), &Mission::Lemniscate { size: 0.0, period: 1.0 }).is_err());
    }

    #[test]
    fn circle_and_lemniscate_by_hand() {
        // Clockwise about (0,0) from (3,0) at V = 1.5: after a quarter period at (0,−3).
        let m =
            Mission::Circle { center: Vector::<3>::new(0.0, 0.0, -7.0), speed: 1.5, direction: Direction::Clockwise };
        let l = Leader::new(Vector::<3>::new(3.0, 0.0, 2.0), &m).unwrap();
        let quarter = 0.5 * PI * 3.0 / 1.5;
        let s = l.state(quarter);
        assert_relative_eq!(s.x, Vector::<3>::new(0.0, -3.0, 2.0), epsilon = 1e-14);
        assert_relative_eq!(s.v, Vector::<3>::new(-1.5, 0.0, 0.0), epsilon = 1e-14);
        assert_relative_eq!(s.u, Vector::<3>::new(0.0, 0.75, 0.0), epsilon = 1e-14);
        // Gerono, a = 4, P = 8: at P/4 the tip of the right lobe (x_s + (4, 0)).
        let l = Leader::new(Vector::<2>::new(1.0, 1.0), &Mission::Lemniscate { size: 4.0, period: 8.0 }).unwrap();
        assert_relative_eq!(l.state(2.0).x, Vector::<2>::new(5.0, 1.0), epsilon = 1e-14);
        assert_relative_eq!(l.state(8.0).x, Vector::<2>::new(1.0, 1.0), epsilon = 1e-14);
        let w = 2.0 * PI / 8.0;
        assert_relative_eq!(l.state(0.0).v, Vector::<2>::new(4.0 * w, 4.0 * w), epsilon = 1e-14);
    }

    #[test]
    fn a_change_continues_from_the_current_position() {
        let mut l = Leader::constant(Vector::<2>::zeros(), Vector::<2>::new(1.0, 0.0), Vector::<2>::zeros());
        l.change(5.0, &Mission::Constant { velocity: None, acceleration: Vector::<2>::new(0.0, 1.0) }).unwrap();
        assert_eq!(l.next_breakpoint(0.0), 5.0);
        assert_eq!(l.next_breakpoint(5.0), f64::INFINITY);
        let s = l.state(7.0);
        assert_eq!(s.x, Vector::<2>::new(7.0, 2.0));
        assert_eq!(s.v, Vector::<2>::new(1.0, 2.0));
        // A later change drops what was planned after it; an earlier one too.
        l.change(
            6.0,
            &Mission::Circle { center: Vector::<2>::new(6.0, 3.0), speed: 2.0, direction: Direction::default() },
        )
        .unwrap();
        assert_eq!(l.breakpoints().collect::<Vec<_>>(), vec![5.0, 6.0]);
        let at6 = l.state(6.0).x;
        assert_relative_eq!(at6, Vector::<2>::new(6.0, 0.5), epsilon = 1e-15);
        assert_relative_eq!((l.state(9.0).x - Vector::<2>::new(6.0, 3.0)).norm(), 2.5, max_relative = 1e-14);
        l.change(5.5, &Mission::Constant { velocity: Some(Vector::<2>::zeros()), acceleration: Vector::<2>::zeros() })
            .unwrap();
        assert_eq!(l.breakpoints().collect::<Vec<_>>(), vec![5.0, 5.5]);
        assert_relative_eq!(l.state(100.0).x, Vector::<2>::new(5.5, 0.125), epsilon = 1e-15);
        // A failed change leaves the leader as it was.
        let before = l.clone();
        assert!(l.change(8.0, &Mission::Lemniscate { size: -1.0, period: 1.0 }).is_err());
        assert_eq!(l, before);
    }
}
