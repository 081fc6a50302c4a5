//! # Errors of the core
//!
//! Every variant carries the offending values, so that a front end can say
//! what was found and what is expected without re-deriving it.

/// An impossible parameter or an inconsistent structure given to the model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// A parameter that must be a finite number is NaN or infinite.
    #[error("{name} must be a finite number, found {value}")]
    NotFinite {
        /// Parameter name as in the scenario file (`potential.k`).
        name: &'static str,
        /// The value found.
        value: f64,
    },
    /// A parameter outside its admissible interval.
    #[error("{name} = {value} is out of range: expected {expected}")]
    OutOfRange {
        /// Parameter name as in the scenario file.
        name: &'static str,
        /// The value found.
        value: f64,
        /// The admissible set, in words (`> 0`, `in (0, 1)`).
        expected: &'static str,
    },
    /// Lengths that must be strictly ordered are not.
    #[error("expected {expected}, found {found}")]
    Order {
        /// The required order, in words (`0 <= d_safe < d_a < range`).
        expected: &'static str,
        /// The values found, in words.
        found: String,
    },
    /// An agent index outside `0..n`.
    #[error("{context}: agent {id} does not exist (agents are 1..={n})")]
    UnknownAgent {
        /// Where the index appeared.
        context: String,
        /// The 1-based agent id found.
        id: usize,
        /// Number of agents.
        n: usize,
    },
    /// A communication parameter outside its admissible set.
    #[error("{key} = {value} is out of range: expected {expected}")]
    Comm {
        /// Key as in the scenario file (`comm.leader.loss`).
        key: String,
        /// The value found.
        value: f64,
        /// The admissible set, in words.
        expected: String,
    },
    /// The structure (alliances, edges, AAs) is inconsistent.
    #[error("{0}")]
    Structure(String),
    /// A leader mission that cannot be flown (waypoints too close for the
    /// turn radius, a 180° turn, a circle of radius 0).
    #[error("{message}")]
    Mission {
        /// The 0-based index of the waypoint at fault, if one is.
        waypoint: Option<usize>,
        /// What was found and what is expected.
        message: String,
    },
}
