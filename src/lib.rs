//! sailmpc: a MAVLink sailing companion with line-of-sight guidance and a model-predictive
//! controller that sets sail and rudder together, plus the boat model it is built on.
//!
//! Layers, top to bottom (each depends only on those below it): `scenario` (files and runs),
//! `model` (the 4-DOF boat, pure functions).

pub mod model;
pub mod plot;
pub mod scenario;
