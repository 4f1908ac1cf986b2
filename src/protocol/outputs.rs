//! The flight controller's servo outputs as ArduPilot assigns them (SERVOn_FUNCTION), the
//! rule by which ArduPilot's MAV_CMD_DO_SET_SERVO refuses an output a function drives
//! (`AP_ServoRelayEvents::do_set_servo`), and the companion's servo contract on
//! MAV_CMD_USER_1: the command a Lua script on the real ArduPilot implements with
//! `SRV_Channels:set_output_pwm_chan_timeout`. Pure rules; the vehicle applies them.

use mavlink::dialects::ardupilotmega::MavResult;

use crate::protocol::params::{ParamDef, ParamStore};

/// Outputs a SITL build has (`NUM_SERVO_CHANNELS` is 32 on boards with more than 1 MB of
/// flash, SITL among them); DO_SET_SERVO on a channel beyond it fails without a text.
pub const NUM_SERVO_CHANNELS: u8 = 32;

/// SERVOn_FUNCTION values the emulator names (ArduPilot's `SRV_Channel::Aux_servo_function_t`).
pub mod function {
    /// Disabled: the output is free for DO_SET_SERVO.
    pub const NONE: i32 = 0;
    /// RCPassThru.
    pub const MANUAL: i32 = 1;
    /// Sprayer pump.
    pub const SPRAYER_PUMP: i32 = 22;
    /// Sprayer spinner.
    pub const SPRAYER_SPINNER: i32 = 23;
    /// GroundSteering: the rudder of a Rover boat.
    pub const GROUND_STEERING: i32 = 26;
    /// Gripper.
    pub const GRIPPER: i32 = 28;
    /// RCIN1 (pass-through of RC input 1); RCIN2..RCIN16 follow.
    pub const RCIN1: i32 = 51;
    /// RCIN16.
    pub const RCIN16: i32 = 66;
    /// Throttle (SERVO3 on a stock Rover).
    pub const THROTTLE: i32 = 70;
    /// MainSail.
    pub const MAINSAIL: i32 = 89;
}

/// Whether DO_SET_SERVO may drive an output with this function: the cases
/// `AP_ServoRelayEvents::do_set_servo` lets through; any other function is "already in use".
pub fn set_servo_allowed(function: i32) -> bool {
    matches!(
        function,
        function::NONE
            | function::MANUAL
            | function::SPRAYER_PUMP
            | function::SPRAYER_SPINNER
            | function::GRIPPER
            | function::RCIN1..=function::RCIN16
    )
}

/// The STATUSTEXT ArduPilot sends when DO_SET_SERVO names an output a function drives.
pub fn in_use_text(channel: u8) -> String {
    format!("ServoRelayEvent: Channel {channel} is already in use")
}

/// The channel DO_SET_SERVO's param1 names, as ArduPilot reads it (a float cast to uint8_t,
/// then `srv_channel(channel - 1)`): `None` when there is no such output.
pub fn set_servo_channel(param1: f32) -> Option<u8> {
    if !(1.0..256.0).contains(&param1) {
        return None;
    }
    let channel = param1 as u8;
    (1..=NUM_SERVO_CHANNELS)
        .contains(&channel)
        .then_some(channel)
}

/// MAV_CMD_DO_SET_SERVO as `AP_ServoRelayEvents::do_set_servo`, given every output's
/// function: `Ok((channel, pulse))` to apply (pulse 0 stops the pulses: the servo stays), or
/// the refusal with its STATUSTEXT: no such output fails; an output whose function is not
/// free fails with "already in use"; a pulse that would not fit ArduPilot's uint16_t is denied
/// (the cast is undefined there, so the emulator says no rather than guess).
pub fn do_set_servo(
    functions: &[i32],
    channel: f32,
    pwm: f32,
) -> Result<(u8, u16), (MavResult, Option<String>)> {
    let Some(channel) = set_servo_channel(channel) else {
        return Err((MavResult::MAV_RESULT_FAILED, None));
    };
    let f = functions
        .get(usize::from(channel) - 1)
        .copied()
        .unwrap_or(function::NONE);
    if !set_servo_allowed(f) {
        return Err((MavResult::MAV_RESULT_FAILED, Some(in_use_text(channel))));
    }
    if !(pwm.is_finite() && (0.0..=f32::from(u16::MAX)).contains(&pwm)) {
        return Err((MavResult::MAV_RESULT_DENIED, None));
    }
    // Within 0..=65535 and truncated, so the cast is exact.
    Ok((channel, pwm.trunc() as u16))
}

