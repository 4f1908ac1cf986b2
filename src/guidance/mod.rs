//! Guidance: where to steer. LOS along the current leg and waypoint switching, as pure
//! functions of the position (no clocks, no I/O).

pub mod geo;
mod los;
mod mission;

pub use los::{Leg, LegPosition, Point};
pub use mission::{
    GuidanceConfig, Steering, WaypointTracker, GUIDANCE_PARAMS, LOS_LOOKAHEAD, WP_RADIUS,
};
