//! # Control law
//!
//! docs/model.md §7, the paper's eq. 7 in its no-collision form eq. 13:
//!
//! ```text
//! u_i =   Σ_{j ∈ P_i}  φ_a'(d_ij) n_ij          pairwise potential (sensing)
//!       + g_i φ_l'(d_il) n_il                   AA only: leader potential
//!       − Σ_{j ∈ C_i}  a_ij (v_i − v_j)         velocity consensus (messages)
//!       − b_i (v_i − v_l)                       AA only: leader velocity
//!       + u_l                                   leader feed-forward
//! ```
//!
//! **Formation shapes** (a **\[choice\]** per alliance, [`crate::shape`]):
//! an agent with a slot `p_i` replaces the attractive part of φ_a inside its
//! alliance by a spring towards the desired displacement to each
//! communication neighbour `j` of its alliance,
//!
//! ```text
//! + Σ_{j ∈ C_i, same alliance}  k_f ( (x_j − x_i) − (p_j − p_i) )
//! ```
//!
//! the force of the potential `½ k_f |x_j − x_i − (p_j − p_i)|²` per edge,
//! while the repulsive part of φ_a (collision avoidance) keeps acting between
//! every pair; an AA's leader term then pulls it to `x_l + c_a + p_i`.
//!
//! **Vehicle limits** (docs/model.md §4 with saturation): `|u_i| ≤ u_max` by
//! scaling, and `|v_i| ≤ v_max` by removing the outward part `u·v̂` of the
//! control, linearly over the band `[(1 − β) v_max, v_max]` and entirely at
//! `v_max`, so that `d|v_i|/dt = u·v̂ ≤ 0` on the sphere `|v_i| = v_max`:
//! the exact flow never exceeds it. Beyond `v_max` (reached only by
//! integration error) the outward part is reversed, linearly up to fully at
//! `(1 + β) v_max`, so that such a drift returns. Measured on a 12-agent
//! dopri5 run (`random_formation`, seed 0): the largest `|v_i|/v_max − 1`
//! is 5.4e-9 at rtol 1e-8 and 2.7e-11 at rtol 1e-10, against 1.5e-6 and
//! 1.1e-9 without the reversal.
//!
//! with `d_ij = ‖x_j − x_i‖_σ`, `n_ij = σ_ε(x_j − x_i)`, `d_il`, `n_il` on the
//! anchor error `x_l + c_a − x_i`. `P_i` is every other agent within the
//! interaction range (physical sensing, independent of the graph); between
//! agents of different alliances only the repulsive part acts by default (a
//! **\[choice\]**, [`BetweenAlliances`]). Obstacles add their force (docs/model.md §9).
//!
//! [`ControlLaw::control`] is the controller of one agent as a pure function
//! of what that agent knows: its own state, the states it senses, the
//! velocities its neighbours sent, and the leader's message if it is an AA.
//! The simulation's right-hand side computes exactly this function for
//! every agent (with Verlet lists, as its two halves
//! [`ControlLaw::add_listed_pair_term`] and [`ControlLaw::add_other_terms`],
//! which `control` is made of), and so can a process running on one
//! vehicle.

use crate::math::Vector;
use crate::neighbors::{Candidates, CellCandidates};
use crate::obstacle::Obstacles;
use crate::potential::{LeaderPotential, PairPotential, select_min};

/// Sensed agents per chunk of the pair term (a power of two and a multiple
/// of [`PAIR_LANES`]).
const PAIR_CHUNK: usize = 32;

/// Interleaved partial sums of the pair term (the sum is `((s_0 + s_1) +
/// (s_2 + s_3))` of the sums `s_l` over pairs `k ≡ l mod 4`): four
/// independent additions in flight instead of one chain.
const PAIR_LANES: usize = 4;

/// Which part of φ_a acts between agents of different alliances (a **\[choice\]**).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BetweenAlliances {
    /// Only the repulsive part, `min(φ_a', 0)` (default): alliances avoid
    /// each other without merging into one cluster.
    #[default]
    Repulsive,
    /// The full φ_a, as the paper writes it.
    Full,
}

/// What one agent knows of itself: its state, its formation slot, its limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentState<const D: usize> {
    /// Position `x_i`.
    pub x: Vector<D>,
    /// Velocity `v_i`.
    pub v: Vector<D>,
    /// Its slot `p_i` relative to the alliance's anchor, if its alliance
    /// flies a shape (`None`: the paper's lattice).
    pub slot: Option<Vector<D>>,
    /// Its speed and acceleration limits.
    pub limits: Limits,
}

impl<const D: usize> AgentState<D> {
    /// An agent with no slot and no limits.
    pub fn new(x: Vector<D>, v: Vector<D>) -> Self {
        Self { x, v, slot: None, limits: Limits::NONE }
    }
}

/// Speed and acceleration limits of a vehicle (infinite: none).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// `v_max > 0`, the largest speed.
    pub max_speed: f64,
    /// `u_max > 0`, the largest acceleration `|u_i|`.
    pub max_acceleration: f64,
    /// `β ∈ (0, 1]`: the outward control fades out over `[(1 − β) v_max, v_max]`
    /// (default [`DEFAULT_SPEED_BAND`]).
    pub speed_band: f64,
}

/// Default `β` of [`Limits::speed_band`]: 0.05, the last 5 % below `v_max`.
pub const DEFAULT_SPEED_BAND: f64 = 0.05;

impl Limits {
    /// No limits.
    pub const NONE: Limits =
        Limits { max_speed: f64::INFINITY, max_acceleration: f64::INFINITY, speed_band: DEFAULT_SPEED_BAND };

