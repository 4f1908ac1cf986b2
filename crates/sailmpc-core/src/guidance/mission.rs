//! The guidance settings of a mission (acceptance radius, LOS look-ahead) and its arrival rule.
//! The sequencing itself, which leg is sailed and what follows an arrival, is the autopilot's
//! (`sailmpc::autopilot`, ArduPilot Rover's AUTO): the flight controller, the companion, the
//! experiments and the sweep all sail missions through it.

use super::los::{Leg, Point};
use crate::params::{ParamDef, ParamStore};

/// WP_RADIUS: default acceptance radius of a waypoint.
pub const WP_RADIUS: ParamDef = ParamDef::real(
    "WP_RADIUS",
    10.0,
    0.5,
    1000.0,
    "m",
    "Waypoint acceptance radius when the mission item gives none",
);
/// LOS_LOOKAHEAD: line-of-sight look-ahead distance.
pub const LOS_LOOKAHEAD: ParamDef = ParamDef::real(
    "LOS_LOOKAHEAD",
    20.0,
    1.0,
    1000.0,
    "m",
    "Line-of-sight look-ahead distance (1.5-2.5 boat lengths)",
);

/// Guidance parameters.
pub const GUIDANCE_PARAMS: &[ParamDef] = &[WP_RADIUS, LOS_LOOKAHEAD];

/// Guidance settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GuidanceConfig {
    /// LOS look-ahead distance Delta, m (1.5-2.5 boat lengths).
    pub lookahead_m: f64,
    /// Default acceptance radius, m.
    pub acceptance_radius_m: f64,
}

impl GuidanceConfig {
    /// The settings in `params`.
    pub fn from_params(params: &ParamStore) -> Self {
        GuidanceConfig {
            lookahead_m: params.read(&LOS_LOOKAHEAD),
            acceptance_radius_m: params.read(&WP_RADIUS),
        }
    }
}

impl Default for GuidanceConfig {
    fn default() -> Self {
        GuidanceConfig {
            lookahead_m: LOS_LOOKAHEAD.default_value(),
            acceptance_radius_m: WP_RADIUS.default_value(),
        }
    }
}

/// Whether a boat at `p` has reached the end of `leg` (the waypoint `leg.to`): inside its
/// acceptance `radius`, or past the line through it square to the leg (ArduPilot's rule too:
/// a boat that misses the circle must not circle back for it). The one arrival rule, asked by
/// the autopilot's AUTO, which also sails the experiments' missions.
pub fn reached(leg: &Leg, p: &Point, radius: f64) -> bool {
    let pos = leg.locate(p);
    p.distance(&leg.to) <= radius || pos.along_track >= pos.length
}