/// Message ids ArduPilot has no `ap_message` for, so that MAV_CMD_SET_MESSAGE_INTERVAL on them
/// is DENIED with a STATUSTEXT (measured on its SITL: tests/pymavlink/test_fc_conformance.py),
/// for every interval, 0 and -1 included. NAMED_VALUE_FLOAT (251) is one: the apparent wind
/// pair rides with WIND instead.
pub const NO_AP_MESSAGE: [u32; 2] = [251, 253];

/// ArduPilot's text for a SET_MESSAGE_INTERVAL on a message it cannot stream, if `id` is one.
pub fn no_ap_message_text(id: u32) -> Option<String> {
    NO_AP_MESSAGE
        .contains(&id)
        .then(|| format!("No ap_message for mavlink id ({id})"))
}

/// Shortest pulse the servo contract accepts, us.
pub const PULSE_MIN: f32 = 800.0;
/// Longest pulse the servo contract accepts, us.
pub const PULSE_MAX: f32 = 2200.0;
/// Hold time when param3 is 0, ms.
pub const HOLD_DEFAULT_MS: u64 = 600;
/// Shortest hold, ms.
pub const HOLD_MIN_MS: u64 = 100;
/// Longest hold, ms.
pub const HOLD_MAX_MS: u64 = 1000;

/// One MAV_CMD_USER_1 request: pulses for the GroundSteering and MainSail outputs (`None`:
/// left to the flight controller) and how long they hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoRequest {
    /// Rudder pulse, us.
    pub rudder: Option<u16>,
    /// Mainsail pulse, us.
    pub sail: Option<u16>,
    /// Hold time, us.
    pub hold_us: u64,
}

/// Reads param1..param3 of a MAV_CMD_USER_1; `None` (to be DENIED) when a pulse is neither 0
/// nor within 800..2200 us, or a value is not finite.
pub fn parse_request(p1: f32, p2: f32, p3: f32) -> Option<ServoRequest> {
    let pulse = |p: f32| -> Option<Option<u16>> {
        if !p.is_finite() {
            None
        } else if p == 0.0 {
            Some(None)
        } else if (PULSE_MIN..=PULSE_MAX).contains(&p) {
            // Within 800..2200, so the cast after rounding is exact.
            Some(Some(p.round() as u16))
        } else {
            None
        }
    };
    if !p3.is_finite() {
        return None;
    }
    let hold_ms = if p3 == 0.0 {
        HOLD_DEFAULT_MS
    } else {
        // Clamped first, so the cast is exact.
        p3.round().clamp(HOLD_MIN_MS as f32, HOLD_MAX_MS as f32) as u64
    };
    Some(ServoRequest {
        rudder: pulse(p1)?,
        sail: pulse(p2)?,
        hold_us: hold_ms * 1000,
    })
}

/// The first output (1-based) whose function is `function`, as the script finds it with
/// `SRV_Channels:find_channel`.
pub fn find_channel(functions: &[i32], function: i32) -> Option<u8> {
    functions
        .iter()
        .position(|&f| f == function)
        .and_then(|i| u8::try_from(i + 1).ok())
}

/// The STATUSTEXT when an output the request drives has no SERVOn_FUNCTION for it, word for
/// word the script's (ardupilot/scripts/sailmpc_servo.lua).
pub fn missing_function_text(function: i32) -> String {
    let name = match function {
        function::GROUND_STEERING => "rudder",
        function::MAINSAIL => "mainsail",
        _ => "?",
    };
    format!("sailmpc: no SERVOn_FUNCTION {function} ({name})")
}

