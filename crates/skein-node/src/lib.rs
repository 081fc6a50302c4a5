//! # skein-node: one process per vehicle
//!
//! The distributed controller of docs/model.md run as one process per
//! agent, exchanging state over Eclipse Zenoh, and the simulator's exact
//! twin:
//!
//! - [`wire`]: key expressions and the versioned CBOR messages
//!   (docs/network.md lists every field);
//! - [`bus`]: the transport seen by a node ([`bus::Endpoint`]), in memory
//!   between threads; [`zenoh_bus`]: the same over Zenoh;
//! - [`lockstep`]: the rounds of a lockstep run and the `rk4` integrator
//!   that computes one agent and takes the others from the network;
//! - [`node`]: an agent's node and the recorder, which writes the output
//!   folder with `skein run`'s own writer;
//! - [`realtime`]: the other clock: every node on its own control timer,
//!   the AA election over the network, the recorder's feed;
//! - [`launch`]: every node as its own OS process on this machine;
//!   [`placement`]: each node's links, from its command line or the
//!   scenario's `[network]`;
//! - [`vehicle`]: what a node flies ([`vehicle::Vehicle`]); [`autopilot`]:
//!   a MAVLink autopilot as that vehicle, and the choice of vehicle;
//! - [`keys`]: the swarm roster and key files; [`auth`]: authenticated
//!   messages ([`auth::Sealed`], an [`bus::Endpoint`] that signs and checks);
//!   [`tls`]: the swarm CA and certificates of Zenoh's mutual TLS;
//! - [`election`]: a new AA for an alliance that lost its own, agreed
//!   over the network.
#![warn(missing_docs)]

pub mod auth;
pub mod autopilot;
pub mod bus;
pub mod election;
pub mod keys;
pub mod launch;
pub mod lockstep;
pub mod node;
pub mod placement;
pub mod ports;
pub mod realtime;
pub mod tls;
pub mod vehicle;
pub mod wire;
pub mod zenoh_bus;
