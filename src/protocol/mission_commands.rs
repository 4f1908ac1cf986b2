//! What each mission command means to this boat: which MAV_CMDs an uploaded plan may hold, and
//! the role each plays when AUTO sails the plan.
//!
//! Accepted are exactly the commands ArduPilot's AP_Mission stores
//! (libraries/AP_Mission/AP_Mission.cpp, `mavlink_int_to_mission_cmd`), so a plan that ArduPilot
//! Rover takes is taken here too; anything else is MAV_MISSION_UNSUPPORTED. What AUTO does with
//! each follows Rover/mode_auto.cpp (`start_command`, `verify_command`) as far as it means
//! something for a sailboat:
//!
//! | command | here |
//! |---|---|
//! | NAV_WAYPOINT | sail to it; param1 > 0 holds station there that many seconds first (Rover's `do_nav_wp`) |
//! | NAV_LOITER_UNLIM | sail to it and hold station until told otherwise |
//! | NAV_LOITER_TIME | sail to it, hold station param1 seconds, go on |
//! | NAV_LOITER_TURNS | sail to it and go on: a sailboat sails no tight circles |
//! | NAV_RETURN_TO_LAUNCH | sail home, go on |
//! | NAV_DELAY | hold station where the boat is for param1 seconds (Rover's boats loiter); the time-of-day form (param1 < 0) waits 0 s, as ArduPilot without a clock |
//! | DO_JUMP | go to item param1, param2 times (-1: for ever), counted as AP_Mission counts |
//! | other NAV_* (take-off, land, spline, guided, yaw-speed, ...) | skipped, as Rover skips those its `start_command` refuses |
//! | DO_*, CONDITION_* (DO_CHANGE_SPEED, DO_SET_SERVO, CONDITION_DELAY, ...) | accepted and ignored: the sail sets the speed, and a condition only gates do-commands |
//!
//! Hold times saturate at 65535 s, ArduPilot's 16-bit field.

// DO_SET_ROI and DO_MOUNT_CONTROL are deprecated in the dialect, but ArduPilot stores them and
// ground stations still write them.
#![allow(deprecated)]

use mavlink::dialects::ardupilotmega::MavCmd;

/// What a mission command does when AUTO reaches it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Sail to the item's position, hold station param1 seconds when > 0, go on.
    Waypoint,
    /// Sail to the position and hold station there for good.
    LoiterUnlimited,
    /// Sail to the position, hold station param1 seconds, go on.
    LoiterTime,
    /// Sail home, go on.
    ReturnToLaunch,
    /// Hold station where the boat is for param1 seconds, go on.
    Delay,
    /// Continue at item param1, param2 times.
    Jump,
    /// A navigation command a boat cannot carry out: passed over.
    Skipped,
    /// A do or condition command: accepted, without effect on a sailboat.
    Ignored,
}

impl Role {
    /// Whether AUTO stops at this item to sail or wait (AP_Mission's "nav command" that Rover
    /// starts); every other item is passed over on the way to the next such one.
    pub fn is_sailed(self) -> bool {
        matches!(
            self,
            Role::Waypoint
                | Role::LoiterUnlimited
                | Role::LoiterTime
                | Role::ReturnToLaunch
                | Role::Delay
        )
    }

    /// Whether the item's x/y is a point the boat sails to.
    pub fn sails_to_position(self) -> bool {
        matches!(
            self,
            Role::Waypoint | Role::LoiterUnlimited | Role::LoiterTime
        )
    }
}