    /// `u` saturated: scaled to `|u| ≤ u_max`, then its outward part along
    /// `v` faded out near `v_max` (module docs). `|u| ≤ u_max` holds exactly
    /// in floating point.
    #[inline]
    pub fn saturate<const D: usize>(&self, v: &Vector<D>, mut u: Vector<D>) -> Vector<D> {
        let u2 = u.norm_squared();
        if u2 > self.max_acceleration * self.max_acceleration {
            u *= self.max_acceleration / u2.sqrt();
        }
        if self.max_speed.is_finite() {
            let speed = v.norm();
            let start = (1.0 - self.speed_band) * self.max_speed;
            if speed > start {
                let dir = v / speed;
                let outward = u.dot(&dir);
                if outward > 0.0 {
                    // keep < 0 beyond v_max: the outward part is reversed (module docs).
                    let keep = ((self.max_speed - speed) / (self.max_speed - start)).clamp(-1.0, 1.0);
                    u -= dir * (outward * (1.0 - keep));
                }
            }
        }
        // Rounding may leave |u| an ulp above u_max; the bound is exact.
        let limit2 = self.max_acceleration * self.max_acceleration;
        for _ in 0..4 {
            if u.norm_squared() <= limit2 {
                break;
            }
            u *= 1.0 - f64::EPSILON;
        }
        u
    }

    /// Whether there is no limit.
    pub fn is_none(&self) -> bool {
        self.max_speed == f64::INFINITY && self.max_acceleration == f64::INFINITY
    }
}

/// What a communication neighbour `j` sent: its state and, inside a shaped
/// alliance, its slot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighborMessage<const D: usize> {
    /// Position `x_j`.
    pub x: Vector<D>,
    /// Velocity `v_j`.
    pub v: Vector<D>,
    /// Its slot `p_j` if it is in the receiver's alliance and that alliance
    /// flies a shape.
    pub slot: Option<Vector<D>>,
}

/// What the virtual leader tells an AA: its anchor `x_l + c_a` and `v_l`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeaderMessage<const D: usize> {
    /// The AA's anchor `x_l + c_a`.
    pub anchor: Vector<D>,
    /// The leader's velocity `v_l`.
    pub v: Vector<D>,
}

/// Another agent as sensed: its position and whether the attractive part of
/// φ_a acts towards it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sensed<const D: usize> {
    /// Position `x_j`.
    pub x: Vector<D>,
    /// Whether the full φ_a acts (see [`ControlLaw::attracts`]); otherwise
    /// only its repulsive part `min(φ_a', 0)`.
    pub attract: bool,
}

/// Another agent as one agent senses it: its position and its alliance
/// (which decides whether φ_a attracts, [`ControlLaw::attracts`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensedAgent<const D: usize> {
    /// Position `x_j` (true, or as sensed with sampled sensing).
    pub x: Vector<D>,
    /// Its alliance (0-based).
    pub alliance: usize,
}

/// Everything one agent's controller reads (docs/model.md §Control): the
/// inputs of [`crate::model::Model::agent_control`].
#[derive(Debug, Clone, Copy)]
pub struct AgentInputs<'a, const D: usize> {
    /// Its own state, slot (in the formation frame) and limits.
    pub own: AgentState<D>,
    /// The other agents it senses (those beyond range weigh nothing), in
    /// ascending index, as the simulation sums them.
    pub sensed: &'a [SensedAgent<D>],
    /// The messages it uses from its communication neighbours, in the order
    /// of [`crate::topology::Topology::neighbors`].
    pub neighbors: &'a [NeighborMessage<D>],
    /// The leader's message, for an AA that has a usable one.
    pub leader: Option<LeaderMessage<D>>,
}

/// The gains and potentials of eq. 13, shared by every agent.
#[derive(Debug, Clone)]
pub struct ControlLaw {
    /// The pairwise potential φ_a.
    pub pair: PairPotential,
    /// The leader potential φ_l.
    pub leader: LeaderPotential,
    /// Velocity-consensus weight `a* = a_ij` (symmetric).
    pub a: f64,
    /// Leader-velocity gain `b* = b_i` of an AA.
    pub b: f64,
    /// What acts between alliances.
    pub between_alliances: BetweenAlliances,
    /// Gain `k_f` of the shape springs (default 10, the pair gain `k` of the
    /// paper's simulation).
    pub k_shape: f64,
}

/// Default [`ControlLaw::k_shape`].
pub const DEFAULT_K_SHAPE: f64 = 10.0;

impl ControlLaw {
    /// Whether the full φ_a (attraction included) acts between an agent and
    /// another: inside an alliance that flies the lattice, or between any two
    /// agents of different alliances with [`BetweenAlliances::Full`].
    #[inline(always)]
    pub fn attracts(&self, same_alliance: bool, shaped: bool) -> bool {
        if same_alliance { !shaped } else { self.between_alliances == BetweenAlliances::Full }
    }

    /// The pair term `φ_a'(d_ij) n_ij` of agent `i` at `x_i` from agent `j` at
    /// `x_j` (zero beyond the range; only its repulsive part unless `attract`).
    #[inline(always)]
    pub fn pair_force<const D: usize>(&self, x_i: &Vector<D>, x_j: &Vector<D>, attract: bool) -> Vector<D> {
        let z = x_j - x_i;
        let z2 = z.norm_squared();
        let p = &self.pair;
        if z2 >= p.range * p.range {
            return Vector::<D>::zeros();
        }
        // One square root serves both the σ-norm and σ_ε(z) = z / s.
        let s = (1.0 + p.sigma * z2).sqrt();
        let d = z2 / (s + 1.0);
        let phi = if attract { p.action(d) } else { p.action_repulsive(d) };
        z * (phi / s)
    }

