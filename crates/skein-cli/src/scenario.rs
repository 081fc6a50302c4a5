//! # Scenario files, format v1 (TOML)
//!
//! The file format of README's "Scenario format" section, read with serde
//! (unknown keys are errors) and turned into a core [`Model`], an initial
//! state and an integrator by [`Scenario::build`]. Lengths are Euclidean;
//! the core converts them to σ-norm. Agent ids are `1..=N` in files and
//! output, `0..N` inside the core.
//!
//! Random initial conditions (`position_box`, `[swarm]`) are drawn from the
//! scenario's `seed` in a fixed order: the leader's position (if boxed), then
//! every agent's position in id order, then every agent's velocity.

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};
use skein_core::control::{BetweenAlliances, ControlLaw};
use skein_core::initial::{Uniform, spaced_points};
use skein_core::integrate::{Dopri5, Dopri5Options, Integrator, Rk4, SemiImplicitEuler};
use skein_core::leader::Leader;
use skein_core::metrics::DEFAULT_SETTLE_TOLERANCE;
use skein_core::model::{NeighborSearch, SearchMode};
use skein_core::obstacle::{Obstacle, ObstacleModel, Obstacles};
use skein_core::potential::{DEFAULT_CAP_EPSILON, DEFAULT_H, LeaderPotential, LeaderPotentialKind, PairPotential};
use skein_core::simulate::RunSettings;
use skein_core::structure::{Alliance, Structure};
use skein_core::topology::{Crossings, Proximity, Topology};
use skein_core::{Model, Vector};

/// A whole scenario file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Where the scenario came from (a file path or `preset NAME`), for errors.
    #[serde(skip)]
    pub origin: String,
    /// SHA-256 of the text the scenario was parsed from (lowercase hex);
    /// empty for a scenario built in code.
    #[serde(skip)]
    pub sha256: String,
    /// Name; the default output folder is `out/<name>/`.
    pub name: String,
    /// Dimension: 2 or 3.
    pub dim: usize,
    /// Seed of the random initial conditions.
    #[serde(default)]
    pub seed: u64,
    /// Time span, output grid and integrator.
    pub sim: Sim,
    /// The pair potential.
    #[serde(default)]
    pub potential: PotentialSection,
    /// Consensus and leader gains.
    #[serde(default)]
    pub gains: Gains,
    /// The virtual leader.
    pub leader: LeaderSection,
    /// The communication graph.
    pub topology: TopologySection,
    /// Alliances, each with one AA (or `[swarm] alliance_size`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub alliances: Vec<AllianceSection>,
    /// Explicit agents (or `[swarm]`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub agents: Vec<AgentSection>,
    /// Random agents (or `[[agents]]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub swarm: Option<SwarmSection>,
    /// Obstacles.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obstacles: Vec<ObstacleSection>,
    /// What is written.
    #[serde(default)]
    pub output: OutputSection,
    /// Tolerances of the run metrics.
    #[serde(default, skip_serializing_if = "AnalysisSection::is_default")]
    pub analysis: AnalysisSection,
}

/// `[analysis]`: tolerances of the settling times in `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisSection {
    /// Settling tolerance of `max_i |v_i − v_l|` (default 1e-2).
    pub settle_tolerance: f64,
    /// Settling tolerance of the AA position error (default 1e-2).
    pub aa_settle_tolerance: f64,
}

impl Default for AnalysisSection {
    fn default() -> Self {
        Self { settle_tolerance: DEFAULT_SETTLE_TOLERANCE, aa_settle_tolerance: DEFAULT_SETTLE_TOLERANCE }
    }
}

impl AnalysisSection {
    fn is_default(&self) -> bool {
        *self == Self::default()
    }
}

/// `[output]`: what `skein run` writes.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// Write `trajectory.csv` (default true); metrics and summary are always written.
    pub trajectory: bool,
    /// Only the leader and agents `1..=trajectory_agents` in `trajectory.csv` (default: all).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory_agents: Option<usize>,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self { trajectory: true, trajectory_agents: None }
    }
}

/// Scenario spelling of [`SearchMode`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum NeighborSearchKey {
    /// Verlet lists from 64 agents on, all pairs below.
    #[default]
    Auto,
    /// Always the cell grid, rebuilt at every evaluation.
    Grid,
    /// Always all pairs.
    AllPairs,
}

