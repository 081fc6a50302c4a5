//! # Vehicles
//!
//! What turns the formation controller's acceleration into motion
//! (docs/vehicles.md). The model's agents are double integrators: the
//! controller's `u_i` is applied exactly and at once, and the ordinary
//! integrators ([`crate::integrate`]) run that. A multirotor instead turns
//! a commanded acceleration into thrust and tilt through its attitude
//! loop, with motor lag and limits:
//!
//! - [`quadrotor`]: the rigid body, its four rotors, and the geometric
//!   attitude controller that flies a commanded acceleration;
//!
//! [`crate::integrate::Fleet`] flies them: an integrator whose agents are
//! such vehicles (or sampled point masses), the formation controller
//! sampled at its own rate and the attitude loop at its own.

pub mod quadrotor;

pub use quadrotor::{AttitudeGains, Quadrotor};

/// Which dynamics an agent flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum VehicleModel {
    /// The double integrator (the default).
    #[default]
    Point,
    /// The rigid-body quadrotor.
    Quadrotor,
}

/// How the attitude loop chooses the desired yaw `ψ_d`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum YawMode {
    /// Held at the initial yaw, 0 (default).
    #[default]
    Hold,
    /// Along the horizontal velocity where it exceeds 0.1 m/s, else held.
    Velocity,
}
