//! # skein-mavlink: the MAVLink vehicle back end (PX4 offboard, ArduPilot Copter guided)
//!
//! A skein node computes an acceleration `u_i` (m/s², swarm frame ENU) at
//! every control tick (docs/model.md §Control law) and needs its vehicle's
//! position and velocity. [`MavlinkVehicle`] is that vehicle when it is a
//! real autopilot reached over MAVLink 2 (common dialect): a reader thread
//! keeps the latest HEARTBEAT, LOCAL_POSITION_NED, ATTITUDE and
//! GLOBAL_POSITION_INT of the autopilot; a heartbeat thread says "onboard
//! controller" at 1 Hz; a streaming thread sends SET_POSITION_TARGET_LOCAL_NED
//! at the setpoint rate (default 20 Hz) carrying the controller's output as a
//! velocity setpoint with acceleration feed-forward, or a position hold.
//!
//! The three calls a node makes, [`MavlinkVehicle::state`],
//! [`MavlinkVehicle::command`] and [`MavlinkVehicle::hold`], have the shape
//! of skein-node's `Vehicle` trait over 3-D ENU `[f64; 3]`;
//! [`MavlinkVehicle::start`] runs the autopilot's mode, arming and takeoff
//! sequence. How it all works, the autopilot parameters to set and a field
//! checklist are in docs/autopilots.md.
//!
//! Modules: [`frame`] (ENU/NED, the per-vehicle origin, geodetic → ENU),
//! [`setpoint`] (type_mask, limits, geofence, the setpoint a command
//! becomes), [`command`] (COMMAND_LONG / COMMAND_ACK matching), [`config`]
//! (options and URLs), [`vehicle`] (the threads and the sequences).
//!
//! ## References
//! - MAVLink common message set, <https://mavlink.io/en/messages/common.html>
//!   (SET_POSITION_TARGET_LOCAL_NED, POSITION_TARGET_TYPEMASK, COMMAND_ACK).
//! - PX4 User Guide, "Offboard Mode" (setpoints at > 2 Hz before the switch,
//!   COM_OF_LOSS_T, COM_OBL_RC_ACT).
//! - ArduPilot Copter, "Copter Commands in Guided Mode" (velocity zeroed
//!   after 3 s without an update).
#![warn(missing_docs)]

pub mod command;
pub mod config;
pub mod error;
pub mod frame;
pub mod setpoint;
pub mod vehicle;

pub use config::{Autopilot, LinkUrl, MavlinkConfig, SetpointKind};
pub use error::MavlinkError;
pub use frame::{GeoReference, Origin};
pub use setpoint::{Geofence, Limits};
pub use vehicle::{CommandOutcome, HoldReason, MavlinkVehicle, Status, VehicleState3};

/// The MAVLink crate this back end speaks through (its common dialect).
pub use mavlink;