/// The script's STATUSTEXT when the companion takes the outputs.
pub const STEERING_TEXT: &str = "sailmpc: companion steering";
/// The script's STATUSTEXT when the companion no longer holds them.
pub const RELEASED_TEXT: &str = "sailmpc: companion released";
/// The companion's STATUSTEXT when its rudder guard gives the boat back to the flight
/// controller (`companion::rudder_watch`); the flight controller's summary reads it.
pub const HANDED_BACK_TEXT: &str = "Rudder stop-to-stop: companion hands back to FC";
/// The companion's STATUSTEXT when it commands the servos (again).
pub const COMPANION_SAILING_TEXT: &str = "Companion sailing";

/// A pulse held on one output until a simulated time, as `set_output_pwm_chan_timeout`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hold {
    /// Output, 1-based.
    pub channel: u8,
    /// Pulse, us.
    pub pwm: u16,
    /// Simulated time the hold runs out, us.
    pub until_us: u64,
}

/// The holds in force, at most one per output; each command renews only the outputs it names.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Holds {
    holds: Vec<Hold>,
}

impl Holds {
    /// Holds `pwm` on `channel` until `until_us`, replacing any hold there.
    pub fn set(&mut self, channel: u8, pwm: u16, until_us: u64) {
        self.holds.retain(|h| h.channel != channel);
        self.holds.push(Hold {
            channel,
            pwm,
            until_us,
        });
    }

    /// The pulse held on `channel` at `now_us`, if any.
    pub fn pulse(&self, channel: u8, now_us: u64) -> Option<u16> {
        self.holds
            .iter()
            .find(|h| h.channel == channel && now_us < h.until_us)
            .map(|h| h.pwm)
    }

    /// Removes and returns the holds that have run out at `now_us`.
    pub fn expire(&mut self, now_us: u64) -> Vec<Hold> {
        let (gone, kept) = self.holds.iter().partition(|h| now_us >= h.until_us);
        self.holds = kept;
        gone
    }

    /// Drops the hold on `channel`; whether there was one (a 0 pulse gives the output back
    /// at once, as the script does with a timeout of 0).
    pub fn release(&mut self, channel: u8) -> bool {
        let before = self.holds.len();
        self.holds.retain(|h| h.channel != channel);
        self.holds.len() != before
    }

    /// Drops every hold (a reboot).
    pub fn clear(&mut self) {
        self.holds.clear();
    }

    /// Whether any hold is in force.
    pub fn is_empty(&self) -> bool {
        self.holds.is_empty()
    }
}

/// SERVO1..SERVO4 output functions (ArduPilot's names; the emulator has four outputs).
pub const SERVO_FUNCTIONS: [&str; 4] = [
    "SERVO1_FUNCTION",
    "SERVO2_FUNCTION",
    "SERVO3_FUNCTION",
    "SERVO4_FUNCTION",
];
/// The ground station's system id: RC_CHANNELS_OVERRIDE from any other system is dropped.
pub const SYSID_MYGCS: &str = "SYSID_MYGCS";

/// The flight controller's output and ground-station parameters, ArduPilot's own defaults for
/// a sailboat (Rover's firmware defaults plus the SITL sailboat.parm): the rudder on SERVO1,
/// the mainsail on SERVO4. Both stand-ins for ArduPilot hold them: the emulator's physics
/// (`sailmpc physics`) and `sailmpc sim`'s flight controller.
pub const OUTPUT_PARAMS: &[ParamDef] = &[
    ParamDef::int(
        SERVO_FUNCTIONS[0],
        function::GROUND_STEERING as f32,
        -1.0,
        255.0,
        "SERVO1 output function (26 GroundSteering = rudder, 0 = free for DO_SET_SERVO)",
    ),
    ParamDef::int(
        SERVO_FUNCTIONS[1],
        function::NONE as f32,
        -1.0,
        255.0,
        "SERVO2 output function (drives nothing on this boat)",
    ),
    ParamDef::int(
        SERVO_FUNCTIONS[2],
        function::THROTTLE as f32,
        -1.0,
        255.0,
        "SERVO3 output function (70 Throttle; drives nothing on this boat)",
    ),
    ParamDef::int(
        SERVO_FUNCTIONS[3],
        function::MAINSAIL as f32,
        -1.0,
        255.0,
        "SERVO4 output function (89 MainSail = sail, 0 = free for DO_SET_SERVO)",
    ),
    ParamDef::int(
        SYSID_MYGCS,
        255.0,
        1.0,
        255.0,
        "Ground station system id; RC_CHANNELS_OVERRIDE from others is ignored",
    ),
];

