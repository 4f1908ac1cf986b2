//! The boat's physics as ArduPilot SITL's external physics (`ardurover --model
//! JSON:127.0.0.1`, libraries/SITL/SIM_JSON.cpp): the real Rover firmware flies the boat of a
//! scenario through the same 4-DOF model the MAVLink face steps (docs/json_physics.md).
//!
//! - [`packet`]: the 40-byte servo packet ArduPilot sends every physics step.
//! - [`reply`]: the JSON line the physics answers with, in the form ArduPilot's
//!   `strstr`/`sscanf` parser reads.
//! - [`imu`]: what ArduPilot's gyro, accelerometer and masthead wind vane see of the state.
//! - [`physics`]: the socket-free state machine (frames, repeats, restarts, the launch).
//! - [`server`]: the UDP edge, with the pace gate, commands and truth samples a driver plugs in.
//! - [`track`]: the truth samples as a CSV track.

pub mod imu;
pub mod packet;
pub mod physics;
pub mod reply;
pub mod server;
pub mod track;

pub use packet::{PacketError, ServoPacket};
pub use physics::{
    Counters, FrameKind, JsonConfig, JsonPhysics, Launch, Phase, TruthSample,
    DEFAULT_LAUNCH_DISTANCE_M,
};
pub use server::{Command, EdgeCounters, Hooks, JsonServer, Report, GATE_PATIENCE};
