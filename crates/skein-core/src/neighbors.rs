//! # Neighbour search
//!
//! Fixed-radius neighbour queries in O(N): a uniform cell grid whose cells
//! are at least the cut-off radius wide, so the neighbours of an agent lie in
//! its own cell and the `3^D` cells around it. Agents are counting-sorted by
//! cell into one flat array (CSR: `cell_start`, `order`); within a cell they
//! keep ascending index order, and cells are visited in a fixed order, so a
//! query returns the same candidates in the same order for the same
//! positions — sums over them are deterministic.
//!
//! The grid spans the bounding box of the agents. If that box would need
//! more than `4N + 64` cells (a swarm spread far apart), the cells are made
//! wider: still correct, just more candidates per query. Non-finite positions
//! put everything into one cell (the integrator rejects such a state; the
//! query must merely not panic).
//!
//! ## References
//! - M. P. Allen, D. J. Tildesley, *Computer Simulation of Liquids*, 2nd ed.,
//!   Oxford 2017, §5.3 (cell lists), doi:10.1093/oso/9780198803195.001.0001.

use crate::math::vector_at;

/// A uniform cell grid over `N` points in `R^D`.
#[derive(Debug, Clone)]
pub struct CellGrid<const D: usize> {
    cell: f64,
    origin: [f64; D],
    dims: [usize; D],
    cell_start: Vec<u32>,
    order: Vec<u32>,
    cell_of: Vec<u32>,
    /// Positions in cell order (`order[k]`'s position at `pos[k·D..]`), so
    /// that a query streams contiguous memory.
    pos: Vec<f64>,
    /// A caller's tag per point (an alliance id), in cell order.
    tag: Vec<u32>,
}

impl<const D: usize> Default for CellGrid<D> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const D: usize> CellGrid<D> {
    /// An empty grid; [`CellGrid::rebuild`] fills it.
    pub fn new() -> Self {
        Self {
            cell: 1.0,
            origin: [0.0; D],
            dims: [1; D],
            cell_start: Vec::new(),
            order: Vec::new(),
            cell_of: Vec::new(),
            pos: Vec::new(),
            tag: Vec::new(),
        }
    }

    /// Sorts the `n` points of the flat slice `x` (`n·D` numbers) into cells
    /// at least `cutoff` wide. Allocates only when `n` or the cell count grows.
    pub fn rebuild(&mut self, x: &[f64], n: usize, cutoff: f64) {
        self.rebuild_tagged(x, n, cutoff, |_| 0);
    }

    /// [`CellGrid::rebuild`], keeping `tag(i)` of every point beside its
    /// sorted position ([`CellGrid::sorted`] returns it).
    pub fn rebuild_tagged(&mut self, x: &[f64], n: usize, cutoff: f64, tag: impl Fn(usize) -> u32) {
        let mut lo = [f64::INFINITY; D];
        let mut hi = [f64::NEG_INFINITY; D];
        for i in 0..n {
            for k in 0..D {
                let c = x[i * D + k];
                lo[k] = lo[k].min(c);
                hi[k] = hi[k].max(c);
            }
        }
        let finite = n > 0 && (0..D).all(|k| (hi[k] - lo[k]).is_finite()) && cutoff.is_finite() && cutoff > 0.0;
        self.origin = if finite { lo } else { [0.0; D] };
        let max_cells = (4 * n + 64) as f64;
        let mut cell = if finite { cutoff } else { f64::INFINITY };
        loop {
            let mut total = 1.0;
            for k in 0..D {
                let d = if finite { ((hi[k] - lo[k]) / cell).floor() + 1.0 } else { 1.0 };
                // NaN (an infinite cell over an infinite extent) means one cell.
                let d = if d >= 1.0 { d } else { 1.0 };
                self.dims[k] = d as usize;
                total *= d;
            }
            if total <= max_cells {
                break;
            }
            cell *= (total / max_cells).powf(1.0 / D as f64) * 1.0001;
        }
        self.cell = cell;
        let cells: usize = self.dims.iter().product();
        self.cell_start.clear();
        self.cell_start.resize(cells + 1, 0);
        self.cell_of.resize(n, 0);
        for i in 0..n {
            let c = self.linear(&self.coords(x, i));
            self.cell_of[i] = c as u32;
            self.cell_start[c + 1] += 1;
        }
        for c in 0..cells {
            self.cell_start[c + 1] += self.cell_start[c];
        }
        self.order.resize(n, 0);
        // Fill each cell from its start, agents in ascending order (stable).
        let mut fill = std::mem::take(&mut self.cell_start);
        for i in 0..n {
            let c = self.cell_of[i] as usize;
            self.order[fill[c] as usize] = i as u32;
            fill[c] += 1;
        }
        // `fill[c]` is now the end of cell c = the start of cell c + 1.
        fill.rotate_right(1);
        fill[0] = 0;
        self.cell_start = fill;
        self.pos.resize(n * D, 0.0);
        self.tag.resize(n, 0);
        for (k, &i) in self.order.iter().enumerate() {
            let i = i as usize;
            self.pos[k * D..(k + 1) * D].copy_from_slice(&x[i * D..(i + 1) * D]);
            self.tag[k] = tag(i);
        }
    }