/// The function of every output, SERVO1 first; outputs past the table have function 0, as an
/// unassigned ArduPilot output.
pub fn servo_functions(store: &ParamStore) -> [i32; NUM_SERVO_CHANNELS as usize] {
    let mut out = [function::NONE; NUM_SERVO_CHANNELS as usize];
    for (slot, name) in out.iter_mut().zip(SERVO_FUNCTIONS) {
        // Int parameters hold whole numbers within -1..255, so the cast is exact.
        *slot = store.get(name).map_or(function::NONE, |v| v as i32);
    }
    out
}

/// The ground station's system id.
pub fn sysid_mygcs(store: &ParamStore) -> u8 {
    // Within 1..255 by the table's range.
    store.get(SYSID_MYGCS).map_or(255, |v| v as u8)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn do_set_servo_is_allowed_only_on_the_functions_ardupilot_lists() {
        for f in [0, 1, 22, 23, 28, 51, 60, 66] {
            assert!(set_servo_allowed(f), "{f}");
        }
        for f in [-1, 2, 21, 26, 27, 50, 67, 70, 89, 137] {
            assert!(!set_servo_allowed(f), "{f}");
        }
        assert_eq!(
            in_use_text(1),
            "ServoRelayEvent: Channel 1 is already in use"
        );
    }

    #[test]
    fn channels_are_cast_like_ardupilot() {
        assert_eq!(set_servo_channel(1.0), Some(1));
        assert_eq!(set_servo_channel(4.7), Some(4));
        assert_eq!(set_servo_channel(32.0), Some(32));
        for p in [0.0, 0.5, 33.0, 300.0, -1.0, f32::NAN, f32::INFINITY] {
            assert_eq!(set_servo_channel(p), None, "{p}");
        }
    }

    #[test]
    fn requests_check_pulses_and_clamp_the_hold() {
        let r = parse_request(1700.0, 0.0, 0.0).expect("valid");
        assert_eq!((r.rudder, r.sail, r.hold_us), (Some(1700), None, 600_000));
        let r = parse_request(800.0, 2200.0, 5000.0).expect("valid");
        assert_eq!(
            (r.rudder, r.sail, r.hold_us),
            (Some(800), Some(2200), 1_000_000)
        );
        assert_eq!(
            parse_request(0.0, 0.0, 10.0).map(|r| r.hold_us),
            Some(100_000)
        );
        assert_eq!(
            parse_request(0.0, 0.0, -10.0).map(|r| r.hold_us),
            Some(100_000)
        );
        for (a, b, c) in [
            (799.0, 0.0, 0.0),
            (0.0, 2201.0, 0.0),
            (f32::NAN, 0.0, 0.0),
            (1500.0, f32::INFINITY, 0.0),
            (1500.0, 1500.0, f32::NAN),
            (-1500.0, 0.0, 0.0),
        ] {
            assert_eq!(parse_request(a, b, c), None, "{a} {b} {c}");
        }
    }

    #[test]
    fn outputs_are_found_by_function() {
        let stock = [26, 0, 70, 89];
        assert_eq!(find_channel(&stock, function::GROUND_STEERING), Some(1));
        assert_eq!(find_channel(&stock, function::MAINSAIL), Some(4));
        assert_eq!(
            find_channel(&[0, 0, 70, 89], function::GROUND_STEERING),
            None
        );
    }

    #[test]
    fn holds_run_out_on_their_own_and_renew_per_output() {
        let mut h = Holds::default();
        h.set(1, 1700, 600);
        h.set(4, 1200, 600);
        assert_eq!(h.pulse(1, 599), Some(1700));
        h.set(1, 1800, 1000);
        assert_eq!(h.expire(600).len(), 1, "only the sail ran out");
        assert_eq!((h.pulse(1, 600), h.pulse(4, 600)), (Some(1800), None));
        assert_eq!(h.expire(1000)[0].channel, 1);
        assert!(h.is_empty());
    }
}
