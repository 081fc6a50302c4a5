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
//! every agent's position in id order, then every agent's velocity. A
//! swarm with `alliance_size` is then renumbered tile by tile (each agent
//! keeps the position and velocity drawn together): the members of an
//! alliance have consecutive ids, and agents near in space are near in
//! memory, which is what makes large swarms fast (docs/performance.md).

use serde::{Deserialize, Serialize};
use skein_core::comm::{CommConfig, Hold, Link, Phase, Sensing};
use skein_core::control::{BetweenAlliances, ControlLaw, DEFAULT_K_SHAPE, Limits};
use skein_core::events::{Action, Event};
use skein_core::initial::{Uniform, spaced_points};
use skein_core::integrate::{Dopri5, Dopri5Options, Integrator, Rk4, SemiImplicitEuler};
use skein_core::leader::{Direction, Leader, Mission};
use skein_core::metrics::DEFAULT_SETTLE_TOLERANCE;
use skein_core::model::Formation;
use skein_core::model::{NeighborSearch, SearchMode};
use skein_core::obstacle::{Obstacle, ObstacleModel, Obstacles};
use skein_core::potential::{DEFAULT_CAP_EPSILON, DEFAULT_H, LeaderPotential, LeaderPotentialKind, PairPotential};
use skein_core::shape::{DEFAULT_WEDGE_HALF_ANGLE, ShapeKind, SlotFrame, heading, min_slot_distance};
use skein_core::simulate::RunSettings;
use skein_core::structure::TakeoverRule;
use skein_core::structure::{Alliance, Structure};
use skein_core::topology::{Crossings, Proximity, Topology};
use skein_core::vehicle::VehicleModel;
use skein_core::{Model, ModelError, Vector};

use crate::vehicle::VehicleModelKey;

use crate::error::{Diagnostic, ScenarioError};
use crate::schema::{Bound, Kind};

/// The builder's result: its error is the key at fault and what is wrong.
type Result<T, E = KeyProblem> = std::result::Result<T, E>;

/// Returns a [`KeyProblem`] from a `"KEY: MESSAGE"` text (see [`KeyProblem::parse`]).
macro_rules! bail {
    ($($t:tt)*) => {
        return Err(KeyProblem::parse(&format!($($t)*)))
    };
}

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
    /// Shape gain, slots' frame, take-over rule.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub formation: Option<FormationSection>,
    /// Vehicle limits for every agent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub limits: Option<LimitsSection>,
    /// Timed events: failures, formation and leader changes.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub events: Vec<EventSection>,
    /// Radio links (default: none, every agent knows its neighbours' true states).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comm: Option<CommSection>,
    /// The objective of `skein tune` (default: its defaults).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tune: Option<crate::tune::TuneSection>,
    /// What flies the formation (default: point masses).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<crate::vehicle::VehicleSection>,
    /// Where each node of a distributed run listens and connects (read by
    /// `skein-node` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub network: Option<crate::network::NetworkSection>,
}

/// `[formation]`: how shapes and take-overs behave.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FormationSection {
    /// Gain `k_f` of the shape springs (default 10).
    pub k_shape: f64,
    /// `world` (default: the leader's initial heading) or `heading` (turning with it).
    pub frame: FrameKey,
    /// `nearest-anchor` (default) or `highest-degree`.
    pub takeover: TakeoverKey,
    /// Seconds from an AA's failure to the election (default 0).
    pub takeover_delay: f64,
}

impl Default for FormationSection {
    fn default() -> Self {
        Self {
            k_shape: DEFAULT_K_SHAPE,
            frame: FrameKey::World,
            takeover: TakeoverKey::NearestAnchor,
            takeover_delay: 0.0,
        }
    }
}

/// Scenario spelling of [`SlotFrame`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FrameKey {
    /// Fixed at the leader's initial heading.
    World,
    /// Turning with the leader's heading.
    Heading,
}

/// Scenario spelling of [`TakeoverRule`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TakeoverKey {
    /// The surviving member nearest the anchor.
    NearestAnchor,
    /// The surviving member with the most neighbours in the alliance.
    HighestDegree,
}

/// `[limits]` (and the same keys in `[[agents]]`): vehicle limits.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsSection {
    /// Largest speed `v_max` (default: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speed: Option<f64>,
    /// Largest acceleration `u_max` (default: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_acceleration: Option<f64>,
    /// Fraction β of `v_max` over which the outward control fades (default 0.05).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed_band: Option<f64>,
}

