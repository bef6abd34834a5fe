//! # robot-runtime
//!
//! The binary deployed on the robot's computer (`dtn-robot`), run as separate processes joined
//! by zero-copy iceoryx2 IPC:
//!
//! * [`gateway`] — TCP server for authenticated planner messages; validates plans against this
//!   robot and publishes them; streams status back;
//! * [`follower`] — tracks the active plan from odometry (or an external pose) at a fixed rate
//!   and publishes velocity commands;
//! * [`drivers`] — platform drivers (ODrive CAN Simple, AgileX CAN v2, ODrive ASCII serial,
//!   Unitree Go1 high-level UDP, Unitree Go2 sport mode over DDS) with command watchdogs and
//!   odometry;
//! * [`supervisor`] — starts the three processes, restarts a crashed one, stops the platform
//!   first on shutdown;
//! * [`recorder`] — `dtn-robot record`: the IPC services to MCAP as ROS 2 messages;
//! * `ros2_bridge` (feature `ros2-bridge`) — `dtn-robot ros2-bridge`: the same as ROS 2 topics over DDS;
//! * [`codec`] — pure hardware protocol codecs (bytes in, typed values out);
//! * [`sim`] — simulated controllers that speak the same protocols;
//! * [`ipc`] — the iceoryx2 services (`dtn/…`) and their adapters;
//! * [`clock`] — the injected time source every algorithm uses;
//! * [`realtime`] — SCHED_FIFO / locked memory for the control loops and their absolute-deadline wait;
//! * [`cli`] — the `dtn-robot` command line and its failure summary.

pub mod cli;
pub mod clock;
pub mod codec;
pub mod drivers;
pub mod follower;
pub mod gateway;
pub mod ipc;
pub mod realtime;
pub mod recorder;
#[cfg(feature = "ros2-bridge")]
pub mod ros2_bridge;
pub mod sim;
pub mod supervisor;
