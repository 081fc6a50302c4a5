//! # Obstacles
//!
//! MODEL.md §8 (the paper's §5.4). An obstacle has a centre `c`, a detection
//! radius `r_det` and a critical radius `r_crit` (`R ≤ r_crit < r_det` for a
//! body of radius `R`). Two readings (a **\[choice\]**, `obstacle_model`):
//!
//! - **rings** (default): φ_a's shape on the obstacle's own rings, with
//!   `z = ‖x_i − c‖_σ`, `z_c = ‖r_crit‖_σ`, `z_d = ‖r_det‖_σ`,
//!
//!   ```text
//!   φ_o'(z) = k_o ( 1/(z_d − z_c)² − 1/(z − z_c)² )   z_c < z < z_d,   0 for z ≥ z_d
//!   ```
//!
//!   and force `φ_o'(z) σ_ε(c − x_i)`: repulsive only, zero at the detection
//!   ring, a barrier at the critical ring (capped like the pair potential at
//!   `z_c + ε (z_d − z_c)`).
//! - **literal**: the paper's reuse of φ_a (unclipped) on the σ-norm of the
//!   distance to the surface, `‖ |x_i − c| − R ‖_σ`, acting only inside the
//!   detection ring, with gain `k_obstacle`.
//!
//! Obstacles are not in the energy J: static obstacles break its monotonicity.

use crate::math::Vector;
use crate::potential::PairPotential;
use crate::sigma::{sigma_grad, sigma_norm_of_length};

/// Which obstacle force (MODEL.md §8, a **\[choice\]**).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ObstacleModel {
    /// Barrier on the obstacle's own rings (default).
    #[default]
    Rings,
    /// The paper's φ_a on the distance to the surface, gated by the detection ring.
    Literal,
}

/// A point or round obstacle (circle in 2-D, sphere in 3-D).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle<const D: usize> {
    /// Centre `c`.
    pub center: Vector<D>,
    /// Body radius `R` (0 for a point).
    pub radius: f64,
    /// Detection radius `r_det` from the centre.
    pub detect: f64,
    /// Critical radius `r_crit` from the centre (`R ≤ r_crit < r_det`).
    pub critical: f64,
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
    /// Collision-cap fraction ε (as for the pair potential).
    pub cap_epsilon: f64,
    /// The pair potential reused by the literal model, with gain `k_obstacle`.
    pub literal: Option<PairPotential>,
}

impl<const D: usize> Obstacles<D> {
    /// No obstacles.
    pub fn none(sigma: f64) -> Self {
        Self { list: Vec::new(), model: ObstacleModel::Rings, k: 0.0, sigma, cap_epsilon: 0.01, literal: None }
    }

    /// The obstacle force on an agent at `x`, summed over all obstacles.
    #[inline]
    pub fn force(&self, x: &Vector<D>) -> Vector<D> {
        let mut f = Vector::<D>::zeros();
        for o in &self.list {
            let to_center = o.center - x;
            let dist = to_center.norm();
            if dist >= o.detect {
                continue;
            }
            let gain = match self.model {
                ObstacleModel::Rings => {
                    let z = sigma_norm_of_length(dist, self.sigma);
                    let zc = sigma_norm_of_length(o.critical, self.sigma);
                    let zd = sigma_norm_of_length(o.detect, self.sigma);
                    let z = z.max(zc + self.cap_epsilon * (zd - zc));
                    let a = 1.0 / (zd - zc);
                    let b = 1.0 / (z - zc);
                    self.k * (a * a - b * b)
                }
                ObstacleModel::Literal => {
                    let p = self.literal.as_ref().expect("literal obstacle model carries its potential");
                    p.action(sigma_norm_of_length((dist - o.radius).max(0.0), self.sigma))
                }
            };
            f += sigma_grad(&to_center, self.sigma) * gain;
        }
        f
    }

    /// The smallest clearance `|x − c| − r_crit` of a point over all obstacles
    /// (negative inside a critical ring), or infinity with no obstacles.
    pub fn clearance(&self, x: &Vector<D>) -> f64 {
        self.list.iter().map(|o| (o.center - x).norm() - o.critical).fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rings_force_is_repulsive_and_vanishes_at_the_detection_ring() {
        let obs = Obstacles {
            list: vec![Obstacle { center: Vector::<2>::zeros(), radius: 0.0, detect: 3.0, critical: 1.0 }],
            model: ObstacleModel::Rings,
            k: 10.0,
            sigma: 1.0,
            cap_epsilon: 0.01,
            literal: None,
        };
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
}
