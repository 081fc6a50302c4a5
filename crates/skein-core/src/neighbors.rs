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
//! **Verlet lists** ([`VerletList`]): each point keeps the points within
//! `r_c + r_skin` of it, found by a grid of that width, and the lists are
//! reused until some point has moved more than `r_skin/2` since they were
//! built. Then no pair within `r_c` is missing: their distance at the build
//! was at most `r_c + 2·(r_skin/2)`. Each point's list is sorted by point
//! index, so a sum over it runs in the order of the all-pairs loop, whatever
//! the skin and whenever the lists were built. A build sorts the candidates
//! once per cell, not once per point (every point of a cell has the same
//! `3^D` cells around it), and filters each point's list from them in that
//! order, eight candidates per turn with AVX-512, four with AVX2. The lists
//! are held that way too ([`Candidates`]): each cell's candidates once, and
//! per point a mask with one bit per candidate of its cell. In a gathered 2-D swarm
//! (about 24 points per cell, 216 candidates per cell, 75 per point) that
//! is about 75 bytes per point (its mask 28, its share of the cell's
//! candidates 37) where a list of 4-byte slots took 300. The pair loop
//! copies a cell's candidates' positions side by side once
//! ([`CellCandidates`]) and every point of the cell reads its list from
//! that copy as contiguous vectors.
//!
//! ## References
//! - M. P. Allen, D. J. Tildesley, *Computer Simulation of Liquids*, 2nd ed.,
//!   Oxford 2017, §5.3 (cell lists), §5.3.1 (Verlet lists with a skin),
//!   doi:10.1093/oso/9780198803195.001.0001.
//! - L. Verlet, "Computer 'experiments' on classical fluids. I.", Phys. Rev.
//!   159 (1967) 98–103, doi:10.1103/PhysRev.159.98.

use crate::buffers::trim_spare;
use crate::math::{Vector, vector_at};
#[cfg(feature = "parallel")]
use crate::parallel::PARALLEL_MIN_AGENTS;
use crate::parallel::split_lengths;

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
    pub fn sorted(&self, k: usize) -> (usize, Vector<D>, u32) {
        (self.order[k] as usize, vector_at::<D>(&self.pos, k), self.tag[k])
    }

    /// The sorted indices `k` of every point in the `3^D` cells around the
    /// point at `x_i` (a superset of those within the cut-off, the point
    /// itself included): the rows of 3 cells along the first axis are
    /// contiguous, visited in a fixed order.
    #[inline]
    pub fn sorted_candidates(&self, x_i: &[f64]) -> impl Iterator<Item = usize> + '_ {
        let (rows, count) = self.candidate_rows(x_i);
        rows.into_iter().take(count).flatten()
    }

    /// The contiguous ranges of sorted indices behind
    /// [`CellGrid::sorted_candidates`]: one per combination of the other
    /// coordinates (at most `3^(D−1) ≤ 9`), and how many there are.
    #[inline]
    fn candidate_rows(&self, x_i: &[f64]) -> ([std::ops::Range<usize>; 9], usize) {
        let c = self.coords(x_i, 0);
        let mut lo = [0usize; D];
        let mut hi = [0usize; D];
        for k in 0..D {
            lo[k] = c[k].saturating_sub(1);
            hi[k] = (c[k] + 1).min(self.dims[k] - 1);
        }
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
                    return (rows, count);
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

/// Slots per block of a [`VerletList`] as a power of two: a block is the
/// unit of work of a (parallel) build.
const BLOCK_SHIFT: u32 = 10;
const BLOCK: usize = 1 << BLOCK_SHIFT;

/// Most candidates per point, on average over a block of points, that a
/// [`VerletList`] keeps, and most 4-byte words per point it stores for
/// them (cells' candidates and masks). A denser cloud (a collapsed swarm)
/// gets no list ([`VerletList::update`] returns `false`, the caller uses a
/// [`CellGrid`]), so that the lists never take O(N²) memory: at most
/// `4 · 256` bytes per point. A swarm at the presets' density keeps about
/// 30 candidates per point and stores about 13 words per point for them
/// (about 75 and 18 once gathered).
pub const VERLET_MAX_CANDIDATES: usize = 256;

/// Points from which the per-evaluation copies into slot order
/// (positions, tags, velocities, and the controls back to point order) run
/// in parallel: below, a pass takes less than waking the other threads.
pub const PARALLEL_COPY_MIN: usize = 1 << 15;

/// The displacement that triggers a build, as a fraction of `r_skin/2`: a
/// little below 1, so that rounding in the distances can never hide a pair.
const TRIGGER: f64 = 0.99;

/// A point's position and tag at the last update of a [`VerletList`].
#[derive(Debug, Clone, Copy)]
pub struct Slot<const D: usize> {
    /// Its position.
    pub x: [f64; D],
    /// Its tag.
    pub tag: u32,
}

impl<const D: usize> Default for Slot<D> {
    fn default() -> Self {
        Self { x: [0.0; D], tag: 0 }
    }
}

/// The lists of one block of slots. A slot's list is held as a mask over
/// its cell's candidates ([`Candidates`]): every slot of a cell has the same
/// `3^D` cells around it, so their candidates are stored once per cell (its
/// part in this block) and each slot keeps one bit per candidate, about a
/// quarter of the memory of its list of slots in a gathered swarm.
#[derive(Debug, Clone, Default)]
struct Block {
    /// The candidates of each cell, one after another: the slots of the
    /// `3^D` cells around it, sorted by point index, padded with `u32::MAX`
    /// to a multiple of [`WORD`].
    around: Vec<u32>,
    /// Where slot `first + m`'s cell's candidates start in `around`.
    cell: Vec<u32>,
    /// `mask_start[m]..mask_start[m + 1]`: slot `first + m`'s mask words in
    /// `masks`, one per [`WORD`] candidates of its cell.
    mask_start: Vec<u32>,
    /// Bit `b` of a slot's word `w`: candidate `WORD·w + b` of its cell is in
    /// its list.
    masks: Vec<u16>,
    /// Pairs of slots `[a, b]` (`a` in this block, `point(a) < point(b)`)
    /// within `r_near + r_skin` at the build.
    near: Vec<[u32; 2]>,
    /// The block went over [`VERLET_MAX_CANDIDATES`].
    full: bool,
}

impl Block {
    /// Bytes held by the block's arrays.
    fn bytes(&self) -> usize {
        4 * (self.around.capacity() + self.cell.capacity() + self.mask_start.capacity())
            + 2 * self.masks.capacity()
            + 8 * self.near.capacity()
    }
}

/// Candidates per mask word of a [`Candidates`].
pub const WORD: usize = 16;

/// One point's Verlet list: the candidates of its cell (slots, sorted by
/// point index) and a mask of those in the list, bit `b` of word `w` for
/// candidate `WORD·w + b`. The list is the candidates whose bit is set, in
/// that order.
#[derive(Debug, Clone, Copy)]
pub struct Candidates<'a> {
    around: &'a [[u32; WORD]],
    mask: &'a [u16],
}