/// Declares the keys of one radio link tier once: each line gives the
/// key, its Rust type, its [`Kind`](crate::schema::Kind), its default and
/// its doc. From it come [`LinkSection`] (and its merge over `[comm]`, its
/// core [`Link`], whose field of the same name each key sets), the same keys
/// in [`CommSection`] as the defaults of every tier, and the schema table
/// [`COMM_LINK`]. A new link parameter is one line here and its field in
/// the core's [`Link`].
macro_rules! link_keys {
    (
        $( $(#[doc = $doc:literal])+ $name:ident: $ty:ty = $kind:expr, $default:literal; )+
        ---
        $(#[$comm_meta:meta])*
        pub struct CommSection { $($own:tt)* }
    ) => {
        /// The keys of one link tier, in `[comm]` (defaults for every tier) and in
        /// `[comm.leader]`, `[comm.intra]`, `[comm.inter]` (README "Communication").
        #[derive(Debug, Clone, Default, Serialize, Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct LinkSection {
            $(
                $(#[doc = $doc])+
                #[serde(default, skip_serializing_if = "Option::is_none")]
                pub $name: Option<$ty>,
            )+
        }

        /// The link keys of every tier, declared with [`LinkSection`].
        pub const COMM_LINK: &[crate::schema::Field] = &[
            $( crate::schema::opt(stringify!($name), $kind, $default, concat!($($doc),+)), )+
        ];

        #[allow(clippy::clone_on_copy)]
        impl LinkSection {
            /// These keys over `base`.
            fn over(&self, base: &LinkSection) -> LinkSection {
                LinkSection { $( $name: self.$name.clone().or_else(|| base.$name.clone()), )+ }
            }

            /// Whether this table sets the key `name`.
            fn sets(&self, name: &str) -> bool {
                match name {
                    $( stringify!($name) => self.$name.is_some(), )+
                    _ => false,
                }
            }

            /// The core link: each key given, else the continuous link's value.
            fn link(&self) -> Link {
                let d = Link::CONTINUOUS;
                Link { $( $name: self.$name.clone().unwrap_or_else(|| d.$name.clone()), )+ }
            }
        }

        $(#[$comm_meta])*
        pub struct CommSection {
            $(
                $(#[doc = $doc])+
                #[serde(default, skip_serializing_if = "Option::is_none")]
                pub $name: Option<$ty>,
            )+
            $($own)*
        }

        #[allow(clippy::clone_on_copy)]
        impl CommSection {
            /// The `[comm]`-level tier keys.
            fn defaults(&self) -> LinkSection {
                LinkSection { $( $name: self.$name.clone(), )+ }
            }
        }
    };
}

link_keys! {
    /// Beacon rate in Hz (`inf`: continuous, the true state).
    rate: f64 = crate::schema::INF_OK, "inf";
    /// Fixed delay in s.
    latency: f64 = Kind::Num(Bound::NonNegative), "0";
    /// Random extra delay, uniform in `[0, jitter]` s.
    jitter: f64 = Kind::Num(Bound::NonNegative), "0";
    /// Bernoulli loss probability.
    loss: f64 = Kind::Num(Bound::Unit), "0";
    /// Distance where the distance loss starts rising.
    loss_start: f64 = Kind::Num(Bound::NonNegative), "0";
    /// Distance where the distance loss reaches 1 (`inf`: none).
    loss_range: f64 = crate::schema::INF_OK, "inf";
    /// Age in s at which a held message is dropped (`inf`: never).
    staleness: f64 = crate::schema::INF_OK, "1";
    /// Windows `[t0, t1]` of 100 % loss.
    outages: Vec<[f64; 2]> = Kind::Windows, "none";
    ---
    /// `[comm]`: the communication model (core [`skein_core::comm`]). Its
    /// first keys are a [`LinkSection`]'s, the defaults of every tier
    /// (declared once, by `link_keys!`; serde cannot combine `flatten` with
    /// `deny_unknown_fields`, and an unknown key must stay an error).
    #[derive(Debug, Clone, Default, Serialize, Deserialize)]
    #[serde(deny_unknown_fields)]
    pub struct CommSection {
        /// `zoh` (default) or `extrapolate`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub hold: Option<HoldKey>,
        /// `exact` (default) or `sampled`: what the pair potential reads.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub sensing: Option<SensingKey>,
        /// Sensing rate in Hz with `sensing = "sampled"` (default: the intra tier's rate).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub sensing_rate: Option<f64>,
        /// `random` (default) or `aligned` beacon phases.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub phase: Option<PhaseKey>,
        /// Virtual leader → AA.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub leader: Option<LinkSection>,
        /// Inside an alliance.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub intra: Option<LinkSection>,
        /// Between alliances.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pub inter: Option<LinkSection>,
    }
}

impl CommSection {
    /// The core parameters with the scenario's `seed`, checked (errors
    /// name the key: `comm.leader.loss`; the first of [`CommSection::problems`]).
    pub fn config(&self, seed: u64) -> Result<CommConfig, ModelError> {
        let (config, mut problems) = self.unchecked(seed);
        if problems.is_empty() { Ok(config) } else { Err(problems.remove(0)) }
    }

    /// Every problem of the section, each a [`ModelError::Comm`]. A value
    /// a tier inherits from `[comm]` is named there (`comm.loss`), with the
    /// tier in what is expected.
    pub fn problems(&self, seed: u64) -> Vec<ModelError> {
        self.unchecked(seed).1
    }

    fn unchecked(&self, seed: u64) -> (CommConfig, Vec<ModelError>) {
        let base = self.defaults();
        let tier = |t: &Option<LinkSection>| t.as_ref().map_or_else(|| base.clone(), |t| t.over(&base)).link();
        let (leader, intra, inter) = (tier(&self.leader), tier(&self.intra), tier(&self.inter));
        let mut problems = Vec::new();
        let rate_problem = |value: f64, expected: &str| ModelError::Comm {
            key: "comm.sensing_rate".into(),
            value,
            expected: expected.into(),
        };
        let sensing = match (self.sensing == Some(SensingKey::Sampled), self.sensing_rate) {
            (false, Some(rate)) => {
                problems.push(rate_problem(rate, "no sensing_rate unless sensing = \"sampled\""));
                Sensing::Exact
            }
            (false, None) => Sensing::Exact,
            (true, Some(rate)) => Sensing::Sampled { rate },
            (true, None) if intra.rate.is_finite() => Sensing::Sampled { rate: intra.rate },
            (true, None) => {
                problems.push(rate_problem(
                    intra.rate,
                    "a finite rate with sensing = \"sampled\" (its default, the intra tier's rate, is inf)",
                ));
                Sensing::Sampled { rate: 1.0 }
            }
        };
        let config = CommConfig {
            leader,
            intra,
            inter,
            hold: match self.hold {
                None | Some(HoldKey::Zoh) => Hold::Zoh,
                Some(HoldKey::Extrapolate) => Hold::Extrapolate,
            },
            sensing,
            phase: match self.phase {
                None | Some(PhaseKey::Random) => Phase::Random,
                Some(PhaseKey::Aligned) => Phase::Aligned,
            },
            seed,
        };
        // A value inherited from [comm] is reported once, at its [comm] key,
        // with the tiers it fails in.
        let mut inherited: Vec<(String, f64, String, Vec<&str>)> = Vec::new();
        for e in config.problems() {
            let ModelError::Comm { key, value, expected } = e else {
                problems.push(e);
                continue;
            };
            match self.inherited(&key) {
                Some((tier, top)) => match inherited.iter_mut().find(|(k, ..)| *k == top) {
                    Some((.., tiers)) if tiers.contains(&tier) => {}
                    Some((.., tiers)) => tiers.push(tier),
                    None => inherited.push((top, value, expected, vec![tier])),
                },
                None => problems.push(ModelError::Comm { key, value, expected }),
            }
        }
        for (key, value, expected, tiers) in inherited {
            let which = match tiers.as_slice() {
                [one] => format!("the {one} tier inherits it"),
                many => format!("the {} tiers inherit it", many.join(", ")),
            };
            problems.push(ModelError::Comm { key, value, expected: format!("{expected} ({which})") });
        }
        (config, problems)
    }

    /// For a tier's key (`comm.intra.loss`) whose value the tier inherits
    /// from `[comm]`: the tier and the `[comm]` key (`comm.loss`).
    fn inherited(&self, key: &str) -> Option<(&'static str, String)> {
        let mut parts = key.splitn(3, '.');
        let (tier, field) = (parts.nth(1)?, parts.next()?);
        let (tier, own) = match tier {
            "leader" => ("leader", &self.leader),
            "intra" => ("intra", &self.intra),
            "inter" => ("inter", &self.inter),
            _ => return None,
        };
        let name = field.split('[').next().unwrap_or_default();
        if own.as_ref().is_some_and(|t| t.sets(name)) { None } else { Some((tier, format!("comm.{field}"))) }
    }
}

/// Scenario spelling of [`Hold`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HoldKey {
    /// Zero-order hold.
    Zoh,
    /// Position extrapolated with the received velocity.
    Extrapolate,
}

/// Scenario spelling of [`Sensing`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SensingKey {
    /// True positions.
    Exact,
    /// Sampled at `sensing_rate`.
    Sampled,
}

/// Scenario spelling of [`Phase`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PhaseKey {
    /// From the seed.
    Random,
    /// All zero.
    Aligned,
}

/// Scenario spelling of a [`ShapeKind`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ShapeKey {
    /// φ_a between every pair (the paper's).
    Lattice,
    /// Abreast.
    Line,
    /// One behind another.
    Column,
    /// A V pointing forward.
    Wedge,
    /// A 45°-turned square lattice.
    Diamond,
    /// A regular polygon.
    Circle,
    /// The given `slots`.
    Custom,
}

/// The shape keys shared by `[[alliances]]` and `[[events]]`.
#[derive(Debug, Clone, Default)]
struct ShapeSpec<'a> {
    shape: Option<ShapeKey>,
    spacing: Option<f64>,
    wedge_angle: Option<f64>,
    slots: Option<&'a Vec<Vec<f64>>>,
}

impl ShapeSpec<'_> {
    /// The core shape, checked; `key` names the table in errors.
    fn kind<const D: usize>(&self, key: &str) -> Result<ShapeKind<D>> {
        let shape = self.shape.unwrap_or(ShapeKey::Lattice);
        if self.slots.is_some() && shape != ShapeKey::Custom {
            bail!("{key}.slots: only a custom shape takes slots (shape = \"custom\")");
        }
        if self.spacing.is_some() && matches!(shape, ShapeKey::Lattice | ShapeKey::Custom) {
            let (name, instead) = match shape {
                ShapeKey::Lattice => {
                    ("lattice", "a lattice keeps every pair at potential.d_a (an event's d_a changes it)")
                }
                _ => ("custom", "a custom shape's slots are given as they are"),
            };
            bail!("{key}.spacing: found a spacing with shape = \"{name}\", expected none: {instead}");
        }
        if self.wedge_angle.is_some() && shape != ShapeKey::Wedge {
            bail!("{key}.wedge_angle: only a wedge takes a wedge_angle (shape = \"wedge\")");
        }
        Ok(match shape {
            ShapeKey::Lattice => ShapeKind::Lattice,
            ShapeKey::Line => ShapeKind::Line,
            ShapeKey::Column => ShapeKind::Column,
            ShapeKey::Diamond => ShapeKind::Diamond,
            ShapeKey::Circle => ShapeKind::Circle,
            ShapeKey::Wedge => {
                let deg = self.wedge_angle.unwrap_or(DEFAULT_WEDGE_HALF_ANGLE.to_degrees());
                if !(deg.is_finite() && deg > 0.0 && deg < 90.0) {
                    bail!("{key}.wedge_angle: expected degrees in (0, 90), found {deg}");
                }
                ShapeKind::Wedge { half_angle: deg.to_radians() }
            }
            ShapeKey::Custom => {
                let Some(slots) = &self.slots else { bail!("{key}.slots: required for shape = \"custom\"") };
                ShapeKind::Custom(
                    slots
                        .iter()
                        .enumerate()
                        .map(|(k, p)| vector::<D>(p, &format!("{key}.slots[{k}]")))
                        .collect::<Result<_>>()?,
                )
            }
        })
    }

    /// The spacing, checked, or `d_a`.
    fn spacing(&self, key: &str, d_a: f64) -> Result<f64> {
        match self.spacing {
            Some(d) => positive(d, &format!("{key}.spacing")),
            None => Ok(d_a),
        }
    }
}