    /// `Σ_k φ_a'(d_k) n_k` over the first `len` relative positions
    /// `z_k = x_j − x_i` (component `c` of `z_k` at `z[c][k]`, `|z_k|²` at
    /// `z2[k]`, all within range; `clip[k]` is `+∞`, or 0 where only the
    /// repulsive part acts), branch-free: the weights by
    /// [`PairPotential::pair_weight`] for the `len` pairs rounded up to a
    /// multiple of 8 (the extra ones are set to `z = 0` here, so weigh
    /// nothing), then each component summed in [`PAIR_LANES`] interleaved
    /// partial sums `k mod 4`, added pairwise at the end. The order is fixed
    /// by the order of the pairs, so the sum is the same for the same sensed
    /// agents in the same order. Not inlined: the candidate loop that fills
    /// the chunk stays small and keeps its registers.
    #[inline(never)]
    fn pair_forces<const D: usize>(
        &self,
        z: &mut [[f64; PAIR_CHUNK]; D],
        z2: &mut [f64; PAIR_CHUNK],
        clip: &[f64; PAIR_CHUNK],
        len: usize,
    ) -> Vector<D> {
        let forces = PairForces { pair: &self.pair, z, z2, clip, len };
        #[cfg(target_arch = "x86_64")]
        match crate::simd::wide() {
            crate::simd::Wide::Avx512(width) => return pulp::Simd::vectorize(width, PairForcesAt { forces, width }),
            crate::simd::Wide::Avx2(width) => return pulp::Simd::vectorize(width, PairForcesAt { forces, width }),
            crate::simd::Wide::None => {}
        }
        // SSE2, x86-64's baseline, or another architecture: no target
        // features to enable.
        forces.sum(Plain)
    }

    /// The control input `u_i` of eq. 13 for one agent, with its shape
    /// springs and saturated to its limits (module docs).
    ///
    /// `sensed`: every other agent it senses (positions; those beyond range
    /// contribute nothing). `neighbors`: the messages of `j ∈ C_i`.
    /// `leader`: the leader's message, for an AA only. `u_l`: the leader's
    /// acceleration, fed forward by every agent.
    #[inline]
    pub fn control<const D: usize>(
        &self,
        own: &AgentState<D>,
        sensed: impl IntoIterator<Item = Sensed<D>>,
        neighbors: impl IntoIterator<Item = NeighborMessage<D>>,
        leader: Option<&LeaderMessage<D>>,
        u_l: &Vector<D>,
        obstacles: &Obstacles<D>,
    ) -> Vector<D> {
        let u = self.add_pair_term(*u_l, &own.x, sensed);
        self.add_other_terms(own, u, neighbors, leader, obstacles)
    }

    /// `u + Σ_{j sensed} φ_a'(d_ij) n_ij`, the pair term of an agent at
    /// `x_i`: the pairs within range, in the order sensed, go in chunks of
    /// 32 to the SIMD kernel, whose sums are added to `u` one after another.
    #[inline]
    pub fn add_pair_term<const D: usize>(
        &self,
        mut u: Vector<D>,
        x_i: &Vector<D>,
        sensed: impl IntoIterator<Item = Sensed<D>>,
    ) -> Vector<D> {
        // Sensed agents go through the pair term in chunks: a straight-line
        // loop over a chunk lets the processor overlap the pairs' square
        // roots, divisions and bump polynomials; the sum stays in order.
        let mut z = [[0.0; PAIR_CHUNK]; D];
        let mut z2 = [0.0; PAIR_CHUNK];
        let mut clip = [0.0; PAIR_CHUNK];
        let mut len = 0;
        let range2 = self.pair.range * self.pair.range;
        for s in sensed {
            let zk = s.x - x_i;
            let zk2 = zk.norm_squared();
            // Only pairs within range stay in the chunk (beyond, φ_a' = 0);
            // written without a branch, as many candidates are out of range.
            // `len < PAIR_CHUNK` here; the mask tells the compiler so (no
            // bounds checks).
            let k = len & (PAIR_CHUNK - 1);
            for c in 0..D {
                z[c][k] = zk[c];
            }
            z2[k] = zk2;
            // `+∞` where φ_a attracts, else 0: a select on the bits, as a
            // branch here mispredicts at alliance borders.
            clip[k] = f64::from_bits(f64::INFINITY.to_bits() & (s.attract as u64).wrapping_neg());
            len = k + (zk2 < range2) as usize;
            if len == PAIR_CHUNK {
                u += self.pair_forces(&mut z, &mut z2, &clip, len);
                len = 0;
            }
        }
        if len > 0 {
            u += self.pair_forces(&mut z, &mut z2, &clip, len);
        }
        u
    }

    /// [`ControlLaw::add_pair_term`] over the agents a Verlet list names
    /// ([`Listed`]: the candidates of the agent's cell its mask selects;
    /// [`Sensed::attract`] by [`ControlLaw::attracts`] on the tags), with the
    /// same bits. With AVX-512 the candidates are read eight at a time from
    /// the cell's copy (plain vector loads: every agent of the cell reads
    /// the same copy), and those in the mask and within range compressed into
    /// the chunk by one instruction per component, instead of one candidate
    /// per loop turn; with AVX2 four at a time, compressed by a permutation
    /// (`CandidateGroups`). The chunks hold the same pairs in the same
    /// order. `chunk`: scratch, any [`PairChunk`] (one per thread).
    #[inline]
    pub fn add_listed_pair_term<const D: usize>(
        &self,
        u: Vector<D>,
        x_i: &Vector<D>,
        listed: Listed<'_, D>,
        chunk: &mut PairChunk<D>,
    ) -> Vector<D> {
        #[cfg(target_arch = "x86_64")]
        match crate::simd::wide() {
            crate::simd::Wide::Avx512(width) => {
                return pulp::Simd::vectorize(width, ListedPairs { law: self, width, u, x_i, listed, chunk });
            }
            crate::simd::Wide::Avx2(width) => {
                return pulp::Simd::vectorize(width, ListedPairs { law: self, width, u, x_i, listed, chunk });
            }
            crate::simd::Wide::None => {}
        }
        let Listed { mask, cell, alliance, shaped } = listed;
        let xs: [&[f64]; D] = std::array::from_fn(|c| cell.component(c));
        let tags = cell.tags();
        let sensed = Candidates::selected(cell.selectable(mask)).map(|m| Sensed {
            x: Vector::<D>::from_fn(|c, _| xs[c][m]),
            attract: self.attracts(tags[m] == alliance, shaped),
        });
        self.add_pair_term(u, x_i, sensed)
    }

