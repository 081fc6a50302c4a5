//! # Builders with the paper's defaults
//!
//! Named parameters for the three things a program sets up before a run,
//! each starting from the values of the paper's simulation (docs/model.md
//! §Parameters):
//!
//! - [`PairPotentialBuilder`]: `k = 10`, `σ = 1`, `h = 0.2`, `d_safe = 0`,
//!   `d_a = 1`, `range = 10`, cap fraction `ε = 0.01`;
//! - [`ControlLawBuilder`]: `a* = b* = 10`, `k_l = 10`, the σ-norm leader
//!   potential, only repulsion between alliances, shape gain `k_f = 10`;
//! - [`ModelBuilder`]: a structure, a topology and a leader, with the
//!   default law, no obstacles, the automatic neighbour search, no limits,
//!   no events and ideal communication.
//!
//! ```
//! use skein_core::prelude::*;
//!
//! let law = ControlLaw::builder().a(5.0).pair(PairPotential::builder().d_a(2.0)).build().unwrap();
//! assert_eq!((law.a, law.b, law.leader.k_l), (5.0, 10.0, 10.0));
//! assert!((law.pair.spacing() - 2.0).abs() < 1e-12);
//! ```

use crate::comm::CommConfig;
use crate::control::{BetweenAlliances, ControlLaw, DEFAULT_K_SHAPE, Limits};
use crate::error::ModelError;
use crate::events::Event;
use crate::leader::Leader;
use crate::model::{Model, NeighborSearch, SearchMode};
use crate::obstacle::Obstacles;
use crate::potential::{DEFAULT_CAP_EPSILON, LeaderPotential, LeaderPotentialKind, PairPotential};
use crate::shape::SlotFrame;
use crate::structure::{Structure, TakeoverRule};
use crate::topology::Topology;

/// Named parameters of a [`PairPotential`], from the paper's values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairPotentialBuilder {
    k: f64,
    sigma: f64,
    h: f64,
    d_safe: f64,
    d_a: f64,
    range: f64,
    cap_epsilon: f64,
}

impl Default for PairPotentialBuilder {
    /// `k = 10, σ = 1, h = 0.2, d_safe = 0, d_a = 1, range = 10, ε = 0.01`.
    fn default() -> Self {
        Self { k: 10.0, sigma: 1.0, h: 0.2, d_safe: 0.0, d_a: 1.0, range: 10.0, cap_epsilon: DEFAULT_CAP_EPSILON }
    }
}

impl PairPotential {
    /// A builder from the paper's values ([`PairPotentialBuilder`]).
    pub fn builder() -> PairPotentialBuilder {
        PairPotentialBuilder::default()
    }
}

impl PairPotentialBuilder {
    /// Gain `k` (default 10).
    pub fn k(self, k: f64) -> Self {
        Self { k, ..self }
    }
    /// σ of the σ-norm (default 1).
    pub fn sigma(self, sigma: f64) -> Self {
        Self { sigma, ..self }
    }
    /// Bump parameter `h ∈ (0, 1)` (default 0.2).
    pub fn h(self, h: f64) -> Self {
        Self { h, ..self }
    }
    /// Safety distance (Euclidean, default 0).
    pub fn d_safe(self, d_safe: f64) -> Self {
        Self { d_safe, ..self }
    }
    /// Desired spacing `d_a` (Euclidean, default 1).
    pub fn d_a(self, d_a: f64) -> Self {
        Self { d_a, ..self }
    }
    /// Interaction range (Euclidean, default 10).
    pub fn range(self, range: f64) -> Self {
        Self { range, ..self }
    }
    /// Collision-cap fraction `ε` (default 0.01).
    pub fn cap_epsilon(self, cap_epsilon: f64) -> Self {
        Self { cap_epsilon, ..self }
    }
    /// The potential, with the checks of [`PairPotential::new`].
    pub fn build(self) -> Result<PairPotential, ModelError> {
        PairPotential::new(self.k, self.sigma, self.h, self.d_safe, self.d_a, self.range, self.cap_epsilon)
    }
}

/// Named parameters of a [`ControlLaw`], from the paper's values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlLawBuilder {
    pair: PairPotentialBuilder,
    leader: LeaderPotentialKind,
    k_l: f64,
    a: f64,
    b: f64,
    between_alliances: BetweenAlliances,
    k_shape: f64,
}

impl Default for ControlLawBuilder {
    /// The paper's pair potential, `a* = b* = 10`, `k_l = 10` with the σ-norm
    /// leader potential, repulsion only between alliances, `k_f = 10`.
    fn default() -> Self {
        Self {
            pair: PairPotentialBuilder::default(),
            leader: LeaderPotentialKind::Sigma,
            k_l: 10.0,
            a: 10.0,
            b: 10.0,
            between_alliances: BetweenAlliances::Repulsive,
            k_shape: DEFAULT_K_SHAPE,
        }
    }
}

impl ControlLaw {
    /// A builder from the paper's values ([`ControlLawBuilder`]).
    pub fn builder() -> ControlLawBuilder {
        ControlLawBuilder::default()
    }
}