/// `[[events]]`: at time `t`, any of these (applied in this order).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EventSection {
    /// Time (s), `0 ≤ t < sim.t_end`.
    pub t: f64,
    /// Agent ids that fail.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fail: Option<Vec<usize>>,
    /// New lattice spacing `d_a` for every alliance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub d_a: Option<f64>,
    /// The alliance (1-based, in file order) a shape or offset change is for
    /// (default for a shape: every alliance).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alliance: Option<usize>,
    /// The shape (default `lattice`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape: Option<ShapeKey>,
    /// Distance between neighbouring slots (default `d_a`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spacing: Option<f64>,
    /// Half-angle of a wedge in degrees (default 45).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wedge_angle: Option<f64>,
    /// Slots of a custom shape, one per member in member order, formation frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slots: Option<Vec<Vec<f64>>>,
    /// New anchor offset `c_a` of `alliance`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset: Option<Vec<f64>>,
    /// New leader mission from `t` on, from where the leader is: the
    /// mission keys of `[leader]` without `position`, `position_box` and
    /// `start_angle` (a constant mission without `velocity` keeps the
    /// current one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leader: Option<LeaderSection>,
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
    /// Write the trajectory table (default true); metrics and summary are always written.
    pub trajectory: bool,
    /// Only the leader and agents `1..=trajectory_agents` in the trajectory (default: all).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trajectory_agents: Option<usize>,
    /// File format of the trajectory and metrics tables (default `csv`).
    pub format: OutputFormat,
    /// Rows per Parquet row group (default
    /// [`DEFAULT_ROW_GROUP_ROWS`] = 65 536): the most rows a
    /// Parquet table holds in memory.
    pub row_group_rows: usize,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self {
            trajectory: true,
            trajectory_agents: None,
            format: OutputFormat::default(),
            row_group_rows: DEFAULT_ROW_GROUP_ROWS,
        }
    }
}

/// Rows per Parquet row group unless `[output] row_group_rows` says otherwise.
pub const DEFAULT_ROW_GROUP_ROWS: usize = 65_536;

/// `[output] format`: which files hold the trajectory and metrics tables.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum OutputFormat {
    /// `trajectory.csv`, `metrics.csv` (default).
    #[default]
    Csv,
    /// `trajectory.parquet`, `metrics.parquet`.
    Parquet,
    /// Both, with the same rows.
    Both,
}

impl OutputFormat {
    /// Whether CSV files are written.
    pub fn csv(self) -> bool {
        matches!(self, OutputFormat::Csv | OutputFormat::Both)
    }

    /// Whether Parquet files are written.
    pub fn parquet(self) -> bool {
        matches!(self, OutputFormat::Parquet | OutputFormat::Both)
    }
}

/// Scenario spelling of [`SearchMode`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum NeighborSearchKey {
    /// Verlet lists from 64 agents on, all pairs below.
    #[default]
    Auto,
    /// Always Verlet lists.
    Verlet,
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
    /// How sensed agents are found: `auto` (default), `verlet`, `grid`, `all-pairs`.
    #[serde(default)]
    pub neighbor_search: NeighborSearchKey,
    /// Verlet skin as a fraction of `potential.range` (default 0.2): speed
    /// only, the results do not depend on it.
    #[serde(default = "default_verlet_skin")]
    pub verlet_skin: f64,
}

fn default_verlet_skin() -> f64 {
    skein_core::model::DEFAULT_SKIN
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

/// `[leader]`: the virtual leader's start and its mission
/// ([`skein_core::leader`]). Which keys a mission takes:
///
/// - `constant` (default): `position` or `position_box`, `velocity`,
///   optional `acceleration`;
/// - `waypoints`: `waypoints` (the first is the start), `speed`,
///   `max_acceleration`;
/// - `circle`: `center`, `radius`, `speed`, optional `direction` and
///   `start_angle` (the start is `center + radius (cos a, sin a)`);
/// - `lemniscate`: `center` (the start, where the figure eight crosses
///   itself), `size`, `period`.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeaderSection {
    /// `constant` (default) | `waypoints` | `circle` | `lemniscate`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mission: Option<MissionKey>,
    /// Initial position (constant mission), or
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<Vec<f64>>,
    /// a box `[[min…], [max…]]` to draw it from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_box: Option<[Vec<f64>; 2]>,
    /// Initial velocity (constant mission).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocity: Option<Vec<f64>>,
    /// Constant acceleration `u_l` (constant mission; default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub acceleration: Option<Vec<f64>>,
    /// Waypoints, the first one the start (waypoints mission).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub waypoints: Option<Vec<Vec<f64>>>,
    /// Cruise speed (waypoints, circle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speed: Option<f64>,
    /// Largest acceleration; the turns have radius `speed²/max_acceleration` (waypoints).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_acceleration: Option<f64>,
    /// Centre (circle, lemniscate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<Vec<f64>>,
    /// Radius (circle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// `counterclockwise` (default) | `clockwise`, seen from above (circle).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<DirectionKey>,
    /// Angle of the start on the circle, degrees counterclockwise from +x (circle; default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start_angle: Option<f64>,
    /// Half-width of the figure eight along x (lemniscate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<f64>,
    /// Period of one figure eight, s (lemniscate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub period: Option<f64>,
}

/// Scenario spelling of the leader's [`Mission`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MissionKey {
    /// Constant acceleration.
    Constant,
    /// Waypoints at a cruise speed.
    Waypoints,
    /// A circle.
    Circle,
    /// Gerono's lemniscate.
    Lemniscate,
}

impl MissionKey {
    /// The name as in the file.
    pub fn as_str(self) -> &'static str {
        match self {
            MissionKey::Constant => "constant",
            MissionKey::Waypoints => "waypoints",
            MissionKey::Circle => "circle",
            MissionKey::Lemniscate => "lemniscate",
        }
    }

    /// The `[leader]` keys this mission takes besides `mission`, and which of them it needs.
    pub fn keys(self) -> (&'static [&'static str], &'static [&'static str]) {
        match self {
            MissionKey::Constant => (&["position", "position_box", "velocity", "acceleration"], &["velocity"]),
            MissionKey::Waypoints => {
                (&["waypoints", "speed", "max_acceleration"], &["waypoints", "speed", "max_acceleration"])
            }
            MissionKey::Circle => {
                (&["center", "radius", "speed", "direction", "start_angle"], &["center", "radius", "speed"])
            }
            MissionKey::Lemniscate => (&["center", "size", "period"], &["center", "size", "period"]),
        }
    }
}

/// Scenario spelling of [`Direction`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DirectionKey {
    /// Counterclockwise, seen from above.
    Counterclockwise,
    /// Clockwise, seen from above.
    Clockwise,
}

/// A problem with one key: its path and what was found and expected.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyProblem {
    /// Key path (`leader.speed`, `obstacles[2].normal`).
    pub key: String,
    /// What was found and what is expected.
    pub message: String,
}

impl KeyProblem {
    pub(crate) fn new(key: impl Into<String>, message: impl Into<String>) -> Self {
        Self { key: key.into(), message: message.into() }
    }

    /// From the builder's `"KEY: MESSAGE"` texts: the key is what comes
    /// before the first `": "` (no key path holds one).
    fn parse(text: &str) -> Self {
        match text.split_once(": ") {
            Some((key, message)) => Self::new(key, message),
            None => Self::new("", text),
        }
    }
}