    /// The terms of eq. 13 after the pair term `u` (consensus, shape
    /// springs, leader, obstacles), then the saturation: `u_i`.
    #[inline]
    pub fn add_other_terms<const D: usize>(
        &self,
        own: &AgentState<D>,
        mut u: Vector<D>,
        neighbors: impl IntoIterator<Item = NeighborMessage<D>>,
        leader: Option<&LeaderMessage<D>>,
        obstacles: &Obstacles<D>,
    ) -> Vector<D> {
        for m in neighbors {
            u -= (own.v - m.v) * self.a;
            if let (Some(p_i), Some(p_j)) = (own.slot, m.slot) {
                u += ((m.x - own.x) - (p_j - p_i)) * self.k_shape;
            }
        }
        if let Some(m) = leader {
            u += self.leader.force(&(m.anchor - own.x));
            u -= (own.v - m.v) * self.b;
        }
        if !obstacles.list.is_empty() {
            u += obstacles.force(&own.x);
        }
        if own.limits.is_none() { u } else { own.limits.saturate(&own.v, u) }
    }
}

/// The sensed agents of one agent as the Verlet lists hold them
/// ([`ControlLaw::add_listed_pair_term`]): a mask over the candidates of
/// its cell.
#[derive(Debug, Clone, Copy)]
pub struct Listed<'a, const D: usize> {
    /// Bit `b` of word `w`: candidate `WORD·w + b` of `cell` is sensed
    /// ([`crate::neighbors::WORD`]); the sum runs in candidate order.
    pub mask: &'a [u16],
    /// The positions and tags of the cell's candidates (`+∞`: not sensed).
    pub cell: &'a CellCandidates<D>,
    /// The sensing agent's tag: φ_a attracts towards points with the same.
    pub alliance: u32,
    /// Whether the sensing agent's alliance flies a shape.
    pub shaped: bool,
}

/// The chunk of the wide candidate loops: [`PAIR_CHUNK`] pairs and room for
/// one more group of the widest (8 candidates).
const LISTED_CHUNK: usize = PAIR_CHUNK + 8;

/// What the wide candidate loops test a group of candidates against, and
/// the cell's candidates.
#[cfg(target_arch = "x86_64")]
struct Sensing<'a, const D: usize> {
    /// The candidates' components ([`CellCandidates::component`]) and tags.
    xs: [&'a [f64]; D],
    tags: &'a [u32],
    /// The sensing agent's position.
    x_i: [f64; D],
    /// The interaction range, squared.
    range2: f64,
    /// The sensing agent's tag.
    alliance: u32,
    /// [`ControlLaw::attracts`] towards a candidate with the same tag, and
    /// with another.
    if_same: bool,
    if_other: bool,
}

/// The chunk [`ControlLaw::add_listed_pair_term`] fills with pairs for the
/// kernel (`z`, `|z|²` and `clip` per pair, as the kernel reads them):
/// scratch, kept by the caller from one agent to the next so that no call
/// clears a kilobyte first.
#[derive(Debug, Clone)]
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))] // read by the wide loops only
pub struct PairChunk<const D: usize> {
    z: [[f64; LISTED_CHUNK]; D],
    z2: [f64; LISTED_CHUNK],
    clip: [f64; LISTED_CHUNK],
}

impl<const D: usize> Default for PairChunk<D> {
    fn default() -> Self {
        Self { z: [[0.0; LISTED_CHUNK]; D], z2: [0.0; LISTED_CHUNK], clip: [0.0; LISTED_CHUNK] }
    }
}

impl<const D: usize> PairChunk<D> {
    /// An empty chunk.
    pub fn new() -> Self {
        Self::default()
    }
}

/// One width of [`ControlLaw::add_listed_pair_term`]'s candidate loop:
/// tests a group of a cell's candidates as one vector and compresses those
/// in the mask and within range to the end of the chunk, in order.
#[cfg(target_arch = "x86_64")]
trait CandidateGroups: pulp::Simd {
    /// Candidates per group: the `f64` lanes of one vector.
    const GROUP: usize;

    /// Group `g` (candidates `GROUP·g ..`) of the cell's candidates: `z =
    /// x_j − x_i`, `|z|²` (summed as
    /// [`Vector::norm_squared`] sums it) and `clip` (`+∞` where φ_a
    /// attracts, else 0), of the lanes whose bit of `lanes` is set and with
    /// `|z|² < range²` (a candidate not sensed is at `+∞`, never within
    /// range), written to `chunk` from pair `len` on, in order. Returns how
    /// many; the chunk's numbers past them are left undefined.
    fn put_group<const D: usize>(
        self,
        s: &Sensing<D>,
        g: usize,
        lanes: u8,
        chunk: &mut PairChunk<D>,
        len: usize,
    ) -> usize;
}

/// AVX-512: eight candidates per group, compressed by `vcompresspd`.
#[cfg(target_arch = "x86_64")]
impl CandidateGroups for pulp::x86::V4 {
    const GROUP: usize = 8;

