//! # `r_s` crossings: which edges switch in a step
//!
//! docs/model.md §3 and §14. In proximity mode an edge `e = (i, j)` must
//! switch when its pair crosses the sensing range `r_s`; its *switching
//! value* `g_e = ±(|x_i − x_j|² − r_s²)` (`+` for an active edge, `−` for an
//! inactive one) is negative while the flag agrees with the geometry, and
//! the edges to switch after a step are those with `g_e ≥ 0`.
//!
//! **The watch list.** Testing every edge after every step reads both ends
//! of every edge: about 15 edges per agent once a large swarm has
//! gathered. [`CrossingWatch`] tests them all only now and then. The length
//! of an edge changes by at most `|Δ_i − Δ_j|`, where `Δ_i` is agent `i`'s
//! displacement, and `|Δ_i − Δ_j| ≤ |Δ_i − Δ_k| + |Δ_j − Δ_k|` for any
//! agent `k`. At a *full scan* the watch keeps every position, an *anchor*
//! `k(i)` per agent (the AA of its alliance: a formation moves with it)
//! and the edges whose length lies within a band `δ` of `r_s`, those that
//! cross, and those whose two ends have different anchors. Until some
//! agent has moved more than `δ/2` relative to its anchor since then, an
//! edge outside that list (its flag agreeing with its side of `r_s`) cannot
//! have crossed: only the list's edges are tested, after one pass over the
//! agents that checks the displacements. The edges found are the same, in
//! the same (ascending) order, as those of a full scan: the result does not
//! depend on `δ` or on the anchors (tested). The band is half the gap
//! `r_s − r_nb` between the sensing range and the sampling radius; right
//! after a re-sampling every edge is shorter than `r_nb`, so the band is
//! empty.
//!
//! The list is made again after a re-sampling, a failure or any switch it
//! did not report itself (the topology's version and switch count say so).

use crate::math::vector_at;
#[cfg(feature = "parallel")]
use crate::parallel::PARALLEL_MIN_AGENTS;
use crate::topology::{Topology, TopologyMode};

/// Relative margin on the band, against rounding in the lengths.
const MARGIN: f64 = 1e-3;

/// The edges that may cross `r_s` before some agent has moved `δ/2`
/// relative to its anchor (module docs).
#[derive(Debug, Clone, Default)]
pub struct CrossingWatch {
    /// The topology (rows version, switch count) the list holds for.
    key: Option<(u64, u64)>,
    /// Positions at the full scan (point order, `N·D`).
    x_ref: Vec<f64>,
    /// The anchor `k(i)` of each agent at the full scan.
    anchor: Vec<u32>,
    /// The band's edges, the crossing ones and those between anchors at
    /// the full scan, ascending.
    edges: Vec<u32>,
    /// `δ`; `None`: the default, half of `r_s − r_nb`.
    band: Option<f64>,
    /// Full scans so far.
    full_scans: u64,
}

impl CrossingWatch {
    /// A watch with the default band.
    pub fn new() -> Self {
        Self::default()
    }

    /// A watch with band `δ` (0: a full scan at every call).
    pub fn with_band(band: f64) -> Self {
        Self { band: Some(band), ..Self::default() }
    }

    /// Full scans so far.
    pub fn full_scans(&self) -> u64 {
        self.full_scans
    }

    /// Every edge of `topo` with `g_e ≥ 0` at positions `x` (point order,
    /// `N·D`), ascending, into `crossed` (cleared first). `anchor(i)` is the
    /// agent whose motion agent `i`'s is measured against (read at full
    /// scans only; any agent is correct, one that moves with `i` is fast).
    /// The caller switches exactly the edges it then keeps of `crossed` and
    /// says how many with [`CrossingWatch::will_switch`].
    pub fn scan<const D: usize>(
        &mut self,
        topo: &Topology,
        x: &[f64],
        anchor: impl Fn(usize) -> usize + Sync,
        crossed: &mut Vec<usize>,
    ) {
        crossed.clear();
        let TopologyMode::Proximity(p) = topo.mode else { return };
        let band = self.band.unwrap_or(0.5 * (p.r_s - p.r_nb));
        let usable = band.is_finite() && band > 0.0 && band < p.r_s;
        let key = Some((topo.rows().version, topo.switches()));
        if usable && self.key == key && self.within::<D>(topo, x, 0.5 * band * (1.0 - MARGIN)) {
            let g = |e: u32| topo.switching_value::<D>(e as usize, x);
            crossed.extend(self.edges.iter().filter(|&&e| g(e) >= 0.0).map(|&e| e as usize));
            return;
        }
        // The full scan.
        let n = x.len() / D;
        self.anchor.clear();
        self.anchor.extend((0..n).map(|i| anchor(i) as u32));
        let (lo, hi) = (p.r_s - band * (1.0 + MARGIN), p.r_s + band * (1.0 + MARGIN));
        let (lo2, hi2) = (lo * lo, hi * hi);
        let anchors = &self.anchor;
        let kept = |e: usize| {
            // The squared length as `Topology::switching_value` computes it.
            let [i, j] = topo.edges()[e].map(|k| k as usize);
            let d2 = (vector_at::<D>(x, i) - vector_at::<D>(x, j)).norm_squared();
            let watched = (d2 >= lo2 && d2 <= hi2) || anchors[i] != anchors[j];
            (topo.switching_value_at(e, d2) >= 0.0 || !usable || watched).then_some(e as u32)
        };
        let m = topo.edges().len();
        self.edges.clear();
        #[cfg(feature = "parallel")]
        if m >= PARALLEL_MIN_AGENTS {
            use rayon::prelude::*;
            self.edges.par_extend((0..m).into_par_iter().filter_map(kept));
        } else {
            self.edges.extend((0..m).filter_map(kept));
        }
        #[cfg(not(feature = "parallel"))]
        self.edges.extend((0..m).filter_map(kept));
        crossed.extend(self.edges.iter().map(|&e| e as usize).filter(|&e| topo.switching_value::<D>(e, x) >= 0.0));
        self.x_ref.clear();
        self.x_ref.extend_from_slice(x);
        self.key = if usable { key } else { None };
        self.full_scans += 1;
    }

