//! How a vehicle link is set up: its parameters (SERVO_*, SYSID_VEHICLE), the servo channels,
//! pulse mapping and command form, how streams are asked for, the timeouts.

use super::*;

/// Rudder angle at the SERVO_RUD_MIN / SERVO_RUD_MAX pulses, deg (ArduPilot's sailboat SITL).
pub const RUDDER_TRAVEL_DEG: f64 = 35.0;

/// Boom angle at SERVO_SAIL_MAX, deg (SERVO_SAIL_MIN is the centreline).
pub const SAIL_TRAVEL_DEG: f64 = 90.0;

const fn pwm_param(name: &'static str, default: f32, description: &'static str) -> ParamDef {
    ParamDef {
        name,
        default,
        min: 500.0,
        max: 2500.0,
        unit: "us",
        description,
        kind: ParamKind::Int,
    }
}

/// SERVO_RUD_CH: the flight controller's output channel driving the rudder.
pub const SERVO_RUD_CH: ParamDef = ParamDef::int(
    "SERVO_RUD_CH",
    1.0,
    1.0,
    16.0,
    "Flight controller output (SERVOn) driving the rudder",
);
/// SERVO_SAIL_CH: the output channel driving the mainsail winch.
pub const SERVO_SAIL_CH: ParamDef = ParamDef::int(
    "SERVO_SAIL_CH",
    4.0,
    1.0,
    16.0,
    "Flight controller output (SERVOn) driving the mainsail",
);
/// SERVO_RUD_MIN: rudder pulse at full port.
pub const SERVO_RUD_MIN: ParamDef = pwm_param(
    "SERVO_RUD_MIN",
    1000.0,
    "Rudder pulse at full port rudder (-35 deg)",
);
/// SERVO_RUD_TRIM: rudder pulse at the centre.
pub const SERVO_RUD_TRIM: ParamDef = pwm_param(
    "SERVO_RUD_TRIM",
    1500.0,
    "Rudder pulse with the rudder centred",
);
/// SERVO_RUD_MAX: rudder pulse at full starboard.
pub const SERVO_RUD_MAX: ParamDef = pwm_param(
    "SERVO_RUD_MAX",
    2000.0,
    "Rudder pulse at full starboard rudder (+35 deg, bow to starboard)",
);
/// SERVO_SAIL_MIN: mainsail pulse, boom on the centreline.
pub const SERVO_SAIL_MIN: ParamDef = pwm_param(
    "SERVO_SAIL_MIN",
    1000.0,
    "Mainsail pulse with the boom on the centreline (0 deg)",
);
/// SERVO_SAIL_MAX: mainsail pulse, boom fully out.
pub const SERVO_SAIL_MAX: ParamDef = pwm_param(
    "SERVO_SAIL_MAX",
    2000.0,
    "Mainsail pulse with the boom fully out (90 deg)",
);
/// SERVO_MODE: how servo commands go out.
pub const SERVO_MODE: ParamDef = ParamDef::int(
    "SERVO_MODE",
    2.0,
    0.0,
    3.0,
    "Servo commands: 0 MAV_CMD_DO_SET_SERVO, 1 RC_CHANNELS_OVERRIDE, 2 MAV_CMD_USER_1 to the flight controller's sailmpc_servo.lua, 3 SERVO_OUTPUT_RAW (the emulated flight controller's own outputs to its physics)",
);
/// SYSID_VEHICLE: the flight controller's system id.
pub const SYSID_VEHICLE: ParamDef = ParamDef::int(
    "SYSID_VEHICLE",
    1.0,
    1.0,
    255.0,
    "MAVLink system id of the flight controller the companion drives",
);

/// The parameters of the vehicle link.
pub const VEHICLE_LINK_PARAMS: &[ParamDef] = &[
    SERVO_RUD_CH,
    SERVO_SAIL_CH,
    SERVO_RUD_MIN,
    SERVO_RUD_TRIM,
    SERVO_RUD_MAX,
    SERVO_SAIL_MIN,
    SERVO_SAIL_MAX,
    SERVO_MODE,
    SYSID_VEHICLE,
];