impl<'a> Candidates<'a> {
    /// The list of `around` selected by `mask`: one word per [`WORD`]
    /// candidates (`None` unless `around.len() == WORD · mask.len()`).
    pub fn new(around: &'a [u32], mask: &'a [u16]) -> Option<Self> {
        let (around, rest) = around.as_chunks::<WORD>();
        (rest.is_empty() && around.len() == mask.len()).then_some(Self { around, mask })
    }

    /// The slots in the list, in order.
    #[inline]
    pub fn iter(&self) -> impl Iterator<Item = u32> + 'a {
        self.mask.iter().zip(self.around).flat_map(|(&word, slots)| Bits(word).map(move |b| slots[b]))
    }

    /// The candidates a mask selects, in order: `WORD·w + b` for every set
    /// bit `b` of word `w`.
    #[inline]
    pub fn selected(mask: &[u16]) -> impl Iterator<Item = usize> + '_ {
        mask.iter().enumerate().flat_map(|(w, &word)| Bits(word).map(move |b| WORD * w + b))
    }

    /// The mask words and the [`WORD`] candidates each selects from.
    #[inline]
    pub fn parts(&self) -> (&'a [u16], &'a [[u32; WORD]]) {
        (self.mask, self.around)
    }

    /// How many slots are in the list.
    pub fn len(&self) -> usize {
        self.mask.iter().map(|w| w.count_ones() as usize).sum()
    }

    /// Whether the list is empty.
    pub fn is_empty(&self) -> bool {
        self.mask.iter().all(|&w| w == 0)
    }
}

/// The set bits of a mask word, lowest first.
struct Bits(u16);

impl Iterator for Bits {
    type Item = usize;

    #[inline(always)]
    fn next(&mut self) -> Option<usize> {
        (self.0 != 0).then(|| {
            let b = self.0.trailing_zeros() as usize;
            self.0 &= self.0 - 1;
            b
        })
    }
}

/// The points of the `3^D` cells around one cell, sorted by point index,
/// with their positions side by side: every point of the cell has the same
/// candidates, so a build sorts them once per cell instead of once per
/// point, and each point's list, filtered from them in this order, comes
/// out sorted, as a mask over them (scratch of a build, one per thread;
/// only grows).
#[derive(Debug, Clone, Default)]
struct Around {
    /// `point << 32 | slot` per candidate, for the sort.
    keys: Vec<u64>,
    /// How many candidates there are: the first `len` entries of the arrays
    /// below; the rest pad them to a multiple of [`WORD`].
    len: usize,
    /// Component `c` of the candidates' positions at `x[c·P..(c + 1)·P]`,
    /// `P` the padded length; the padding is `+∞`, never within reach.
    x: Vec<f64>,
    /// Their slots (padding: `u32::MAX`, no slot).
    slot: Vec<u32>,
    /// Their points (padding: 0, never above the point picking).
    point: Vec<u32>,
}

impl Around {
    /// Gathers the candidates of the cell of sorted index `k` of `grid`.
    fn gather<const D: usize>(&mut self, grid: &CellGrid<D>, k: usize) {
        let (rows, count) = grid.candidate_rows(&grid.pos[k * D..(k + 1) * D]);
        self.keys.clear();
        for r in &rows[..count] {
            self.keys.extend(r.clone().map(|s| (grid.order[s] as u64) << 32 | s as u64));
        }
        self.keys.sort_unstable();
        self.len = self.keys.len();
        let padded = self.len.next_multiple_of(WORD);
        self.x.clear();
        self.x.resize(D * padded, f64::INFINITY);
        for (m, &key) in self.keys.iter().enumerate() {
            let s = key as u32 as usize;
            for c in 0..D {
                self.x[c * padded + m] = grid.pos[s * D + c];
            }
        }
        self.slot.clear();
        self.slot.extend(self.keys.iter().map(|&key| key as u32));
        self.slot.resize(padded, u32::MAX);
        self.point.clear();
        self.point.extend(self.keys.iter().map(|&key| (key >> 32) as u32));
        self.point.resize(padded, 0);
    }

    /// Appends to `masks` the mask of the candidate slots `s ≠ k` with
    /// `|x_s − x_k|² < reach2` ([`Candidates`]: one word per [`WORD`]
    /// candidates) and pushes `[k, s]` to `near` for those with
    /// `|x_s − x_k|² < near2` and `p_k < p_s`; `x_k` and `p_k` are slot
    /// `k`'s position and point. Returns how many are in the mask. Eight
    /// candidates per turn with AVX-512, four with AVX2, one otherwise
    /// ([`PickGroups`]): the same distances to the bit, so the same lists.
    fn pick<const D: usize>(&self, pick: Pick<D>, masks: &mut Vec<u16>, near: &mut Vec<[u32; 2]>) -> usize {
        #[cfg(target_arch = "x86_64")]
        match crate::simd::wide() {
            crate::simd::Wide::Avx512(width) => {
                return pulp::Simd::vectorize(width, PickWide { width, around: self, pick, masks, near });
            }
            crate::simd::Wide::Avx2(width) => {
                return pulp::Simd::vectorize(width, PickWide { width, around: self, pick, masks, near });
            }
            crate::simd::Wide::None => {}
        }
        self.pick_one_at_a_time(pick, masks, near)
    }

    /// [`Around::pick`], one candidate per turn.
    fn pick_one_at_a_time<const D: usize>(
        &self,
        pick: Pick<D>,
        masks: &mut Vec<u16>,
        near: &mut Vec<[u32; 2]>,
    ) -> usize {
        let Pick { x_k, k, p_k, reach2, near2 } = pick;
        let padded = self.slot.len();
        let mut kept = 0;
        for w in 0..padded / WORD {
            let mut word = 0u16;
            for b in 0..WORD {
                let m = w * WORD + b;
                let mut d2 = 0.0;
                for c in 0..D {
                    let d = self.x[c * padded + m] - x_k[c];
                    d2 += d * d;
                }
                let s = self.slot[m];
                // Without a branch: about a third are within reach.
                word |= (((d2 < reach2) & (s != k)) as u16) << b;
                // One branch, rarely taken.
                if (d2 < near2) & (p_k < self.point[m]) {
                    near.push([k, s]);
                }
            }
            masks.push(word);
            kept += word.count_ones() as usize;
        }
        kept
    }
}