/// Integrator choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum IntegratorKind {
    /// Dormand–Prince 5(4), adaptive (default).
    #[default]
    Dopri5,
    /// Classical RK4, fixed step `dt`.
    Rk4,
    /// Semi-implicit (symplectic) Euler, fixed step `dt`.
    SemiImplicitEuler,
}

/// `[sim]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sim {
    /// End time (s).
    pub t_end: f64,
    /// Output grid spacing (s).
    pub output_dt: f64,
    /// `dopri5` | `rk4` | `semi-implicit-euler`.
    #[serde(default)]
    pub integrator: IntegratorKind,
    /// Relative tolerance of `dopri5` (default 1e-6).
    #[serde(default = "default_rtol")]
    pub rtol: f64,
    /// Absolute tolerance of `dopri5` (default 1e-9).
    #[serde(default = "default_atol")]
    pub atol: f64,
    /// Step of the fixed-step integrators (default 0.01 s).
    #[serde(default = "default_dt")]
    pub dt: f64,
    /// How sensed agents are found: `auto` (default), `grid`, `all-pairs`.
    #[serde(default)]
    pub neighbor_search: NeighborSearchKey,
}

fn default_rtol() -> f64 {
    1e-6
}
fn default_atol() -> f64 {
    1e-9
}
fn default_dt() -> f64 {
    0.01
}

/// `[potential]`: Euclidean lengths, converted to σ-norm in the core.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PotentialSection {
    /// Gain `k` (default 10).
    pub k: f64,
    /// σ of the σ-norm (default 1).
    pub sigma: f64,
    /// Bump parameter `h` (default 0.2, Olfati-Saber 2006).
    pub h: f64,
    /// Safety distance (default 0, the paper's).
    pub d_safe: f64,
    /// Desired spacing (default 1).
    pub d_a: f64,
    /// Interaction range (default 10).
    pub range: f64,
    /// `repulsive` (default) or `full`: what acts between alliances.
    pub between_alliances: BetweenAlliancesKey,
    /// Collision-cap fraction ε (default 0.01).
    pub collision_cap: f64,
    /// Obstacle gain `k_o` (default `k`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub k_obstacle: Option<f64>,
    /// `rings` (default) or `literal`.
    pub obstacle_model: ObstacleModelKey,
}

impl Default for PotentialSection {
    fn default() -> Self {
        Self {
            k: 10.0,
            sigma: 1.0,
            h: DEFAULT_H,
            d_safe: 0.0,
            d_a: 1.0,
            range: 10.0,
            between_alliances: BetweenAlliancesKey::Repulsive,
            collision_cap: DEFAULT_CAP_EPSILON,
            k_obstacle: None,
            obstacle_model: ObstacleModelKey::Rings,
        }
    }
}

/// Scenario spelling of [`BetweenAlliances`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BetweenAlliancesKey {
    /// Repulsive part only.
    Repulsive,
    /// Full φ_a.
    Full,
}

/// Scenario spelling of [`ObstacleModel`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObstacleModelKey {
    /// Barrier on the obstacle's rings.
    Rings,
    /// The paper's φ_a on the distance to the surface.
    Literal,
}

/// Scenario spelling of [`LeaderPotentialKind`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LeaderPotentialKey {
    /// The paper's σ-norm potential.
    Sigma,
    /// Euclidean quadratic potential.
    Quadratic,
}

/// `[gains]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Gains {
    /// Velocity-consensus weight `a*` (default 10).
    pub a: f64,
    /// AA leader-velocity gain `b*` (default 10).
    pub b: f64,
    /// Leader potential gain `k_l` (default 10).
    pub k_l: f64,
    /// `sigma` (default, the paper's) or `quadratic`.
    pub leader_potential: LeaderPotentialKey,
}

impl Default for Gains {
    fn default() -> Self {
        Self { a: 10.0, b: 10.0, k_l: 10.0, leader_potential: LeaderPotentialKey::Sigma }
    }
}

/// `[leader]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaderSection {
    /// Initial position, or
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<Vec<f64>>,
    /// a box `[[min…], [max…]]` to draw it from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_box: Option<[Vec<f64>; 2]>,
    /// Initial velocity.
    pub velocity: Vec<f64>,
    /// Constant acceleration `u_l` (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acceleration: Option<Vec<f64>>,
}

/// Scenario spelling of the topology mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TopologyModeKey {
    /// Explicit edges.
    Fixed,
    /// Proximity neighbours at dwell instants.
    Proximity,
}

