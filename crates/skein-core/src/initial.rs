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

/// `n` points uniform in the box `[min, max)` with every pair at least
/// `min_spacing` apart, by dart throwing (random sequential adsorption):
/// candidates are drawn one after another and kept when no kept point is
/// closer; a hash grid of cells `min_spacing` wide makes each test O(1).
/// `None` when `100·n + 1000` candidates in all are not enough
/// (the box is too small for that spacing; random packings jam near 55 %
/// area coverage in 2-D).
pub fn spaced_points<const D: usize>(
    rng: &mut Uniform,
    n: usize,
    min: &Vector<D>,
    max: &Vector<D>,
    min_spacing: f64,
) -> Option<Vec<Vector<D>>> {
    use std::collections::HashMap;
    let mut cells: HashMap<[i64; D], Vec<u32>> = HashMap::with_capacity(n);
    let mut points: Vec<Vector<D>> = Vec::with_capacity(n);
    let cell_of = |p: &Vector<D>| -> [i64; D] { std::array::from_fn(|k| (p[k] / min_spacing).floor() as i64) };
    let budget = 100 * n + 1000;
    let r2 = min_spacing * min_spacing;
    for _ in 0..budget {
        if points.len() == n {
            break;
        }
        let p = rng.in_box(min, max);
        let c = cell_of(&p);
        let mut free = true;
        let mut offset = [-1i64; D];
        'search: loop {
            let key: [i64; D] = std::array::from_fn(|k| c[k].saturating_add(offset[k]));
            if let Some(list) = cells.get(&key) {
                for &q in list {
                    if (points[q as usize] - p).norm_squared() < r2 {
                        free = false;
                        break 'search;
                    }
                }
            }
            let mut k = 0;
            loop {
                if k == D {
                    break 'search;
                }
                if offset[k] < 1 {
                    offset[k] += 1;
                    break;
                }
                offset[k] = -1;
                k += 1;
            }
        }
        if free {
            cells.entry(c).or_default().push(points.len() as u32);
            points.push(p);
        }
    }
    (points.len() == n).then_some(points)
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
    fn spaced_points_keep_their_spacing() {
        let mut u = Uniform::new(5);
        let (lo, hi) = (Vector::<2>::zeros(), Vector::<2>::repeat(30.0));
        let p = spaced_points(&mut u, 900, &lo, &hi, 0.6).unwrap();
        assert_eq!(p.len(), 900);
        let mut min = f64::INFINITY;
        for i in 0..p.len() {
            assert!(p[i][0] >= 0.0 && p[i][0] < 30.0);
            for j in i + 1..p.len() {
                min = min.min((p[i] - p[j]).norm());
            }
        }
        assert!(min >= 0.6, "{min}");
        // Same seed, same points; an impossible packing is refused.
        assert_eq!(spaced_points(&mut Uniform::new(5), 900, &lo, &hi, 0.6).unwrap(), p);
        assert!(spaced_points(&mut Uniform::new(5), 10_000, &lo, &hi, 0.6).is_none());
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