/// The point [`Around::pick`] picks for and its two radii.
#[derive(Debug, Clone, Copy)]
struct Pick<const D: usize> {
    x_k: [f64; D],
    k: u32,
    p_k: u32,
    reach2: f64,
    near2: f64,
}

/// One width of [`Around::pick`]: tests a group of candidates as one vector.
#[cfg(target_arch = "x86_64")]
trait PickGroups: pulp::Simd {
    /// Candidates per group: the `f64` lanes of one vector (a divisor of
    /// [`WORD`]).
    const GROUP: usize;

    /// For candidates `at .. at + GROUP` of `around` (`at` a multiple of
    /// `GROUP`), `|x_s − x_k|²` summed over the components as the
    /// one-at-a-time loop sums it, and one bit per candidate: those with
    /// `|x_s − x_k|² < reach2` and `s ≠ k`, and those with `|x_s − x_k|² <
    /// near2`.
    fn test_group<const D: usize>(self, around: &Around, pick: &Pick<D>, at: usize) -> (u16, u16);
}

#[cfg(target_arch = "x86_64")]
impl PickGroups for pulp::x86::V4 {
    const GROUP: usize = 8;

    #[inline(always)]
    fn test_group<const D: usize>(self, around: &Around, pick: &Pick<D>, at: usize) -> (u16, u16) {
        use pulp::cast;
        use std::arch::x86_64::__m256i;
        let f = self.avx512f;
        let padded = around.slot.len();
        let mut r2 = f._mm512_setzero_pd();
        for c in 0..D {
            let xc = around.x[c * padded..(c + 1) * padded].as_chunks::<8>().0[at / 8];
            let d = f._mm512_sub_pd(cast(xc), f._mm512_set1_pd(pick.x_k[c]));
            r2 = f._mm512_add_pd(r2, f._mm512_mul_pd(d, d));
        }
        let slot: __m256i = cast(around.slot.as_chunks::<8>().0[at / 8]);
        let keep = f._mm512_cmplt_pd_mask(r2, f._mm512_set1_pd(pick.reach2))
            & f._mm256_cmpneq_epi32_mask(slot, cast([pick.k; 8]));
        (keep as u16, f._mm512_cmplt_pd_mask(r2, f._mm512_set1_pd(pick.near2)) as u16)
    }
}

#[cfg(target_arch = "x86_64")]
impl PickGroups for pulp::x86::V3 {
    const GROUP: usize = 4;

    #[inline(always)]
    fn test_group<const D: usize>(self, around: &Around, pick: &Pick<D>, at: usize) -> (u16, u16) {
        use pulp::cast;
        use std::arch::x86_64::__m128i;
        let avx = self.avx;
        let padded = around.slot.len();
        let mut r2 = avx._mm256_setzero_pd();
        for c in 0..D {
            let xc = around.x[c * padded..(c + 1) * padded].as_chunks::<4>().0[at / 4];
            let d = avx._mm256_sub_pd(cast(xc), avx._mm256_set1_pd(pick.x_k[c]));
            r2 = avx._mm256_add_pd(r2, avx._mm256_mul_pd(d, d));
        }
        // `_CMP_LT_OQ`: false for NaN, as `<` is.
        let below = |r: f64| avx._mm256_movemask_pd(avx._mm256_cmp_pd::<0x11>(r2, avx._mm256_set1_pd(r))) as u16;
        let slot: __m128i = cast(around.slot.as_chunks::<4>().0[at / 4]);
        let me = self.sse._mm_movemask_ps(cast(self.sse2._mm_cmpeq_epi32(slot, cast([pick.k; 4])))) as u16;
        (below(pick.reach2) & !me & 0xf, below(pick.near2))
    }
}

/// [`Around::pick`] on a wide level.
#[cfg(target_arch = "x86_64")]
struct PickWide<'a, W, const D: usize> {
    width: W,
    around: &'a Around,
    pick: Pick<D>,
    masks: &'a mut Vec<u16>,
    near: &'a mut Vec<[u32; 2]>,
}

#[cfg(target_arch = "x86_64")]
impl<W: PickGroups, const D: usize> pulp::WithSimd for PickWide<'_, W, D> {
    /// How many candidates the mask keeps.
    type Output = usize;

    /// [`PickGroups::GROUP`] candidates per turn, the group's bits of the
    /// mask word from the comparison; the close pairs, rare, tested for
    /// `p_k < p_s` one by one.
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> usize {
        let PickWide { width, around, pick, masks, near } = self;
        let mut kept = 0;
        let mut word = 0u16;
        for at in (0..around.slot.len()).step_by(W::GROUP) {
            let (keep, mut closer) = width.test_group(around, &pick, at);
            // `padded` is a multiple of WORD, which GROUP divides.
            word |= keep << (at % WORD);
            if at % WORD == WORD - W::GROUP {
                masks.push(word);
                kept += word.count_ones() as usize;
                word = 0;
            }
            while closer != 0 {
                let m = at + closer.trailing_zeros() as usize;
                if pick.p_k < around.point[m] {
                    near.push([pick.k, around.slot[m]]);
                }
                closer &= closer - 1;
            }
        }
        kept
    }
}

/// Verlet neighbour lists with a skin over `N` points in `R^D`.
///
/// Points are renumbered into *slots* in the cell order of the build (so
/// that neighbours in space are neighbours in memory); [`VerletList::update`]
/// copies the current positions into slot order at every call and rebuilds
/// the lists only when some point has moved more than `r_skin/2` since the
/// last build (more exactly, `0.99 · r_skin/2`), or when `N`, `r_c`,
/// `r_near` or `r_skin` changed. Besides the lists at `r_c`, it keeps the
/// pairs within a second, smaller cut-off `r_near` (the collision distance)
/// for [`VerletList::close_pairs`].
#[derive(Debug, Clone, Default)]
pub struct VerletList<const D: usize> {
    grid: CellGrid<D>,
    cutoff: f64,
    near_cutoff: f64,
    skin: f64,
    n: usize,
    valid: bool,
    /// Point → slot (the inverse of the grid's `order`).
    slot_of: Vec<u32>,
    /// Positions and tags at the last update, in slot order (side by side:
    /// one bounds check and one cache line per sensed agent in the hot loop).
    slots: Vec<Slot<D>>,
    /// Velocities (or any other per-point vectors) in slot order, by
    /// [`VerletList::copy_velocities`].
    vel: Vec<[f64; D]>,
    blocks: Vec<Block>,
    builds: u64,
    /// Changes at every update (unique in the process), for [`CellKey`].
    stamp: u64,
}

