//! # Vehicles: what a node flies
//!
//! A node's controller computes an acceleration for its own agent
//! (docs/model.md §Control law); a [`Vehicle`] is what carries it out and
//! reports where the agent is. The back ends are a simulated double
//! integrator (the default, the model's own vehicle) and an autopilot
//! reached over MAVLink. Every quantity is in the swarm frame of the
//! scenario: east-north-up, metres, seconds, with the scenario's
//! dimension `D` (2 or 3; a 2-D swarm flies at a constant altitude).

/// A vehicle back end failed: no state, or a command it could not send.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("vehicle: {0}")]
pub struct VehicleError(pub String);

/// The position and velocity of one vehicle in the swarm frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleState<const D: usize> {
    /// Position `q_i` (m).
    pub position: [f64; D],
    /// Velocity `p_i` (m/s).
    pub velocity: [f64; D],
}

/// One agent's vehicle, as its node sees it.
///
/// The node calls [`Vehicle::state`] at every control tick, computes the
/// control `u_i` from it and its neighbours' messages, and hands `u_i` to
/// [`Vehicle::command`], which holds it until the next command. Times are
/// the node's clock in scenario seconds.
pub trait Vehicle<const D: usize>: Send {
    /// The vehicle's state at time `t`.
    fn state(&mut self, t: f64) -> Result<VehicleState<D>, VehicleError>;

    /// Commands the acceleration `u` (m/s²) from time `t` on.
    fn command(&mut self, t: f64, u: [f64; D]) -> Result<(), VehicleError>;

    /// Holds the vehicle at its current position (a hover) from time `t`
    /// on, until the next [`Vehicle::command`]; calling it again is
    /// harmless.
    fn hold(&mut self, t: f64) -> Result<(), VehicleError>;
}
