//! # skein-core
//!
//! The model of a *hybrid hierarchical distributed formation structure*: a
//! virtual leader, active agents (AA) that lead alliances and hear the
//! leader, and followers that talk only to their neighbours, driven by a
//! second-order consensus law with artificial potential fields and collision
//! and obstacle avoidance. `MODEL.md` of the project is the specification;
//! each module is named after the concept it implements there.
//!
//! This crate opens no file, prints nothing and reads no clock: front ends
//! (the `skein` CLI) drive it through [`simulate::simulate`] and its
//! [`simulate::Observer`]s.
#![warn(missing_docs)]

pub mod analysis;
pub mod builder;
pub mod comm;
pub mod control;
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
pub mod simulate;
pub mod simulation;
pub mod slot_graph;
pub mod spectrum;
pub mod structure;
pub mod test_models;
pub mod topology;

pub use error::ModelError;
pub use math::Vector;
pub use model::Model;