/// The next [`VerletList`] stamp: every update in the process gets its own.
static STAMPS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

/// Names one cell of one update of a [`VerletList`] ([`VerletList::cell_key`]):
/// two slots have the same key exactly when they share their cell's
/// candidates and positions, so a [`CellCandidates`] copied for one serves
/// the other. No two updates in the process share a key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CellKey {
    stamp: u64,
    block: u32,
    at: u32,
}

/// The candidates of one cell side by side, as the pair loop reads them
/// ([`VerletList::copy_cell`], [`crate::control::Listed`]): component `c`
/// of their positions at `x[c·P..(c + 1)·P]` and their tags, `P` =
/// [`CellCandidates::len`], a multiple of [`WORD`]. Every point of the cell
/// reads them as contiguous vectors instead of gathering each candidate from
/// the slots. The padding and the points that are not sensed (failed
/// agents) are at `+∞`, beyond every range, so no pair term counts them.
#[derive(Debug, Clone)]
pub struct CellCandidates<const D: usize> {
    len: usize,
    x: Vec<f64>,
    tag: Vec<u32>,
}

impl<const D: usize> Default for CellCandidates<D> {
    fn default() -> Self {
        Self { len: 0, x: Vec::new(), tag: Vec::new() }
    }
}

impl<const D: usize> CellCandidates<D> {
    /// An empty copy; [`CellCandidates::fill`] or [`VerletList::copy_cell`] fills it.
    pub fn new() -> Self {
        Self::default()
    }

    /// Copies the points `around` (slots of `slots`; `u32::MAX` or any
    /// slot past the end: none), padded to a multiple of [`WORD`]; those
    /// tagged `unsensed` are put at `+∞`. Allocates only when it grows.
    pub fn fill(&mut self, around: &[u32], slots: &[Slot<D>], unsensed: u32) {
        let p = around.len().next_multiple_of(WORD);
        self.len = p;
        self.x.clear();
        self.x.resize(D * p, f64::INFINITY);
        self.tag.clear();
        self.tag.resize(p, unsensed);
        for (m, &s) in around.iter().enumerate() {
            if let Some(s) = slots.get(s as usize)
                && s.tag != unsensed
            {
                for c in 0..D {
                    self.x[c * p + m] = s.x[c];
                }
                self.tag[m] = s.tag;
            }
        }
    }

    /// How many candidates, padding included (a multiple of [`WORD`]).
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Component `c < D` of every candidate's position (`+∞`: not
    /// sensed), [`CellCandidates::len`] numbers; empty for `c ≥ D`.
    #[inline(always)]
    pub fn component(&self, c: usize) -> &[f64] {
        self.x.get(c * self.len..(c + 1) * self.len).unwrap_or(&[])
    }

    /// Every candidate's tag.
    #[inline(always)]
    pub fn tags(&self) -> &[u32] {
        &self.tag[..self.len]
    }

    /// The words of `mask` that select among these candidates: a mask
    /// longer than the copy selects nothing past its end.
    #[inline(always)]
    pub fn selectable<'m>(&self, mask: &'m [u16]) -> &'m [u16] {
        &mask[..mask.len().min(self.len / WORD)]
    }
}

impl<const D: usize> VerletList<D> {
    /// An empty list; [`VerletList::update`] builds it.
    pub fn new() -> Self {
        Self::default()
    }

    /// Brings the lists up to date for the `n` points of `x` (`n·D`
    /// numbers): pairs within `cutoff` (`r_c`) and within `near_cutoff`
    /// (`r_near ≤ r_c`, clamped), with skin `skin > 0`; `tag(i)` is kept per
    /// point as with [`CellGrid::rebuild_tagged`]. Rebuilds only when needed
    /// (see the type). Returns `false`, and leaves no list, for non-finite
    /// positions or parameters and for clouds denser than
    /// [`VERLET_MAX_CANDIDATES`]: the caller then searches another way.
    pub fn update(
        &mut self,
        x: &[f64],
        n: usize,
        cutoff: f64,
        near_cutoff: f64,
        skin: f64,
        tag: impl Fn(usize) -> u32 + Sync,
    ) -> bool {
        self.stamp = STAMPS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let near_cutoff = near_cutoff.min(cutoff);
        let same =
            self.valid && n == self.n && cutoff == self.cutoff && near_cutoff == self.near_cutoff && skin == self.skin;
        if same && self.refresh(x, &tag) {
            return true;
        }
        self.build(x, n, cutoff, near_cutoff, skin, &tag)
    }

    /// Copies positions and tags into slot order; whether every point is
    /// still within the trigger distance of its position at the build.
    fn refresh(&mut self, x: &[f64], tag: &(impl Fn(usize) -> u32 + Sync)) -> bool {
        let limit = TRIGGER * 0.5 * self.skin;
        let limit2 = limit * limit;
        let order = &self.grid.order;
        // The positions at the build, in slot order: the grid's.
        let x_ref = &self.grid.pos;
        let chunk = |first: usize, slots: &mut [Slot<D>]| {
            let mut ok = true;
            for (m, slot) in slots.iter_mut().enumerate() {
                let k = first + m;
                let i = order[k] as usize;
                let mut d2 = 0.0;
                for c in 0..D {
                    let xc = x[i * D + c];
                    slot.x[c] = xc;
                    let d = xc - x_ref[k * D + c];
                    d2 += d * d;
                }
                slot.tag = tag(i);
                // `!(d2 <= limit2)` also catches NaN.
                ok &= d2 <= limit2;
            }
            ok
        };
        #[cfg(feature = "parallel")]
        if self.n >= PARALLEL_COPY_MIN {
            use rayon::prelude::*;
            return self
                .slots
                .par_chunks_mut(BLOCK)
                .enumerate()
                .map(|(b, slots)| chunk(b * BLOCK, slots))
                .reduce(|| true, |a, b| a && b);
        }
        chunk(0, &mut self.slots)
    }