    /// The caller is about to switch `count` of the edges the last scan
    /// found: the list still holds after those switches.
    pub fn will_switch(&mut self, count: usize) {
        if let Some((_, switches)) = &mut self.key {
            *switches += count as u64;
        }
    }

    /// Whether every agent that has not failed has moved less than `limit`
    /// relative to its anchor since the full scan (`!(d2 <= limit²)` also
    /// catches NaN).
    fn within<const D: usize>(&self, topo: &Topology, x: &[f64], limit: f64) -> bool {
        let limit2 = limit * limit;
        let n = x.len() / D;
        if self.x_ref.len() != x.len() || self.anchor.len() != n {
            return false;
        }
        let r = &self.x_ref;
        let agent = |i: usize| {
            let k = self.anchor[i] as usize;
            let d2: f64 = (0..D).map(|c| ((x[i * D + c] - r[i * D + c]) - (x[k * D + c] - r[k * D + c])).powi(2)).sum();
            d2 <= limit2 || topo.is_failed(i)
        };
        #[cfg(feature = "parallel")]
        if n >= PARALLEL_MIN_AGENTS {
            use rayon::prelude::*;
            return (0..n).into_par_iter().with_min_len(4096).all(agent);
        }
        (0..n).all(agent)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::initial::Uniform;
    use crate::topology::Proximity;

    /// Every crossing edge, by testing them all.
    fn all_crossing(topo: &Topology, x: &[f64]) -> Vec<usize> {
        (0..topo.edges().len()).filter(|&e| topo.switching_value::<2>(e, x) >= 0.0).collect()
    }

    #[test]
    fn the_watch_finds_the_edges_of_a_full_scan_at_every_step() {
        // 2,000 agents (parallel scans) in nine groups by tile, each group
        // drifting its own way around its first agent (the anchor), with
        // jitter and a few fast agents; each step's crossings switched (all,
        // or a prefix as a located crossing does); re-samplings, a failure,
        // a jump of one agent, a NaN. The default band, a wide one and none
        // (a full scan every time) find the same edges as testing every
        // edge.
        let n = 2000;
        let p = Proximity::new(2.2, 1.8, 0.5, 0.5, false).unwrap();
        let mut u = Uniform::new(7);
        let x0: Vec<f64> = (0..2 * n).map(|_| 45.0 * u.unit()).collect();
        let group: Vec<usize> =
            (0..n).map(|i| (x0[2 * i] / 15.0) as usize * 3 + (x0[2 * i + 1] / 15.0) as usize).collect();
        let first: Vec<usize> = (0..9).map(|g| group.iter().position(|&h| h == g).unwrap()).collect();
        let anchor = |i: usize| first[group[i]];
        for band in [None, Some(1.0), Some(0.0)] {
            let mut watch = band.map_or_else(CrossingWatch::new, CrossingWatch::with_band);
            let mut topo = Topology::proximity(n, p);
            let mut x = x0.clone();
            topo.resample::<2>(&x, |_, _| true);
            let mut u = Uniform::new(8);
            let (mut crossed, mut switched) = (Vec::new(), 0);
            for step in 0..300 {
                let speed = if step % 50 < 10 { 0.2 } else { 0.01 };
                for i in 0..n {
                    let fast = if i % 97 == 0 { 5.0 } else { 1.0 };
                    let drift = [0.05 * (group[i] % 3) as f64, -0.02 * (group[i] / 3) as f64];
                    for c in 0..2 {
                        x[2 * i + c] += (u.unit() - 0.5) * speed * fast + drift[c];
                    }
                }
                match step {
                    120 => topo.resample::<2>(&x, |_, _| true),
                    150 => topo.fail(17),
                    200 => x[2 * 5] += 3.0,
                    _ => {}
                }
                let nan = step == 250;
                if nan {
                    x[3] = f64::NAN;
                }
                watch.scan::<2>(&topo, &x, anchor, &mut crossed);
                assert_eq!(crossed, all_crossing(&topo, &x), "band {band:?}, step {step}");
                if nan {
                    x[3] = x0[3];
                    continue;
                }
                let keep = if step % 3 == 0 { crossed.len() / 2 } else { crossed.len() };
                crossed.truncate(keep);
                watch.will_switch(crossed.len());
                for &e in &crossed {
                    topo.toggle(e);
                }
                switched += crossed.len();
            }
            assert!(switched > 200, "band {band:?}: {switched} switches");
            match band {
                Some(0.0) => assert_eq!(watch.full_scans(), 300),
                _ => assert!(watch.full_scans() < 150, "band {band:?}: {} full scans", watch.full_scans()),
            }
        }
    }
}