impl ControlLawBuilder {
    /// The pair potential's parameters (default: the paper's).
    pub fn pair(self, pair: PairPotentialBuilder) -> Self {
        Self { pair, ..self }
    }
    /// Which leader potential (default σ-norm).
    pub fn leader_potential(self, leader: LeaderPotentialKind) -> Self {
        Self { leader, ..self }
    }
    /// Leader gain `k_l` (default 10).
    pub fn k_l(self, k_l: f64) -> Self {
        Self { k_l, ..self }
    }
    /// Velocity-consensus weight `a*` (default 10).
    pub fn a(self, a: f64) -> Self {
        Self { a, ..self }
    }
    /// Leader-velocity gain `b*` (default 10).
    pub fn b(self, b: f64) -> Self {
        Self { b, ..self }
    }
    /// What acts between alliances (default repulsion only).
    pub fn between_alliances(self, between_alliances: BetweenAlliances) -> Self {
        Self { between_alliances, ..self }
    }
    /// Shape-spring gain `k_f` (default 10).
    pub fn k_shape(self, k_shape: f64) -> Self {
        Self { k_shape, ..self }
    }
    /// The law; the leader potential shares the pair potential's σ.
    pub fn build(self) -> Result<ControlLaw, ModelError> {
        let pair = self.pair.build()?;
        for (name, value) in [("gains.a", self.a), ("gains.b", self.b), ("shape.k_f", self.k_shape)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ModelError::OutOfRange { name, value, expected: "a finite number >= 0" });
            }
        }
        Ok(ControlLaw {
            leader: LeaderPotential::new(self.leader, self.k_l, pair.sigma)?,
            pair,
            a: self.a,
            b: self.b,
            between_alliances: self.between_alliances,
            k_shape: self.k_shape,
        })
    }
}

/// Named parameters of a [`Model`]: a structure, a topology and a leader,
/// everything else from defaults (module docs).
///
/// ```
/// use skein_core::prelude::*;
///
/// let model = ModelBuilder::<2>::new(
///     Structure::single(2, 0).unwrap(),
///     Topology::fixed(2, &[[0, 1]]).unwrap(),
///     Leader::constant(Vector::<2>::zeros(), Vector::<2>::new(1.0, 0.0), Vector::<2>::zeros()),
/// )
/// .law(ControlLaw::builder().a(2.0).build().unwrap())
/// .search(SearchMode::AllPairs)
/// .build();
/// assert_eq!((model.n(), model.law.a), (2, 2.0));
/// ```
#[derive(Debug, Clone)]
pub struct ModelBuilder<const D: usize> {
    structure: Structure<D>,
    topology: Topology,
    leader: Leader<D>,
    law: Option<ControlLaw>,
    obstacles: Option<Obstacles<D>>,
    search: SearchMode,
    skin: Option<f64>,
    frame: SlotFrame,
    takeover: TakeoverRule,
    takeover_delay: f64,
    limits: Vec<Limits>,
    events: Vec<Event<D>>,
    comm: Option<CommConfig>,
}

impl<const D: usize> ModelBuilder<D> {
    /// A model of `structure` on `topology` following `leader`.
    pub fn new(structure: Structure<D>, topology: Topology, leader: Leader<D>) -> Self {
        Self {
            structure,
            topology,
            leader,
            law: None,
            obstacles: None,
            search: SearchMode::default(),
            skin: None,
            frame: SlotFrame::World,
            takeover: TakeoverRule::default(),
            takeover_delay: 0.0,
            limits: Vec::new(),
            events: Vec::new(),
            comm: None,
        }
    }
    /// The control law (default [`ControlLaw::builder`]'s).
    pub fn law(self, law: ControlLaw) -> Self {
        Self { law: Some(law), ..self }
    }
    /// Obstacles (default none).
    pub fn obstacles(self, obstacles: Obstacles<D>) -> Self {
        Self { obstacles: Some(obstacles), ..self }
    }
    /// How sensed agents are found (default [`SearchMode::Auto`]).
    pub fn search(self, search: SearchMode) -> Self {
        Self { search, ..self }
    }
    /// Verlet skin as a fraction of the range (default [`crate::model::DEFAULT_SKIN`]).
    pub fn skin(self, skin: f64) -> Self {
        Self { skin: Some(skin), ..self }
    }
    /// Whether slots turn with the leader's heading (default fixed).
    pub fn frame(self, frame: SlotFrame) -> Self {
        Self { frame, ..self }
    }
    /// How an alliance that lost its AA elects a new one, and after what delay (default at once).
    pub fn takeover(self, rule: TakeoverRule, delay: f64) -> Self {
        Self { takeover: rule, takeover_delay: delay, ..self }
    }
    /// Vehicle limits: one for every agent, or one per agent (default none).
    pub fn limits(self, limits: Vec<Limits>) -> Self {
        Self { limits, ..self }
    }
    /// Events (failures, formation and leader changes; default none).
    pub fn events(self, events: Vec<Event<D>>) -> Self {
        Self { events, ..self }
    }
    /// A communication model (default none: ideal communication).
    pub fn comm(self, comm: CommConfig) -> Self {
        Self { comm: Some(comm), ..self }
    }
    /// The model. The slots' world frame is the leader's initial heading.
    pub fn build(self) -> Model<D> {
        let law = match self.law {
            Some(law) => law,
            None => ControlLaw::builder().build().expect("the paper's parameters are valid"),
        };
        let obstacles = self.obstacles.unwrap_or_else(|| Obstacles::none(law.pair.sigma));
        let mut model = Model::new(law, self.structure, self.topology, self.leader, obstacles);
        model.neighbors = NeighborSearch::new(self.search);
        if let Some(skin) = self.skin {
            model.neighbors.skin = skin;
        }
        model.formation.frame = self.frame;
        model.formation.takeover = self.takeover;
        model.formation.takeover_delay = self.takeover_delay;
        model.limits = self.limits;
        model.events = self.events;
        model.comm = self.comm;
        model
    }
}
