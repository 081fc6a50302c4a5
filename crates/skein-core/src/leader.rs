//! # Virtual leader
//!
//! MODEL.md §3: the virtual leader is a reference point with second-order
//! motion `ẋ_l = v_l, v̇_l = u_l`. With constant `u_l` its motion is known in
//! closed form, so it is not part of the integrated state:
//!
//! ```text
//! x_l(t) = x_l(0) + v_l(0) t + ½ u_l t²,   v_l(t) = v_l(0) + u_l t
//! ```

use crate::math::Vector;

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

/// The virtual leader's motion: constant acceleration from its initial state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Leader<const D: usize> {
    /// `x_l(0)`.
    pub x0: Vector<D>,
    /// `v_l(0)`.
    pub v0: Vector<D>,
    /// Constant `u_l`.
    pub u: Vector<D>,
}

impl<const D: usize> Leader<D> {
    /// The leader's state at time `t`.
    #[inline]
    pub fn state(&self, t: f64) -> LeaderState<D> {
        LeaderState { x: self.x0 + self.v0 * t + self.u * (0.5 * t * t), v: self.v0 + self.u * t, u: self.u }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_acceleration_motion() {
        let l =
            Leader { x0: Vector::<2>::new(1.0, 2.0), v0: Vector::<2>::new(1.0, -1.0), u: Vector::<2>::new(0.5, 0.0) };
        let s = l.state(2.0);
        assert_eq!(s.x, Vector::<2>::new(1.0 + 2.0 + 1.0, 2.0 - 2.0));
        assert_eq!(s.v, Vector::<2>::new(2.0, -1.0));
    }
}
