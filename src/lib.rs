//! sailmpc: a MAVLink sailing companion with line-of-sight guidance and a model-predictive
//! controller that sets sail and rudder together, plus the boat model it is built on.
//!
//! Layers, top to bottom (each depends only on those below it): `scenario` (files and the
//! in-process simulation loop), `control` (MPC and baselines), `guidance` (LOS and waypoints),
//! `model` (the 4-DOF boat). All but `scenario`'s file reading are pure functions.

// Clippy 1.95 flags the index loops of the dense matrix code; they mirror the maths there.
#[allow(clippy::needless_range_loop)]
pub mod control;
pub mod experiment;
pub mod guidance;
pub mod link;
pub mod model;
pub mod plot;
pub mod protocol;
pub mod scenario;
pub mod sitl;
