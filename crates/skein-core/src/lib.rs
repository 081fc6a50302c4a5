//! # skein-core
//!
//! The model of a *hybrid hierarchical distributed formation structure*: a
//! virtual leader, active agents (AA) that lead alliances and hear the
//! leader, and followers that talk only to their neighbours, driven by a
//! second-order consensus law with artificial potential fields and collision
//! and obstacle avoidance. docs/model.md is the specification;
//! each module is named after the concept it implements there.
//!
//! This crate opens no file, prints nothing and reads no clock: front ends
//! (the `skein` CLI) drive it through [`simulation::Simulation`] — stepped
//! by hand, or run with [`simulation::Observer`]s ([`simulate::simulate`])
//! — and a vehicle's own controller calls [`Model::agent_control`], the
//! code the simulation runs for each agent. [`prelude`] has what a program
//! needs:
//!
//! ```
//! use skein_core::prelude::*;
//!
//! // The paper's 5-agent case, run for 10 s with Dormand–Prince.
//! let (model, y0) = skein_core::test_models::paper_fig4();
//! let mut sim = Simulation::new(&model, Box::new(Dopri5::new(y0.len(), Dopri5Options::default())), &y0)?;
//! sim.advance_to(10.0)?;
//! let v_l = model.leader.state(10.0).v;
//! let spread = (0..4).map(|i| (model.velocity(sim.y(), i) - v_l).norm()).fold(0.0, f64::max);
//! assert!(spread < 0.1, "the velocities approach the leader's: {spread}");
//! # Ok::<(), SimError>(())
//! ```
#![warn(missing_docs)]

pub mod analysis;
pub mod buffers;
pub mod builder;
pub mod comm;
pub mod control;
pub mod crossings;
pub mod energy;
pub mod error;
pub mod events;
pub mod initial;
pub mod integrate;
pub mod leader;
pub mod math;
pub mod metrics;
pub mod model;
pub mod neighbors;
pub mod obstacle;
pub mod parallel;
pub mod potential;
pub mod prelude;
pub mod shape;
pub mod sigma;
pub mod simd;
pub mod simulate;
pub mod simulation;
pub mod slot_graph;
pub mod spectrum;
pub mod structure;
pub mod test_models;
pub mod topology;
pub mod vehicle;

pub use error::ModelError;
pub use math::Vector;
pub use model::Model;

/// The README's "Use skein as a library" example, compiled and run as a doc
/// test so that it cannot go stale.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
pub struct ReadmeLibraryExample;