impl From<ModelError> for KeyProblem {
    /// A problem the core found, for the file as a whole (its message names the parameter).
    fn from(e: ModelError) -> Self {
        Self::new("", e.to_string())
    }
}

impl std::fmt::Display for KeyProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.key, self.message)
    }
}

impl std::error::Error for KeyProblem {}

impl LeaderSection {
    /// The mission (`constant` when not given).
    pub fn mission_key(&self) -> MissionKey {
        self.mission.unwrap_or(MissionKey::Constant)
    }

    /// The keys given, by name.
    fn given(&self) -> Vec<&'static str> {
        let keys: [(&str, bool); 13] = [
            ("position", self.position.is_some()),
            ("position_box", self.position_box.is_some()),
            ("velocity", self.velocity.is_some()),
            ("acceleration", self.acceleration.is_some()),
            ("waypoints", self.waypoints.is_some()),
            ("speed", self.speed.is_some()),
            ("max_acceleration", self.max_acceleration.is_some()),
            ("center", self.center.is_some()),
            ("radius", self.radius.is_some()),
            ("direction", self.direction.is_some()),
            ("start_angle", self.start_angle.is_some()),
            ("size", self.size.is_some()),
            ("period", self.period.is_some()),
        ];
        keys.into_iter().filter(|(_, given)| *given).map(|(k, _)| k).collect()
    }

    /// Keys that the mission does not take, keys it needs and lacks, and
    /// the start's position keys (exactly one of `position`, `position_box`
    /// for a constant mission). Values are checked elsewhere.
    pub fn problems(&self) -> Vec<KeyProblem> {
        let mission = self.mission_key();
        let (allowed, needed) = mission.keys();
        let mut out = Vec::new();
        let name = mission.as_str();
        for key in self.given() {
            if !allowed.contains(&key) {
                out.push(KeyProblem::new(
                    format!("leader.{key}"),
                    format!(
                        "found a key that mission = \"{name}\" does not use, expected only mission, {}",
                        allowed.join(", ")
                    ),
                ));
            }
        }
        let given = self.given();
        for key in needed {
            if !given.contains(key) {
                out.push(KeyProblem::new(
                    format!("leader.{key}"),
                    format!("missing: mission = \"{name}\" needs leader.{key}"),
                ));
            }
        }
        if mission == MissionKey::Constant {
            match (&self.position, &self.position_box) {
                (Some(_), Some(_)) => out.push(KeyProblem::new(
                    "leader.position_box",
                    "found both leader.position and leader.position_box, expected exactly one",
                )),
                (None, None) => out.push(KeyProblem::new(
                    "leader.position",
                    "missing: expected leader.position or leader.position_box",
                )),
                _ => {}
            }
        }
        if let Some(w) = &self.waypoints
            && w.len() < 2
        {
            out.push(KeyProblem::new(
                "leader.waypoints",
                format!("found {} point(s), expected at least 2: the start and one more", w.len()),
            ));
        }
        out
    }

    /// The leader's start `x_l(0)`: `position` (or a draw from
    /// `position_box`) for a constant mission, the first waypoint, the
    /// point of the circle at `start_angle`, the lemniscate's centre.
    pub fn start<const D: usize>(&self, rng: &mut Uniform) -> Result<Vector<D>> {
        if let Some(p) = self.problems().into_iter().next() {
            return Err(p);
        }
        Ok(match self.mission_key() {
            MissionKey::Constant => match (&self.position, &self.position_box) {
                (Some(x), _) => vector::<D>(x, "leader.position")?,
                (None, Some(b)) => {
                    let (lo, hi) = boxed::<D>(b, "leader.position_box")?;
                    rng.in_box(&lo, &hi)
                }
                (None, None) => unreachable!("checked by problems()"),
            },
            MissionKey::Waypoints => vector::<D>(&self.waypoints.as_ref().expect("checked")[0], "leader.waypoints[0]")?,
            MissionKey::Circle => {
                let c = vector::<D>(self.center.as_ref().expect("checked"), "leader.center")?;
                let r = positive(self.radius.expect("checked"), "leader.radius")?;
                let a = self.start_angle.unwrap_or(0.0);
                if !a.is_finite() {
                    bail!("leader.start_angle: expected a finite number, found {a}");
                }
                let (sin, cos) = a.to_radians().sin_cos();
                let mut x = c;
                x[0] += r * cos;
                x[1] += r * sin;
                x
            }
            MissionKey::Lemniscate => vector::<D>(self.center.as_ref().expect("checked"), "leader.center")?,
        })
    }

    /// The mission these keys describe; `key` names the table in errors. A
    /// constant mission without `velocity` keeps the velocity the leader has
    /// when it starts (a mission change in `[[events]]`).
    pub fn mission<const D: usize>(&self, key: &str) -> Result<Mission<D>> {
        let need = |v: Option<f64>, name: &str| match v {
            Some(x) => positive(x, &format!("{key}.{name}")),
            None => bail!("{key}.{name}: required by mission = \"{}\"", self.mission_key().as_str()),
        };
        let need_vec = |v: &Option<Vec<f64>>, name: &str| match v {
            Some(x) => vector::<D>(x, &format!("{key}.{name}")),
            None => bail!("{key}.{name}: required by mission = \"{}\"", self.mission_key().as_str()),
        };
        Ok(match self.mission_key() {
            MissionKey::Constant => Mission::Constant {
                velocity: self.velocity.as_ref().map(|v| vector::<D>(v, &format!("{key}.velocity"))).transpose()?,
                acceleration: match &self.acceleration {
                    Some(a) => vector::<D>(a, &format!("{key}.acceleration"))?,
                    None => Vector::<D>::zeros(),
                },
            },
            MissionKey::Waypoints => Mission::Waypoints {
                points: match &self.waypoints {
                    Some(w) => w
                        .iter()
                        .enumerate()
                        .map(|(k, p)| vector::<D>(p, &format!("{key}.waypoints[{k}]")))
                        .collect::<Result<_>>()?,
                    None => bail!("{key}.waypoints: required by mission = \"waypoints\""),
                },
                speed: need(self.speed, "speed")?,
                max_acceleration: need(self.max_acceleration, "max_acceleration")?,
            },
            MissionKey::Circle => Mission::Circle {
                center: need_vec(&self.center, "center")?,
                speed: need(self.speed, "speed")?,
                direction: match self.direction {
                    None | Some(DirectionKey::Counterclockwise) => Direction::Counterclockwise,
                    Some(DirectionKey::Clockwise) => Direction::Clockwise,
                },
            },
            MissionKey::Lemniscate => {
                Mission::Lemniscate { size: need(self.size, "size")?, period: need(self.period, "period")? }
            }
        })
    }

    /// The leader flying its mission from `x0` (from [`LeaderSection::start`]).
    /// An impossible waypoint path names the waypoint at fault.
    pub fn leader<const D: usize>(&self, x0: Vector<D>) -> Result<Leader<D>> {
        if let Some(p) = self.problems().into_iter().next() {
            return Err(p);
        }
        let mission = self.mission::<D>("leader")?;
        Leader::new(x0, &mission).map_err(|e| match e {
            ModelError::Mission { waypoint: Some(k), message } => {
                KeyProblem::new(format!("leader.waypoints[{k}]"), message)
            }
            other => KeyProblem::new("leader", other.to_string()),
        })
    }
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
    /// The shape (default `lattice`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shape: Option<ShapeKey>,
    /// Distance between neighbouring slots (default `d_a`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spacing: Option<f64>,
    /// Half-angle of a wedge in degrees (default 45).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wedge_angle: Option<f64>,
    /// Slots of a custom shape, one per member in member order, formation frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub slots: Option<Vec<Vec<f64>>>,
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
    /// This agent's largest speed (default: `[limits]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_speed: Option<f64>,
    /// This agent's largest acceleration (default: `[limits]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_acceleration: Option<f64>,
    /// This agent's dynamics (default: `[vehicle] model`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vehicle: Option<crate::vehicle::VehicleModelKey>,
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
    /// The agents are numbered tile by tile, in tile order (first axis
    /// fastest) and, within a tile, in the order they were drawn.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alliance_size: Option<usize>,
}