/// `[topology]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopologySection {
    /// `fixed` | `proximity`.
    pub mode: TopologyModeKey,
    /// Fixed mode: undirected edges by agent id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edges: Option<Vec<[usize; 2]>>,
    /// Proximity: sensing range `r_s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_s: Option<f64>,
    /// Proximity: neighbour radius `r_nb`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_nb: Option<f64>,
    /// Proximity: critical radius `r_a`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_a: Option<f64>,
    /// Proximity: dwell time `τ_d`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dwell: Option<f64>,
    /// Proximity: neighbours only inside the alliance (default false).
    #[serde(default)]
    pub within_alliance: bool,
    /// Proximity: `locate` (default) or `step-end`, how r_s crossings switch the graph.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crossings: Option<CrossingsKey>,
}

/// Scenario spelling of [`Crossings`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CrossingsKey {
    /// Located by root finding, the step redone to end on it.
    Locate,
    /// Switched at the end of the step.
    StepEnd,
}

/// `[[alliances]]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AllianceSection {
    /// Id of the AA (a member).
    pub aa: usize,
    /// Member ids.
    pub members: Vec<usize>,
    /// Anchor offset `c_a` from the leader (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset: Option<Vec<f64>>,
}

/// `[[agents]]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AgentSection {
    /// Id, `1..=N` in order.
    pub id: usize,
    /// Initial position.
    pub position: Vec<f64>,
    /// Initial velocity (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Vec<f64>>,
}

/// `[swarm]`: random agents.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SwarmSection {
    /// Number of agents.
    pub count: usize,
    /// Box of initial positions.
    pub position_box: [Vec<f64>; 2],
    /// Box of initial velocities (default: all zero).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity_box: Option<[Vec<f64>; 2]>,
    /// Smallest initial distance between agents (dart throwing; default: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min_spacing: Option<f64>,
    /// Form alliances automatically: the position box is cut into tiles of
    /// about this many agents; each tile's agents are an alliance, its AA the
    /// member nearest the tile's centre (lowest id on a tie), its anchor
    /// offset the tile's centre relative to the leader's initial position.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alliance_size: Option<usize>,
}

/// `[[obstacles]]`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSection {
    /// Centre.
    pub center: Vec<f64>,
    /// Body radius (0 = point).
    #[serde(default)]
    pub radius: f64,
    /// Detection radius (outer ring).
    pub detect: f64,
    /// Critical radius (inner ring).
    pub critical: f64,
}

/// Alliances from tiles of the box `[lo, hi]` holding about `size` agents
/// each (see [`SwarmSection::alliance_size`]); empty tiles are skipped.
fn tile_alliances<const D: usize>(
    x: &[Vector<D>],
    lo: &Vector<D>,
    hi: &Vector<D>,
    size: usize,
    leader: &Vector<D>,
) -> Vec<Alliance<D>> {
    let per_axis = ((x.len() as f64 / size as f64).powf(1.0 / D as f64).round() as usize).max(1);
    let width = (hi - lo) / per_axis as f64;
    let tile_of = |p: &Vector<D>| -> usize {
        let mut t = 0;
        for k in (0..D).rev() {
            let c = if width[k] > 0.0 { ((p[k] - lo[k]) / width[k]).floor() as usize } else { 0 };
            t = t * per_axis + c.min(per_axis - 1);
        }
        t
    };
    let tiles = per_axis.pow(D as u32);
    let mut members = vec![Vec::new(); tiles];
    for (i, p) in x.iter().enumerate() {
        members[tile_of(p)].push(i);
    }
    members
        .into_iter()
        .enumerate()
        .filter(|(_, m)| !m.is_empty())
        .map(|(t, members)| {
            let mut rest = t;
            let centre = Vector::<D>::from_fn(|k, _| {
                let c = rest % per_axis;
                rest /= per_axis;
                lo[k] + (c as f64 + 0.5) * width[k]
            });
            let aa = *members
                .iter()
                .min_by(|&&a, &&b| (x[a] - centre).norm_squared().total_cmp(&(x[b] - centre).norm_squared()))
                .expect("non-empty");
            Alliance { aa, members, offset: centre - leader }
        })
        .collect()
}

/// The largest number of agents a scenario may have (the state alone of
/// 10⁷ agents in 3-D is 480 MB).
pub const MAX_AGENTS: usize = 10_000_000;

/// SHA-256 of `text` as lowercase hex.
pub fn sha256_hex(text: &str) -> String {
    use sha2::{Digest, Sha256};
    Sha256::digest(text.as_bytes()).iter().map(|b| format!("{b:02x}")).collect()
}

