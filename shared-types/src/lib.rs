//! # shared-types
//!
//! Everything in DreamToNav that crosses a process or machine boundary:
//!
//! * [`wire`] — the framed, authenticated host↔robot envelope (magic, version, kind, sender,
//!   sequence, length, postcard body, HMAC-SHA256 tag) and its replay guard;
//! * [`planner_to_robot`] and [`robot_to_planner`] — the messages each direction carries
//!   (`Plan`, `Cancel`, `Stop`, `Ping`; `Ack`, `Status`, `Pong`);
//! * [`ipc`] — the robot's fixed-size `#[repr(C)]` IPC payloads for iceoryx2 (the derive of
//!   iceoryx2's `ZeroCopySend` is behind the `ipc` feature, so the host side stays light);
//! * [`geometry`], [`names`], [`faults`] and [`state`] — small value types both sides share;
//! * `ros2` (feature `ros2`, needs `std`) — the ROS 2 messages both sides record in MCAP files,
//!   with their `ros2msg` schemas and CDR encoding.
//!
//! Units are SI in the typed API (`x_m`, `yaw_rad`); the wire uses scaled integers
//! (millimetres, milliradians, mm/s) and every codec says so.
//!
//! The crate is `no_std` (with `alloc`) when the default `std` feature is off.
//!
//! ```
//! use shared_types::planner_to_robot::{PlannerMessage, Ping};
//! use shared_types::wire::{AuthKey, ReplayGuard, SenderId, SequenceCounter};
//!
//! let key = AuthKey::new([7u8; 32]).unwrap();
//! let mut seq = SequenceCounter::new(SenderId(1), 1_000);
//! let bytes = PlannerMessage::Ping(Ping { nonce: 42 }).encode(&mut seq, &key).unwrap();
//!
//! let mut guard = ReplayGuard::new();
//! let got = PlannerMessage::decode(&bytes, &key, &mut guard).unwrap();
//! assert_eq!(got.message, PlannerMessage::Ping(Ping { nonce: 42 }));
//! // The same bytes again are a replay and are refused.
//! assert!(PlannerMessage::decode(&bytes, &key, &mut guard).is_err());
//! ```
#![cfg_attr(not(feature = "std"), no_std)]

extern crate alloc;

pub mod faults;
pub mod geometry;
pub mod ipc;
pub mod names;
pub mod planner_to_robot;
pub mod robot_to_planner;
#[cfg(feature = "ros2")]
pub mod ros2;
pub mod state;
pub mod wire;
