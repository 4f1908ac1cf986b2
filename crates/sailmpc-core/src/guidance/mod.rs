//! Guidance: where to steer. LOS along the current leg, the rule for when a waypoint is
//! reached, and the sailing guidance that turns a LOS heading into a sailable one (tacking,
//! gybing, irons), as pure functions of the position, the wind and time (no clocks, no I/O).
//! Which leg is the current one is the autopilot's sequencing, in the `sailmpc` crate.

pub mod geo;
mod los;
mod mission;
mod navigator;
mod points_of_sail;
mod sailing;

pub use los::{Leg, LegPosition, Point};
pub use mission::{reached, GuidanceConfig, GUIDANCE_PARAMS, LOS_LOOKAHEAD, WP_RADIUS};
pub use navigator::{Navigation, Navigator, LOS_INTEGRAL, NAVIGATOR_PARAMS};
pub use points_of_sail::{PointsOfSail, PointsOfSailTable};
pub use sailing::{
    Phase, SailCourse, SailEvent, SailingConfig, SailingGuidance, SailingStats, Situation, Tack,
    SAILING_PARAMS, SAIL_GYBE_DNWIND, SAIL_NO_GO_ANGLE, SAIL_TACKING, SAIL_TACK_TMAX,
    SAIL_XTRACK_MAX,
};