    #[inline(always)]
    fn put_group<const D: usize>(
        self,
        s: &Sensing<D>,
        g: usize,
        lanes: u8,
        chunk: &mut PairChunk<D>,
        len: usize,
    ) -> usize {
        use pulp::cast;
        use std::arch::x86_64::{__m256i, __m512d};
        let f = self.avx512f;
        let zc: [__m512d; D] =
            std::array::from_fn(|c| f._mm512_sub_pd(cast(s.xs[c].as_chunks::<8>().0[g]), f._mm512_set1_pd(s.x_i[c])));
        let mut r2 = f._mm512_mul_pd(zc[0], zc[0]);
        for zc in &zc[1..] {
            r2 = f._mm512_add_pd(r2, f._mm512_mul_pd(*zc, *zc));
        }
        let t: __m256i = cast(s.tags.as_chunks::<8>().0[g]);
        let same = f._mm256_cmpeq_epi32_mask(t, cast([s.alliance; 8]));
        let keep = f._mm512_cmplt_pd_mask(r2, f._mm512_set1_pd(s.range2)) & lanes;
        let (if_same, if_other) = (0u8.wrapping_sub(s.if_same as u8), 0u8.wrapping_sub(s.if_other as u8));
        let attract = f._mm512_maskz_mov_pd((same & if_same) | (!same & if_other), f._mm512_set1_pd(f64::INFINITY));
        let put = |to: &mut [f64; LISTED_CHUNK], v: __m512d| {
            let packed: [f64; 8] = cast(f._mm512_maskz_compress_pd(keep, v));
            to[len..len + 8].copy_from_slice(&packed);
        };
        for (to, &v) in chunk.z.iter_mut().zip(&zc) {
            put(to, v);
        }
        put(&mut chunk.z2, r2);
        put(&mut chunk.clip, attract);
        keep.count_ones() as usize
    }
}

/// For each 4-bit mask, the 32-bit lanes that move the `f64` lanes it
/// selects to the front of a vector in order (`vpermd`): AVX2's stand-in
/// for a compress instruction. The lanes after them repeat lane 0.
#[cfg(target_arch = "x86_64")]
const LEFT_PACK: [[u32; 8]; 16] = {
    let mut table = [[0u32; 8]; 16];
    let mut mask = 0;
    while mask < 16 {
        let mut to = 0;
        let mut lane = 0;
        while lane < 4 {
            if mask >> lane & 1 == 1 {
                table[mask][2 * to] = 2 * lane as u32;
                table[mask][2 * to + 1] = 2 * lane as u32 + 1;
                to += 1;
            }
            lane += 1;
        }
        mask += 1;
    }
    table
};

/// AVX2: four candidates per group, compressed by a permutation from
/// [`LEFT_PACK`].
#[cfg(target_arch = "x86_64")]
impl CandidateGroups for pulp::x86::V3 {
    const GROUP: usize = 4;

    #[inline(always)]
    fn put_group<const D: usize>(
        self,
        s: &Sensing<D>,
        g: usize,
        lanes: u8,
        chunk: &mut PairChunk<D>,
        len: usize,
    ) -> usize {
        use pulp::cast;
        use std::arch::x86_64::{__m128i, __m256d, __m256i};
        let (avx, avx2) = (self.avx, self.avx2);
        let zc: [__m256d; D] = std::array::from_fn(|c| {
            avx._mm256_sub_pd(cast(s.xs[c].as_chunks::<4>().0[g]), avx._mm256_set1_pd(s.x_i[c]))
        });
        let mut r2 = avx._mm256_mul_pd(zc[0], zc[0]);
        for zc in &zc[1..] {
            r2 = avx._mm256_add_pd(r2, avx._mm256_mul_pd(*zc, *zc));
        }
        // `_CMP_LT_OQ`: false for NaN, as `<` is.
        let within = avx._mm256_movemask_pd(avx._mm256_cmp_pd::<0x11>(r2, avx._mm256_set1_pd(s.range2)));
        let keep = within as u8 & lanes;
        // The tags compared as 32-bit lanes, widened to the 64-bit lanes'
        // masks; `clip` the bits of +∞ where φ_a attracts.
        let t: __m128i = cast(s.tags.as_chunks::<4>().0[g]);
        let same = avx2._mm256_cvtepi32_epi64(self.sse2._mm_cmpeq_epi32(t, cast([s.alliance; 4])));
        let all = |on: bool| -> __m256i { cast([0u64.wrapping_sub(on as u64); 4]) };
        let attract = avx2._mm256_or_si256(
            avx2._mm256_and_si256(same, all(s.if_same)),
            avx2._mm256_andnot_si256(same, all(s.if_other)),
        );
        let clip = avx2._mm256_and_si256(attract, cast([f64::INFINITY.to_bits(); 4]));
        let order: __m256i = cast(LEFT_PACK[keep as usize]);
        let put = |to: &mut [f64; LISTED_CHUNK], v: __m256i| {
            let packed: [f64; 4] = cast(avx2._mm256_permutevar8x32_epi32(v, order));
            to[len..len + 4].copy_from_slice(&packed);
        };
        for (to, &v) in chunk.z.iter_mut().zip(&zc) {
            put(to, cast(v));
        }
        put(&mut chunk.z2, cast(r2));
        put(&mut chunk.clip, clip);
        keep.count_ones() as usize
    }
}

/// The arguments of [`ControlLaw::add_listed_pair_term`] on a wide level.
#[cfg(target_arch = "x86_64")]
struct ListedPairs<'a, W, const D: usize> {
    law: &'a ControlLaw,
    width: W,
    u: Vector<D>,
    x_i: &'a Vector<D>,
    listed: Listed<'a, D>,
    chunk: &'a mut PairChunk<D>,
}