/// Every command a mission may hold, with its role: AP_Mission's list.
const COMMANDS: &[(MavCmd, Role)] = {
    use MavCmd::*;
    use Role::*;
    &[
        (MAV_CMD_NAV_WAYPOINT, Waypoint),
        (MAV_CMD_NAV_LOITER_TURNS, Waypoint),
        (MAV_CMD_NAV_LOITER_UNLIM, LoiterUnlimited),
        (MAV_CMD_NAV_LOITER_TIME, LoiterTime),
        (MAV_CMD_NAV_RETURN_TO_LAUNCH, ReturnToLaunch),
        (MAV_CMD_NAV_DELAY, Delay),
        (MAV_CMD_DO_JUMP, Jump),
        (MAV_CMD_NAV_LAND, Skipped),
        (MAV_CMD_NAV_TAKEOFF, Skipped),
        (MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT, Skipped),
        (MAV_CMD_NAV_LOITER_TO_ALT, Skipped),
        (MAV_CMD_NAV_SPLINE_WAYPOINT, Skipped),
        (MAV_CMD_NAV_ALTITUDE_WAIT, Skipped),
        (MAV_CMD_NAV_VTOL_TAKEOFF, Skipped),
        (MAV_CMD_NAV_VTOL_LAND, Skipped),
        (MAV_CMD_NAV_GUIDED_ENABLE, Skipped),
        (MAV_CMD_NAV_PAYLOAD_PLACE, Skipped),
        (MAV_CMD_NAV_SET_YAW_SPEED, Skipped),
        (MAV_CMD_CONDITION_DELAY, Ignored),
        (MAV_CMD_CONDITION_DISTANCE, Ignored),
        (MAV_CMD_CONDITION_YAW, Ignored),
        (MAV_CMD_DO_SET_MODE, Ignored),
        (MAV_CMD_DO_CHANGE_SPEED, Ignored),
        (MAV_CMD_DO_SET_HOME, Ignored),
        (MAV_CMD_DO_SET_RELAY, Ignored),
        (MAV_CMD_DO_REPEAT_RELAY, Ignored),
        (MAV_CMD_DO_SET_SERVO, Ignored),
        (MAV_CMD_DO_REPEAT_SERVO, Ignored),
        (MAV_CMD_DO_LAND_START, Ignored),
        (MAV_CMD_DO_GO_AROUND, Ignored),
        (MAV_CMD_DO_SET_ROI, Ignored),
        (MAV_CMD_DO_DIGICAM_CONFIGURE, Ignored),
        (MAV_CMD_DO_DIGICAM_CONTROL, Ignored),
        (MAV_CMD_DO_MOUNT_CONTROL, Ignored),
        (MAV_CMD_DO_SET_CAM_TRIGG_DIST, Ignored),
        (MAV_CMD_DO_FENCE_ENABLE, Ignored),
        (MAV_CMD_DO_PARACHUTE, Ignored),
        (MAV_CMD_DO_INVERTED_FLIGHT, Ignored),
        (MAV_CMD_DO_GRIPPER, Ignored),
        (MAV_CMD_DO_GUIDED_LIMITS, Ignored),
        (MAV_CMD_DO_AUTOTUNE_ENABLE, Ignored),
        (MAV_CMD_DO_VTOL_TRANSITION, Ignored),
        (MAV_CMD_DO_SET_REVERSE, Ignored),
        (MAV_CMD_DO_ENGINE_CONTROL, Ignored),
        (MAV_CMD_DO_WINCH, Ignored),
        (MAV_CMD_DO_SET_RESUME_REPEAT_DIST, Ignored),
    ]
};

/// The role of `command`, or None when ArduPilot would refuse it (MAV_MISSION_UNSUPPORTED).
pub fn role(command: MavCmd) -> Option<Role> {
    COMMANDS
        .iter()
        .find(|(c, _)| *c == command)
        .map(|(_, r)| *r)
}

/// The accepted command with MAV_CMD number `number`, for files that name commands by number.
pub fn by_number(number: u16) -> Option<MavCmd> {
    COMMANDS
        .iter()
        .map(|(c, _)| *c)
        .find(|c| *c as u32 == u32::from(number))
}

/// Whether the command's x/y/z hold a location, so that the frame must be a global one and
/// the coordinates in range (AP_Mission's `stored_in_location`).
pub fn has_location(command: MavCmd) -> bool {
    use MavCmd::*;
    matches!(
        command,
        MAV_CMD_NAV_WAYPOINT
            | MAV_CMD_NAV_LOITER_UNLIM
            | MAV_CMD_NAV_LOITER_TURNS
            | MAV_CMD_NAV_LOITER_TIME
            | MAV_CMD_NAV_LAND
            | MAV_CMD_NAV_TAKEOFF
            | MAV_CMD_NAV_CONTINUE_AND_CHANGE_ALT
            | MAV_CMD_NAV_LOITER_TO_ALT
            | MAV_CMD_NAV_SPLINE_WAYPOINT
            | MAV_CMD_NAV_GUIDED_ENABLE
            | MAV_CMD_DO_SET_HOME
            | MAV_CMD_DO_LAND_START
            | MAV_CMD_DO_GO_AROUND
            | MAV_CMD_DO_SET_ROI
            | MAV_CMD_NAV_VTOL_TAKEOFF
            | MAV_CMD_NAV_VTOL_LAND
            | MAV_CMD_NAV_PAYLOAD_PLACE
    )
}

