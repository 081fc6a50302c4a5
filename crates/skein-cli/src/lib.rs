//! # skein (CLI)
//!
//! The `skein` command on top of `skein-core`: scenario files, presets, runs
//! and their output files. The binary (`src/main.rs`) only parses arguments.
#![warn(missing_docs)]

pub mod analyze;
pub mod presets;
pub mod run;
pub mod scenario;