#[cfg(target_arch = "x86_64")]
impl<W: CandidateGroups + PairWeights, const D: usize> pulp::WithSimd for ListedPairs<'_, W, D> {
    type Output = Vector<D>;

    /// [`CandidateGroups::GROUP`] of the cell's candidates per turn, for
    /// every group of the mask with a bit set. A chunk of [`PAIR_CHUNK`]
    /// pairs goes to the kernel as soon as it is full and the overflow
    /// moves to the front: the chunks of [`ControlLaw::add_pair_term`],
    /// pair for pair.
    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> Vector<D> {
        use crate::neighbors::WORD;
        let ListedPairs { law, width, mut u, x_i, listed, chunk } = self;
        let Listed { mask, cell, alliance, shaped } = listed;
        let sensing = Sensing {
            xs: std::array::from_fn(|c| cell.component(c)),
            tags: cell.tags(),
            x_i: std::array::from_fn(|c| x_i[c]),
            range2: law.pair.range * law.pair.range,
            alliance,
            if_same: law.attracts(true, shaped),
            if_other: law.attracts(false, shaped),
        };
        let per_word = WORD / W::GROUP;
        let group_bits = (1u32 << W::GROUP) - 1;
        let mut len = 0;
        for (w, &word) in cell.selectable(mask).iter().enumerate() {
            for h in 0..per_word {
                let lanes = (word as u32 >> (W::GROUP * h) & group_bits) as u8;
                if lanes == 0 {
                    continue;
                }
                len += width.put_group(&sensing, w * per_word + h, lanes, chunk, len);
                if len >= PAIR_CHUNK {
                    let PairChunk { z, z2, clip } = &mut *chunk;
                    u += PairForces { pair: &law.pair, z, z2, clip, len: PAIR_CHUNK }.sum(width);
                    len -= PAIR_CHUNK;
                    for a in z.iter_mut().chain([z2, clip]) {
                        a.copy_within(PAIR_CHUNK..PAIR_CHUNK + len, 0);
                    }
                }
            }
        }
        if len > 0 {
            let PairChunk { z, z2, clip } = &mut *chunk;
            u += PairForces { pair: &law.pair, z, z2, clip, len }.sum(width);
        }
        u
    }
}

/// The arguments of [`ControlLaw::pair_forces`], whose body is compiled for
/// each SIMD width of [`crate::simd`].
struct PairForces<'a, const D: usize, const N: usize = PAIR_CHUNK> {
    pair: &'a PairPotential,
    z: &'a mut [[f64; N]; D],
    z2: &'a mut [f64; N],
    clip: &'a [f64; N],
    /// At most [`PAIR_CHUNK`] (and `N`).
    len: usize,
}

impl<const D: usize, const N: usize> PairForces<'_, D, N> {
    /// The chunk's sum: its pairs padded to a multiple of 8 with `z = 0`,
    /// their weights by `width` ([`PairWeights`]), then each component in
    /// [`PAIR_LANES`] interleaved partial sums. Plain loops apart from the
    /// weights, vectorised by the compiler for the target features of the
    /// caller (the same operations in the same order at every width).
    #[inline(always)]
    fn sum(self, width: impl PairWeights) -> Vector<D> {
        let PairForces { pair: p, z, z2, clip, len } = self;
        // A multiple of PAD (8 ≥ the widest vector, 2·PAIR_LANES), at most
        // PAIR_CHUNK: the loops below then vectorise with no remainder at
        // every width. The lanes past `len` are set to `z = 0`, so weigh
        // nothing: `z·w = ±0`, and adding a zero leaves a partial sum as it
        // is (it starts at `+0`, and round-to-nearest never makes a sum `−0`
        // from a `+0` operand), so the sum is the one over the first `len`.
        const PAD: usize = 8;
        let padded = ((len + PAD - 1) & !(PAD - 1)).min(PAIR_CHUNK);
        for k in len..padded {
            z2[k] = 0.0;
            for zc in z.iter_mut() {
                zc[k] = 0.0;
            }
        }
        let mut w = [0.0; PAIR_CHUNK];
        width.pair_weights(p, &z2[..padded], &clip[..padded], &mut w[..padded]);
        let mut f = Vector::<D>::zeros();
        for c in 0..D {
            let mut acc = [0.0; PAIR_LANES];
            for g in 0..padded / PAIR_LANES {
                for l in 0..PAIR_LANES {
                    let k = g * PAIR_LANES + l;
                    acc[l] = z[c][k].mul_add(w[k], acc[l]);
                }
            }
            f[c] = (acc[0] + acc[1]) + (acc[2] + acc[3]);
        }
        f
    }
}

/// [`PairForces`] with the weights of one width, run by
/// [`pulp::Simd::vectorize`].
#[cfg(target_arch = "x86_64")]
struct PairForcesAt<'a, W, const D: usize> {
    forces: PairForces<'a, D>,
    width: W,
}

#[cfg(target_arch = "x86_64")]
impl<W: PairWeights, const D: usize> pulp::WithSimd for PairForcesAt<'_, W, D> {
    type Output = Vector<D>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> Vector<D> {
        self.forces.sum(self.width)
    }
}

/// How one SIMD width computes a chunk's pair weights
/// `w[k] = min(pair_weight(z2[k]), clip[k])` ([`PairPotential::pair_weight`]),
/// a multiple of 8 of them; every width gives the same bits.
trait PairWeights: Copy {
    fn pair_weights(self, p: &PairPotential, z2: &[f64], clip: &[f64], w: &mut [f64]);
}

/// The plain loop over [`PairPotential::pair_weight`], vectorised by the
/// compiler where it runs.
#[derive(Debug, Clone, Copy)]
struct Plain;

impl PairWeights for Plain {
    #[inline(always)]
    fn pair_weights(self, p: &PairPotential, z2: &[f64], clip: &[f64], w: &mut [f64]) {
        for ((w, &z2), &clip) in w.iter_mut().zip(z2).zip(clip) {
            *w = select_min(p.pair_weight(z2), clip);
        }
    }
}