    /// The point at sorted index `k`: its index, position and tag.
    #[inline(always)]
    pub fn sorted(&self, k: usize) -> (usize, crate::math::Vector<D>, u32) {
        (self.order[k] as usize, vector_at::<D>(&self.pos, k), self.tag[k])
    }

    /// The sorted indices `k` of every point in the `3^D` cells around the
    /// point at `x_i` (a superset of those within the cut-off, the point
    /// itself included): the rows of 3 cells along the first axis are
    /// contiguous, visited in a fixed order.
    #[inline]
    pub fn sorted_candidates(&self, x_i: &[f64]) -> impl Iterator<Item = usize> + '_ {
        let c = self.coords(x_i, 0);
        let mut lo = [0usize; D];
        let mut hi = [0usize; D];
        for k in 0..D {
            lo[k] = c[k].saturating_sub(1);
            hi[k] = (c[k] + 1).min(self.dims[k] - 1);
        }
        // One contiguous range per combination of the other coordinates.
        let mut rows: [std::ops::Range<usize>; 9] = std::array::from_fn(|_| 0..0);
        let mut count = 0;
        let mut cur = lo;
        loop {
            cur[0] = lo[0];
            let first = self.linear(&cur);
            cur[0] = hi[0];
            let last = self.linear(&cur);
            rows[count] = self.cell_start[first] as usize..self.cell_start[last + 1] as usize;
            count += 1;
            let mut k = 1;
            loop {
                if k >= D {
                    return rows.into_iter().take(count).flatten();
                }
                if cur[k] < hi[k] {
                    cur[k] += 1;
                    break;
                }
                cur[k] = lo[k];
                k += 1;
            }
        }
    }

    /// Cell width in use (at least the cut-off).
    pub fn cell_width(&self) -> f64 {
        self.cell
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        self.cell_start.len().saturating_sub(1)
    }

    /// Integer cell coordinates of point `i`, clamped into the grid.
    #[inline(always)]
    fn coords(&self, x: &[f64], i: usize) -> [usize; D] {
        let mut c = [0usize; D];
        for k in 0..D {
            let f = ((x[i * D + k] - self.origin[k]) / self.cell).floor();
            // `as` saturates (NaN → 0); the clamp keeps rounding at the top edge inside.
            c[k] = (f.max(0.0) as usize).min(self.dims[k] - 1);
        }
        c
    }

    #[inline(always)]
    fn linear(&self, c: &[usize; D]) -> usize {
        let mut idx = 0;
        for k in (0..D).rev() {
            idx = idx * self.dims[k] + c[k];
        }
        idx
    }

    /// Every point `j ≠ i` in the `3^D` cells around point `i` (a superset
    /// of those within the cut-off), in the fixed order of
    /// [`CellGrid::sorted_candidates`].
    #[inline]
    pub fn candidates<'a>(&'a self, x: &'a [f64], i: usize) -> impl Iterator<Item = usize> + 'a {
        self.sorted_candidates(&x[i * D..(i + 1) * D]).map(|k| self.order[k] as usize).filter(move |&j| j != i)
    }

    /// Calls `f(j, |x_j − x_i|²)` for every `j ≠ i` with `|x_j − x_i| < cutoff`
    /// (`cutoff` at most the one the grid was built for).
    #[inline]
    pub fn for_each_within(&self, x: &[f64], i: usize, cutoff: f64, mut f: impl FnMut(usize, f64)) {
        let xi = vector_at::<D>(x, i);
        let r2 = cutoff * cutoff;
        for j in self.candidates(x, i) {
            let d2 = (vector_at::<D>(x, j) - xi).norm_squared();
            if d2 < r2 {
                f(j, d2);
            }
        }
    }

    /// Bytes held by the grid's arrays.
    pub fn bytes(&self) -> usize {
        4 * (self.cell_start.capacity() + self.order.capacity() + self.cell_of.capacity() + self.tag.capacity())
            + 8 * self.pos.capacity()
    }
}

/// Every unordered pair `(i, j)`, `i < j`, closer than `cutoff`, ascending,
/// by the grid (`grid` is rebuilt).
pub fn pairs_within<const D: usize>(grid: &mut CellGrid<D>, x: &[f64], n: usize, cutoff: f64) -> Vec<[u32; 2]> {
    let mut out = Vec::new();
    pairs_within_into(grid, x, n, cutoff, &mut out);
    out
}

/// [`pairs_within`] into a reused vector (cleared first).
pub fn pairs_within_into<const D: usize>(
    grid: &mut CellGrid<D>,
    x: &[f64],
    n: usize,
    cutoff: f64,
    out: &mut Vec<[u32; 2]>,
) {
    grid.rebuild(x, n, cutoff);
    out.clear();
    let grid = &*grid;
    let partners = |i: usize| {
        let mut p: Vec<[u32; 2]> = Vec::new();
        grid.for_each_within(x, i, cutoff, |j, _| {
            if j > i {
                p.push([i as u32, j as u32]);
            }
        });
        p.sort_unstable();
        p
    };
    #[cfg(feature = "parallel")]
    if n >= crate::model::PARALLEL_MIN_AGENTS {
        use rayon::prelude::*;
        // Order-preserving collect: the same list for any number of threads.
        out.par_extend((0..n).into_par_iter().with_min_len(1024).flat_map_iter(partners));
        return;
    }
    for i in 0..n {
        out.extend(partners(i));
    }
}

