//! A scenario's waypoint course as the mission the autopilot sails: what `sim` uploads to its
//! flight controller and what the experiments' pilot runs, so both sail one mission.

use mavlink::dialects::ardupilotmega::{MavCmd, MavFrame};

use crate::guidance::geo::{to_deg_e7, GeoOrigin};
use crate::protocol::mission::{Mission, MissionItem};
use crate::scenario::Scenario;

/// The scenario's waypoints as a mission around `home`: item 0 is home, then one NAV_WAYPOINT
/// each with the scenario's acceptance radius (param 2). The positions are MAVLink's degE7, so
/// a waypoint moves by up to half of 1e-7 deg (under a centimetre) from the scenario's metres.
pub fn scenario_mission(scenario: &Scenario, home: &GeoOrigin) -> Mission {
    let item = |seq: u16, north: f64, east: f64, radius: f32| {
        let (lat, lon) = home.to_global(north, east);
        let mut it = MissionItem::waypoint(seq, to_deg_e7(lat), to_deg_e7(lon));
        it.frame = if seq == 0 {
            MavFrame::MAV_FRAME_GLOBAL
        } else {
            MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT
        };
        it.command = MavCmd::MAV_CMD_NAV_WAYPOINT;
        it.param2 = radius;
        it
    };
    let mut items = vec![item(0, 0.0, 0.0, 0.0)];
    let radius = scenario.course.acceptance_radius_m as f32;
    for (i, w) in scenario.course.waypoints.iter().enumerate() {
        items.push(item(i as u16 + 1, w.north, w.east, radius));
    }
    Mission::new(items)
}