    fn build(
        &mut self,
        x: &[f64],
        n: usize,
        cutoff: f64,
        near_cutoff: f64,
        skin: f64,
        tag: &(impl Fn(usize) -> u32 + Sync),
    ) -> bool {
        self.valid = false;
        let length = |v: f64| v.is_finite() && v >= 0.0;
        let usable = length(cutoff)
            && cutoff > 0.0
            && length(near_cutoff)
            && length(skin)
            && skin > 0.0
            && x[..n * D].iter().all(|c| c.is_finite());
        if !usable {
            return false;
        }
        let reach = cutoff + skin;
        self.grid.rebuild(x, n, reach);
        let (cutoff_near, reach2) = (near_cutoff + skin, reach * reach);
        let near2 = cutoff_near * cutoff_near;
        let grid = &self.grid;
        self.slots.clear();
        self.slots.extend(
            grid.pos
                .chunks_exact(D)
                .zip(&grid.order)
                .map(|(p, &i)| Slot { x: std::array::from_fn(|c| p[c]), tag: tag(i as usize) }),
        );
        self.slot_of.resize(n, 0);
        for (k, &i) in grid.order.iter().enumerate() {
            self.slot_of[i as usize] = k as u32;
        }
        self.blocks.resize_with(n.div_ceil(BLOCK), Block::default);
        let fill = |scratch: &mut Around, (b, block): (usize, &mut Block)| {
            let Block { around, cell, mask_start, masks, near, full } = block;
            around.clear();
            cell.clear();
            mask_start.clear();
            masks.clear();
            near.clear();
            *full = false;
            mask_start.push(0);
            let end = ((b + 1) * BLOCK).min(n);
            let mut first = b * BLOCK;
            let mut kept = 0;
            while first < end {
                // The slots of one cell (within this block) share their candidates.
                let c = grid.cell_of[grid.order[first] as usize] as usize;
                let last = (grid.cell_start[c + 1] as usize).min(end);
                scratch.gather(grid, first);
                let at = around.len() as u32;
                around.extend_from_slice(&scratch.slot);
                for k in first..last {
                    let x_k: [f64; D] = std::array::from_fn(|c| grid.pos[k * D + c]);
                    let pick = Pick { x_k, k: k as u32, p_k: grid.order[k], reach2, near2 };
                    kept += scratch.pick(pick, masks, near);
                    cell.push(at);
                    mask_start.push(masks.len() as u32);
                    if kept.max(around.len() + masks.len() / 2) > BLOCK * VERLET_MAX_CANDIDATES {
                        *full = true;
                        return;
                    }
                }
                first = last;
            }
            trim_spare(around);
            trim_spare(masks);
            trim_spare(near);
        };
        #[cfg(feature = "parallel")]
        if n >= PARALLEL_MIN_AGENTS {
            use rayon::prelude::*;
            self.blocks.par_iter_mut().enumerate().for_each_init(Around::default, fill);
        } else {
            let mut around = Around::default();
            self.blocks.iter_mut().enumerate().for_each(|b| fill(&mut around, b));
        }
        #[cfg(not(feature = "parallel"))]
        {
            let mut around = Around::default();
            self.blocks.iter_mut().enumerate().for_each(|b| fill(&mut around, b));
        }
        if self.blocks.iter().any(|b| b.full) {
            return false;
        }
        (self.n, self.cutoff, self.near_cutoff, self.skin) = (n, cutoff, near_cutoff, skin);
        self.builds += 1;
        self.valid = true;
        true
    }

    /// Number of points (slots) of the last successful update.
    pub fn len(&self) -> usize {
        if self.valid { self.n } else { 0 }
    }

    /// Whether the list holds no points.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The point in slot `k`.
    #[inline(always)]
    pub fn point(&self, k: usize) -> usize {
        self.grid.order[k] as usize
    }

    /// The slot of point `i`.
    #[inline(always)]
    pub fn slot(&self, i: usize) -> usize {
        self.slot_of[i] as usize
    }

    /// The position of slot `k` at the last update (the same numbers as in `x`).
    #[inline(always)]
    pub fn position(&self, k: usize) -> Vector<D> {
        Vector::<D>::from(self.slots[k].x)
    }

    /// Copies the `D`-vectors `v` of the points (`N·D` numbers, point order)
    /// into slot order, for [`VerletList::velocity`]: a caller that visits
    /// points in slot order then reads them from memory next to their
    /// neighbours'.
    pub fn copy_velocities(&mut self, v: &[f64]) {
        let n = self.len();
        let order = &self.grid.order;
        self.vel.resize(n, [0.0; D]);
        let chunk = |first: usize, vel: &mut [[f64; D]]| {
            for (m, out) in vel.iter_mut().enumerate() {
                let i = order[first + m] as usize;
                out.copy_from_slice(&v[i * D..(i + 1) * D]);
            }
        };
        #[cfg(feature = "parallel")]
        if n >= PARALLEL_COPY_MIN {
            use rayon::prelude::*;
            self.vel.par_chunks_mut(BLOCK).enumerate().for_each(|(b, vel)| chunk(b * BLOCK, vel));
            return;
        }
        chunk(0, &mut self.vel);
    }

    /// The vector of slot `k` from the last [`VerletList::copy_velocities`].
    #[inline(always)]
    pub fn velocity(&self, k: usize) -> Vector<D> {
        Vector::<D>::from(self.vel[k])
    }

    /// The tag of slot `k` at the last update.
    #[inline(always)]
    pub fn tag(&self, k: usize) -> u32 {
        self.slots[k].tag
    }