/// `[[obstacles]]`: a point, a circle (2-D) or sphere (3-D) by `center`
/// and `radius`, or a wall: a segment `from`–`to` (2-D) or a plane through
/// `point` with `normal` (3-D). `detect` and `critical` are the rings, from
/// the centre or from the wall.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSection {
    /// `point` | `circle` | `sphere` | `wall`; inferred when left out: a
    /// wall from its keys, else a point (radius 0) or a circle/sphere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<ObstacleKindKey>,
    /// Centre (point, circle, sphere).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub center: Option<Vec<f64>>,
    /// Body radius (circle, sphere; default 0 = point).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Detection radius (outer ring).
    pub detect: f64,
    /// Critical radius (inner ring).
    pub critical: f64,
    /// One end of a 2-D wall.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from: Option<Vec<f64>>,
    /// The other end of a 2-D wall.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<Vec<f64>>,
    /// A point of a 3-D wall.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub point: Option<Vec<f64>>,
    /// The normal of a 3-D wall (any non-zero length).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal: Option<Vec<f64>>,
}

/// Scenario spelling of an obstacle's [`skein_core::obstacle::Shape`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObstacleKindKey {
    /// A point (radius 0).
    Point,
    /// A circle (2-D).
    Circle,
    /// A sphere (3-D).
    Sphere,
    /// A wall: a segment (2-D) or a plane (3-D).
    Wall,
}

impl ObstacleKindKey {
    /// The name as in the file.
    pub fn as_str(self) -> &'static str {
        match self {
            ObstacleKindKey::Point => "point",
            ObstacleKindKey::Circle => "circle",
            ObstacleKindKey::Sphere => "sphere",
            ObstacleKindKey::Wall => "wall",
        }
    }
}

impl ObstacleSection {
    /// The kind, given or inferred (see [`ObstacleSection::kind`]).
    pub fn resolved_kind(&self, dim: usize) -> ObstacleKindKey {
        self.kind.unwrap_or_else(|| {
            let wall = self.from.is_some() || self.to.is_some() || self.point.is_some() || self.normal.is_some();
            match (wall, self.radius.unwrap_or(0.0) > 0.0, dim) {
                (true, _, _) => ObstacleKindKey::Wall,
                (false, false, _) => ObstacleKindKey::Point,
                (false, true, 3) => ObstacleKindKey::Sphere,
                (false, true, _) => ObstacleKindKey::Circle,
            }
        })
    }

    /// Whether this is a wall.
    pub fn is_wall(&self, dim: usize) -> bool {
        self.resolved_kind(dim) == ObstacleKindKey::Wall
    }

    /// Keys of obstacle `k` that its kind does not take or needs and lacks,
    /// a kind in the wrong dimension, a zero-length wall or normal. The
    /// rings are checked by the core (and, key by key, by the validator).
    pub fn problems(&self, k: usize, dim: usize) -> Vec<KeyProblem> {
        let kind = self.resolved_kind(dim);
        let key = |name: &str| format!("obstacles[{k}].{name}");
        let mut out = Vec::new();
        let (allowed, needed): (&[&str], &[&str]) = match (kind, dim) {
            (ObstacleKindKey::Point, _) => (&["center"], &["center"]),
            (ObstacleKindKey::Circle | ObstacleKindKey::Sphere, _) => (&["center", "radius"], &["center"]),
            (ObstacleKindKey::Wall, 3) => (&["point", "normal"], &["point", "normal"]),
            (ObstacleKindKey::Wall, _) => (&["from", "to"], &["from", "to"]),
        };
        match (kind, dim) {
            (ObstacleKindKey::Circle, 3) => out.push(KeyProblem::new(
                key("kind"),
                "found \"circle\" in a 3-D scenario, expected \"sphere\" (or \"point\", \"wall\")",
            )),
            (ObstacleKindKey::Sphere, 2) => out.push(KeyProblem::new(
                key("kind"),
                "found \"sphere\" in a 2-D scenario, expected \"circle\" (or \"point\", \"wall\")",
            )),
            _ => {}
        }
        let given = [
            ("center", self.center.as_ref()),
            ("from", self.from.as_ref()),
            ("to", self.to.as_ref()),
            ("point", self.point.as_ref()),
            ("normal", self.normal.as_ref()),
        ];
        let what = match (kind, dim) {
            (ObstacleKindKey::Wall, 3) => "a 3-D wall (a plane)".to_string(),
            (ObstacleKindKey::Wall, _) => "a 2-D wall (a segment)".to_string(),
            (kind, _) => format!("kind = \"{}\"", kind.as_str()),
        };
        let expected = format!("expected only {}, detect, critical", allowed.join(", "));
        for (name, value) in given {
            if value.is_some() && !allowed.contains(&name) {
                let why = match name {
                    "from" | "to" if dim == 3 => " (a segment wall is 2-D; a 3-D wall is a plane: point, normal)",
                    "point" | "normal" if dim == 2 => " (a plane wall is 3-D; a 2-D wall is a segment: from, to)",
                    _ => "",
                };
                out.push(KeyProblem::new(key(name), format!("found a key that {what} does not use{why}, {expected}")));
            }
        }
        if let Some(r) = self.radius {
            if kind == ObstacleKindKey::Wall {
                out.push(KeyProblem::new(
                    key("radius"),
                    format!("found {r}, but a wall has no radius: its rings (detect, critical) are distances from the wall; {expected}"),
                ));
            } else if kind == ObstacleKindKey::Point && r != 0.0 {
                out.push(KeyProblem::new(
                    key("radius"),
                    format!(
                        "found {r} for kind = \"point\", expected 0 or no radius (a body of radius > 0 is kind = \"{}\")",
                        if dim == 3 { "sphere" } else { "circle" }
                    ),
                ));
            }
        }
        let present = |name: &str| given.iter().any(|(n, v)| *n == name && v.is_some());
        for name in needed {
            if !present(name) {
                out.push(KeyProblem::new(key(name), format!("missing: {what} needs obstacles[{k}].{name}")));
            }
        }
        let finite = |v: &Vec<f64>| v.len() == dim && v.iter().all(|x| x.is_finite());
        if let (Some(a), Some(b)) = (&self.from, &self.to)
            && finite(a)
            && finite(b)
            && a == b
        {
            out.push(KeyProblem::new(
                key("to"),
                format!("found the same point as obstacles[{k}].from, expected a wall segment of length > 0"),
            ));
        }
        if let Some(n) = &self.normal
            && finite(n)
            && n.iter().all(|&x| x == 0.0)
        {
            out.push(KeyProblem::new(key("normal"), "found the zero vector, expected a normal of length > 0"));
        }
        out
    }

    /// The core obstacle `k` in `D` dimensions.
    pub fn obstacle<const D: usize>(&self, k: usize) -> Result<Obstacle<D>> {
        if let Some(p) = self.problems(k, D).into_iter().next() {
            return Err(p);
        }
        let key = |name: &str| format!("obstacles[{k}].{name}");
        let get = |v: &Option<Vec<f64>>, name: &str| -> Result<Vector<D>> {
            vector::<D>(v.as_ref().expect("checked by problems()"), &key(name))
        };
        let o = match self.resolved_kind(D) {
            ObstacleKindKey::Wall if D == 3 => {
                Obstacle::plane(get(&self.point, "point")?, get(&self.normal, "normal")?, self.detect, self.critical)
            }
            ObstacleKindKey::Wall => {
                Obstacle::segment(get(&self.from, "from")?, get(&self.to, "to")?, self.detect, self.critical)
            }
            _ => Obstacle::round(get(&self.center, "center")?, self.radius.unwrap_or(0.0), self.detect, self.critical),
        };
        o.map_err(|e| KeyProblem::new(format!("obstacles[{k}]"), e.to_string()))
    }
}

/// The tiles of `swarm.alliance_size`: the box `[lo, hi]` cut into
/// `per_axis^D` equal tiles holding about `size` of the `n` agents each,
/// numbered with the first axis fastest.
struct Tiles<const D: usize> {
    lo: Vector<D>,
    width: Vector<D>,
    per_axis: usize,
}

