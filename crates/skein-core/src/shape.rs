//! # Formation shapes
//!
//! Besides the paper's lattice (one spacing `d_a` for every pair, the
//! attraction of φ_a, docs/model.md §6), an alliance can fly a **shape**: each
//! member `i` has a slot `p_i` relative to the alliance's anchor
//! `x_l + c_a`, and the control law ([`crate::control`]) pulls every
//! communication edge `i–j` inside the alliance towards the displacement
//! `p_j − p_i` with the potential `½ k_f |x_j − x_i − (p_j − p_i)|²`,
//! while the repulsive part of φ_a keeps acting between every pair. The
//! AA's leader term pulls it to `x_l + c_a + p_AA`, so the whole shape
//! sits on its anchor. The sum of these potentials is part of the energy J
//! ([`crate::energy`]), so with constant slots J still never increases.
//!
//! Slots are given in the **formation frame**: `x` forward (along the
//! leader's velocity), `y` to its left, `z` up (3-D). That frame is fixed at
//! the leader's initial heading ([`SlotFrame::World`], default) or turns with
//! the leader's current heading ([`SlotFrame::Heading`]; J may then rise
//! while the leader turns, as docs/model.md §2 says of turning offsets).
//!
//! The predefined shapes, for `n` members at spacing `d` (the AA takes slot
//! 0, the anchor itself; the others follow in member order):
//!
//! - `line` (abreast): `(0, s_k d)` with `s = 0, +1, −1, +2, −2, …`;
//! - `column`: `(−k d, 0)`, the AA in front;
//! - `wedge` (a V pointing forward, half-angle `α`, default 45°): the AA at
//!   the tip, member `k` at `r = ⌈k/2⌉` steps along the left (odd `k`) or
//!   right (even `k`) arm, `(−r d cos α, ±r d sin α)`;
//! - `diamond`: the square lattice of side `d` turned by 45°, a corner
//!   forward, filled diagonal by diagonal (four members make the diamond);
//! - `circle`: the regular `n`-gon of side `d`, radius `d / (2 sin(π/n))`,
//!   the AA at its front point;
//! - `custom`: one slot per member, in member order, as given.
//!
//! Slots of members closer together than `d_a` fight the repulsive part of
//! φ_a; [`min_slot_distance`] lets a caller check that.

use crate::error::ModelError;
use crate::math::Vector;

/// Which shape an alliance flies.
#[derive(Debug, Clone, PartialEq)]
pub enum ShapeKind<const D: usize> {
    /// The paper's lattice: φ_a between every pair, no slots (default).
    Lattice,
    /// Side by side, across the direction of flight.
    Line,
    /// One behind another.
    Column,
    /// A V pointing forward with the given half-angle (radians).
    Wedge {
        /// Half-angle `α` between each arm and the backward axis.
        half_angle: f64,
    },
    /// The 45°-turned square lattice, a corner forward.
    Diamond,
    /// The regular polygon of side `d`.
    Circle,
    /// One slot per member, in member order, in the formation frame.
    Custom(Vec<Vector<D>>),
}

/// Default half-angle of the wedge: 45°.
pub const DEFAULT_WEDGE_HALF_ANGLE: f64 = std::f64::consts::FRAC_PI_4;

/// Whether slots turn with the leader (a **\[choice\]**).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SlotFrame {
    /// Fixed at the leader's initial heading (default).
    #[default]
    World,
    /// Turning with the leader's current heading.
    Heading,
}

impl<const D: usize> ShapeKind<D> {
    /// The slots of `members` (the AA among them) at spacing `d`, in member
    /// order, in the formation frame; `None` for the lattice.
    pub fn slots(&self, members: &[usize], aa: usize, d: f64) -> Result<Option<Vec<Vector<D>>>, ModelError> {
        let n = members.len();
        if !(d.is_finite() && d > 0.0) {
            return Err(ModelError::OutOfRange { name: "shape spacing", value: d, expected: "finite and > 0" });
        }
        let planar = |f: f64, l: f64| {
            let mut p = Vector::<D>::zeros();
            p[0] = f;
            p[1] = l;
            p
        };
        let ordered: Vec<Vector<D>> = match self {
            ShapeKind::Lattice => return Ok(None),
            ShapeKind::Custom(slots) => {
                if slots.len() != n {
                    return Err(ModelError::Structure(format!(
                        "a custom shape needs one slot per member: {n} members, {} slots",
                        slots.len()
                    )));
                }
                return Ok(Some(slots.clone()));
            }
            ShapeKind::Line => (0..n)
                .map(|k| {
                    let r = k.div_ceil(2) as f64;
                    planar(0.0, if k % 2 == 1 { r * d } else { -r * d })
                })
                .collect(),
            ShapeKind::Column => (0..n).map(|k| planar(-(k as f64) * d, 0.0)).collect(),
            ShapeKind::Wedge { half_angle } => {
                if !(half_angle.is_finite() && *half_angle > 0.0 && *half_angle < std::f64::consts::FRAC_PI_2) {
                    return Err(ModelError::OutOfRange {
                        name: "wedge half-angle",
                        value: half_angle.to_degrees(),
                        expected: "between 0 and 90 degrees",
                    });
                }
                let (s, c) = half_angle.sin_cos();
                (0..n)
                    .map(|k| {
                        let r = k.div_ceil(2) as f64;
                        planar(-r * d * c, if k % 2 == 1 { r * d * s } else { -r * d * s })
                    })
                    .collect()
            }
            ShapeKind::Diamond => {
                // Lattice points (a, b) ≥ 0 of the square grid, filled by
                // diagonal a + b, then by a; turned 45° with (0, 0) forward.
                let side = (n as f64).sqrt().ceil() as usize;
                let mut pts: Vec<(usize, usize)> = (0..side).flat_map(|a| (0..side).map(move |b| (a, b))).collect();
                pts.sort_by_key(|&(a, b)| (a + b, a));
                let h = d / std::f64::consts::SQRT_2;
                pts.iter().take(n).map(|&(a, b)| planar(-((a + b) as f64) * h, (a as f64 - b as f64) * h)).collect()
            }
            ShapeKind::Circle => {
                if n < 2 {
                    vec![planar(0.0, 0.0); n]
                } else {
                    let radius = d / (2.0 * (std::f64::consts::PI / n as f64).sin());
                    (0..n)
                        .map(|k| {
                            let a = 2.0 * std::f64::consts::PI * k as f64 / n as f64;
                            planar(radius * (a.cos() - 1.0), radius * a.sin())
                        })
                        .collect()
                }
            }
        };
        // Slot 0 goes to the AA, the rest to the others in member order.
        let mut slots = vec![Vector::<D>::zeros(); n];
        let mut next = 1;
        for (k, &m) in members.iter().enumerate() {
            if m == aa {
                slots[k] = ordered[0];
            } else {
                slots[k] = ordered[next];
                next += 1;
            }
        }
        Ok(Some(slots))
    }
}