    /// The slots of every point within `r_c + r_skin` of slot `k` at the
    /// build, `k` excluded, in ascending point index: a superset of those
    /// within `r_c` now.
    #[inline(always)]
    pub fn candidates(&self, k: usize) -> Candidates<'_> {
        let b = &self.blocks[k >> BLOCK_SHIFT];
        let mask = self.mask(k);
        let at = b.cell[k & (BLOCK - 1)] as usize;
        let (around, _) = b.around[at..at + WORD * mask.len()].as_chunks::<WORD>();
        Candidates { around, mask }
    }

    /// Calls `f(i, j, |x_i − x_j|²)` for every pair `i < j` within `cutoff`
    /// (at most the `r_c` of the update) at the last update, in the order of
    /// the all-pairs loop (`i`, then `j`, ascending).
    pub fn for_each_pair_within(&self, cutoff: f64, mut f: impl FnMut(usize, usize, f64)) {
        let r2 = cutoff * cutoff;
        for i in 0..self.len() {
            self.for_each_partner_within(i, r2, |j, d2| f(i, j, d2));
        }
    }

    /// Calls `f(j, |x_i − x_j|²)` for every `j > i` closer than `√r2` to
    /// point `i`, ascending in `j`.
    #[inline(always)]
    fn for_each_partner_within(&self, i: usize, r2: f64, mut f: impl FnMut(usize, f64)) {
        let k = self.slot(i);
        let x_i = self.position(k);
        for s in self.candidates(k).iter() {
            let s = s as usize;
            let j = self.point(s);
            let d2 = (self.position(s) - x_i).norm_squared();
            if j > i && d2 < r2 {
                f(j, d2);
            }
        }
    }

    /// One accumulator per block of [`PAIR_CHUNK`] agents (`i` in
    /// `[c·PAIR_CHUNK, (c+1)·PAIR_CHUNK)`), each started from `zero()` and
    /// given `f(acc, i, j, |x_i − x_j|²)` for every pair `i < j` of its
    /// agents `i` within `cutoff`, in the order of
    /// [`Self::for_each_pair_within`]; in block order. The blocks do not
    /// depend on the thread count, so neither does the result; they run in
    /// parallel.
    pub fn fold_pairs_within<T: Send>(
        &self,
        cutoff: f64,
        zero: impl Fn() -> T + Sync,
        f: impl Fn(&mut T, usize, usize, f64) + Sync,
    ) -> Vec<T> {
        let r2 = cutoff * cutoff;
        let block = |c: usize| {
            let mut acc = zero();
            for i in c * PAIR_CHUNK..((c + 1) * PAIR_CHUNK).min(self.len()) {
                self.for_each_partner_within(i, r2, |j, d2| f(&mut acc, i, j, d2));
            }
            acc
        };
        let blocks = self.len().div_ceil(PAIR_CHUNK);
        #[cfg(feature = "parallel")]
        if blocks > 1 {
            use rayon::prelude::*;
            return (0..blocks).into_par_iter().map(block).collect();
        }
        (0..blocks).map(block).collect()
    }

    /// Every pair `[i, j]`, `i < j`, with `|x_i − x_j| ≤ cutoff` (note: `≤`)
    /// at the last update, ascending, into `out` (cleared first), from the
    /// close pairs kept at the build; `false` (and nothing in `out`) where
    /// `cutoff` exceeds the `r_near` of the update or there is no list.
    pub fn close_pairs(&self, cutoff: f64, out: &mut Vec<[u32; 2]>) -> bool {
        out.clear();
        if !self.valid || cutoff.partial_cmp(&self.near_cutoff).is_none_or(|o| o.is_gt()) {
            return false;
        }
        let r2 = cutoff * cutoff;
        let close = |&[a, s]: &[u32; 2]| (self.position(a as usize) - self.position(s as usize)).norm_squared() <= r2;
        // Most updates find none: look for one on every thread first, and
        // collect (in one pass, in order) only where there is one.
        let closer = |b: &Block| b.near.iter().any(close);
        #[cfg(feature = "parallel")]
        let any = {
            use rayon::prelude::*;
            self.blocks.par_iter().any(closer)
        };
        #[cfg(not(feature = "parallel"))]
        let any = self.blocks.iter().any(closer);
        if any {
            for b in &self.blocks {
                let pairs = b.near.iter().filter(|p| close(p));
                out.extend(pairs.map(|&[a, s]| [self.point(a as usize) as u32, self.point(s as usize) as u32]));
            }
            out.sort_unstable();
        }
        true
    }

    /// Every pair `[i, j]`, `i < j`, closer than `cutoff` (at most the `r_c`
    /// of the update) at the last update with `keep(i, j)`, ascending, into
    /// `out` (cleared first): the pairs [`pairs_within_where`] finds at the
    /// same positions, from the lists instead of a new grid, in parallel
    /// for large swarms.
    pub fn pairs_within_where(&self, cutoff: f64, keep: impl Fn(usize, usize) -> bool + Sync, out: &mut Vec<[u32; 2]>) {
        let r2 = cutoff * cutoff;
        let partners = |i: usize, buf: &mut Vec<u32>| {
            self.for_each_partner_within(i, r2, |j, _| {
                if keep(i, j) {
                    buf.push(j as u32);
                }
            })
        };
        collect_pairs(self.len(), partners, out);
    }

    /// The key of slot `k`'s cell at this update: slots with the same key
    /// have the same [`CellCandidates`].
    #[inline(always)]
    pub fn cell_key(&self, k: usize) -> CellKey {
        let b = &self.blocks[k >> BLOCK_SHIFT];
        CellKey { stamp: self.stamp, block: (k >> BLOCK_SHIFT) as u32, at: b.cell[k & (BLOCK - 1)] }
    }

    /// Copies the candidates of slot `k`'s cell into `out`, those tagged
    /// `unsensed` at `+∞` ([`CellCandidates::fill`]); slot `k`'s list is
    /// then the bits of [`VerletList::mask`] over them.
    pub fn copy_cell(&self, k: usize, unsensed: u32, out: &mut CellCandidates<D>) {
        let (_, around) = self.candidates(k).parts();
        out.fill(around.as_flattened(), &self.slots, unsensed);
    }

    /// Slot `k`'s list as a mask over its cell's candidates: bit `b` of
    /// word `w` for candidate `WORD·w + b` ([`Candidates`]).
    #[inline(always)]
    pub fn mask(&self, k: usize) -> &[u16] {
        let b = &self.blocks[k >> BLOCK_SHIFT];
        let m = k & (BLOCK - 1);
        &b.masks[b.mask_start[m] as usize..b.mask_start[m + 1] as usize]
    }

    /// How many times the lists were built.
    pub fn builds(&self) -> u64 {
        self.builds
    }

    /// Bytes held by the lists, their grid and their copies of the positions.
    pub fn bytes(&self) -> usize {
        let blocks: usize = self.blocks.iter().map(Block::bytes).sum();
        self.grid.bytes()
            + 4 * self.slot_of.capacity()
            + 8 * D * self.vel.capacity()
            + std::mem::size_of::<Slot<D>>() * self.slots.capacity()
            + blocks
    }
}

/// The agents per block of the pair folds ([`VerletList::fold_pairs_within`],
/// `Model::fold_pairs_in_range`): the unit of their parallel work and of
/// their summation order.
pub const PAIR_CHUNK: usize = 4096;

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
    pairs_within_where(grid, x, n, cutoff, |_, _| true, out);
}