/// The same pairs by the all-pairs loop: the reference.
pub fn pairs_within_brute<const D: usize>(x: &[f64], n: usize, cutoff: f64) -> Vec<[u32; 2]> {
    let r2 = cutoff * cutoff;
    let mut out = Vec::new();
    for i in 0..n {
        let xi = vector_at::<D>(x, i);
        for j in i + 1..n {
            if (vector_at::<D>(x, j) - xi).norm_squared() < r2 {
                out.push([i as u32, j as u32]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::initial::Uniform;
    use crate::math::Vector;
    use proptest::prelude::*;

    fn cloud<const D: usize>(seed: u64, n: usize, side: f64) -> Vec<f64> {
        let mut u = Uniform::new(seed);
        let (lo, hi) = (Vector::<D>::zeros(), Vector::<D>::repeat(side));
        (0..n).flat_map(|_| u.in_box(&lo, &hi).as_slice().to_vec()).collect()
    }

    #[test]
    fn grid_equals_brute_force_on_random_clouds() {
        let mut g2 = CellGrid::<2>::new();
        let mut g3 = CellGrid::<3>::new();
        for seed in 0..20 {
            let x = cloud::<2>(seed, 500, 20.0);
            assert_eq!(pairs_within(&mut g2, &x, 500, 1.3), pairs_within_brute::<2>(&x, 500, 1.3));
            let x = cloud::<3>(seed, 400, 8.0);
            assert_eq!(pairs_within(&mut g3, &x, 400, 1.1), pairs_within_brute::<3>(&x, 400, 1.1));
        }
    }

    #[test]
    fn points_exactly_on_cell_borders() {
        // A lattice of spacing exactly the cut-off: every point sits on a cell
        // border, and neighbours at exactly the cut-off are excluded (strict <).
        let mut x = Vec::new();
        for a in 0..12 {
            for b in 0..12 {
                x.extend_from_slice(&[a as f64, b as f64]);
            }
        }
        let mut g = CellGrid::<2>::new();
        assert!(pairs_within(&mut g, &x, 144, 1.0).is_empty());
        let p = pairs_within(&mut g, &x, 144, 1.0 + 1e-9);
        assert_eq!(p.len(), 2 * 12 * 11);
        assert_eq!(p, pairs_within_brute::<2>(&x, 144, 1.0 + 1e-9));
        // Diagonals at √2 with cut-off 1.5.
        assert_eq!(pairs_within(&mut g, &x, 144, 1.5), pairs_within_brute::<2>(&x, 144, 1.5));
    }

    #[test]
    fn all_points_in_one_cell_and_empty_cells() {
        let mut g = CellGrid::<2>::new();
        let x = cloud::<2>(3, 50, 0.5);
        assert_eq!(pairs_within(&mut g, &x, 50, 10.0), pairs_within_brute::<2>(&x, 50, 10.0));
        assert_eq!(g.cells(), 1);
        // Two far clusters: most cells empty, and the cell cap widens cells.
        let mut x = cloud::<2>(4, 100, 1.0);
        x.extend(cloud::<2>(5, 100, 1.0).iter().map(|c| c + 1e5));
        assert_eq!(pairs_within(&mut g, &x, 200, 0.2), pairs_within_brute::<2>(&x, 200, 0.2));
        assert!(g.cells() <= 4 * 200 + 64, "{}", g.cells());
        assert!(g.cell_width() >= 0.2);
    }

    #[test]
    fn non_finite_positions_do_not_panic() {
        let mut g = CellGrid::<2>::new();
        let x = [0.0, 0.0, f64::NAN, 1.0, f64::INFINITY, 0.0, 0.5, 0.5];
        let p = pairs_within(&mut g, &x, 4, 1.0);
        assert_eq!(p, vec![[0, 3]]);
        // Extents that overflow, and cut-offs far below them.
        let x = [-1e308, 0.0, 1e308, 0.0, 0.0, 0.0, 0.0, 1e-300];
        assert_eq!(pairs_within(&mut g, &x, 4, 1e-9), vec![[2, 3]]);
        assert_eq!(pairs_within_brute::<2>(&x, 4, 1e-9), vec![[2, 3]]);
        assert!(pairs_within(&mut g, &[], 0, 1.0).is_empty());
    }

    proptest! {
        #[test]
        fn grid_equals_brute_force(seed in 0u64..10_000, n in 0usize..300, side in 0.1f64..30.0, cutoff in 0.05f64..5.0) {
            let x = cloud::<3>(seed, n, side);
            let mut g = CellGrid::<3>::new();
            prop_assert_eq!(pairs_within(&mut g, &x, n, cutoff), pairs_within_brute::<3>(&x, n, cutoff));
        }
    }
}
