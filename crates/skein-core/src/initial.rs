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

/// An upper bound on how many points with every pair at least `d` apart
/// fit in the box `[min, max]` (side lengths `L_k`):
///
/// - in 2-D, Oler's inequality for a convex region of area `A` and
///   perimeter `P`: `n ≤ 2A / (√3 d²) + P / (2d) + 1` (exact for a
///   segment, asymptotically the hexagonal packing);
/// - in 3-D, the balls of radius `d/2` around the points are disjoint and
///   lie in the box grown by `d/2` on every side: `n ≤ Π(L_k + d) / (π d³ / 6)`.
///
/// A count above it cannot be placed by any method.
pub fn max_spaced_points<const D: usize>(min: &Vector<D>, max: &Vector<D>, d: f64) -> f64 {
    let side = |k: usize| (max[k] - min[k]).max(0.0);
    match D {
        2 => {
            let (a, b) = (side(0), side(1));
            2.0 * a * b / (3f64.sqrt() * d * d) + (a + b) / d + 1.0
        }
        _ => (0..D).map(|k| side(k) + d).product::<f64>() / (std::f64::consts::PI / 6.0 * d.powi(D as i32)),
    }
}

/// `n` points uniform in the box `[min, max)` with every pair at least
/// `min_spacing` apart, by dart throwing (random sequential adsorption):
/// candidates are drawn one after another and kept when no kept point is
/// closer; a grid of cells at least `min_spacing` wide makes each test O(1)
/// and the whole draw O(n).
/// `None` when `100·n + 1000` candidates in all are not enough
/// (the box is too small for that spacing; random packings jam near 55 %
/// area coverage in 2-D), or as soon as the rate of the last block of
/// candidates, kept up to the end of the budget, would place too few: the
/// free area only shrinks, so the rate only falls.
pub fn spaced_points<const D: usize>(
    rng: &mut Uniform,
    n: usize,
    min: &Vector<D>,
    max: &Vector<D>,
    min_spacing: f64,
) -> Option<Vec<Vector<D>>> {
    throw_darts(rng, n, min, max, min_spacing).0
}

/// [`spaced_points`] and the number of candidates it drew.
fn throw_darts<const D: usize>(
    rng: &mut Uniform,
    n: usize,
    min: &Vector<D>,
    max: &Vector<D>,
    min_spacing: f64,
) -> (Option<Vec<Vector<D>>>, usize) {
    let mut grid = DartGrid::new(min, max, min_spacing, n);
    let mut points: Vec<Vector<D>> = Vec::with_capacity(n);
    let budget = 100 * n + 1000;
    let block = n.max(10_000);
    let mut kept_at_block_start = 0;
    let r2 = min_spacing * min_spacing;
    let mut tried = 0;
    while tried < budget && points.len() < n {
        if tried > 0 && tried % block == 0 {
            let rate = (points.len() - kept_at_block_start) as f64 / block as f64;
            if rate * ((budget - tried) as f64) < (n - points.len()) as f64 {
                return (None, tried);
            }
            kept_at_block_start = points.len();
        }
        tried += 1;
        let p = rng.in_box(min, max);
        let cell = grid.cell_of(&p);
        if grid.is_free(&points, &p, cell, r2) {
            grid.insert(cell, points.len());
            points.push(p);
        }
    }
    ((points.len() == n).then_some(points), tried)
}

/// The kept points of [`throw_darts`] by cell: a dense grid of cells at
/// least `min_spacing` wide over the box (so every point closer than that
/// to a candidate is in the 3^D cells around the candidate's), each cell a
/// linked list of point indices. Cells are widened until there are at
/// most `4n + 1024` of them, so the grid's memory is O(n) whatever the box.
struct DartGrid<const D: usize> {
    min: Vector<D>,
    width: f64,
    cells: [usize; D],
    /// First point of each cell, `NONE` for an empty one.
    head: Vec<u32>,
    /// The next point in the same cell, by point index.
    next: Vec<u32>,
}

const NONE: u32 = u32::MAX;

impl<const D: usize> DartGrid<D> {
    fn new(min: &Vector<D>, max: &Vector<D>, min_spacing: f64, n: usize) -> Self {
        let cap = (4 * n + 1024) as f64;
        let count = |w: f64| -> [usize; D] {
            std::array::from_fn(|k| {
                let m = ((max[k] - min[k]) / w).ceil();
                if m.is_finite() && m >= 1.0 { m as usize } else { 1 }
            })
        };
        let mut width = min_spacing;
        while count(width).iter().map(|&m| m as f64).product::<f64>() > cap {
            width *= 2.0;
        }
        let cells = count(width);
        Self { min: *min, width, cells, head: vec![NONE; cells.iter().product()], next: Vec::with_capacity(n) }
    }

    /// The cell of `p`, per axis.
    fn cell_of(&self, p: &Vector<D>) -> [usize; D] {
        std::array::from_fn(|k| {
            let c = ((p[k] - self.min[k]) / self.width).floor();
            if c >= 0.0 { (c as usize).min(self.cells[k] - 1) } else { 0 }
        })
    }

