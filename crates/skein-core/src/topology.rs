//! # Communication topology
//!
//! docs/model.md §3 (the paper's §3.1 and Definition 1, eq. 6). The communication
//! neighbours `C_i(t)` of agent `i`, with weights `a_ij = a*` (symmetric, the
//! paper's simulation; the energy guarantee needs `a_ij = a_ji`), come from one
//! of two modes (a **\[choice\]**, both available):
//!
//! - **fixed**: an explicit undirected edge list, for all time;
//! - **proximity**: with `0 < r_a < r_nb < r_s` (Euclidean), the neighbours
//!   during `[t_k, t_{k+1})`, `t_k = t_0 + k τ_d`, are
//!   `N_i(t_k) ∩ S_i(t)`, where `N_i(t_k) = { j : |x_i(t_k) − x_j(t_k)| < r_nb }`
//!   is sampled at the dwell instant and `S_i(t) = { j : |x_i − x_j| < r_s }`;
//!   optionally only inside the alliance.
//!
//! The graph is stored as undirected edges with an `active` flag each, and
//! as CSR rows: per agent its neighbours, ascending, each with the flag of
//! their edge beside it. In proximity mode an edge of `N_i(t_k)` is
//! switched off (on) exactly when its pair crosses `r_s` outward (inward):
//! the simulation driver locates those crossings and calls [`Topology::toggle`],
//! so the right-hand side is smooth between switches.

use crate::buffers::refill;
use crate::error::ModelError;
use crate::initial::Uniform;
use crate::math::vector_at;
use crate::neighbors::{CellGrid, pairs_within, pairs_within_where};

/// Parameters of the proximity mode (Euclidean lengths).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proximity {
    /// Sensing range `r_s`: an edge stays active while `|x_i − x_j| < r_s`.
    pub r_s: f64,
    /// Neighbour radius `r_nb`: edges are sampled at dwell instants within it.
    pub r_nb: f64,
    /// Critical radius `r_a` (enters the Theorem 2 dwell bound only).
    pub r_a: f64,
    /// Dwell time `τ_d > 0` between re-samplings.
    pub dwell: f64,
    /// Sample neighbours only inside an agent's alliance.
    pub within_alliance: bool,
    /// How `r_s` crossings switch the graph (default [`Crossings::Locate`]).
    pub crossings: Crossings,
}

/// How the driver treats an edge whose pair crosses `r_s` inside a step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Crossings {
    /// Locate the earliest crossing by root finding on the dense output,
    /// redo the step to end on it and switch there (docs/model.md §14; default).
    /// Exact for the switched system, but every crossing ends a step: in a
    /// swarm of 10⁶ agents there are more crossings than steps.
    #[default]
    Locate,
    /// Switch every crossed edge at the end of the step it was seen in: an
    /// error of one step in the switching time, the cost of a step kept,
    /// for large swarms with a fixed-step method.
    StepEnd,
}

impl Proximity {
    /// Checks `0 < r_a < r_nb < r_s` and `dwell > 0`, all finite.
    pub fn new(r_s: f64, r_nb: f64, r_a: f64, dwell: f64, within_alliance: bool) -> Result<Self, ModelError> {
        for (name, value) in
            [("topology.r_s", r_s), ("topology.r_nb", r_nb), ("topology.r_a", r_a), ("topology.dwell", dwell)]
        {
            if !value.is_finite() {
                return Err(ModelError::NotFinite { name, value });
            }
        }
        if !(0.0 < r_a && r_a < r_nb && r_nb < r_s) {
            return Err(ModelError::Order {
                expected: "0 < topology.r_a < topology.r_nb < topology.r_s",
                found: format!("r_a = {r_a}, r_nb = {r_nb}, r_s = {r_s}"),
            });
        }
        if dwell <= 0.0 {
            return Err(ModelError::OutOfRange { name: "topology.dwell", value: dwell, expected: "> 0" });
        }
        Ok(Self { r_s, r_nb, r_a, dwell, within_alliance, crossings: Crossings::Locate })
    }
}

/// How communication neighbours are chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TopologyMode {
    /// An explicit undirected edge list, for all time.
    Fixed,
    /// Proximity neighbours re-sampled at dwell instants.
    Proximity(Proximity),
}