/// AVX-512: the plain loop, which the compiler vectorises eight lanes wide.
#[cfg(target_arch = "x86_64")]
impl PairWeights for pulp::x86::V4 {
    #[inline(always)]
    fn pair_weights(self, p: &PairPotential, z2: &[f64], clip: &[f64], w: &mut [f64]) {
        Plain.pair_weights(p, z2, clip, w);
    }
}

/// AVX2: four lanes at a time, written out ([`PairPotential::pair_weights_avx2`]).
#[cfg(target_arch = "x86_64")]
impl PairWeights for pulp::x86::V3 {
    #[inline(always)]
    fn pair_weights(self, p: &PairPotential, z2: &[f64], clip: &[f64], w: &mut [f64]) {
        p.pair_weights_avx2(self, z2, clip, w);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::potential::{DEFAULT_CAP_EPSILON, LeaderPotentialKind};
    use approx::assert_relative_eq;

    fn law(between: BetweenAlliances) -> ControlLaw {
        ControlLaw {
            pair: PairPotential::new(10.0, 1.0, 0.2, 0.0, 1.0, 10.0, DEFAULT_CAP_EPSILON).unwrap(),
            leader: LeaderPotential::new(LeaderPotentialKind::Sigma, 10.0, 1.0).unwrap(),
            a: 10.0,
            b: 10.0,
            between_alliances: between,
            k_shape: DEFAULT_K_SHAPE,
        }
    }

    #[test]
    fn hand_computed_control_of_one_aa() {
        // One AA at the origin with v = (1, 0); one neighbour at (2, 0) with v = (0, 1);
        // the anchor at (0, 1), v_l = (1, 1), u_l = (0.5, 0).
        let l = law(BetweenAlliances::Repulsive);
        let own = AgentState::new(Vector::<2>::zeros(), Vector::<2>::new(1.0, 0.0));
        let sensed = [Sensed { x: Vector::<2>::new(2.0, 0.0), attract: true }];
        let msg = LeaderMessage { anchor: Vector::<2>::new(0.0, 1.0), v: Vector::<2>::new(1.0, 1.0) };
        let u = l.control(
            &own,
            sensed,
            [NeighborMessage { x: Vector::<2>::new(2.0, 0.0), v: Vector::<2>::new(0.0, 1.0), slot: None }],
            Some(&msg),
            &Vector::<2>::new(0.5, 0.0),
            &Obstacles::none(1.0),
        );
        // Pair: d = √5 − 1 < h r2 so ρ = 1; φ' = 10 (1/(√2−1)² − 1/d²); n = (2,0)/√5.
        let r1 = 2f64.sqrt() - 1.0;
        let d = 5f64.sqrt() - 1.0;
        let pair_x = 10.0 * (1.0 / (r1 * r1) - 1.0 / (d * d)) * 2.0 / 5f64.sqrt();
        // Leader: e = (0,1), ‖e‖_σ = √2 − 1, σ_ε(e) = (0,1)/√2, φ_l' = 10 ‖e‖_σ.
        let lead_y = 10.0 * r1 / 2f64.sqrt();
        // Consensus: −10 ((1,0) − (0,1)) = (−10, 10); leader velocity: −10 ((1,0) − (1,1)) = (0, 10).
        assert_relative_eq!(u[0], 0.5 + pair_x - 10.0, max_relative = 1e-14);
        assert_relative_eq!(u[1], lead_y + 10.0 + 10.0, max_relative = 1e-14);
    }

    /// The listed pair term (a vector of the cell's candidates per turn on
    /// AVX2 and AVX-512, those in the mask and in range compressed; one
    /// per turn at the SSE2 level) against the iterator
    /// form over the same agents: the same bits, for lists from empty to
    /// several chunks long, masks from empty to full, failed, padding and
    /// cross-alliance candidates mixed in, shaped or not, both
    /// rules between alliances, in 2-D and 3-D.
    fn listed_equals_iterated<const D: usize>(seed: u64) {
        use crate::neighbors::{Slot, WORD};
        let mut r = crate::initial::Uniform::new(seed);
        let (lo, hi) = (Vector::<D>::repeat(-12.0), Vector::<D>::repeat(12.0));
        let slots: Vec<Slot<D>> = (0..400)
            .map(|k| {
                let x = r.in_box(&lo, &hi);
                // A tenth failed, the rest in three alliances.
                let tag = if k % 10 == 3 { u32::MAX } else { (r.unit() * 3.0) as u32 };
                Slot { x: std::array::from_fn(|c| x[c]), tag }
            })
            .collect();
        let sizes = [0, 1, 2, 3, 5, 10, 25, 40].into_iter();
        let cases: Vec<(usize, f64)> = sizes.flat_map(|w| [0.0, 0.1, 0.35, 0.8, 1.0].map(|d| (w, d))).collect();
        // One chunk for every call, as a thread keeps it.
        let mut chunk = PairChunk::new();
        for between in [BetweenAlliances::Repulsive, BetweenAlliances::Full] {
            let law = law(between);
            for &(words, density) in &cases {
                // A twentieth no slot (a cell's padding).
                let around: Vec<u32> = (0..WORD * words)
                    .map(|_| if r.unit() < 0.05 { u32::MAX } else { (r.unit() * 400.0) as u32 })
                    .collect();
                let mask: Vec<u16> =
                    (0..words).map(|_| (0..WORD).map(|b| ((r.unit() < density) as u16) << b).sum()).collect();
                let candidates = Candidates::new(&around, &mask).unwrap();
                let list: Vec<u32> =
                    (0..WORD * words).filter(|&m| mask[m / WORD] >> (m % WORD) & 1 == 1).map(|m| around[m]).collect();
                assert_eq!(candidates.iter().collect::<Vec<_>>(), list);
                assert_eq!(candidates.len(), list.len());
                let mut cell = CellCandidates::new();
                cell.fill(&around, &slots, u32::MAX);
                let x_i = r.in_box(&Vector::<D>::repeat(-4.0), &Vector::<D>::repeat(4.0));
                let u0 = r.in_box(&lo, &hi);
                for (alliance, shaped) in [(0, false), (1, true), (2, false)] {
                    let listed = Listed { mask: &mask, cell: &cell, alliance, shaped };
                    let sensed =
                        list.iter().filter_map(|&c| slots.get(c as usize)).filter(|s| s.tag != u32::MAX).map(|s| {
                            Sensed { x: Vector::<D>::from(s.x), attract: law.attracts(s.tag == alliance, shaped) }
                        });
                    let want = law.add_pair_term(u0, &x_i, sensed);
                    let got = law.add_listed_pair_term(u0, &x_i, listed, &mut chunk);
                    let bits = |v: Vector<D>| v.iter().map(|c| c.to_bits()).collect::<Vec<_>>();
                    let n = list.len();
                    assert_eq!(bits(got), bits(want), "{between:?}, {n} of {words} words, alliance {alliance}");
                }
            }
        }
    }

    #[test]
    fn the_listed_pair_term_has_the_bits_of_the_iterated_one() {
        // At every level this processor runs: the one-at-a-time loop, four
        // candidates per turn (AVX2) and eight (AVX-512).
        let _cap = crate::simd::tests::LEVEL.lock().unwrap_or_else(|e| e.into_inner());
        for level in crate::simd::available() {
            crate::simd::set_level(Some(level)).unwrap();
            for seed in 0..4 {
                listed_equals_iterated::<2>(seed);
                listed_equals_iterated::<3>(seed);
            }
        }
        crate::simd::set_level(None).unwrap();
    }

    #[test]
    fn cross_alliance_pairs_only_repel() {
        let x_i = Vector::<2>::zeros();
        let far = Vector::<2>::new(3.0, 0.0); // beyond d_a = 1: attraction inside an alliance
        let near = Vector::<2>::new(0.5, 0.0);
        let rep = law(BetweenAlliances::Repulsive);
        assert!(rep.pair_force(&x_i, &far, true)[0] > 0.0);
        assert_eq!(rep.pair_force(&x_i, &far, false), Vector::<2>::zeros());
        assert!(rep.pair_force(&x_i, &near, false)[0] < 0.0);
        assert_eq!(rep.pair_force(&x_i, &near, false), rep.pair_force(&x_i, &near, true));
        let full = law(BetweenAlliances::Full);
        assert!(full.pair_force(&x_i, &far, full.attracts(false, false))[0] > 0.0);
        // A shaped alliance keeps only the repulsive part inside.
        assert!(!rep.attracts(true, true) && rep.attracts(true, false) && !rep.attracts(false, false));
        // Exactly zero at and beyond the range.
        assert_eq!(rep.pair_force(&x_i, &Vector::<2>::new(10.0, 0.0), true), Vector::<2>::zeros());
    }

    #[test]
    fn shape_springs_pull_towards_the_desired_displacement() {
        // Agent at the origin with slot (0, 0); neighbour at (2, 0) with slot
        // (1, 1): the desired displacement is (1, 1), the error (1, −1).
        let l = law(BetweenAlliances::Repulsive);
        let mut own = AgentState::new(Vector::<2>::zeros(), Vector::<2>::zeros());
        own.slot = Some(Vector::<2>::zeros());
        let m = NeighborMessage {
            x: Vector::<2>::new(2.0, 0.0),
            v: Vector::<2>::zeros(),
            slot: Some(Vector::<2>::new(1.0, 1.0)),
        };
        let u = l.control(&own, [] as [Sensed<2>; 0], [m], None, &Vector::<2>::zeros(), &Obstacles::none(1.0));
        assert_eq!(u, Vector::<2>::new(10.0, -10.0));
        // A neighbour outside the shape (no slot) adds only consensus.
        let m = NeighborMessage { slot: None, ..m };
        assert_eq!(
            l.control(&own, [] as [Sensed<2>; 0], [m], None, &Vector::<2>::zeros(), &Obstacles::none(1.0)),
            Vector::<2>::zeros()
        );
    }

    #[test]
    fn saturation_bounds_the_control_and_stops_outward_acceleration_at_max_speed() {
        let lim = Limits { max_speed: 2.0, max_acceleration: 1.0, speed_band: 0.1 };
        // |u| is scaled down to u_max, direction kept.
        let u = lim.saturate(&Vector::<2>::zeros(), Vector::<2>::new(3.0, 4.0));
        assert_relative_eq!(u, Vector::<2>::new(0.6, 0.8), epsilon = 1e-15);
        // At v_max only the tangential part stays; inward is kept.
        let v = Vector::<2>::new(2.0, 0.0);
        assert_eq!(lim.saturate(&v, Vector::<2>::new(0.6, 0.8)), Vector::<2>::new(0.0, 0.8));
        assert_eq!(lim.saturate(&v, Vector::<2>::new(-0.6, 0.8)), Vector::<2>::new(-0.6, 0.8));
        // Half-way into the band, half of the outward part remains.
        let v = Vector::<2>::new(1.9, 0.0);
        assert_relative_eq!(lim.saturate(&v, Vector::<2>::new(0.6, 0.8))[0], 0.3, epsilon = 1e-12);
        // Below the band nothing changes.
        let v = Vector::<2>::new(1.7, 0.0);
        assert_eq!(lim.saturate(&v, Vector::<2>::new(0.6, 0.8)), Vector::<2>::new(0.6, 0.8));
        assert!(Limits::NONE.is_none());
    }
}