/// How servo commands are sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServoMode {
    /// MAV_CMD_DO_SET_SERVO per channel (needs SERVOn_FUNCTION 0 or 1 on ArduPilot).
    DoSetServo,
    /// One RC_CHANNELS_OVERRIDE for both channels (the RC inputs, in MANUAL mode; ArduPilot
    /// obeys it only from its ground station's system id).
    RcOverride,
    /// The servo contract of `ardupilot/scripts/sailmpc_servo.lua` (and the emulator):
    /// MAV_CMD_USER_1 with both pulses and a hold time, applied by the flight controller to
    /// its GroundSteering and MainSail outputs only while it lets the companion sail, and
    /// handed back to its own sailing when the hold runs out.
    Script,
    /// The emulated flight controller's own outputs to its physics (`sailmpc sim`): one
    /// SERVO_OUTPUT_RAW with both pulses, as SRV_Channels puts them on the outputs. Only the
    /// emulator's physics reads it; a companion never uses it.
    FcOutputs,
}

/// The servo contract's command: MAV_CMD_USER_1, kept from ArduPilot by the script's
/// `mavlink:block_command`.
pub const SERVO_COMMAND: MavCmd = MavCmd::MAV_CMD_USER_1;

/// The hold time asked for with every [`ServoMode::Script`] command, ms: the flight controller
/// has its outputs back this long after the companion's last command. Commands go out every
/// tick (100 ms), so up to five in a row may be lost before the flight controller takes over.
pub const SERVO_HOLD_MS: u16 = 600;

/// Whether the flight controller applies the companion's servo commands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ServoPath {
    /// No answer yet.
    Unknown,
    /// The last command was applied.
    Accepted,
    /// The last command was refused with this result (TEMPORARILY_REJECTED: not armed or not in
    /// a mode where the companion sails; UNSUPPORTED: no script on the flight controller).
    Refused(MavResult),
}

/// How the telemetry streams are asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamRequest {
    /// MAV_CMD_SET_MESSAGE_INTERVAL only.
    MessageInterval,
    /// REQUEST_DATA_STREAM only (old firmware).
    DataStream,
    /// SET_MESSAGE_INTERVAL, and REQUEST_DATA_STREAM once if the vehicle answers UNSUPPORTED.
    IntervalWithFallback,
}

/// Where the servos are and how pulses map to angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServoConfig {
    /// Output channel of the rudder, 1..16.
    pub rudder_channel: u8,
    /// Output channel of the mainsail, 1..16.
    pub sail_channel: u8,
    /// Rudder pulse mapping.
    pub rudder: ServoMap,
    /// Mainsail pulse mapping.
    pub sail: ServoMap,
    /// How commands go out.
    pub mode: ServoMode,
}

impl Default for ServoConfig {
    fn default() -> Self {
        match Self::from_params(
            &ParamStore::new(&[VEHICLE_LINK_PARAMS]).unwrap_or_else(|e| {
                unreachable!("the vehicle link's parameter table is inconsistent: {e}")
            }),
        ) {
            Ok(c) => c,
            Err(e) => unreachable!("the default servo settings are inconsistent: {e}"),
        }
    }
}