/// The initial state a scenario describes, drawn from its seed.
pub struct InitialState<const D: usize> {
    /// The leader's position `x_l(0)`.
    pub leader: Vector<D>,
    /// Agent positions, in id order.
    pub positions: Vec<Vector<D>>,
    /// Agent velocities, in id order.
    pub velocities: Vec<Vector<D>>,
}

/// A scenario turned into what the core runs.
pub struct Built<const D: usize> {
    /// The model.
    pub model: Model<D>,
    /// Initial state `[x; v]`.
    pub y0: Vec<f64>,
    /// The integrator.
    pub integrator: Box<dyn Integrator>,
    /// End time and output grid.
    pub settings: RunSettings,
}

fn vector<const D: usize>(v: &[f64], key: &str) -> Result<Vector<D>> {
    if v.len() != D {
        bail!("{key}: expected {D} numbers (dim = {D}), found {}", v.len());
    }
    if let Some(x) = v.iter().find(|x| !x.is_finite()) {
        bail!("{key}: expected finite numbers, found {x}");
    }
    Ok(Vector::<D>::from_column_slice(v))
}

fn boxed<const D: usize>(b: &[Vec<f64>; 2], key: &str) -> Result<(Vector<D>, Vector<D>)> {
    let lo = vector::<D>(&b[0], &format!("{key}[0]"))?;
    let hi = vector::<D>(&b[1], &format!("{key}[1]"))?;
    if let Some(k) = (0..D).find(|&k| lo[k] > hi[k]) {
        bail!("{key}: min {} exceeds max {} in component {k}", lo[k], hi[k]);
    }
    Ok((lo, hi))
}

fn positive(x: f64, key: &str) -> Result<f64> {
    if !x.is_finite() || x <= 0.0 {
        bail!("{key}: expected a finite number > 0, found {x}");
    }
    Ok(x)
}

/// Converts a 1-based id from the file into a 0-based index.
fn index(id: usize, n: usize, key: &str) -> Result<usize> {
    if id == 0 || id > n {
        bail!("{key}: agent {id} does not exist (agents are 1..={n})");
    }
    Ok(id - 1)
}

