//! # The communication graph in slot order
//!
//! The right-hand side visits agents in the slot order of the Verlet lists
//! ([`crate::neighbors::VerletList`]: neighbours in space are neighbours in
//! memory). Reading each agent's communication neighbours from the
//! topology's rows ([`crate::topology::GraphRows`], agent order) would then
//! jump across memory; [`SlotGraph`] keeps a copy of those rows renumbered
//! into slots, with each edge's on/off flag beside it. Row `k` lists the
//! same neighbours as [`crate::topology::Topology::neighbors`] of the agent
//! in slot `k`, in the same (ascending) order, so sums over it are the same
//! bits.

use crate::buffers::refill;
#[cfg(feature = "parallel")]
use crate::neighbors::PARALLEL_COPY_MIN;
use crate::neighbors::VerletList;
use crate::parallel::split_lengths;
use crate::topology::GraphRows;

/// Slots per unit of work of a (parallel) gather.
const BLOCK: usize = 1 << 10;

/// The communication graph renumbered into the slot order of a
/// [`VerletList`] (module docs).
#[derive(Debug, Clone, Default)]
pub struct SlotGraph {
    /// The (list build, graph version) the rows were built for.
    key: Option<(u64, u64)>,
    /// The graph's [`GraphRows::flags`] at the last sync.
    flags: u64,
    /// `start[k]..start[k + 1]`: the entries of slot `k`.
    start: Vec<u32>,
    /// The slot of the other end per entry.
    adj: Vec<u32>,
    /// Whether each entry's edge is on.
    on: Vec<bool>,
}

impl SlotGraph {
    /// An empty copy; [`SlotGraph::sync`] fills it.
    pub fn new() -> Self {
        Self::default()
    }

    /// Brings the slot-order copy of the graph `g` (rows over the points of
    /// `list`, `N + 1` offsets) up to date. The rows are rebuilt when
    /// `g.version` changed or the lists were rebuilt since (the slots
    /// changed), each slot's row gathered from its point's row (in parallel
    /// for large swarms); otherwise, if the flags changed, each slot's
    /// flags are copied again from its point's row (the entries are in the
    /// same order).
    pub fn sync<const D: usize>(&mut self, list: &VerletList<D>, g: GraphRows<'_>) {
        let n = list.len();
        let rebuild = self.key != Some((list.builds(), g.version));
        if !rebuild && self.flags == g.flags {
            return;
        }
        if rebuild {
            self.start.clear();
            self.start.push(0);
            let mut total = 0;
            self.start.extend((0..n).map(|k| {
                let i = list.point(k);
                total += g.offsets[i + 1] - g.offsets[i];
                total
            }));
            refill(&mut self.adj, total as usize, 0);
            refill(&mut self.on, total as usize, false);
        }
        let start = &self.start;
        // The entries of the slots of block b, from its points' rows.
        let fill = |b: usize, adj: &mut [u32], on: &mut [bool]| {
            let mut p = 0;
            for k in b * BLOCK..((b + 1) * BLOCK).min(n) {
                let i = list.point(k);
                let r = g.offsets[i] as usize..g.offsets[i + 1] as usize;
                let m = r.len();
                on[p..p + m].copy_from_slice(&g.on[r.clone()]);
                if rebuild {
                    for (a, &j) in adj[p..p + m].iter_mut().zip(&g.others[r]) {
                        *a = list.slot(j as usize) as u32;
                    }
                }
                p += m;
            }
        };
        // Split at the blocks' first entries.
        let lengths = (0..n.div_ceil(BLOCK)).map(|b| (start[((b + 1) * BLOCK).min(n)] - start[b * BLOCK]) as usize);
        let parts = split_lengths(&mut self.adj, lengths.clone()).into_iter().zip(split_lengths(&mut self.on, lengths));
        let parts: Vec<_> = parts.enumerate().collect();
        #[cfg(feature = "parallel")]
        if n >= PARALLEL_COPY_MIN {
            use rayon::prelude::*;
            parts.into_par_iter().for_each(|(b, (a, o))| fill(b, a, o));
        } else {
            parts.into_iter().for_each(|(b, (a, o))| fill(b, a, o));
        }
        #[cfg(not(feature = "parallel"))]
        parts.into_iter().for_each(|(b, (a, o))| fill(b, a, o));
        self.key = Some((list.builds(), g.version));
        self.flags = g.flags;
    }