/// The communication graph: undirected edges with an active flag each.
#[derive(Debug, Clone)]
pub struct Topology {
    /// The mode.
    pub mode: TopologyMode,
    n: usize,
    edges: Vec<[u32; 2]>,
    active: Vec<bool>,
    offsets: Vec<u32>,
    /// The other end of each row entry.
    others: Vec<u32>,
    /// The flag of each row entry's edge (`active`, once per end).
    on: Vec<bool>,
    switches: u64,
    crossings: u64,
    sampled: bool,
    failed: Vec<bool>,
    version: u64,
    flags: u64,
}

/// The last [`GraphRows::version`] or [`GraphRows::flags`] handed out:
/// unique over all graphs of the process, so that a reader never takes new
/// rows or flags for the ones it copied (not even a clone's).
static VERSIONS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// A new version number ([`VERSIONS`]).
fn next_version() -> u64 {
    VERSIONS.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1
}

/// The communication graph's rows in CSR form, for readers that keep
/// copies of them: row `i` is entries `offsets[i]..offsets[i + 1]`, one per
/// edge at `i`, active or not, in ascending index `others[p]` of the other
/// end, with the edge's flag `on[p]`. `version` changes whenever the rows
/// do, `flags` whenever a flag does; neither is ever the same for two
/// different states.
#[derive(Debug, Clone, Copy)]
pub struct GraphRows<'a> {
    /// Row starts, `N + 1` of them.
    pub offsets: &'a [u32],
    /// The other end per entry.
    pub others: &'a [u32],
    /// The edge's flag per entry.
    pub on: &'a [bool],
    /// Changes whenever `offsets` or `others` do.
    pub version: u64,
    /// Changes whenever `on` does (with the same rows).
    pub flags: u64,
}

/// The random geometric graph of `n` points drawn uniform (seeded, `x` then
/// `y` of each point) in a square of side `sqrt(n / density)`, linked below
/// `range`: the communication graph of a swarm in a plane, for the
/// benchmarks and tests of the spectra (`random_geometric(10⁵, 1/1.44, 2.8,
/// 5)` is the graph of `cargo bench -p skein-core --bench spectrum`).
pub fn random_geometric(n: usize, density: f64, range: f64, seed: u64) -> Result<Topology, ModelError> {
    let side = (n as f64 / density).sqrt();
    let mut rng = Uniform::new(seed);
    let x: Vec<f64> = (0..2 * n).map(|_| rng.unit() * side).collect();
    let pairs = pairs_within(&mut CellGrid::<2>::new(), &x, n, range);
    let edges: Vec<[usize; 2]> = pairs.into_iter().map(|[i, j]| [i as usize, j as usize]).collect();
    Topology::fixed(n, &edges)
}

impl Topology {
    /// A fixed graph on `n` agents from 0-based undirected edges. Rejects
    /// self-loops, unknown agents and duplicates.
    pub fn fixed(n: usize, edges: &[[usize; 2]]) -> Result<Self, ModelError> {
        let mut seen = std::collections::HashSet::new();
        let mut list = Vec::with_capacity(edges.len());
        for (k, &[i, j]) in edges.iter().enumerate() {
            for id in [i, j] {
                if id >= n {
                    return Err(ModelError::UnknownAgent { context: format!("topology.edges[{k}]"), id: id + 1, n });
                }
            }
            if i == j {
                return Err(ModelError::Structure(format!("topology.edges[{k}]: self-loop on agent {}", i + 1)));
            }
            let key = [i.min(j) as u32, i.max(j) as u32];
            if !seen.insert(key) {
                return Err(ModelError::Structure(format!(
                    "topology.edges[{k}]: duplicate edge {}-{}",
                    key[0] + 1,
                    key[1] + 1
                )));
            }
            list.push(key);
        }
        let mut t = Self {
            mode: TopologyMode::Fixed,
            n,
            edges: list,
            active: Vec::new(),
            offsets: Vec::new(),
            others: Vec::new(),
            on: Vec::new(),
            switches: 0,
            crossings: 0,
            sampled: false,
            failed: vec![false; n],
            version: 0,
            flags: 0,
        };
        t.rebuild_adjacency();
        Ok(t)
    }