impl Scenario {
    /// Parses a scenario from TOML text; `origin` names the file in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self> {
        let mut s: Scenario = toml::from_str(text).map_err(|e| anyhow::anyhow!("{origin}: {e}"))?;
        s.origin = origin.to_string();
        s.sha256 = sha256_hex(text);
        if s.dim != 2 && s.dim != 3 {
            bail!("{origin}: dim: expected 2 or 3, found {}", s.dim);
        }
        Ok(s)
    }

    /// The scenario as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scenario always serialises")
    }

    /// Number of agents.
    pub fn agent_count(&self) -> usize {
        self.swarm.as_ref().map_or(self.agents.len(), |s| s.count)
    }

    /// Builds the model, the initial state and the integrator; checks every
    /// parameter the core needs on the way. Errors name the scenario's origin
    /// and the key.
    pub fn build<const D: usize>(&self) -> Result<Built<D>> {
        self.build_unnamed().map_err(|e| anyhow::anyhow!("{}: {e:#}", self.origin))
    }

    fn build_unnamed<const D: usize>(&self) -> Result<Built<D>> {
        let p = &self.potential;
        let g = &self.gains;
        let sim = &self.sim;
        positive(sim.t_end, "sim.t_end")?;
        positive(sim.output_dt, "sim.output_dt")?;
        if sim.output_dt > sim.t_end {
            bail!("sim.output_dt: expected at most sim.t_end = {}, found {}", sim.t_end, sim.output_dt);
        }
        positive(self.analysis.settle_tolerance, "analysis.settle_tolerance")?;
        positive(self.analysis.aa_settle_tolerance, "analysis.aa_settle_tolerance")?;
        let pair = PairPotential::new(p.k, p.sigma, p.h, p.d_safe, p.d_a, p.range, p.collision_cap)?;
        let kind = match g.leader_potential {
            LeaderPotentialKey::Sigma => LeaderPotentialKind::Sigma,
            LeaderPotentialKey::Quadratic => LeaderPotentialKind::Quadratic,
        };
        let leader_potential = LeaderPotential::new(kind, g.k_l, p.sigma)?;
        positive(g.a, "gains.a")?;
        positive(g.b, "gains.b")?;
        let law = ControlLaw {
            pair,
            leader: leader_potential,
            a: g.a,
            b: g.b,
            between_alliances: match p.between_alliances {
                BetweenAlliancesKey::Repulsive => BetweenAlliances::Repulsive,
                BetweenAlliancesKey::Full => BetweenAlliances::Full,
            },
        };

        let InitialState { leader: x_l, positions, velocities } = self.initial_state::<D>()?;
        let lead = &self.leader;
        let leader = Leader {
            x0: x_l,
            v0: vector::<D>(&lead.velocity, "leader.velocity")?,
            u: match &lead.acceleration {
                Some(a) => vector::<D>(a, "leader.acceleration")?,
                None => Vector::<D>::zeros(),
            },
        };

        let n = positions.len();

        let tiled = self.swarm.as_ref().and_then(|s| s.alliance_size);
        let mut alliances = Vec::with_capacity(self.alliances.len());
        if let Some(size) = tiled {
            if !self.alliances.is_empty() {
                bail!("alliances: expected either [[alliances]] or swarm.alliance_size, found both");
            }
            if size == 0 {
                bail!("swarm.alliance_size: expected at least 1, found 0");
            }
            let swarm = self.swarm.as_ref().expect("alliance_size is a swarm key");
            let (lo, hi) = boxed::<D>(&swarm.position_box, "swarm.position_box")?;
            alliances = tile_alliances(&positions, &lo, &hi, size, &x_l);
        }
        for (a, al) in self.alliances.iter().enumerate() {
            let key = format!("alliances[{a}]");
            let members = al
                .members
                .iter()
                .enumerate()
                .map(|(m, &id)| index(id, n, &format!("{key}.members[{m}]")))
                .collect::<Result<Vec<_>>>()?;
            let offset = match &al.offset {
                Some(o) => vector::<D>(o, &format!("{key}.offset"))?,
                None => Vector::<D>::zeros(),
            };
            alliances.push(Alliance { aa: index(al.aa, n, &format!("{key}.aa"))?, members, offset });
        }
        let structure = Structure::new(n, alliances)?;

        let t = &self.topology;
        let topology = match t.mode {
            TopologyModeKey::Fixed => {
                let Some(edges) = &t.edges else { bail!("topology.edges: required in fixed mode") };
                let edges = edges
                    .iter()
                    .enumerate()
                    .map(|(k, &[i, j])| {
                        let key = format!("topology.edges[{k}]");
                        Ok([index(i, n, &key)?, index(j, n, &key)?])
                    })
                    .collect::<Result<Vec<_>>>()?;
                Topology::fixed(n, &edges)?
            }
            TopologyModeKey::Proximity => {
                let need = |v: Option<f64>, key: &str| v.with_context(|| format!("{key}: required in proximity mode"));
                let mut prox = Proximity::new(
                    need(t.r_s, "topology.r_s")?,
                    need(t.r_nb, "topology.r_nb")?,
                    need(t.r_a, "topology.r_a")?,
                    need(t.dwell, "topology.dwell")?,
                    t.within_alliance,
                )?;
                prox.crossings = match t.crossings {
                    None | Some(CrossingsKey::Locate) => Crossings::Locate,
                    Some(CrossingsKey::StepEnd) => Crossings::StepEnd,
                };
                Topology::proximity(n, prox)
            }
        };

        let mut obstacles = Obstacles::none(p.sigma);
        obstacles.model = match p.obstacle_model {
            ObstacleModelKey::Rings => ObstacleModel::Rings,
            ObstacleModelKey::Literal => ObstacleModel::Literal,
        };
        obstacles.k = positive(p.k_obstacle.unwrap_or(p.k), "potential.k_obstacle")?;
        obstacles.cap_epsilon = p.collision_cap;
        if obstacles.model == ObstacleModel::Literal {
            obstacles.literal =
                Some(PairPotential::new(obstacles.k, p.sigma, p.h, p.d_safe, p.d_a, p.range, p.collision_cap)?);
        }
        for (k, o) in self.obstacles.iter().enumerate() {
            let key = format!("obstacles[{k}]");
            let center = vector::<D>(&o.center, &format!("{key}.center"))?;
            if !(o.radius >= 0.0 && o.radius <= o.critical && o.critical < o.detect && o.detect.is_finite()) {
                bail!(
                    "{key}: expected 0 <= radius <= critical < detect, found radius = {}, critical = {}, detect = {}",
                    o.radius,
                    o.critical,
                    o.detect
                );
            }
            obstacles.list.push(Obstacle { center, radius: o.radius, detect: o.detect, critical: o.critical });
        }

        let mut y0 = Vec::with_capacity(2 * n * D);
        positions.iter().for_each(|x| y0.extend_from_slice(x.as_slice()));
        velocities.iter().for_each(|v| y0.extend_from_slice(v.as_slice()));

        let len = y0.len();
        let integrator: Box<dyn Integrator> = match sim.integrator {
            IntegratorKind::Dopri5 => {
                positive(sim.rtol, "sim.rtol")?;
                positive(sim.atol, "sim.atol")?;
                Box::new(Dopri5::new(len, Dopri5Options { rtol: sim.rtol, atol: sim.atol, ..Default::default() }))
            }
            IntegratorKind::Rk4 => Box::new(Rk4::new(len, positive(sim.dt, "sim.dt")?)),
            IntegratorKind::SemiImplicitEuler => Box::new(SemiImplicitEuler::new(len, positive(sim.dt, "sim.dt")?)),
        };
        let neighbors = NeighborSearch::new(match sim.neighbor_search {
            NeighborSearchKey::Auto => SearchMode::Auto,
            NeighborSearchKey::Grid => SearchMode::Grid,
            NeighborSearchKey::AllPairs => SearchMode::AllPairs,
        });
        let model = Model { law, structure, topology, leader, obstacles, neighbors };
        Ok(Built { model, y0, integrator, settings: RunSettings { t_end: sim.t_end, output_dt: sim.output_dt } })
    }

    /// The leader's initial position and the agents' initial positions and
    /// velocities, random ones drawn from the seed in the order of the
    /// module docs. Checks the vectors and boxes on the way.
    pub fn initial_state<const D: usize>(&self) -> Result<InitialState<D>> {
        let mut rng = Uniform::new(self.seed);
        let lead = &self.leader;
        let leader = match (&lead.position, &lead.position_box) {
            (Some(x), None) => vector::<D>(x, "leader.position")?,
            (None, Some(b)) => {
                let (lo, hi) = boxed::<D>(b, "leader.position_box")?;
                rng.in_box(&lo, &hi)
            }
            _ => bail!("leader: expected exactly one of position or position_box"),
        };
        let (positions, velocities) = self.initial_agents::<D>(&mut rng)?;
        if positions.is_empty() {
            bail!("agents: expected at least one agent");
        }
        Ok(InitialState { leader, positions, velocities })
    }

    /// Initial positions and velocities of the agents, in id order.
    #[allow(clippy::type_complexity)]
    fn initial_agents<const D: usize>(&self, rng: &mut Uniform) -> Result<(Vec<Vector<D>>, Vec<Vector<D>>)> {
        match (&self.swarm, self.agents.is_empty()) {
            (Some(_), false) => bail!("agents: expected either [[agents]] or [swarm], found both"),
            (None, true) => bail!("agents: expected [[agents]] tables or a [swarm] table, found neither"),
            (Some(s), true) => {
                if s.count > MAX_AGENTS {
                    bail!("swarm.count: expected at most {MAX_AGENTS} agents, found {}", s.count);
                }
                let (lo, hi) = boxed::<D>(&s.position_box, "swarm.position_box")?;
                let x = match s.min_spacing {
                    None => (0..s.count).map(|_| rng.in_box(&lo, &hi)).collect(),
                    Some(d) => {
                        positive(d, "swarm.min_spacing")?;
                        spaced_points(rng, s.count, &lo, &hi, d).with_context(|| {
                            format!(
                                "swarm.min_spacing: cannot place {} agents {d} apart in swarm.position_box",
                                s.count
                            )
                        })?
                    }
                };
                let v = match &s.velocity_box {
                    Some(b) => {
                        let (lo, hi) = boxed::<D>(b, "swarm.velocity_box")?;
                        (0..s.count).map(|_| rng.in_box(&lo, &hi)).collect()
                    }
                    None => vec![Vector::<D>::zeros(); s.count],
                };
                Ok((x, v))
            }
            (None, false) => {
                let mut x = Vec::with_capacity(self.agents.len());
                let mut v = Vec::with_capacity(self.agents.len());
                for (k, a) in self.agents.iter().enumerate() {
                    if a.id != k + 1 {
                        bail!("agents[{k}].id: expected {} (ids are 1..N in order), found {}", k + 1, a.id);
                    }
                    x.push(vector::<D>(&a.position, &format!("agents[{k}].position"))?);
                    v.push(match &a.velocity {
                        Some(vel) => vector::<D>(vel, &format!("agents[{k}].velocity"))?,
                        None => Vector::<D>::zeros(),
                    });
                }
                Ok((x, v))
            }
        }
    }
}
