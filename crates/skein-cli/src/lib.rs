//! # skein (CLI)
//!
//! The `skein` command on top of `skein-core`: scenario files, presets, runs
//! and their output files, parameter sweeps (`sweep`), plots (`plot`), the
//! animated viewer (`view`), its video export (`video`) and the progress bar
//! (`progress`). The binary (`src/main.rs`) only parses arguments.
#![warn(missing_docs)]

pub mod analyze;
pub mod bench;
pub mod outdir;
pub mod plot;
pub mod presets;
pub mod progress;
pub mod run;
pub mod rundata;
pub mod scenario;
pub mod sweep;
pub mod sweepplot;
pub mod table;
pub mod validate;
pub mod video;
pub mod view;
