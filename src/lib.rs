//! sailmpc: a MAVLink sailing companion with line-of-sight guidance and a model-predictive
//! controller that sets sail and rudder together, plus the boat model it is built on.
//!
//! Layers, top to bottom (each depends only on those below it): `scenario` (files and the
//! in-process simulation loop), `control` (MPC and baselines), `guidance` (LOS and waypoints),
//! `model` (the 4-DOF boat). All but `scenario`'s file reading are pure functions.

pub mod control;
pub mod experiment;
pub mod guidance;
pub mod model;
pub mod plot;
pub mod scenario;