    /// Whether no kept point is closer than `√r2` to `p` (in cell `cell`).
    fn is_free(&self, points: &[Vector<D>], p: &Vector<D>, cell: [usize; D], r2: f64) -> bool {
        let mut offset = [0usize; D];
        loop {
            // The cell at `cell + offset − 1` on every axis (below 0 wraps
            // to a huge index), if inside the grid.
            let near: [usize; D] = std::array::from_fn(|k| (cell[k] + offset[k]).wrapping_sub(1));
            if near.iter().zip(&self.cells).all(|(c, m)| c < m) {
                let mut q = self.head[self.index(near)];
                while q != NONE {
                    if (points[q as usize] - p).norm_squared() < r2 {
                        return false;
                    }
                    q = self.next[q as usize];
                }
            }
            let mut k = 0;
            loop {
                if k == D {
                    return true;
                }
                if offset[k] < 2 {
                    offset[k] += 1;
                    break;
                }
                offset[k] = 0;
                k += 1;
            }
        }
    }

    /// Adds point `i` (the next index) to `cell`.
    fn insert(&mut self, cell: [usize; D], i: usize) {
        let index = self.index(cell);
        self.next.push(self.head[index]);
        self.head[index] = i as u32;
    }

    /// The flat index of a cell inside the grid (first axis fastest).
    fn index(&self, cell: [usize; D]) -> usize {
        (0..D).rev().fold(0, |index, k| index * self.cells[k] + cell[k])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_packing_bound_holds_for_known_packings_and_is_tight_on_a_segment() {
        let o2 = Vector::<2>::zeros();
        // A segment of length 10 holds 11 points 1 apart, and no more.
        assert_eq!(max_spaced_points(&o2, &Vector::<2>::new(10.0, 0.0), 1.0), 11.0);
        // A square grid of 11 × 11 points 1 apart fits in [0, 10]²; the
        // hexagonal packing holds about 2/√3 per unit area.
        let square = max_spaced_points(&o2, &Vector::<2>::new(10.0, 10.0), 1.0);
        assert!(square >= 121.0 && square < 2.0 * 100.0 / 3f64.sqrt() + 21.0 + 1e-9, "{square}");
        // 3-D: a cubic grid of 11³ points 1 apart in [0, 10]³.
        let o3 = Vector::<3>::zeros();
        assert!(max_spaced_points(&o3, &Vector::<3>::from_element(10.0), 1.0) >= 1331.0);
        // Dart throwing never places more than the bound allows.
        let hi = Vector::<2>::new(3.0, 2.0);
        let bound = max_spaced_points(&o2, &hi, 1.0).floor() as usize;
        assert!(spaced_points(&mut Uniform::new(1), bound + 1, &o2, &hi, 1.0).is_none());
    }

    #[test]
    fn dart_throwing_gives_up_early_once_its_rate_cannot_finish() {
        // 9 000 points 1 apart in a 100 × 100 square: below the packing
        // bound (≈ 11 748) but above random jamming (0.547 of the area,
        // ≈ 7 100 disks of diameter 1 in 101²).
        let (lo, hi) = (Vector::<2>::zeros(), Vector::<2>::new(100.0, 100.0));
        assert!(max_spaced_points(&lo, &hi, 1.0) > 9_000.0);
        let (points, tried) = throw_darts(&mut Uniform::new(3), 9_000, &lo, &hi, 1.0);
        assert!(points.is_none());
        assert!(tried < 100 * 9_000 / 4, "gave up after {tried} candidates");
        // What fits is placed, every pair at least 1 apart.
        let x = spaced_points(&mut Uniform::new(3), 4_000, &lo, &hi, 1.0).expect("4 000 fit");
        assert!(x.iter().enumerate().all(|(i, p)| x[..i].iter().all(|q| (p - q).norm() >= 1.0)));
    }

    /// The brute-force rule the grid must reproduce: each candidate of the
    /// stream is kept when every kept point is at least `d` away.
    fn darts_by_all_pairs<const D: usize>(
        seed: u64,
        n: usize,
        lo: &Vector<D>,
        hi: &Vector<D>,
        d: f64,
    ) -> Vec<Vector<D>> {
        let mut u = Uniform::new(seed);
        let mut kept: Vec<Vector<D>> = Vec::new();
        while kept.len() < n {
            let p = u.in_box(lo, hi);
            if kept.iter().all(|q| (q - p).norm_squared() >= d * d) {
                kept.push(p);
            }
        }
        kept
    }

    #[test]
    fn the_grid_keeps_exactly_the_candidates_that_all_pairs_keeps() {
        // A square, a box with its origin away from 0, a thin strip (one
        // row of cells, widened), a segment (zero height) and a 3-D box.
        let cases2: [(Vector<2>, Vector<2>, usize, f64); 4] = [
            (Vector::<2>::zeros(), Vector::<2>::repeat(30.0), 600, 0.7),
            (Vector::<2>::new(-13.5, 7.25), Vector::<2>::new(-1.0, 19.0), 120, 0.9),
            (Vector::<2>::new(0.0, 0.0), Vector::<2>::new(5000.0, 0.3), 800, 1.0),
            (Vector::<2>::new(0.0, 2.0), Vector::<2>::new(400.0, 2.0), 150, 1.5),
        ];
        for (seed, (lo, hi, n, d)) in cases2.iter().enumerate() {
            let grid = spaced_points(&mut Uniform::new(seed as u64), *n, lo, hi, *d).expect("fits");
            assert_eq!(grid, darts_by_all_pairs(seed as u64, *n, lo, hi, *d), "case {seed}");
        }
        let (lo, hi) = (Vector::<3>::new(1.0, -2.0, 0.0), Vector::<3>::new(9.0, 6.0, 3.0));
        let grid = spaced_points(&mut Uniform::new(9), 300, &lo, &hi, 0.8).expect("fits");
        assert_eq!(grid, darts_by_all_pairs(9, 300, &lo, &hi, 0.8));
    }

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