/// The smallest distance between two slots (infinity for fewer than two).
pub fn min_slot_distance<const D: usize>(slots: &[Vector<D>]) -> f64 {
    let mut best = f64::INFINITY;
    for (k, a) in slots.iter().enumerate() {
        for b in &slots[k + 1..] {
            best = best.min((a - b).norm());
        }
    }
    best
}

/// The rotation from the formation frame to the world frame for a leader
/// heading `(cos θ, sin θ)` in the horizontal plane: `(f, l, u) ↦
/// (f cos θ − l sin θ, f sin θ + l cos θ, u)`.
#[inline(always)]
pub fn to_world<const D: usize>(p: &Vector<D>, cos: f64, sin: f64) -> Vector<D> {
    let mut w = *p;
    w[0] = p[0] * cos - p[1] * sin;
    w[1] = p[0] * sin + p[1] * cos;
    w
}

/// `(cos θ, sin θ)` of the horizontal heading of a velocity, `(1, 0)` when
/// it has no horizontal part.
#[inline]
pub fn heading<const D: usize>(v: &Vector<D>) -> (f64, f64) {
    let h = v[0].hypot(v[1]);
    if h > 0.0 { (v[0] / h, v[1] / h) } else { (1.0, 0.0) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn slots(kind: ShapeKind<2>, n: usize) -> Vec<Vector<2>> {
        let members: Vec<usize> = (0..n).collect();
        kind.slots(&members, 0, 1.0).unwrap().unwrap()
    }

    #[test]
    fn diamond_of_four_is_a_turned_unit_square() {
        let s = slots(ShapeKind::Diamond, 4);
        let h = 0.5f64.sqrt();
        let expected = [(0.0, 0.0), (-h, -h), (-h, h), (-2.0 * h, 0.0)];
        for (p, (f, l)) in s.iter().zip(expected) {
            assert_relative_eq!(p[0], f, epsilon = 1e-15);
            assert_relative_eq!(p[1], l, epsilon = 1e-15);
        }
        assert_relative_eq!(min_slot_distance(&s), 1.0, epsilon = 1e-15);
    }

    #[test]
    fn every_shape_keeps_neighbours_at_the_spacing() {
        for kind in [
            ShapeKind::Line,
            ShapeKind::Column,
            ShapeKind::Wedge { half_angle: DEFAULT_WEDGE_HALF_ANGLE },
            ShapeKind::Diamond,
            ShapeKind::Circle,
        ] {
            for n in [2, 3, 4, 5, 9] {
                let s = slots(kind.clone(), n);
                assert_eq!(s[0], Vector::<2>::zeros(), "{kind:?}: the AA sits on the anchor");
                assert_relative_eq!(min_slot_distance(&s), 1.0, epsilon = 1e-12);
            }
        }
        // The circle: the regular polygon of side 1.
        let s = slots(ShapeKind::Circle, 6);
        assert_relative_eq!((s[1] - s[0]).norm(), 1.0, epsilon = 1e-12);
        assert_relative_eq!((s[3] - s[0]).norm(), 2.0, epsilon = 1e-12);
    }

    #[test]
    fn the_aa_gets_slot_zero_wherever_it_is_listed() {
        let s = ShapeKind::<2>::Column.slots(&[4, 7, 9], 9, 2.0).unwrap().unwrap();
        assert_eq!(s, vec![Vector::<2>::new(-2.0, 0.0), Vector::<2>::new(-4.0, 0.0), Vector::<2>::new(0.0, 0.0)]);
        assert!(ShapeKind::<2>::Lattice.slots(&[1], 1, 1.0).unwrap().is_none());
        assert!(ShapeKind::<2>::Custom(vec![Vector::zeros()]).slots(&[1, 2], 1, 1.0).is_err());
        assert!(ShapeKind::<2>::Wedge { half_angle: 2.0 }.slots(&[1, 2], 1, 1.0).is_err());
    }

    #[test]
    fn frame_rotation_turns_forward_onto_the_heading() {
        let (c, s) = heading(&Vector::<3>::new(0.0, 2.0, 5.0));
        let w = to_world(&Vector::<3>::new(1.0, 0.0, 3.0), c, s);
        assert_relative_eq!(w, Vector::<3>::new(0.0, 1.0, 3.0), epsilon = 1e-15);
        assert_eq!(heading(&Vector::<2>::zeros()), (1.0, 0.0));
    }
}