impl ServoConfig {
    /// The settings in `params` (defaults for what it does not hold); refuses inconsistent
    /// ones (MIN >= TRIM, TRIM >= MAX, both servos on one channel).
    pub fn from_params(params: &ParamStore) -> Result<Self, VehicleLinkError> {
        let ch = |def: &ParamDef| params.read(def).round() as u8;
        let us = |def: &ParamDef| params.read(def).round() as u16;
        let (rudder_channel, sail_channel) = (ch(&SERVO_RUD_CH), ch(&SERVO_SAIL_CH));
        if rudder_channel == sail_channel {
            return Err(VehicleLinkError::Config(format!(
                "SERVO_RUD_CH and SERVO_SAIL_CH are both {rudder_channel}"
            )));
        }
        let (r_min, r_trim, r_max) = (us(&SERVO_RUD_MIN), us(&SERVO_RUD_TRIM), us(&SERVO_RUD_MAX));
        if !(r_min < r_trim && r_trim < r_max) {
            return Err(VehicleLinkError::Config(format!(
                "SERVO_RUD_MIN < SERVO_RUD_TRIM < SERVO_RUD_MAX is needed, got {r_min}, {r_trim}, {r_max}"
            )));
        }
        let (s_min, s_max) = (us(&SERVO_SAIL_MIN), us(&SERVO_SAIL_MAX));
        if s_min >= s_max {
            return Err(VehicleLinkError::Config(format!(
                "SERVO_SAIL_MIN < SERVO_SAIL_MAX is needed, got {s_min}, {s_max}"
            )));
        }
        let rudder = ServoMap {
            pwm_min: r_min,
            pwm_trim: r_trim,
            pwm_max: r_max,
            angle_min: -RUDDER_TRAVEL_DEG.to_radians(),
            angle_trim: 0.0,
            angle_max: RUDDER_TRAVEL_DEG.to_radians(),
        };
        // The winch is linear from end to end: its "trim" is the middle.
        let mid = (u32::from(s_min) + u32::from(s_max)) / 2;
        let sail = ServoMap {
            pwm_min: s_min,
            pwm_trim: mid as u16,
            pwm_max: s_max,
            angle_min: 0.0,
            angle_trim: (f64::from(mid) - f64::from(s_min)) / f64::from(s_max - s_min)
                * SAIL_TRAVEL_DEG.to_radians(),
            angle_max: SAIL_TRAVEL_DEG.to_radians(),
        };
        let mode = match params.read(&SERVO_MODE).round() as u8 {
            0 => ServoMode::DoSetServo,
            1 => ServoMode::RcOverride,
            3 => ServoMode::FcOutputs,
            _ => ServoMode::Script,
        };
        Ok(ServoConfig {
            rudder_channel,
            sail_channel,
            rudder,
            sail,
            mode,
        })
    }

    /// The rudder pulse for `angle` rad (clamped to the travel), us.
    pub fn rudder_pwm(&self, angle: f64) -> u16 {
        self.rudder.pwm(angle)
    }

    /// The mainsail pulse for a boom `angle` rad (clamped to the travel), us.
    pub fn sail_pwm(&self, angle: f64) -> u16 {
        self.sail.pwm(angle)
    }
}

/// Everything a vehicle link is set up with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkConfig {
    /// The companion's (system, component) ids.
    pub own: (u8, u8),
    /// The flight controller's system id.
    pub target_sysid: u8,
    /// Lockstep with the emulator.
    pub lockstep: bool,
    /// Servo channels, mapping and mode.
    pub servos: ServoConfig,
    /// How streams are asked for.
    pub streams: StreamRequest,
    /// How long `connect` keeps trying.
    pub connect_timeout: Duration,
    /// Longest wall time `next_tick` waits for a tick before it gives up with an error.
    pub tick_timeout: Duration,
    /// Frames the `.tlog` tap holds (0: no tap); take it with [`VehicleLink::take_tap`]. Set
    /// here, the tap sees every frame from the first HEARTBEAT on.
    pub tap_capacity: usize,
    /// Ask for MISSION_CURRENT too ([`MISSION_STREAM`]): the companion behind a flight
    /// controller follows its current item.
    pub mission_stream: bool,
}

impl LinkConfig {
    /// The defaults: servos as ArduPilot's sailboat SITL, streams by message interval with the
    /// data-stream fallback, 10 s to connect, 10 s per tick.
    pub fn new(own: (u8, u8), target_sysid: u8, lockstep: bool) -> Self {
        LinkConfig {
            own,
            target_sysid,
            lockstep,
            servos: ServoConfig::default(),
            streams: StreamRequest::IntervalWithFallback,
            connect_timeout: Duration::from_secs(10),
            tick_timeout: Duration::from_secs(10),
            tap_capacity: 0,
            mission_stream: false,
        }
    }

    /// The settings in `params` (SERVO_*, SYSID_VEHICLE), with the other defaults of `new`.
    pub fn from_params(
        params: &ParamStore,
        own: (u8, u8),
        lockstep: bool,
    ) -> Result<Self, VehicleLinkError> {
        let target = params.read(&SYSID_VEHICLE).round() as u8;
        Ok(LinkConfig {
            servos: ServoConfig::from_params(params)?,
            ..LinkConfig::new(own, target, lockstep)
        })
    }
}
