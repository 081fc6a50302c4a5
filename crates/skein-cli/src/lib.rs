//! # skein (CLI)
//!
//! The `skein` command on top of `skein-core` and `skein-scenario` (scenario
//! files, presets, validation): runs and their output files, parameter
//! sweeps (`sweep`), plots (`plot`), the animated viewer (`view`), its video
//! export (`video`), gain tuning (`tune`), output folders (`outdir`) and the progress bar
//! (`progress`). The binary (`src/main.rs`) only parses arguments.
#![warn(missing_docs)]

// Scenario files, validation and presets are `skein-scenario`'s; the
// command's modules reach them by their old paths.
pub use skein_scenario::{keypath, presets, scenario, validate};

pub mod analyze;
pub mod bench;
pub mod outdir;
pub mod plot;
pub mod progress;
pub mod run;
pub mod rundata;
pub mod sweep;
pub mod sweepplot;
pub mod table;
pub mod tune;
pub mod tuneplot;
pub mod video;
pub mod view;
