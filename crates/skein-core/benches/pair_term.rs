//! Time of the pair term of one agent alone, at each SIMD level this
//! processor runs: [`ControlLaw::add_listed_pair_term`] (the candidate loop
//! over the cell's copy and the pair kernel, as the right-hand side runs
//! them) and [`ControlLaw::add_pair_term`] over the same pairs given one by
//! one (the kernel behind a scalar fill). One line per level, form and
//! number of pairs in range: nanoseconds per agent and per pair.
//!
//! The cells are drawn like those of `skein bench`'s swarms at 10⁵ agents
//! (the `swarm-100k` potential; per agent about 98 candidates, 54 listed,
//! 42 within range): candidates uniform in a square around the agent, the
//! listed ones those within 1.13 times the range. 256 agents with their
//! own cells per size, visited in turn, so that no branch pattern repeats.
//!
//! `cargo bench -p skein-core --bench pair_term [-- LEVEL…]` (LEVEL: `sse2`,
//! `avx2`, `avx512`; default every level this processor runs)

use std::hint::black_box;
use std::time::Instant;

use skein_core::control::{BetweenAlliances, ControlLaw, Listed, PairChunk, Sensed};
use skein_core::initial::Uniform;
use skein_core::math::Vector;
use skein_core::neighbors::{CellCandidates, Slot, WORD};
use skein_core::potential::{DEFAULT_CAP_EPSILON, LeaderPotential, LeaderPotentialKind, PairPotential};
use skein_core::simd;

/// Agents (cells) per size.
const AGENTS: usize = 256;
/// Pair terms timed per line at 32 pairs (fewer for more pairs, and an
/// eighth at the SSE2 level, whose fused multiply-adds are calls).
const CALLS: usize = 2_000_000;

/// One sensing agent at the origin and its cell's candidates.
struct Agent {
    cell: CellCandidates<2>,
    mask: Vec<u16>,
    /// The listed candidates within range, in candidate order.
    sensed: Vec<Sensed<2>>,
}

fn law() -> ControlLaw {
    ControlLaw {
        pair: PairPotential::new(1.0, 1.0, 0.2, 0.2, 1.0, 2.5, DEFAULT_CAP_EPSILON).expect("valid potential"),
        leader: LeaderPotential::new(LeaderPotentialKind::Quadratic, 1.0, 1.0).expect("valid leader potential"),
        a: 2.0,
        b: 2.0,
        between_alliances: BetweenAlliances::Repulsive,
        k_shape: skein_core::control::DEFAULT_K_SHAPE,
    }
}

/// An agent with about `pairs` candidates within range (98/42 candidates
/// per pair, a fifth of them of another alliance).
fn agent(law: &ControlLaw, r: &mut Uniform, pairs: usize) -> Agent {
    let range = law.pair.range;
    let listed_radius = 1.13 * range;
    // 54 of 98 candidates within the listed radius.
    let half = (std::f64::consts::PI * listed_radius * listed_radius * 98.0 / 54.0).sqrt() / 2.0;
    let count = (pairs * 98).div_ceil(42);
    let (lo, hi) = (Vector::<2>::repeat(-half), Vector::<2>::repeat(half));
    let slots: Vec<Slot<2>> = (0..count)
        .map(|_| {
            let x = r.in_box(&lo, &hi);
            Slot { x: [x[0], x[1]], tag: if r.unit() < 0.2 { 1 } else { 0 } }
        })
        .collect();
    let around: Vec<u32> = (0..count as u32).collect();
    let mut cell = CellCandidates::new();
    cell.fill(&around, &slots, u32::MAX);
    let mut mask = vec![0u16; count.div_ceil(WORD)];
    let mut sensed = Vec::new();
    for (m, s) in slots.iter().enumerate() {
        let d2 = s.x[0] * s.x[0] + s.x[1] * s.x[1];
        if d2 < listed_radius * listed_radius {
            mask[m / WORD] |= 1 << (m % WORD);
            if d2 < range * range {
                sensed.push(Sensed { x: Vector::<2>::from(s.x), attract: law.attracts(s.tag == 0, false) });
            }
        }
    }
    Agent { cell, mask, sensed }
}

fn main() {
    let law = law();
    let mut r = Uniform::new(7);
    let sizes = [8, 16, 24, 32, 40, 48, 64, 96];
    let cells: Vec<Vec<Agent>> = sizes.iter().map(|&p| (0..AGENTS).map(|_| agent(&law, &mut r, p)).collect()).collect();
    let x_i = Vector::<2>::zeros();
    let mut chunk = PairChunk::new();
    // `-- avx2` (any level names): those levels only.
    let wanted: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with('-')).collect();
    let levels = simd::available().into_iter().filter(|l| wanted.is_empty() || wanted.iter().any(|w| w == l.as_str()));
    println!("level   form     pairs/agent  listed/agent  ns/agent  ns/pair");
    for level in levels {
        simd::set_level(Some(level)).expect("an available level");
        for (agents, &size) in cells.iter().zip(&sizes) {
            let per_agent = |count: usize| count as f64 / AGENTS as f64;
            let pairs = per_agent(agents.iter().map(|a| a.sensed.len()).sum());
            let listed =
                per_agent(agents.iter().map(|a| a.mask.iter().map(|w| w.count_ones() as usize).sum::<usize>()).sum());
            let calls = CALLS * 32 / size / if level == simd::Level::Sse2 { 8 } else { 1 };
            for form in ["listed", "iterated"] {
                let mut u = Vector::<2>::zeros();
                let start = Instant::now();
                for k in 0..calls {
                    let a = &agents[k % AGENTS];
                    u = match form {
                        "listed" => {
                            let list = Listed { mask: &a.mask, cell: &a.cell, alliance: 0, shaped: false };
                            law.add_listed_pair_term(u, black_box(&x_i), list, &mut chunk)
                        }
                        _ => law.add_pair_term(u, black_box(&x_i), a.sensed.iter().copied()),
                    };
                }
                let ns = start.elapsed().as_secs_f64() * 1e9 / calls as f64;
                black_box(u);
                println!("{:<7} {form:<8} {pairs:>11.1} {listed:>13.1} {ns:>9.1} {:>8.2}", level.as_str(), ns / pairs);
            }
        }
    }
}