/// Whether param1 of `command` must be a number because the boat uses it (a hold time, a
/// delay, a jump target); param2 likewise (a jump's repeat count). ArduPilot refuses NaN in
/// every param but a waypoint's yaw; this vehicle keeps NaN as "default" where it reads
/// nothing.
pub fn needs_number(command: MavCmd) -> (bool, bool) {
    use MavCmd::*;
    match command {
        MAV_CMD_NAV_LOITER_TIME | MAV_CMD_NAV_DELAY => (true, false),
        MAV_CMD_DO_JUMP => (true, true),
        _ => (false, false),
    }
}

/// A hold time in seconds from a float param: negative or NaN is none, and it saturates at
/// ArduPilot's 16-bit field.
pub fn hold_seconds(param: f32) -> f64 {
    if param.is_nan() {
        0.0
    } else {
        f64::from(param).clamp(0.0, f64::from(u16::MAX))
    }
}

/// How long AUTO holds station at an item once there, s: a NAV_WAYPOINT's or NAV_LOITER_TIME's
/// param1 (Rover's `do_nav_wp`); nothing for any other item (a LOITER_TURNS' param1 counts
/// turns, a LOITER_UNLIM holds for good).
pub fn hold_on_arrival(command: MavCmd, param1: f32) -> f64 {
    match command {
        MavCmd::MAV_CMD_NAV_WAYPOINT | MavCmd::MAV_CMD_NAV_LOITER_TIME => hold_seconds(param1),
        _ => 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_ground_stations_write_are_accepted_and_the_rest_refused() {
        use MavCmd::*;
        for (command, want) in [
            (MAV_CMD_NAV_WAYPOINT, Role::Waypoint),
            (MAV_CMD_NAV_LOITER_TIME, Role::LoiterTime),
            (MAV_CMD_NAV_DELAY, Role::Delay),
            (MAV_CMD_DO_JUMP, Role::Jump),
            (MAV_CMD_DO_CHANGE_SPEED, Role::Ignored),
            (MAV_CMD_CONDITION_DELAY, Role::Ignored),
            (MAV_CMD_NAV_TAKEOFF, Role::Skipped),
        ] {
            assert_eq!(role(command), Some(want), "{command:?}");
        }
        // Not in AP_Mission's list: refused as ArduPilot refuses them.
        for command in [
            MAV_CMD_NAV_TAKEOFF_LOCAL,
            MAV_CMD_DO_CONTROL_VIDEO,
            MAV_CMD_DO_REPOSITION,
        ] {
            assert_eq!(role(command), None, "{command:?}");
        }
    }

    #[test]
    fn only_sailed_roles_stop_the_sequence() {
        let sailed: Vec<_> = [
            Role::Waypoint,
            Role::LoiterUnlimited,
            Role::LoiterTime,
            Role::ReturnToLaunch,
            Role::Delay,
            Role::Jump,
            Role::Skipped,
            Role::Ignored,
        ]
        .into_iter()
        .filter(|r| r.is_sailed())
        .collect();
        assert_eq!(sailed.len(), 5);
        assert!(!Role::ReturnToLaunch.sails_to_position() && Role::LoiterTime.sails_to_position());
        assert!(has_location(MavCmd::MAV_CMD_NAV_LOITER_TIME));
        assert!(!has_location(MavCmd::MAV_CMD_DO_CHANGE_SPEED));
        assert_eq!(by_number(178), Some(MavCmd::MAV_CMD_DO_CHANGE_SPEED));
        assert_eq!(by_number(24), None, "TAKEOFF_LOCAL is not accepted");
    }

    #[test]
    fn hold_times_are_clamped_like_ardupilots_field() {
        assert_eq!(hold_seconds(30.0), 30.0);
        assert_eq!(hold_seconds(-5.0), 0.0);
        assert_eq!(hold_seconds(f32::NAN), 0.0);
        assert_eq!(hold_seconds(1e9), 65535.0);
        assert_eq!(hold_on_arrival(MavCmd::MAV_CMD_NAV_LOITER_TIME, 30.0), 30.0);
        assert_eq!(hold_on_arrival(MavCmd::MAV_CMD_NAV_WAYPOINT, 5.0), 5.0);
        assert_eq!(
            hold_on_arrival(MavCmd::MAV_CMD_NAV_LOITER_TURNS, 3.0),
            0.0,
            "turns"
        );
        assert_eq!(hold_on_arrival(MavCmd::MAV_CMD_NAV_LOITER_UNLIM, 9.0), 0.0);
    }
}
