//! # skein-scenario: scenario files as a library
//!
//! Everything between a scenario file (TOML, format v1; `docs/keys.md`) and
//! the core's model, for every front end (the `skein` command, a Python
//! binding, a network node) without the command's dependencies:
//!
//! - [`schema`]: every key declared once (its type, bound, default and doc);
//! - [`scenario`]: the serde structs and [`Scenario::build`], which turns a
//!   scenario into the core [`skein_core::Model`], its initial state and an
//!   integrator;
//! - [`validate()`]: three passes that report every problem as a
//!   [`Diagnostic`] (file, line, column, key, found, expected, "did you
//!   mean"), the last of which builds the model and hands it on
//!   ([`Validated`]), so that a run builds nothing again;
//! - [`syntax`]: one message per TOML syntax error, at the line of the mistake;
//! - [`keypath`]: the key-path grammar of `skein sweep --param` and setting
//!   a value at a key path;
//! - [`presets`]: the built-in scenarios;
//! - [`network`]: the `[network]` section, where each node of a
//!   distributed run listens and connects (read by `skein-node` only).
//!
//! ## One declaration per key
//!
//! A key is declared by one row of a table in [`schema`] (`opt("rtol", POS,
//! "1e-6", "Relative tolerance of dopri5.")`): the validator's type and
//! bound checks and their messages, the sweep key paths and the key
//! reference ([`schema::reference`], printed by `skein keys`, stored as
//! `docs/keys.md`) all read that row. Serde parses into the structs of
//! [`scenario`], which the core builder needs typed; a test of [`schema`]
//! holds each struct to its table (the same keys, the same required ones,
//! the same defaults), so a key added to one and not the other fails
//! `cargo test`. The keys of a radio link tier are declared by one
//! `link_keys!` line each, which generates the struct fields of
//! `[comm]` and of each tier, their merge and the schema rows together: a
//! new link parameter is that line and its field in the core's
//! [`skein_core::comm::Link`].
//!
//! ```
//! use skein_scenario::{ValidateOptions, presets, validate};
//!
//! let text = presets::find("paper-fig4").unwrap().toml;
//! let v = validate(text, "preset paper-fig4", &ValidateOptions::default()).into_result().unwrap();
//! assert_eq!(v.scenario.agent_count(), 4);
//! ```
#![warn(missing_docs)]

pub mod analysis;
pub mod error;
pub mod keypath;
pub mod network;
pub mod presets;
pub mod scenario;
pub mod schema;
pub mod summary;
pub mod syntax;
pub mod tune;
pub mod validate;
pub mod vehicle;

pub use error::{Diagnostic, ScenarioError, Severity};
pub use scenario::{Built, InitialState, Scenario};
pub use validate::{BuiltModel, ValidateOptions, Validated, Validation, validate};