    /// An empty proximity graph on `n` agents; call [`Topology::resample`] at `t_0`.
    pub fn proximity(n: usize, p: Proximity) -> Self {
        let mut t = Self {
            mode: TopologyMode::Proximity(p),
            n,
            edges: Vec::new(),
            active: Vec::new(),
            offsets: Vec::new(),
            others: Vec::new(),
            on: Vec::new(),
            switches: 0,
            crossings: 0,
            sampled: false,
            failed: vec![false; n],
            version: 0,
            flags: 0,
        };
        t.rebuild_adjacency();
        t
    }

    fn rebuild_adjacency(&mut self) {
        refill(&mut self.active, self.edges.len(), true);
        self.rebuild_csr();
    }

    fn rebuild_csr(&mut self) {
        let mut degree = vec![0u32; self.n + 1];
        for &[i, j] in &self.edges {
            degree[i as usize + 1] += 1;
            degree[j as usize + 1] += 1;
        }
        for k in 0..self.n {
            degree[k + 1] += degree[k];
        }
        self.offsets = degree;
        let mut fill = self.offsets.clone();
        refill(&mut self.others, self.edges.len() * 2, 0);
        refill(&mut self.on, self.edges.len() * 2, false);
        for (&[i, j], &active) in self.edges.iter().zip(&self.active) {
            for (a, b) in [(i, j), (j, i)] {
                let slot = &mut fill[a as usize];
                (self.others[*slot as usize], self.on[*slot as usize]) = (b, active);
                *slot += 1;
            }
        }
        // A fixed neighbour order (ascending id) keeps every sum
        // deterministic. The rows of a sorted edge list (a proximity graph's)
        // come out sorted; others are sorted here, a row at a time.
        let mut row = Vec::new();
        for i in 0..self.n {
            let r = self.offsets[i] as usize..self.offsets[i + 1] as usize;
            if !self.others[r.clone()].is_sorted() {
                row.clear();
                row.extend(self.others[r.clone()].iter().copied().zip(self.on[r.clone()].iter().copied()));
                row.sort_unstable();
                for ((j, on), (o, f)) in row.iter().zip(self.others[r.clone()].iter_mut().zip(&mut self.on[r])) {
                    (*o, *f) = (*j, *on);
                }
            }
        }
        self.version = next_version();
        self.flags = next_version();
    }

