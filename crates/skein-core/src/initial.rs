//! # Initial conditions
//!
//! Random initial positions and velocities drawn uniformly from boxes with a
//! seeded, portable generator (ChaCha8): the same seed gives the same numbers
//! on every machine. A uniform number is `(u64 >> 11) · 2⁻⁵³ ∈ [0, 1)`,
//! scaled to `[min, max)` component by component, so the stream does not
//! depend on any library's distribution code.

use crate::math::Vector;
use rand_chacha::ChaCha8Rng;
use rand_core::{RngCore, SeedableRng};

/// A seeded, portable source of uniform numbers.
#[derive(Debug, Clone)]
pub struct Uniform {
    rng: ChaCha8Rng,
}

impl Uniform {
    /// A generator from a 64-bit seed.
    pub fn new(seed: u64) -> Self {
        Self { rng: ChaCha8Rng::seed_from_u64(seed) }
    }

    /// A uniform number in `[0, 1)` with 53 random bits.
    pub fn unit(&mut self) -> f64 {
        (self.rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A point uniform in the box `[min, max)`, drawn component by component.
    pub fn in_box<const D: usize>(&mut self, min: &Vector<D>, max: &Vector<D>) -> Vector<D> {
        Vector::<D>::from_fn(|k, _| min[k] + (max[k] - min[k]) * self.unit())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_inside_the_box() {
        let (lo, hi) = (Vector::<2>::new(0.0, -1.0), Vector::<2>::new(20.0, 1.0));
        let mut a = Uniform::new(7);
        let mut b = Uniform::new(7);
        for _ in 0..1000 {
            let p = a.in_box(&lo, &hi);
            assert_eq!(p, b.in_box(&lo, &hi));
            assert!(p[0] >= 0.0 && p[0] < 20.0 && p[1] >= -1.0 && p[1] < 1.0);
        }
        assert_ne!(Uniform::new(1).unit(), Uniform::new(2).unit());
    }

    #[test]
    fn the_mean_is_one_half() {
        let mut u = Uniform::new(3);
        let n = 100_000;
        let mean = (0..n).map(|_| u.unit()).sum::<f64>() / n as f64;
        // Standard error 1/sqrt(12 n) ≈ 9e-4.
        assert!((mean - 0.5).abs() < 5e-3, "{mean}");
    }
}