    /// The edges at slot `k` of the graph of the last [`SlotGraph::sync`],
    /// as the slot of the other end, in ascending index of the other point,
    /// and whether each is on.
    #[inline(always)]
    pub fn row(&self, k: usize) -> (&[u32], &[bool]) {
        let r = self.start[k] as usize..self.start[k + 1] as usize;
        (&self.adj[r.clone()], &self.on[r])
    }

    /// Bytes held by the copy.
    pub fn bytes(&self) -> usize {
        4 * (self.adj.capacity() + self.start.capacity()) + self.on.capacity()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::initial::Uniform;
    use crate::math::Vector;
    use crate::topology::Topology;

    fn cloud<const D: usize>(seed: u64, n: usize, side: f64) -> Vec<f64> {
        let mut u = Uniform::new(seed);
        let (lo, hi) = (Vector::<D>::zeros(), Vector::<D>::repeat(side));
        (0..n).flat_map(|_| u.in_box(&lo, &hi).as_slice().to_vec()).collect()
    }

    #[test]
    fn slot_order_graph_rows_are_the_ascending_neighbours() {
        let n = 600;
        let mut x = cloud::<2>(11, n, 25.0);
        let mut list = VerletList::<2>::new();
        let mut sg = SlotGraph::new();
        assert!(list.update(&x, n, 1.5, 0.0, 0.3, |_| 0));
        let mut u = crate::initial::Uniform::new(12);
        let mut edges: Vec<[u32; 2]> = (0..1500)
            .map(|_| {
                let (i, j) = ((u.unit() * n as f64) as u32, (u.unit() * n as f64) as u32);
                [i.min(j), i.max(j)]
            })
            .filter(|[i, j]| i != j)
            .collect();
        edges.sort_unstable();
        edges.dedup();
        // Unsorted (a fixed topology's order) and sorted (a proximity graph's).
        let mut shuffled = edges.clone();
        shuffled.reverse();
        shuffled.swap(3, 700);
        let graph = |edges: &[[u32; 2]]| {
            let pairs: Vec<[usize; 2]> = edges.iter().map(|&[i, j]| [i as usize, j as usize]).collect();
            let mut t = Topology::fixed(n, &pairs).unwrap();
            (0..edges.len()).filter(|e| e % 3 == 0).for_each(|e| t.toggle(e));
            t
        };
        let check = |list: &VerletList<2>, sg: &SlotGraph, edges: &[[u32; 2]], on_if: fn(usize) -> bool| {
            for i in 0..n {
                let mut expected: Vec<(u32, u32)> = edges
                    .iter()
                    .enumerate()
                    .filter_map(|(e, &[a, b])| {
                        (a as usize == i).then_some((b, e as u32)).or(((b as usize) == i).then_some((a, e as u32)))
                    })
                    .collect();
                expected.sort_unstable();
                let (row, on) = sg.row(list.slot(i));
                let row: Vec<u32> = row.iter().map(|&s| list.point(s as usize) as u32).collect();
                assert_eq!(row, expected.iter().map(|&(j, _)| j).collect::<Vec<_>>(), "agent {i}");
                let flags: Vec<bool> = expected.iter().map(|&(_, e)| on_if(e as usize)).collect();
                assert_eq!(on, &flags[..], "agent {i}");
            }
        };
        for e in [&shuffled, &edges] {
            let mut t = graph(e);
            sg.sync(&list, t.rows());
            check(&list, &sg, e, |e| e % 3 != 0);
            // Flags flipped with the same rows: gathered again.
            (0..e.len()).for_each(|e| t.toggle(e));
            sg.sync(&list, t.rows());
            check(&list, &sg, e, |e| e % 3 == 0);
        }
        // New slots after a rebuild.
        x.iter_mut().for_each(|c| *c = 25.0 - *c);
        assert!(list.update(&x, n, 1.5, 0.0, 0.3, |_| 0));
        assert_eq!(list.builds(), 2);
        sg.sync(&list, graph(&edges).rows());
        check(&list, &sg, &edges, |e| e % 3 != 0);
        list.copy_velocities(&x);
        assert_eq!(list.velocity(list.slot(17)).as_slice(), &x[34..36]);
    }
}