impl<const D: usize> Tiles<D> {
    fn new(n: usize, lo: &Vector<D>, hi: &Vector<D>, size: usize) -> Self {
        let per_axis = ((n as f64 / size as f64).powf(1.0 / D as f64).round() as usize).max(1);
        Self { lo: *lo, width: (hi - lo) / per_axis as f64, per_axis }
    }

    fn count(&self) -> usize {
        self.per_axis.pow(D as u32)
    }

    /// The tile of position `p` (points outside the box go to the nearest tile).
    fn of(&self, p: &Vector<D>) -> usize {
        let mut t = 0;
        for k in (0..D).rev() {
            let c = if self.width[k] > 0.0 { ((p[k] - self.lo[k]) / self.width[k]).floor() as usize } else { 0 };
            t = t * self.per_axis + c.min(self.per_axis - 1);
        }
        t
    }

    fn centre(&self, t: usize) -> Vector<D> {
        let mut rest = t;
        Vector::<D>::from_fn(|k, _| {
            let c = rest % self.per_axis;
            rest /= self.per_axis;
            self.lo[k] + (c as f64 + 0.5) * self.width[k]
        })
    }
}

/// Renumbers the agents of a tiled swarm tile by tile (in tile order, and
/// in the order they were drawn within a tile), each keeping its drawn
/// position and velocity: an alliance's members are then consecutive ids,
/// and agents near in space are near in memory.
fn number_by_tile<const D: usize>(x: &mut Vec<Vector<D>>, v: &mut Vec<Vector<D>>, tiles: &Tiles<D>) {
    let mut order: Vec<(usize, usize)> = x.iter().enumerate().map(|(i, p)| (tiles.of(p), i)).collect();
    order.sort_unstable();
    *x = order.iter().map(|&(_, i)| x[i]).collect();
    *v = order.iter().map(|&(_, i)| v[i]).collect();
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
    let tiles = Tiles::new(x.len(), lo, hi, size);
    let mut members = vec![Vec::new(); tiles.count()];
    for (i, p) in x.iter().enumerate() {
        members[tiles.of(p)].push(i);
    }
    members
        .into_iter()
        .enumerate()
        .filter(|(_, m)| !m.is_empty())
        .map(|(t, members)| {
            let centre = tiles.centre(t);
            let aa = *members
                .iter()
                .min_by(|&&a, &&b| (x[a] - centre).norm_squared().total_cmp(&(x[b] - centre).norm_squared()))
                .expect("non-empty");
            Alliance { aa, members, offset: centre - leader }
        })
        .collect()
}

/// The largest number of `[[events]]` a scenario may have: each applies
/// in O(N) (a take-over, a new set of slots), and a run stops its step on
/// each, so that ten thousand of them keep a run's event work bounded.
pub const MAX_EVENTS: usize = 10_000;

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

/// A built scenario in its dimension.
pub enum BuiltModel {
    /// `dim = 2`.
    D2(Built<2>),
    /// `dim = 3`.
    D3(Built<3>),
}

impl BuiltModel {
    /// The 2-D build, if this is one.
    pub fn into_2d(self) -> Option<Built<2>> {
        match self {
            BuiltModel::D2(b) => Some(b),
            BuiltModel::D3(_) => None,
        }
    }

    /// The 3-D build, if this is one.
    pub fn into_3d(self) -> Option<Built<3>> {
        match self {
            BuiltModel::D3(b) => Some(b),
            BuiltModel::D2(_) => None,
        }
    }
}

/// A scenario turned into what the core runs.
pub struct Built<const D: usize> {
    /// The model.
    pub model: Model<D>,
    /// Initial state `[x; v]`.
    pub y0: Vec<f64>,
    /// The integrator (`Send`, so that a built model can be handed to
    /// another thread, as `skein sweep` does).
    pub integrator: Box<dyn Integrator + Send>,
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

fn positive_or_zero(x: f64, key: &str) -> Result<f64> {
    if !x.is_finite() || x < 0.0 {
        bail!("{key}: expected a finite number >= 0, found {x}");
    }
    Ok(x)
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
    /// The first syntax error is the only one reported (see [`crate::syntax`]).
    pub fn parse(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        if let Some(d) = crate::syntax::first_error(text, origin) {
            return Err(ScenarioError::one(d));
        }
        let mut s: Scenario = toml::from_str(text).map_err(|e| {
            let mut d = Diagnostic::error(origin, "", e.message());
            d.position = e.span().map(|s| crate::syntax::line_col(text, s.start));
            ScenarioError::one(d)
        })?;
        s.origin = origin.to_string();
        s.sha256 = sha256_hex(text);
        if s.dim != 2 && s.dim != 3 {
            return Err(ScenarioError::one(Diagnostic::error(
                origin,
                "dim",
                format!("found {}, expected 2 or 3", s.dim),
            )));
        }
        Ok(s)
    }

    /// The scenario as TOML text.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scenario always serialises")
    }

    /// Each agent's dynamics: its own `vehicle`, else `[vehicle] model`.
    pub fn vehicle_models(&self) -> Vec<VehicleModel> {
        let all = self.vehicle.as_ref().map_or(VehicleModelKey::Point, |v| v.model);
        match self.swarm {
            Some(ref s) => vec![all.into(); s.count],
            None => self.agents.iter().map(|a| a.vehicle.unwrap_or(all).into()).collect(),
        }
    }

    /// Number of agents.
    pub fn agent_count(&self) -> usize {
        self.swarm.as_ref().map_or(self.agents.len(), |s| s.count)
    }

    /// Builds the model, the initial state and the integrator in the
    /// scenario's dimension; checks every parameter the core needs on the
    /// way. Errors name the scenario's origin and the key.
    pub fn build_model(&self) -> Result<BuiltModel, ScenarioError> {
        match self.dim {
            2 => self.build::<2>().map(BuiltModel::D2),
            _ => self.build::<3>().map(BuiltModel::D3),
        }
    }

    /// [`Scenario::build`] in `D` dimensions (the scenario's `dim`).
    pub fn build<const D: usize>(&self) -> Result<Built<D>, ScenarioError> {
        self.build_unnamed().map_err(|p| ScenarioError::one(Diagnostic::error(&self.origin, &p.key, p.message)))
    }

