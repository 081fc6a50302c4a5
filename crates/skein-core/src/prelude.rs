//! # Prelude
//!
//! What a program that builds and runs a formation needs, in one `use`:
//!
//! ```
//! use skein_core::prelude::*;
//! ```

pub use crate::builder::{ControlLawBuilder, ModelBuilder, PairPotentialBuilder};
pub use crate::comm::{Comm, CommConfig, Link, Tier};
pub use crate::control::{
    AgentInputs, AgentState, BetweenAlliances, ControlLaw, LeaderMessage, Limits, NeighborMessage, SensedAgent,
};
pub use crate::error::ModelError;
pub use crate::events::{Action, Event, Record};
pub use crate::integrate::{Dopri5, Dopri5Options, Integrator, OdeSystem, Rk4, SemiImplicitEuler, Stats};
pub use crate::leader::{Leader, Mission};
pub use crate::math::Vector;
pub use crate::model::{Dynamics, Model, SearchMode};
pub use crate::obstacle::Obstacles;
pub use crate::potential::{LeaderPotential, LeaderPotentialKind, PairPotential};
pub use crate::simulation::{
    Collision, Observer, Outcome, RunReport, RunSettings, Sample, SimError, Simulation, StepInfo, StepReport,
};
pub use crate::structure::{Alliance, Role, Structure};
pub use crate::topology::{Proximity, Topology};