/// The pairs of [`pairs_within`] for which `keep(i, j)` holds, into `out`
/// (cleared first), in two passes over blocks of agents: one counts each
/// block's pairs, one writes them where they go, so that `out` is allocated
/// once at its final length.
pub fn pairs_within_where<const D: usize>(
    grid: &mut CellGrid<D>,
    x: &[f64],
    n: usize,
    cutoff: f64,
    keep: impl Fn(usize, usize) -> bool + Sync,
    out: &mut Vec<[u32; 2]>,
) {
    grid.rebuild(x, n, cutoff);
    let grid = &*grid;
    collect_pairs(
        n,
        |i, buf| {
            grid.for_each_within(x, i, cutoff, |j, _| {
                if j > i && keep(i, j) {
                    buf.push(j as u32);
                }
            });
            buf.sort_unstable();
        },
        out,
    );
}

/// Every pair `[i, j]` of `n` points, `i` ascending and then `j`, where
/// `partners(i, buf)` pushes the partners `j > i` of `i` in ascending order
/// into `buf` (empty at the call), into `out` (cleared first), in two passes
/// over blocks of points (in parallel for large `n`): one counts each
/// block's pairs, one writes them where they go. `out` is then allocated
/// once at its final length (exactly, if it was empty), with no per-point
/// or per-thread buffers beside it (at 10⁶ agents the communication graph
/// is 15 million pairs, 126 MB).
fn collect_pairs(n: usize, partners: impl Fn(usize, &mut Vec<u32>) + Sync, out: &mut Vec<[u32; 2]>) {
    let partners = |i: usize, buf: &mut Vec<u32>| {
        buf.clear();
        partners(i, buf);
    };
    let points = |b: usize| b * BLOCK..((b + 1) * BLOCK).min(n);
    let count = |b: usize| {
        let mut buf = Vec::new();
        points(b)
            .map(|i| {
                partners(i, &mut buf);
                buf.len()
            })
            .sum::<usize>()
    };
    let fill = |b: usize, slots: &mut [[u32; 2]]| {
        let (mut buf, mut p) = (Vec::new(), 0);
        for i in points(b) {
            partners(i, &mut buf);
            for (slot, &j) in slots[p..].iter_mut().zip(&buf) {
                *slot = [i as u32, j];
            }
            p += buf.len();
        }
    };
    let blocks = n.div_ceil(BLOCK);
    #[cfg(feature = "parallel")]
    let counts: Vec<usize> = if n >= PARALLEL_MIN_AGENTS {
        use rayon::prelude::*;
        (0..blocks).into_par_iter().map(count).collect()
    } else {
        (0..blocks).map(count).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let counts: Vec<usize> = (0..blocks).map(count).collect();
    out.clear();
    out.resize(counts.iter().sum(), [0, 0]);
    let parts: Vec<_> = split_lengths(out, counts).into_iter().enumerate().collect();
    #[cfg(feature = "parallel")]
    if n >= PARALLEL_MIN_AGENTS {
        use rayon::prelude::*;
        parts.into_par_iter().for_each(|(b, part)| fill(b, part));
        return;
    }
    parts.into_iter().for_each(|(b, part)| fill(b, part));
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
    fn filtered_pairs_over_many_blocks_equal_the_filtered_brute_force() {
        // 5,000 points: five blocks of the two passes, in parallel with the
        // `parallel` feature; the filter drops a third of the pairs.
        let n = 5000;
        let x = cloud::<2>(7, n, 60.0);
        let keep = |i: usize, j: usize| !(i + 2 * j).is_multiple_of(3);
        let mut out = vec![[9, 9]; 3];
        pairs_within_where(&mut CellGrid::<2>::new(), &x, n, 1.4, keep, &mut out);
        let mut brute = pairs_within_brute::<2>(&x, n, 1.4);
        assert!(brute.len() > 10_000, "{} pairs", brute.len());
        brute.retain(|&[i, j]| keep(i as usize, j as usize));
        assert_eq!(out, brute);
        assert!(out.capacity() <= out.len() + out.len() / 4);
    }

    #[test]
    fn filtered_pairs_from_the_lists_equal_those_of_a_grid() {
        // 5,000 points (five blocks), the lists built at r_c = 1.6, then
        // every point moved by less than the trigger (no new build): the
        // pairs within r_nb = 1.2 and 1.6 at the new positions.
        let n = 5000;
        let mut x = cloud::<2>(8, n, 60.0);
        let mut list = VerletList::<2>::new();
        assert!(list.update(&x, n, 1.6, 0.2, 0.4, |_| 0));
        let mut u = Uniform::new(9);
        for c in x.iter_mut() {
            *c += 0.13 * (u.unit() - 0.5);
        }
        assert!(list.update(&x, n, 1.6, 0.2, 0.4, |_| 0));
        assert_eq!(list.builds(), 1);
        let keep = |i: usize, j: usize| !(i + 2 * j).is_multiple_of(3);
        for cutoff in [1.2, 1.6] {
            let mut from_lists = vec![[9, 9]; 3];
            list.pairs_within_where(cutoff, keep, &mut from_lists);
            let mut from_grid = Vec::new();
            pairs_within_where(&mut CellGrid::<2>::new(), &x, n, cutoff, keep, &mut from_grid);
            assert!(from_grid.len() > 5_000, "{} pairs", from_grid.len());
            assert_eq!(from_lists, from_grid);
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

    /// The lists of `n` points in a cube of side `side` against the
    /// all-pairs loop: every pair within `r_c + r_skin` exactly once, each
    /// list ascending, the point itself left out.
    fn lists_equal_the_pairs_in_reach<const D: usize>(seed: u64, n: usize, side: f64) {
        let x = cloud::<D>(seed, n, side);
        let mut list = VerletList::<D>::new();
        assert!(list.update(&x, n, 1.3, 0.2, 0.4, |i| i as u32 % 3));
        let brute = pairs_within_brute::<D>(&x, n, 1.3 + 0.4);
        let mut from_lists = Vec::new();
        for k in 0..n {
            let i = list.point(k);
            assert_eq!(list.slot(i), k);
            assert_eq!(list.position(k).as_slice(), &x[D * i..D * i + D]);
            assert_eq!(list.tag(k), i as u32 % 3);
            let c: Vec<usize> = list.candidates(k).iter().map(|s| list.point(s as usize)).collect();
            assert!(c.windows(2).all(|w| w[0] < w[1]), "ascending point index");
            assert!(!c.contains(&i));
            from_lists.extend(c.iter().filter(|&&j| j > i).map(|&j| [i as u32, j as u32]));
        }
        from_lists.sort_unstable();
        // Built exactly at r_c + r_skin.
        assert_eq!(from_lists, brute);
        assert!(list.bytes() > 0 && list.builds() == 1);
    }

    #[test]
    fn verlet_candidates_are_sorted_supersets_of_the_pairs_in_range() {
        for seed in 0..5 {
            // About 6 points per cell in 2-D and 1 in 3-D, then gathered
            // swarms (about 50 and 80 candidates per point); several blocks,
            // cells cut by the blocks' borders.
            lists_equal_the_pairs_in_reach::<2>(seed, 3000, 50.0);
            lists_equal_the_pairs_in_reach::<3>(seed, 3000, 22.0);
            lists_equal_the_pairs_in_reach::<2>(seed, 3000, 22.0);
            lists_equal_the_pairs_in_reach::<3>(seed, 2500, 8.0);
        }
    }

    /// The wide forms of [`Around::pick`] (AVX2 and AVX-512, those this
    /// processor runs) keep the slots and close pairs of the one-at-a-time
    /// form over every point of a cloud with coincident points and pairs
    /// exactly at either radius.
    #[cfg(target_arch = "x86_64")]
    fn wide_pickers_agree<const D: usize>(seed: u64) {
        if let Some(v3) = pulp::x86::V3::try_new() {
            pickers_agree::<_, D>(seed, v3);
        }
        if let Some(v4) = pulp::x86::V4::try_new() {
            pickers_agree::<_, D>(seed, v4);
        }
    }

    #[cfg(target_arch = "x86_64")]
    fn pickers_agree<W: PickGroups, const D: usize>(seed: u64, width: W) {
        let (n, reach, near_reach) = (700, 1.5, 0.6);
        let mut x = cloud::<D>(seed, n, 9.0);
        for m in 0..20 {
            // Point 2m + 1 on point 2m, points 2m + 41 and 2m + 81 exactly
            // `reach` and `near_reach` away along the first axis.
            for (j, d) in [(2 * m + 1, 0.0), (2 * m + 41, reach), (2 * m + 81, near_reach)] {
                x.copy_within(2 * m * D..(2 * m + 1) * D, j * D);
                x[j * D] += d;
            }
        }
        let mut grid = CellGrid::<D>::new();
        grid.rebuild(&x, n, reach);
        let mut around = Around::default();
        let (mut kept, mut close) = (0, 0);
        for k in 0..n {
            around.gather(&grid, k);
            let x_k: [f64; D] = std::array::from_fn(|c| grid.pos[k * D + c]);
            let pick =
                Pick { x_k, k: k as u32, p_k: grid.order[k], reach2: reach * reach, near2: near_reach * near_reach };
            let (mut one, mut one_near) = (vec![7], Vec::new());
            let one_kept = around.pick_one_at_a_time(pick, &mut one, &mut one_near);
            let (mut wide, mut wide_near) = (vec![7], Vec::new());
            let masks = &mut wide;
            let wide_kept =
                pulp::Simd::vectorize(width, PickWide { width, around: &around, pick, masks, near: &mut wide_near });
            assert_eq!(one, wide, "slot {k}");
            assert_eq!(one_near, wide_near, "slot {k}");
            assert_eq!(one_kept, wide_kept);
            let list = Candidates::new(&around.slot, &one[1..]).unwrap();
            assert_eq!(list.len(), one_kept);
            assert!(!list.iter().any(|s| s == k as u32));
            (kept, close) = (kept + one_kept, close + one_near.len());
        }
        assert!(kept > 10 * n && close > n / 4, "{kept} kept, {close} close");
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_wide_pickers_keep_what_the_one_at_a_time_picker_keeps() {
        for seed in 0..3 {
            wide_pickers_agree::<2>(seed);
            wide_pickers_agree::<3>(seed);
        }
    }

    #[test]
    fn verlet_list_rebuilds_only_when_needed() {
        let n = 2000;
        let mut x = cloud::<3>(7, n, 15.0);
        let mut list = VerletList::<3>::new();
        assert!(list.update(&x, n, 1.0, 0.1, 0.5, |_| 0));
        // 0.99 · skin/2 is the trigger: just below it nothing is rebuilt.
        x[0] += 0.245;
        assert!(list.update(&x, n, 1.0, 0.1, 0.5, |_| 0));
        assert_eq!(list.builds(), 1);
        assert_eq!(list.position(list.slot(0))[0], x[0]);
        x[0] += 0.01;
        assert!(list.update(&x, n, 1.0, 0.1, 0.5, |_| 0));
        assert_eq!(list.builds(), 2);
        // A new skin, cut-off or size rebuilds too.
        assert!(list.update(&x, n, 1.0, 0.1, 0.6, |_| 0));
        assert!(list.update(&x, n, 1.1, 0.1, 0.6, |_| 0));
        assert!(list.update(&x, n - 1, 1.1, 0.1, 0.6, |_| 0));
        assert_eq!(list.builds(), 5);
        assert_eq!(list.len(), n - 1);
    }

    #[test]
    fn verlet_list_gives_up_on_non_finite_and_collapsed_clouds() {
        let mut list = VerletList::<2>::new();
        let mut x = cloud::<2>(8, 500, 20.0);
        assert!(list.update(&x, 500, 1.0, 0.0, 0.2, |_| 0));
        x[17] = f64::NAN;
        assert!(!list.update(&x, 500, 1.0, 0.0, 0.2, |_| 0));
        assert!(list.is_empty());
        let mut out = vec![[1, 2]];
        assert!(!list.close_pairs(0.0, &mut out));
        assert!(out.is_empty());
        x[17] = f64::INFINITY;
        assert!(!list.update(&x, 500, 1.0, 0.0, 0.2, |_| 0));
        x[17] = 3.0;
        assert!(!list.update(&x, 500, f64::NAN, 0.0, 0.2, |_| 0));
        assert!(!list.update(&x, 500, 1.0, 0.0, 0.0, |_| 0));
        assert!(list.update(&x, 500, 1.0, 0.0, 0.2, |_| 0));
        // 2000 points in a 1 × 1 box, cut-off 1: about 2000 candidates each,
        // more than VERLET_MAX_CANDIDATES.
        let x = cloud::<2>(9, 2000, 1.0);
        assert!(!list.update(&x, 2000, 1.0, 0.0, 0.2, |_| 0));
        // Close pairs need r_near ≥ the asked cut-off.
        let x = cloud::<2>(10, 500, 20.0);
        assert!(list.update(&x, 500, 1.0, 0.3, 0.2, |_| 0));
        assert!(!list.close_pairs(0.31, &mut out));
        assert!(list.close_pairs(0.3, &mut out));
        let brute: Vec<[u32; 2]> = pairs_within_brute::<2>(&x, 500, 0.3 + 1e-12);
        assert_eq!(out, brute);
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