    /// The rules between keys that need no model: `output_dt ≤ t_end`,
    /// `d_safe < d_a < range`, the bump beyond the collision cap,
    /// `row_group_rows ≥ 1`. The validator reports every one, the builder
    /// stops at the first; each is written here only.
    pub fn consistency(&self) -> Vec<KeyProblem> {
        let mut out = Vec::new();
        let sim = &self.sim;
        if sim.t_end > 0.0 && sim.output_dt > sim.t_end {
            out.push(KeyProblem::new(
                "sim.output_dt",
                format!("found {}, expected at most sim.t_end = {}", sim.output_dt, sim.t_end),
            ));
        }
        let p = &self.potential;
        if p.d_safe.is_finite() && p.d_a.is_finite() && p.d_safe >= p.d_a {
            out.push(KeyProblem::new(
                "potential.d_safe",
                format!("found {}, expected less than potential.d_a = {}", p.d_safe, p.d_a),
            ));
        }
        if p.d_a.is_finite() && p.range.is_finite() && p.d_a >= p.range {
            out.push(KeyProblem::new(
                "potential.d_a",
                format!("found {}, expected less than potential.range = {}", p.d_a, p.range),
            ));
        }
        // The bump must start beyond the collision cap: h ‖range‖_σ > r_0 + ε (r_1 − r_0).
        let ordered = 0.0 <= p.d_safe && p.d_safe < p.d_a && p.d_a < p.range && p.range.is_finite();
        if ordered && p.sigma > 0.0 && p.sigma.is_finite() && p.collision_cap > 0.0 && p.collision_cap < 1.0 {
            let norm = |x: f64| skein_core::sigma::sigma_norm_of_length(x, p.sigma);
            let (r0, r1, r2) = (norm(p.d_safe), norm(p.d_a), norm(p.range));
            let cap = r0 + p.collision_cap * (r1 - r0);
            if p.h > 0.0 && p.h < 1.0 && p.h * r2 <= cap {
                out.push(KeyProblem::new(
                    "potential.h",
                    format!(
                        "found {}, expected more than {:.4}: the bump must start beyond the collision cap, h·‖range‖_σ > ‖d_safe‖_σ + collision_cap·(‖d_a‖_σ − ‖d_safe‖_σ) = {cap:.4}",
                        p.h,
                        cap / r2
                    ),
                ));
            }
        }
        if self.events.len() > MAX_EVENTS {
            out.push(KeyProblem::new(
                format!("events[{MAX_EVENTS}]"),
                format!("found {} [[events]], expected at most {MAX_EVENTS}", self.events.len()),
            ));
        }
        // A key that the chosen topology mode never reads is a mistake, not a no-op.
        let t = &self.topology;
        match t.mode {
            TopologyModeKey::Fixed => {
                let proximity_only = [
                    ("r_s", t.r_s.map(|x| x.to_string())),
                    ("r_nb", t.r_nb.map(|x| x.to_string())),
                    ("r_a", t.r_a.map(|x| x.to_string())),
                    ("dwell", t.dwell.map(|x| x.to_string())),
                    ("within_alliance", t.within_alliance.then(|| "true".to_string())),
                    (
                        "crossings",
                        t.crossings.map(|c| match c {
                            CrossingsKey::Locate => "\"locate\"".to_string(),
                            CrossingsKey::StepEnd => "\"step-end\"".to_string(),
                        }),
                    ),
                ];
                for (name, value) in proximity_only {
                    if let Some(v) = value {
                        out.push(KeyProblem::new(
                            format!("topology.{name}"),
                            format!(
                                "found {v} in fixed mode, expected no topology.{name}: only proximity mode reads it (fixed mode's graph is topology.edges)"
                            ),
                        ));
                    }
                }
            }
            TopologyModeKey::Proximity => {
                if t.edges.is_some() {
                    out.push(KeyProblem::new(
                        "topology.edges",
                        "found an edge list in proximity mode, expected none: proximity mode finds the neighbours within topology.r_nb (mode = \"fixed\" uses the edges)",
                    ));
                }
            }
        }
        if self.output.row_group_rows == 0 {
            out.push(KeyProblem::new("output.row_group_rows", "found 0, expected a whole number ≥ 1"));
        }
        if let Some(net) = &self.network {
            out.extend(net.problems(self.agent_count()));
        }
        out
    }

    fn build_unnamed<const D: usize>(&self) -> Result<Built<D>> {
        let p = &self.potential;
        let g = &self.gains;
        let sim = &self.sim;
        positive(sim.t_end, "sim.t_end")?;
        positive(sim.output_dt, "sim.output_dt")?;
        if let Some(p) = self.consistency().into_iter().next() {
            return Err(p);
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
            k_shape: positive(self.formation.as_ref().map_or(DEFAULT_K_SHAPE, |f| f.k_shape), "formation.k_shape")?,
        };

        let InitialState { leader: x_l, positions, velocities } = self.initial_state::<D>()?;
        let leader = self.leader.leader::<D>(x_l)?;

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
        let mut structure = Structure::new(n, alliances)?;
        for (a, al) in self.alliances.iter().enumerate() {
            let key = format!("alliances[{a}]");
            let spec = ShapeSpec {
                shape: al.shape,
                spacing: al.spacing,
                wedge_angle: al.wedge_angle,
                slots: al.slots.as_ref(),
            };
            let kind = spec.kind::<D>(&key)?;
            let d = spec.spacing(&key, p.d_a)?;
            let members = &structure.alliances()[a].members;
            let slots = kind.slots(members, structure.alliances()[a].aa, d).map_err(|e| {
                let at = if al.slots.is_some() { "slots" } else { "shape" };
                KeyProblem::new(format!("{key}.{at}"), e.to_string())
            })?;
            if let Some(slots) = &slots {
                let closest = min_slot_distance(slots);
                if closest < p.d_a * (1.0 - 1e-9) {
                    let at = if al.slots.is_some() { "slots" } else { "spacing" };
                    bail!(
                        "{key}.{at}: two slots are {closest} apart, expected at least d_a = {} (closer slots fight the repulsion of φ_a)",
                        p.d_a
                    );
                }
            }
            structure.set_slots(a, slots.as_deref())?;
        }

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
                let need =
                    |v: Option<f64>, key: &str| v.ok_or_else(|| KeyProblem::new(key, "required in proximity mode"));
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
            obstacles.list.push(o.obstacle::<D>(k)?);
        }

        let mut y0 = Vec::with_capacity(2 * n * D);
        positions.iter().for_each(|x| y0.extend_from_slice(x.as_slice()));
        velocities.iter().for_each(|v| y0.extend_from_slice(v.as_slice()));