    /// The graph's rows and flags ([`GraphRows`]).
    pub fn rows(&self) -> GraphRows<'_> {
        GraphRows {
            offsets: &self.offsets,
            others: &self.others,
            on: &self.on,
            version: self.version,
            flags: self.flags,
        }
    }

    /// Re-samples `N_i(t_k)` at a dwell instant from positions `x` (flat,
    /// `n·D`); every sampled edge starts active (`r_nb < r_s`). `same_alliance`
    /// tells whether two agents share an alliance. Counts a switch when the
    /// active edge set changes (not at the first sampling). No-op in fixed mode.
    pub fn resample<const D: usize>(&mut self, x: &[f64], same_alliance: impl Fn(usize, usize) -> bool + Sync) {
        let n = self.n;
        self.resample_by(same_alliance, |r_nb, keep, out| {
            pairs_within_where(&mut CellGrid::<D>::new(), x, n, r_nb, keep, out)
        });
    }

    /// [`Topology::resample`] with the pairs found by `find(r_nb, keep,
    /// out)`: every pair `[i, j]`, `i < j`, closer than `r_nb` with
    /// `keep(i, j)`, ascending, into `out` (as [`pairs_within_where`] finds
    /// them; a caller with Verlet lists at the same positions may use
    /// [`crate::neighbors::VerletList::pairs_within_where`]).
    pub fn resample_by(
        &mut self,
        same_alliance: impl Fn(usize, usize) -> bool + Sync,
        find: impl FnOnce(f64, &(dyn Fn(usize, usize) -> bool + Sync), &mut Vec<[u32; 2]>),
    ) {
        let TopologyMode::Proximity(p) = self.mode else { return };
        // The old edge list goes before the new one is made: the rows still
        // hold the old graph for the comparison below, so the two lists
        // (126 MB each at 10⁶ agents) are never held together.
        drop(std::mem::take(&mut self.edges));
        let failed = &self.failed;
        let keep = |i: usize, j: usize| !failed[i] && !failed[j] && (!p.within_alliance || same_alliance(i, j));
        let mut edges = Vec::new();
        find(p.r_nb, &keep, &mut edges);
        let changed = self.active_edges_by_rows().ne(edges.iter().copied());
        self.edges = edges;
        self.rebuild_adjacency();
        if self.sampled && changed {
            self.switches += 1;
        }
        self.sampled = true;
    }

    /// Removes agent `i` from the graph for good (it failed): its edges go,
    /// the other edges keep their flags; re-samplings leave it out. Counts a
    /// switch if it had an active edge.
    pub fn fail(&mut self, i: usize) {
        if self.failed[i] {
            return;
        }
        self.failed[i] = true;
        let had_active = self.neighbors(i).next().is_some();
        let keep: Vec<bool> = self.edges.iter().map(|&[a, b]| a as usize != i && b as usize != i).collect();
        let mut k = 0;
        self.edges.retain(|_| {
            k += 1;
            keep[k - 1]
        });
        let mut k = 0;
        self.active.retain(|_| {
            k += 1;
            keep[k - 1]
        });
        self.rebuild_csr();
        if had_active {
            self.switches += 1;
        }
    }

    /// Whether agent `i` has been removed by [`Topology::fail`].
    pub fn is_failed(&self, i: usize) -> bool {
        self.failed[i]
    }

    /// Number of active communication neighbours of `i`.
    pub fn degree(&self, i: usize) -> usize {
        self.neighbors(i).count()
    }

    /// Switches edge `e` on or off (an `r_s` crossing) and counts the switch.
    pub fn toggle(&mut self, e: usize) {
        self.active[e] = !self.active[e];
        for (a, b) in [(self.edges[e][0], self.edges[e][1]), (self.edges[e][1], self.edges[e][0])] {
            let r = self.offsets[a as usize] as usize..self.offsets[a as usize + 1] as usize;
            if let Ok(p) = self.others[r.clone()].binary_search(&b) {
                self.on[r.start + p] = self.active[e];
            }
        }
        self.flags = next_version();
        self.switches += 1;
        self.crossings += 1;
    }

    /// Number of `r_s` crossings so far (a subset of [`Topology::switches`]).
    pub fn crossings(&self) -> u64 {
        self.crossings
    }

    /// Bytes held by the edges, their flags and the rows.
    pub fn bytes(&self) -> usize {
        8 * self.edges.capacity()
            + self.active.capacity()
            + 4 * (self.offsets.capacity() + self.others.capacity())
            + self.on.capacity()
            + self.failed.capacity()
    }

    /// Number of agents.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the graph has no agents.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// All edges of the current interval, active or not.
    pub fn edges(&self) -> &[[u32; 2]] {
        &self.edges
    }

    /// Whether edge `e` is active.
    #[inline(always)]
    pub fn is_active(&self, e: usize) -> bool {
        self.active[e]
    }

    /// The active edges.
    pub fn active_edges(&self) -> impl Iterator<Item = [u32; 2]> + '_ {
        self.edges.iter().zip(&self.active).filter(|(_, a)| **a).map(|(e, _)| *e)
    }

    /// The active edges `[i, j]`, `i < j`, ascending, read from the rows:
    /// the order of [`Topology::active_edges`] for a proximity graph, whose
    /// edge list is sorted.
    fn active_edges_by_rows(&self) -> impl Iterator<Item = [u32; 2]> + '_ {
        (0..self.n).flat_map(move |i| self.neighbors(i).filter(move |&j| j > i).map(move |j| [i as u32, j as u32]))
    }

    /// The active communication neighbours `C_i` of agent `i`, ascending.
    #[inline(always)]
    pub fn neighbors(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        let r = self.offsets[i] as usize..self.offsets[i + 1] as usize;
        self.others[r.clone()].iter().zip(&self.on[r]).filter(|(_, on)| **on).map(|(j, _)| *j as usize)
    }

    /// Number of graph switches so far (dwell re-samplings that changed the
    /// edge set, plus `r_s` crossings).
    pub fn switches(&self) -> u64 {
        self.switches
    }

    /// The proximity switching function of edge `e`, oriented so that it is
    /// negative while the flag agrees with the geometry:
    /// `|x_i − x_j|² − r_s²` for an active edge, its negative for an inactive one.
    #[inline]
    pub fn switching_value<const D: usize>(&self, e: usize, x: &[f64]) -> f64 {
        let [i, j] = self.edges[e];
        self.switching_value_at(e, (vector_at::<D>(x, i as usize) - vector_at::<D>(x, j as usize)).norm_squared())
    }

    /// [`Topology::switching_value`] of edge `e` from its squared length `d2`.
    #[inline]
    pub fn switching_value_at(&self, e: usize, d2: f64) -> f64 {
        let TopologyMode::Proximity(p) = self.mode else { return -1.0 };
        let g = d2 - p.r_s * p.r_s;
        if self.active[e] { g } else { -g }
    }

    /// The next dwell instant strictly after `t` (`t_k = k τ_d`), or infinity
    /// in fixed mode.
    pub fn next_dwell(&self, t: f64) -> f64 {
        match self.mode {
            TopologyMode::Fixed => f64::INFINITY,
            TopologyMode::Proximity(p) => {
                let mut k = (t / p.dwell).floor() + 1.0;
                // Guard against t = k τ_d lying a rounding error below a grid point.
                while k * p.dwell <= t {
                    k += 1.0;
                }
                k * p.dwell
            }
        }
    }

    /// The dense Laplacian-plus-leader matrix `La = L + B` (row-major `n×n`)
    /// of the active graph with weights `a`, and `b` on the AAs.
    pub fn la_matrix(&self, a: f64, b: f64, is_aa: impl Fn(usize) -> bool) -> Vec<f64> {
        let n = self.n;
        let mut m = vec![0.0; n * n];
        for [i, j] in self.active_edges() {
            let (i, j) = (i as usize, j as usize);
            m[i * n + j] -= a;
            m[j * n + i] -= a;
            m[i * n + i] += a;
            m[j * n + j] += a;
        }
        for i in 0..n {
            if is_aa(i) {
                m[i * n + i] += b;
            }
        }
        m
    }

    /// Agents with no path of active edges to any AA (the connectivity
    /// assumption of the paper's §4.2 fails for them), ascending.
    pub fn cut_off_from(&self, is_aa: impl Fn(usize) -> bool) -> Vec<usize> {
        let mut reached = vec![false; self.n];
        let mut stack: Vec<usize> = (0..self.n).filter(|&i| is_aa(i)).collect();
        for &i in &stack {
            reached[i] = true;
        }
        while let Some(i) = stack.pop() {
            for j in self.neighbors(i) {
                if !reached[j] {
                    reached[j] = true;
                    stack.push(j);
                }
            }
        }
        (0..self.n).filter(|&i| !reached[i]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_graph_neighbours_and_laplacian() {
        // Paper §5: edges 1-2, 1-3, 1-4, 2-4, 3-4 (0-based here).
        let t = Topology::fixed(4, &[[0, 1], [0, 2], [0, 3], [1, 3], [2, 3]]).unwrap();
        assert_eq!(t.neighbors(0).collect::<Vec<_>>(), vec![1, 2, 3]);
        assert_eq!(t.neighbors(1).collect::<Vec<_>>(), vec![0, 3]);
        assert_eq!(t.neighbors(3).collect::<Vec<_>>(), vec![0, 1, 2]);
        let la = t.la_matrix(1.0, 1.0, |i| i == 0);
        #[rustfmt::skip]
        let expected = vec![
             4.0, -1.0, -1.0, -1.0,
            -1.0,  2.0,  0.0, -1.0,
            -1.0,  0.0,  2.0, -1.0,
            -1.0, -1.0, -1.0,  3.0,
        ];
        assert_eq!(la, expected);
        assert!(t.cut_off_from(|i| i == 0).is_empty());
    }

    #[test]
    fn bad_edges_are_rejected() {
        assert!(Topology::fixed(3, &[[0, 0]]).unwrap_err().to_string().contains("self-loop"));
        assert!(Topology::fixed(3, &[[0, 1], [1, 0]]).unwrap_err().to_string().contains("duplicate"));
        assert!(matches!(Topology::fixed(3, &[[0, 5]]), Err(ModelError::UnknownAgent { id: 6, .. })));
    }

    #[test]
    fn proximity_resampling_and_switching() {
        let p = Proximity::new(3.0, 2.0, 0.5, 0.1, false).unwrap();
        let mut t = Topology::proximity(3, p);
        // Agents on a line at 0, 1.5, 4: only the first pair is within r_nb = 2.
        let x = [0.0, 0.0, 1.5, 0.0, 4.0, 0.0];
        t.resample::<2>(&x, |_, _| true);
        assert_eq!(t.edges(), &[[0, 1]]);
        assert_eq!(t.switches(), 0);
        t.resample::<2>(&[0.0, 0.0, 1.5, 0.0, 3.0, 0.0], |_, _| true);
        assert_eq!(t.edges(), &[[0, 1], [1, 2]]);
        assert_eq!(t.switches(), 1);
        t.resample::<2>(&x, |_, _| true);
        assert_eq!(t.switches(), 2);
        // The same graph again is no switch; an edge switched off by a
        // crossing and sampled on again is one.
        t.resample::<2>(&x, |_, _| true);
        assert_eq!(t.switches(), 2);
        t.toggle(0);
        assert_eq!(t.switches(), 3);
        t.resample::<2>(&x, |_, _| true);
        assert_eq!((t.switches(), t.neighbors(0).count()), (4, 1));
        assert!(t.switching_value::<2>(0, &x) < 0.0);
        // Pair moves to 3.5 apart: beyond r_s = 3, the oriented value turns positive.
        let x2 = [0.0, 0.0, 3.5, 0.0, 4.0, 0.0];
        assert!(t.switching_value::<2>(0, &x2) > 0.0);
        t.toggle(0);
        assert!(t.switching_value::<2>(0, &x2) < 0.0);
        assert_eq!(t.neighbors(0).count(), 0);
        assert_eq!(t.cut_off_from(|i| i == 0), vec![1, 2]);
        // within_alliance drops cross-alliance pairs.
        let p = Proximity::new(3.0, 2.0, 0.5, 0.1, true).unwrap();
        let mut t = Topology::proximity(3, p);
        t.resample::<2>(&x, |i, j| (i == 0) == (j == 0));
        assert!(t.edges().is_empty());
    }

    #[test]
    fn rows_follow_toggles_and_failures() {
        // Edges in no order (a fixed graph's), some toggled off, then an agent failed:
        // every row lists the active edges' other ends, ascending.
        let n = 40;
        let mut u = Uniform::new(3);
        let mut pairs: Vec<[usize; 2]> = (0..300)
            .map(|_| [(u.unit() * n as f64) as usize, (u.unit() * n as f64) as usize])
            .filter(|[i, j]| i != j)
            .map(|[i, j]| [i.min(j), i.max(j)])
            .collect();
        pairs.sort_unstable();
        pairs.dedup();
        pairs.reverse();
        pairs.swap(0, 50);
        let mut t = Topology::fixed(n, &pairs).unwrap();
        let check = |t: &Topology| {
            for i in 0..n {
                let mut expected: Vec<usize> = (0..t.edges().len())
                    .filter(|&e| t.is_active(e))
                    .filter_map(|e| match t.edges()[e].map(|k| k as usize) {
                        [a, b] if a == i => Some(b),
                        [a, b] if b == i => Some(a),
                        _ => None,
                    })
                    .collect();
                expected.sort_unstable();
                assert_eq!(t.neighbors(i).collect::<Vec<_>>(), expected, "agent {i}");
            }
        };
        let flags = t.rows().flags;
        (0..t.edges().len()).filter(|e| e % 4 == 1).for_each(|e| t.toggle(e));
        assert_ne!(t.rows().flags, flags);
        check(&t);
        t.toggle(1);
        check(&t);
        let version = t.rows().version;
        t.fail(pairs[7][0]);
        assert_ne!(t.rows().version, version);
        check(&t);
        assert_eq!(t.degree(pairs[7][0]), 0);
        // The edges (8 + 1 bytes each) and both rows' entries (2 · 5) at least.
        let e = t.edges().len();
        assert!(t.bytes() >= 19 * e + 4 * (n + 1), "{} bytes for {e} edges", t.bytes());
    }

    #[test]
    fn dwell_instants() {
        let p = Proximity::new(3.0, 2.0, 0.5, 0.1, false).unwrap();
        let t = Topology::proximity(1, p);
        assert_eq!(t.next_dwell(0.0), 0.1);
        assert_eq!(t.next_dwell(0.1), 2.0 * 0.1);
        assert_eq!(t.next_dwell(0.25), 3.0 * 0.1);
        assert!(Proximity::new(3.0, 4.0, 0.5, 0.1, false).is_err());
        assert!(Proximity::new(3.0, 2.0, 0.5, 0.0, false).is_err());
    }
}