        let len = y0.len();
        let models = self.vehicle_models();
        let integrator: Box<dyn Integrator + Send> = if models.contains(&VehicleModel::Quadrotor) {
            Box::new(self.vehicle.clone().unwrap_or_default().fleet(models, D)?)
        } else {
            match sim.integrator {
                IntegratorKind::Dopri5 => {
                    positive(sim.rtol, "sim.rtol")?;
                    positive(sim.atol, "sim.atol")?;
                    Box::new(Dopri5::new(len, Dopri5Options { rtol: sim.rtol, atol: sim.atol, ..Default::default() }))
                }
                IntegratorKind::Rk4 => Box::new(Rk4::new(len, positive(sim.dt, "sim.dt")?)),
                IntegratorKind::SemiImplicitEuler => Box::new(SemiImplicitEuler::new(len, positive(sim.dt, "sim.dt")?)),
            }
        };
        let mut neighbors = NeighborSearch::new(match sim.neighbor_search {
            NeighborSearchKey::Auto => SearchMode::Auto,
            NeighborSearchKey::Verlet => SearchMode::Verlet,
            NeighborSearchKey::Grid => SearchMode::Grid,
            NeighborSearchKey::AllPairs => SearchMode::AllPairs,
        });
        neighbors.skin = positive(sim.verlet_skin, "sim.verlet_skin")?;
        let f = self.formation.clone().unwrap_or_default();
        positive_or_zero(f.takeover_delay, "formation.takeover_delay")?;
        let formation = Formation {
            frame: match f.frame {
                FrameKey::World => SlotFrame::World,
                FrameKey::Heading => SlotFrame::Heading,
            },
            heading0: heading(&leader.state(0.0).v),
            takeover: match f.takeover {
                TakeoverKey::NearestAnchor => TakeoverRule::NearestAnchor,
                TakeoverKey::HighestDegree => TakeoverRule::HighestDegree,
            },
            takeover_delay: f.takeover_delay,
        };
        let limits = self.limits_of::<D>(&velocities)?;
        let events = self.events_of::<D>(n, structure.alliances().len())?;
        let comm = match &self.comm {
            Some(c) => Some(c.config(self.seed)?),
            None => None,
        };
        if let Some(c) = &comm {
            c.check()?;
        }
        let model =
            assemble_model(law, structure, topology, leader, obstacles, neighbors, formation, limits, events, comm);
        Ok(Built { model, y0, integrator, settings: RunSettings { t_end: sim.t_end, output_dt: sim.output_dt } })
    }

    /// Per-agent limits (empty when there are none), from `[limits]` and
    /// the agents' own keys; every initial speed must be within its limit.
    fn limits_of<const D: usize>(&self, velocities: &[Vector<D>]) -> Result<Vec<Limits>> {
        let check = |l: &LimitsSection, base: Limits, key: &str| -> Result<Limits> {
            let mut out = base;
            if let Some(v) = l.max_speed {
                out.max_speed = positive(v, &format!("{key}max_speed"))?;
            }
            if let Some(u) = l.max_acceleration {
                out.max_acceleration = positive(u, &format!("{key}max_acceleration"))?;
            }
            if let Some(b) = l.speed_band {
                if !(b.is_finite() && b > 0.0 && b <= 1.0) {
                    bail!("{key}speed_band: expected a number in (0, 1], found {b}");
                }
                out.speed_band = b;
            }
            Ok(out)
        };
        let global = match &self.limits {
            Some(l) => check(l, Limits::NONE, "limits.")?,
            None => Limits::NONE,
        };
        let per_agent = self.agents.iter().any(|a| a.max_speed.is_some() || a.max_acceleration.is_some());
        let limits = if per_agent {
            self.agents
                .iter()
                .enumerate()
                .map(|(k, a)| {
                    let own = LimitsSection {
                        max_speed: a.max_speed,
                        max_acceleration: a.max_acceleration,
                        speed_band: None,
                    };
                    check(&own, global, &format!("agents[{k}]."))
                })
                .collect::<Result<Vec<_>>>()?
        } else if global.is_none() {
            Vec::new()
        } else {
            vec![global]
        };
        for (i, v) in velocities.iter().enumerate() {
            let l = if limits.len() > 1 { limits[i] } else { limits.first().copied().unwrap_or(Limits::NONE) };
            if v.norm() > l.max_speed {
                bail!(
                    "agents[{i}].velocity: initial speed {}, expected at most its max_speed {}",
                    v.norm(),
                    l.max_speed
                );
            }
        }
        Ok(limits)
    }

    /// The core events of `[[events]]`, checked against `n` agents and
    /// `alliances` alliances.
    fn events_of<const D: usize>(&self, n: usize, alliances: usize) -> Result<Vec<Event<D>>> {
        let mut out = Vec::new();
        for (k, e) in self.events.iter().enumerate() {
            let key = format!("events[{k}]");
            if !(e.t.is_finite() && e.t >= 0.0 && e.t < self.sim.t_end) {
                bail!("{key}.t: expected a time in [0, sim.t_end = {}), found {}", self.sim.t_end, e.t);
            }
            let alliance = match e.alliance {
                Some(a) if a == 0 || a > alliances => {
                    bail!("{key}.alliance: alliance {a} does not exist (alliances are 1..={alliances} in file order)")
                }
                a => a.map(|a| a - 1),
            };
            let push = |out: &mut Vec<Event<D>>, action| out.push(Event { t: e.t, action });
            let before = out.len();
            for (m, &id) in e.fail.iter().flatten().enumerate() {
                push(&mut out, Action::Fail(index(id, n, &format!("{key}.fail[{m}]"))?));
            }
            if let Some(d) = e.d_a {
                push(&mut out, Action::Spacing(positive(d, &format!("{key}.d_a"))?));
            }
            let spec =
                ShapeSpec { shape: e.shape, spacing: e.spacing, wedge_angle: e.wedge_angle, slots: e.slots.as_ref() };
            if e.shape.is_some() || e.slots.is_some() {
                let spacing = e.spacing.map(|d| positive(d, &format!("{key}.spacing"))).transpose()?;
                push(&mut out, Action::Shape { alliance, shape: spec.kind::<D>(&key)?, spacing });
            } else if e.spacing.is_some() || e.wedge_angle.is_some() {
                bail!("{key}: spacing and wedge_angle need a shape");
            }
            if let Some(o) = &e.offset {
                let Some(a) = alliance else { bail!("{key}.offset: needs the alliance it is for (alliance = …)") };
                push(&mut out, Action::Offset { alliance: a, offset: vector::<D>(o, &format!("{key}.offset"))? });
            }
            if let Some(l) = &e.leader {
                let lk = format!("{key}.leader");
                for (name, given) in [
                    ("position", l.position.is_some()),
                    ("position_box", l.position_box.is_some()),
                    ("start_angle", l.start_angle.is_some()),
                ] {
                    if given {
                        bail!("{lk}.{name}: a mission change starts where the leader is; remove {name}");
                    }
                }
                let (allowed, _) = l.mission_key().keys();
                let lemniscate = l.mission_key() == MissionKey::Lemniscate;
                for name in l.given() {
                    if !allowed.contains(&name) || lemniscate && name == "center" {
                        bail!(
                            "{lk}.{name}: found a key that mission = \"{}\" does not use in a mission change",
                            l.mission_key().as_str()
                        );
                    }
                }
                push(&mut out, Action::Leader(l.mission::<D>(&lk)?));
            }
            if out.len() == before {
                bail!("{key}: expected at least one of fail, d_a, shape, offset, leader");
            }
        }
        Ok(out)
    }

    /// The leader's initial position and the agents' initial positions and
    /// velocities, random ones drawn from the seed in the order of the
    /// module docs. Checks the vectors and boxes on the way.
    pub fn initial_state<const D: usize>(&self) -> Result<InitialState<D>> {
        let mut rng = Uniform::new(self.seed);
        let leader = self.leader.start::<D>(&mut rng)?;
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
                        let fit = skein_core::initial::max_spaced_points(&lo, &hi, d).floor();
                        if s.count as f64 > fit {
                            bail!(
                                "swarm.min_spacing: found {d}, at which at most {fit} agents fit in swarm.position_box (a packing bound: Oler's inequality in 2-D, the balls' volume in 3-D); expected a spacing that leaves room for swarm.count = {}",
                                s.count
                            );
                        }
                        spaced_points(rng, s.count, &lo, &hi, d).ok_or_else(|| {
                            KeyProblem::parse(&format!(
                                "swarm.min_spacing: cannot place {} agents {d} apart in swarm.position_box",
                                s.count
                            ))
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
                let (mut x, mut v) = (x, v);
                if let Some(size) = s.alliance_size.filter(|&size| size > 0) {
                    number_by_tile(&mut x, &mut v, &Tiles::new(s.count, &lo, &hi, size));
                }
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

/// The core model from its parts: the one place that constructs a
/// [`Model`] (its events scheduled, its radio links started).
#[allow(clippy::too_many_arguments)]
fn assemble_model<const D: usize>(
    law: ControlLaw,
    structure: Structure<D>,
    topology: Topology,
    leader: Leader<D>,
    obstacles: Obstacles<D>,
    neighbors: NeighborSearch<D>,
    formation: Formation,
    limits: Vec<Limits>,
    events: Vec<Event<D>>,
    comm: Option<CommConfig>,
) -> Model<D> {
    Model { law, structure, topology, leader, obstacles, neighbors, formation, limits, events, comm }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The swarm-10k preset at 2,000 agents in a 45 m box, its alliances
    /// from tiles of 50 (`tiled`) or none.
    fn swarm(tiled: bool) -> Scenario {
        let p = crate::presets::find("swarm-10k").unwrap();
        let mut s = Scenario::parse(p.toml, "preset swarm-10k").unwrap();
        let w = s.swarm.as_mut().unwrap();
        w.count = 2000;
        w.position_box = [vec![0.0, 0.0], vec![45.0, 45.0]];
        w.alliance_size = tiled.then_some(50);
        s
    }

    #[test]
    fn a_tiled_swarm_is_numbered_tile_by_tile_with_the_drawn_pairs() {
        let drawn = swarm(false).initial_state::<2>().unwrap();
        let tiled = swarm(true).initial_state::<2>().unwrap();
        assert_eq!(tiled.leader, drawn.leader);
        // round(√(2000/50)) = 6 tiles per axis, 7.5 m wide, first axis fastest.
        let tile = |p: &Vector<2>| ((p[1] / 7.5).floor().min(5.0) * 6.0 + (p[0] / 7.5).floor().min(5.0)) as usize;
        let mut expected: Vec<(usize, usize)> = drawn.positions.iter().enumerate().map(|(i, p)| (tile(p), i)).collect();
        expected.sort();
        assert_eq!(expected.len(), 2000);
        for (k, &(_, i)) in expected.iter().enumerate() {
            // The same position and velocity, drawn together.
            assert_eq!((tiled.positions[k], tiled.velocities[k]), (drawn.positions[i], drawn.velocities[i]), "id {k}");
        }
        // Every alliance is a run of consecutive ids, in tile order.
        let b = swarm(true).build::<2>().unwrap();
        let alliances = b.model.structure.alliances();
        assert_eq!(alliances.len(), 36);
        let mut next = 0;
        for a in alliances {
            assert_eq!(a.members, (next..next + a.members.len()).collect::<Vec<_>>());
            next += a.members.len();
        }
        assert_eq!(next, 2000);
    }
}
