//! The companion's link to the flight controller (the built-in emulator or ArduPilot Rover):
//! the only part of the vehicle side that touches sockets.
//!
//! [`VehicleLink::connect`] opens the endpoint (`tcpout:` retried for a bounded time, `tcpin:`
//! waiting for the vehicle to call, `udpin:` / `udpout:`), announces the companion with a
//! HEARTBEAT (component 191, MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID; then every
//! second of wall time from a writer task), asks for the streams of [`STREAM_RATES`] with
//! MAV_CMD_SET_MESSAGE_INTERVAL (REQUEST_DATA_STREAM with [`DATA_STREAM_RATES`] for firmware
//! that answers UNSUPPORTED, or on request) and for HOME_POSITION. It asks again when the
//! vehicle's clock goes back (a reboot: ArduPilot forgets the intervals) and, in real time,
//! every [`STREAM_REFRESH_MS`]. [`VehicleLink::reconnect`] is how a caller gets a lost link back.
//!
//! Servo commands go out in one of three forms ([`ServoMode`]): the servo contract of
//! `ardupilot/scripts/sailmpc_servo.lua` (MAV_CMD_USER_1 with both pulses and a hold time,
//! renewed every tick by [`VehicleLink::keep`]: the default, which ArduPilot and the emulator
//! both obey), DO_SET_SERVO per channel, or RC_CHANNELS_OVERRIDE.
//!
//! The control loop then alternates [`VehicleLink::next_tick`] and [`VehicleLink::command`]:
//!
//! - **Lockstep** (the emulator's `--lockstep`, see src/sitl/lockstep.rs): a tick is the
//!   emulator's LOCKSTEP marker for a time t_k at or after the next due time; everything the
//!   emulator sent up to t_k has been folded into the view by then. A marker that arrives
//!   before the due time (the emulator's own period differs, or it rounded) is answered at
//!   once with a marker asking for exactly the time remaining, so time keeps flowing.
//!   `command` sends the servo commands and then the marker answering t_k with
//!   `value` = the period in seconds, so the emulator applies them from t_k on. Ticks are
//!   thus exactly one period apart on the vehicle's clock (the emulator rounds spans to whole
//!   integration steps: choose a period that is a multiple of its step, 20 ms by default).
//!   Calling `next_tick` without `command` answers the pending marker with no servo change.
//! - **Real time** (the emulator's real-time or speed-up modes, or a real boat): a tick is the
//!   first vehicle message whose `time_boot_ms` reaches the next due time; whatever else has
//!   already arrived is folded in before the tick is returned. Due times stay on the grid
//!   t_0 + k * period; a late caller gets one tick at once and the missed ones are skipped.
//!
//! Every frame received (and sent) can be tapped for a `.tlog` ([`VehicleLink::tap_frames`],
//! [`tlog_record`]). STATUSTEXT and COMMAND_ACKs for commands the link did not send itself are
//! handed to the caller in each [`Tick`] for forwarding, and messages addressed to the
//! companion's component in its inbox; the link's own news (a refused servo or stream
//! request, the servo contract accepted or refused, a reboot) comes as [`Notice`]s with a text
//! fit for a STATUSTEXT.

// REQUEST_DATA_STREAM is deprecated but is all that old firmware understands.
#![allow(deprecated)]

use std::collections::VecDeque;
use std::io;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use mavlink::dialects::ardupilotmega::{
    MavAutopilot, MavCmd, MavDataStream, MavMessage, MavModeFlag, MavResult, MavSeverity, MavState,
    MavType, ATTITUDE_DATA, COMMAND_ACK_DATA, COMMAND_LONG_DATA, GLOBAL_POSITION_INT_DATA,
    HEARTBEAT_DATA, HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, MISSION_CURRENT_DATA,
    RC_CHANNELS_OVERRIDE_DATA, REQUEST_DATA_STREAM_DATA, SERVO_OUTPUT_RAW_DATA, SYSTEM_TIME_DATA,
    WIND_DATA,
};
use mavlink::{MavHeader, MessageData};
use tokio::io::AsyncWriteExt;
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::{TcpListener, TcpStream, UdpSocket};
use tokio::sync::{mpsc, watch};
use tokio::time::Instant;

use crate::link::{Decoder, Endpoint, Framer};
use crate::model::Input;
use crate::params::{ParamDef, ParamKind, ParamStore};
use crate::sitl::lockstep::Marker;
use crate::sitl::servo::ServoMap;

pub mod view;

use view::VehicleView;
pub use view::AUTOPILOT_COMPONENT;

/// SYSID_THISMAV: this vehicle's MAVLink system id (the flight controller's and
/// its companion's: one vehicle, one system).
pub const SYSID_THISMAV: ParamDef = ParamDef::int(
    "SYSID_THISMAV",
    1.0,
    1.0,
    255.0,
    "MAVLink system id of this vehicle",
);

/// Notifies `interrupted` at Ctrl-C (SIGINT): how the loops that hold a vehicle link (the
/// flight controller's and the companion's) stop, and what [`VehicleLink::reconnect`] waits on. On Unix the handler is installed here and now;
/// `tokio::signal::ctrl_c()` would install it only when its task is first polled, and a SIGINT
/// before that would kill the process instead of stopping it cleanly.
pub fn listen_for_ctrl_c(interrupted: Arc<tokio::sync::Notify>) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        let mut sigint = signal(SignalKind::interrupt())?;
        tokio::spawn(async move {
            if sigint.recv().await.is_some() {
                interrupted.notify_one();
            }
        });
    }
    #[cfg(not(unix))]
    tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            interrupted.notify_one();
        }
    });
    Ok(())
}

/// The companion's component id on the vehicle link (MAV_COMP_ID_ONBOARD_COMPUTER).
pub const COMPANION_COMPONENT: u8 = 191;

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

/// A stream the companion asks for with MAV_CMD_SET_MESSAGE_INTERVAL.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamRate {
    /// MAVLink message id.
    pub message_id: u32,
    /// Message name (logs).
    pub name: &'static str,
    /// Rate, Hz.
    pub hz: f64,
}

impl StreamRate {
    /// Message `M` at `hz`: its id and name are the `mavlink` crate's.
    pub const fn of<M: MessageData>(hz: f64) -> StreamRate {
        StreamRate {
            message_id: M::ID,
            name: M::NAME,
            hz,
        }
    }
}

/// The streams the controller needs and their rates. Position and velocity at 10 Hz, like the
/// attitude, so that every control period (0.5 s, a multiple of 0.1 s) reads a state whose
/// parts are of one instant: in lockstep the trajectory then matches the in-process run.
pub const STREAM_RATES: &[StreamRate] = &[
    StreamRate::of::<ATTITUDE_DATA>(10.0),
    StreamRate::of::<GLOBAL_POSITION_INT_DATA>(10.0),
    StreamRate::of::<LOCAL_POSITION_NED_DATA>(10.0),
    StreamRate::of::<WIND_DATA>(2.0),
    StreamRate::of::<SYSTEM_TIME_DATA>(1.0),
    StreamRate::of::<SERVO_OUTPUT_RAW_DATA>(2.0),
];

/// Behind a flight controller, also the mission item it is sailing to (and its mission's
/// size); the emulator, which has no mission of its own yet, is not asked for it.
pub const MISSION_STREAM: StreamRate = StreamRate::of::<MISSION_CURRENT_DATA>(1.0);

/// The REQUEST_DATA_STREAM groups (ArduPilot's) carrying the same, with rates in Hz.
pub const DATA_STREAM_RATES: &[(MavDataStream, u16)] = &[
    (MavDataStream::MAV_DATA_STREAM_EXTRA1, 10),
    (MavDataStream::MAV_DATA_STREAM_POSITION, 5),
    (MavDataStream::MAV_DATA_STREAM_EXTRA3, 2),
    (MavDataStream::MAV_DATA_STREAM_RC_CHANNELS, 2),
];

/// HOME_POSITION message id.
const HOME_POSITION_ID: u32 = HOME_POSITION_DATA::ID;
/// Vehicle time between HOME_POSITION requests until one arrives, ms.
const HOME_RETRY_MS: u64 = 5_000;
/// Vehicle time between repeated stream requests in real time, ms. ArduPilot forgets the
/// intervals at a reboot, and a reboot quicker than [`view::REBOOT_BACKSTEP_MS`]
/// does not show on the clock; asking again now and then costs six or seven small commands.
pub const STREAM_REFRESH_MS: u64 = 30_000;
/// HOME_POSITION requests before giving up (the first fix stays home).
const HOME_ATTEMPTS: u32 = 10;
/// Wait between TCP connection attempts.
const RETRY: Duration = Duration::from_millis(200);
/// Pause between reconnection attempts that failed at once.
const RECONNECT_PAUSE: Duration = Duration::from_millis(500);
/// Own commands awaiting an ACK, at most (older ones are forgotten).
const PENDING_MAX: usize = 256;
/// Reads folded in before a real-time tick is returned, at most.
const DRAIN_MAX: usize = 64;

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

/// What went wrong on the vehicle link.
#[derive(Debug, thiserror::Error)]
pub enum VehicleLinkError {
    /// No connection within the connect timeout.
    #[error("vehicle link {endpoint}: no connection within {waited_s:.1} s ({reason})")]
    Connect {
        /// The endpoint.
        endpoint: String,
        /// How long it tried, s.
        waited_s: f64,
        /// The last failure.
        reason: String,
    },
    /// A socket error.
    #[error("vehicle link {endpoint}: {source}")]
    Io {
        /// The endpoint.
        endpoint: String,
        /// The error.
        source: io::Error,
    },
    /// The vehicle closed the connection (or the writer stopped).
    #[error("vehicle link {endpoint}: the connection closed")]
    Closed {
        /// The endpoint.
        endpoint: String,
    },
    /// No tick within the tick timeout.
    #[error("vehicle link {endpoint}: no control tick in {waited_s:.1} s ({hint})")]
    NoTick {
        /// The endpoint.
        endpoint: String,
        /// How long it waited, s.
        waited_s: f64,
        /// What probably went wrong.
        hint: &'static str,
    },
    /// Inconsistent settings.
    #[error("vehicle link: {0}")]
    Config(String),
}

/// Which way a frame went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// From the vehicle.
    Inbound,
    /// To the vehicle.
    Outbound,
}

/// One raw MAVLink frame as it crossed the link, for a `.tlog`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LinkFrame {
    /// Wall time, us since the Unix epoch.
    pub unix_us: u64,
    /// Which way.
    pub direction: Direction,
    /// The frame's bytes, exactly as on the wire.
    pub bytes: Vec<u8>,
}

impl LinkFrame {
    /// The frame as a `.tlog` record (see [`tlog_record`]).
    pub fn tlog_record(&self) -> Vec<u8> {
        tlog_record(self.unix_us, &self.bytes)
    }
}

/// A `.tlog` record as pymavlink and MAVProxy write them: the time in microseconds since the
/// Unix epoch as 8 big-endian bytes, then the raw frame.
pub fn tlog_record(unix_us: u64, frame: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(8 + frame.len());
    out.extend_from_slice(&unix_us.to_be_bytes());
    out.extend_from_slice(frame);
    out
}

fn unix_us_now() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// Something the link itself noticed, with a text fit for a STATUSTEXT.
#[derive(Debug, Clone, PartialEq)]
pub enum Notice {
    /// The vehicle refused a servo command.
    ServoRefused {
        /// The channel, when the ACK could be matched to a command.
        channel: Option<u8>,
        /// The result.
        result: MavResult,
        /// What to do about it.
        text: String,
    },
    /// The vehicle refused a stream request.
    StreamRefused {
        /// The message id asked for, when known.
        message_id: Option<u32>,
        /// The result.
        result: MavResult,
        /// What it means.
        text: String,
    },
    /// SET_MESSAGE_INTERVAL is not supported: REQUEST_DATA_STREAM was sent instead.
    DataStreamFallback,
    /// The flight controller's answer to the servo contract changed.
    ServoPath(ServoPath),
    /// The flight controller rebooted (its clock went back): streams asked for again.
    Rebooted,
}

impl Notice {
    /// The text to show an operator.
    pub fn text(&self) -> String {
        match self {
            Notice::ServoRefused { text, .. } | Notice::StreamRefused { text, .. } => text.clone(),
            Notice::DataStreamFallback => {
                "vehicle has no SET_MESSAGE_INTERVAL; using REQUEST_DATA_STREAM".to_string()
            }
            Notice::ServoPath(path) => servo_path_text(*path).to_string(),
            Notice::Rebooted => "Flight controller rebooted: streams asked again".to_string(),
        }
    }

    /// The severity a STATUSTEXT of it should have.
    pub fn severity(&self) -> MavSeverity {
        match self {
            Notice::ServoRefused { .. } => MavSeverity::MAV_SEVERITY_ERROR,
            Notice::StreamRefused { .. } => MavSeverity::MAV_SEVERITY_WARNING,
            Notice::DataStreamFallback | Notice::Rebooted => MavSeverity::MAV_SEVERITY_NOTICE,
            Notice::ServoPath(ServoPath::Refused(MavResult::MAV_RESULT_TEMPORARILY_REJECTED)) => {
                MavSeverity::MAV_SEVERITY_INFO
            }
            Notice::ServoPath(ServoPath::Refused(_)) => MavSeverity::MAV_SEVERITY_ERROR,
            Notice::ServoPath(_) => MavSeverity::MAV_SEVERITY_INFO,
        }
    }
}

/// One control period, due on the vehicle's clock.
#[derive(Debug, Clone)]
pub struct Tick {
    /// Vehicle time of the tick, ms since boot (the marker's time in lockstep).
    pub time_ms: u64,
    /// What the companion knows about the vehicle now.
    pub view: VehicleView,
    /// Whether the link runs in lockstep.
    pub lockstep: bool,
    /// Messages to forward (to the GCS, the log) since the last tick: STATUSTEXT, and
    /// COMMAND_ACKs for commands the link did not send itself.
    pub forward: Vec<(MavHeader, MavMessage)>,
    /// What the link noticed since the last tick.
    pub notices: Vec<Notice>,
    /// Messages addressed to the companion's own component (not COMMAND_ACKs), since the last
    /// tick: a ground station's parameter requests routed by the flight controller, the
    /// flight controller's answers to a mission download; and the flight controller's
    /// MISSION_CURRENT, which says when its mission changed.
    pub inbox: Vec<(MavHeader, MavMessage)>,
}

enum Source {
    Tcp(OwnedReadHalf),
    Udp {
        socket: Arc<UdpSocket>,
        peer: Option<SocketAddr>,
        candidate: Option<SocketAddr>,
        announce: watch::Sender<Option<SocketAddr>>,
    },
}

enum Sink {
    Tcp(OwnedWriteHalf),
    Udp {
        socket: Arc<UdpSocket>,
        peer: watch::Receiver<Option<SocketAddr>>,
    },
}

impl Sink {
    async fn send(&mut self, frames: &[Vec<u8>]) -> io::Result<()> {
        match self {
            Sink::Tcp(w) => w.write_all(&frames.concat()).await,
            Sink::Udp { socket, peer } => {
                // Until the vehicle has been heard (udpin) there is no one to send to.
                let Some(addr) = *peer.borrow() else {
                    return Ok(());
                };
                for f in frames {
                    socket.send_to(f, addr).await?;
                }
                Ok(())
            }
        }
    }
}

enum Out {
    Msg(Box<MavMessage>),
    Tap(mpsc::Sender<LinkFrame>),
}

/// A command the link sent and whose ACK it waits for.
#[derive(Debug, Clone, Copy)]
struct PendingCommand {
    command: MavCmd,
    /// The channel (DO_SET_SERVO) or message id (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE).
    param: u32,
}

/// The companion's connection to the flight controller.
pub struct VehicleLink {
    endpoint: String,
    cfg: LinkConfig,
    source: Source,
    decoder: Decoder,
    out: mpsc::UnboundedSender<Out>,
    writer: tokio::task::JoinHandle<()>,
    tap: Option<mpsc::Sender<LinkFrame>>,
    tap_rx: Option<mpsc::Receiver<LinkFrame>>,
    tap_dropped: Arc<AtomicU64>,
    view: VehicleView,
    period_ms: u64,
    next_due_ms: Option<u64>,
    unanswered: Option<Marker>,
    pending: VecDeque<PendingCommand>,
    forward: Vec<(MavHeader, MavMessage)>,
    notices: Vec<Notice>,
    inbox: Vec<(MavHeader, MavMessage)>,
    refused_servo: u64,
    refused_channels: Vec<u8>,
    refused_streams: Vec<u32>,
    fell_back: bool,
    home_requests: u32,
    next_home_request_ms: u64,
    servo_commands: u64,
    /// The pulses (rudder, sail) the companion holds the servos at, in [`ServoMode::Script`].
    held: Option<(u16, u16)>,
    servo_path: ServoPath,
    next_stream_request_ms: u64,
    reboots_seen: u64,
    ticks: u64,
    buf: Vec<u8>,
}

impl Drop for VehicleLink {
    fn drop(&mut self) {
        self.writer.abort();
    }
}

impl VehicleLink {
    /// Connects to the vehicle at `endpoint` as `own` = (system, 191), driving system
    /// `target_sysid`, in lockstep or not, with the default [`LinkConfig`].
    pub async fn connect(
        endpoint: &Endpoint,
        own: (u8, u8),
        target_sysid: u8,
        lockstep: bool,
    ) -> Result<VehicleLink, VehicleLinkError> {
        Self::connect_with(endpoint, LinkConfig::new(own, target_sysid, lockstep)).await
    }

    /// Connects with explicit settings.
    pub async fn connect_with(
        endpoint: &Endpoint,
        cfg: LinkConfig,
    ) -> Result<VehicleLink, VehicleLinkError> {
        let name = endpoint.to_string();
        let (source, sink) = open(endpoint, cfg.connect_timeout).await?;
        let (out, rx) = mpsc::unbounded_channel();
        let tap_dropped = Arc::new(AtomicU64::new(0));
        let framer = Framer::new(cfg.own.0, cfg.own.1);
        let writer = tokio::spawn(write_frames(sink, framer, rx, tap_dropped.clone()));
        let mut link = VehicleLink {
            endpoint: name,
            cfg,
            source,
            decoder: Decoder::new(),
            out,
            writer,
            tap: None,
            tap_rx: None,
            tap_dropped,
            view: VehicleView::new(cfg.target_sysid),
            period_ms: 500,
            next_due_ms: None,
            unanswered: None,
            pending: VecDeque::new(),
            forward: Vec::new(),
            notices: Vec::new(),
            inbox: Vec::new(),
            refused_servo: 0,
            refused_channels: Vec::new(),
            refused_streams: Vec::new(),
            fell_back: false,
            home_requests: 0,
            next_home_request_ms: 0,
            servo_commands: 0,
            held: None,
            servo_path: ServoPath::Unknown,
            next_stream_request_ms: STREAM_REFRESH_MS,
            reboots_seen: 0,
            ticks: 0,
            buf: vec![0u8; 65_536],
        };
        if cfg.tap_capacity > 0 {
            link.tap_rx = Some(link.tap_frames(cfg.tap_capacity));
        }
        link.send(heartbeat())?;
        link.request_streams()?;
        link.request_home()?;
        Ok(link)
    }

    /// Connects again and again (each attempt bounded by the connect timeout, a refused one
    /// followed by a short pause) until the vehicle answers; None when `interrupted` first.
    pub async fn reconnect(
        endpoint: &Endpoint,
        cfg: LinkConfig,
        interrupted: &tokio::sync::Notify,
    ) -> Option<VehicleLink> {
        loop {
            tokio::select! {
                r = Self::connect_with(endpoint, cfg) => match r {
                    Ok(link) => return Some(link),
                    // A refused connection fails at once: do not spin.
                    Err(_) => tokio::time::sleep(RECONNECT_PAUSE).await,
                },
                _ = interrupted.notified() => return None,
            }
        }
    }

    /// The endpoint, as given.
    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    /// The settings in force.
    pub fn config(&self) -> &LinkConfig {
        &self.cfg
    }

    /// What the companion knows about the vehicle now.
    pub fn view(&self) -> &VehicleView {
        &self.view
    }

    /// Servo commands the vehicle refused (DO_SET_SERVO, or the servo contract's USER_1).
    pub fn refused_servo_commands(&self) -> u64 {
        self.refused_servo
    }

    /// Servo commands sent (DO_SET_SERVO counts one per channel).
    pub fn servo_commands_sent(&self) -> u64 {
        self.servo_commands
    }

    /// The flight controller's last answer to the servo contract ([`ServoMode::Script`]).
    pub fn servo_path(&self) -> ServoPath {
        self.servo_path
    }

    /// Ticks returned so far.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Frames the tap lost because its receiver fell behind.
    pub fn tapped_frames_dropped(&self) -> u64 {
        self.tap_dropped.load(Ordering::Relaxed)
    }

    /// The tap [`LinkConfig::tap_capacity`] asked for, once.
    pub fn take_tap(&mut self) -> Option<mpsc::Receiver<LinkFrame>> {
        self.tap_rx.take()
    }

    /// Starts copying every frame received and sent into a channel of `capacity` frames (the
    /// caller writes them to a `.tlog` with [`LinkFrame::tlog_record`]); a full channel loses
    /// frames (counted) rather than stall the link. Replaces an earlier tap.
    pub fn tap_frames(&mut self, capacity: usize) -> mpsc::Receiver<LinkFrame> {
        let (tx, rx) = mpsc::channel(capacity.max(1));
        self.tap = Some(tx.clone());
        // If the writer is gone the next send reports it.
        let _ = self.out.send(Out::Tap(tx));
        rx
    }

    /// Sends any message to the vehicle (after what was sent before).
    pub fn send(&mut self, msg: MavMessage) -> Result<(), VehicleLinkError> {
        self.out
            .send(Out::Msg(Box::new(msg)))
            .map_err(|_| VehicleLinkError::Closed {
                endpoint: self.endpoint.clone(),
            })
    }

    fn send_command(
        &mut self,
        command: MavCmd,
        params: [f32; 7],
        track: u32,
    ) -> Result<(), VehicleLinkError> {
        let msg = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: params[0],
            param2: params[1],
            param3: params[2],
            param4: params[3],
            param5: params[4],
            param6: params[5],
            param7: params[6],
            command,
            target_system: self.cfg.target_sysid,
            target_component: AUTOPILOT_COMPONENT,
            confirmation: 0,
        });
        if self.pending.len() >= PENDING_MAX {
            self.pending.pop_front();
        }
        self.pending.push_back(PendingCommand {
            command,
            param: track,
        });
        self.send(msg)
    }

    fn request_streams(&mut self) -> Result<(), VehicleLinkError> {
        match self.cfg.streams {
            StreamRequest::DataStream => self.request_data_streams(),
            StreamRequest::MessageInterval | StreamRequest::IntervalWithFallback => {
                let mission = self.cfg.mission_stream.then_some(&MISSION_STREAM);
                for s in STREAM_RATES.iter().chain(mission) {
                    let interval_us = (1e6 / s.hz).round() as f32;
                    let p = [s.message_id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0];
                    self.send_command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, p, s.message_id)?;
                }
                Ok(())
            }
        }
    }

    /// Asks for the streams again after a reboot of the flight controller (its clock went
    /// back) and, in real time, every [`STREAM_REFRESH_MS`].
    fn refresh_streams(&mut self, now_ms: u64) -> Result<(), VehicleLinkError> {
        let rebooted = self.view.clock().reboots() > self.reboots_seen;
        let due = !self.cfg.lockstep && now_ms >= self.next_stream_request_ms;
        if !(rebooted || due) {
            return Ok(());
        }
        self.next_stream_request_ms = now_ms + STREAM_REFRESH_MS;
        if rebooted {
            self.reboots_seen = self.view.clock().reboots();
            self.notices.push(Notice::Rebooted);
            // The new boot knows no home yet either.
            self.home_requests = 0;
            self.next_home_request_ms = now_ms;
        }
        if self.fell_back {
            self.request_data_streams()
        } else {
            self.request_streams()
        }
    }

    fn request_data_streams(&mut self) -> Result<(), VehicleLinkError> {
        for &(group, hz) in DATA_STREAM_RATES {
            self.send(MavMessage::REQUEST_DATA_STREAM(REQUEST_DATA_STREAM_DATA {
                req_message_rate: hz,
                target_system: self.cfg.target_sysid,
                target_component: AUTOPILOT_COMPONENT,
                req_stream_id: group,
                start_stop: 1,
            }))?;
        }
        Ok(())
    }

    fn request_home(&mut self) -> Result<(), VehicleLinkError> {
        self.home_requests += 1;
        self.next_home_request_ms = self.view.time_ms() + HOME_RETRY_MS;
        let p = [HOME_POSITION_ID as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        self.send_command(MavCmd::MAV_CMD_REQUEST_MESSAGE, p, HOME_POSITION_ID)
    }

    /// Reads vehicle messages into the view until the next control period is due on the
    /// vehicle's clock (see the module documentation for lockstep and real time).
    pub async fn next_tick(&mut self, period_ms: u64) -> Result<Tick, VehicleLinkError> {
        self.period_ms = period_ms.max(1);
        let wait = self.cfg.tick_timeout;
        let hint = if self.cfg.lockstep {
            "no LOCKSTEP marker: is the vehicle an emulator in lockstep mode?"
        } else {
            "no timed telemetry from the vehicle"
        };
        let result = if self.cfg.lockstep {
            tokio::time::timeout(wait, self.next_lockstep_tick()).await
        } else {
            tokio::time::timeout(wait, self.next_realtime_tick()).await
        };
        match result {
            Ok(r) => r,
            Err(_) => Err(VehicleLinkError::NoTick {
                endpoint: self.endpoint.clone(),
                waited_s: wait.as_secs_f64(),
                hint,
            }),
        }
    }

    async fn next_lockstep_tick(&mut self) -> Result<Tick, VehicleLinkError> {
        if let Some(m) = self.unanswered.take() {
            // Ticked again without a command: let the emulator go on, servos as they were.
            self.answer(m, self.period_ms)?;
        }
        loop {
            let (header, msg) = self.next_message().await?;
            let from = (header.system_id as u8, header.component_id);
            let marker = if self.view.is_from_vehicle(from) {
                Marker::parse(&msg)
            } else {
                None
            };
            self.absorb(header, msg)?;
            let Some(marker) = marker else { continue };
            let t = self.view.observe_time(marker.time_boot_ms);
            match self.next_due_ms {
                Some(due) if t < due => self.answer(marker, due - t)?,
                _ => {
                    self.unanswered = Some(marker);
                    return self.tick(t);
                }
            }
        }
    }

    async fn next_realtime_tick(&mut self) -> Result<Tick, VehicleLinkError> {
        loop {
            let (header, msg) = self.next_message().await?;
            self.absorb(header, msg)?;
            if !self.view.clock().started() {
                continue;
            }
            let t = self.view.time_ms();
            if self.next_due_ms.is_none_or(|due| t >= due) {
                self.drain()?;
                let t = self.view.time_ms();
                return self.tick(t);
            }
        }
    }

    fn answer(&mut self, marker: Marker, advance_ms: u64) -> Result<(), VehicleLinkError> {
        let reply = Marker {
            time_boot_ms: marker.time_boot_ms,
            value: (advance_ms as f64 / 1000.0) as f32,
        };
        self.send(reply.message())
    }

    fn tick(&mut self, t: u64) -> Result<Tick, VehicleLinkError> {
        let period = self.period_ms;
        let mut next = self.next_due_ms.unwrap_or(t) + period;
        if next <= t {
            next += ((t - next) / period + 1) * period;
        }
        self.next_due_ms = Some(next);
        self.refresh_streams(t)?;
        let home_known = self
            .view
            .home_point()
            .is_some_and(|h| h.source == view::HomeSource::HomePosition);
        if !home_known && self.home_requests < HOME_ATTEMPTS && t >= self.next_home_request_ms {
            self.request_home()?;
        }
        self.ticks += 1;
        Ok(Tick {
            time_ms: t,
            view: self.view.clone(),
            lockstep: self.cfg.lockstep,
            forward: std::mem::take(&mut self.forward),
            notices: std::mem::take(&mut self.notices),
            inbox: std::mem::take(&mut self.inbox),
        })
    }

    /// Sends the servo commands for `input` (nothing when `None`: disarmed, MANUAL; in
    /// [`ServoMode::Script`] the flight controller then takes its outputs back when the hold
    /// runs out) and then, in lockstep, the marker that lets the emulator advance one period.
    pub async fn command(&mut self, input: Option<Input>) -> Result<(), VehicleLinkError> {
        if input.is_none() {
            self.held = None;
        }
        if let Some(u) = input {
            let servos = self.cfg.servos;
            let rudder = servos.rudder_pwm(u.rudder);
            let sail = servos.sail_pwm(u.sail);
            match servos.mode {
                ServoMode::DoSetServo => {
                    for (channel, pwm) in
                        [(servos.rudder_channel, rudder), (servos.sail_channel, sail)]
                    {
                        let p = [f32::from(channel), f32::from(pwm), 0.0, 0.0, 0.0, 0.0, 0.0];
                        self.send_command(MavCmd::MAV_CMD_DO_SET_SERVO, p, u32::from(channel))?;
                        self.servo_commands += 1;
                    }
                }
                ServoMode::RcOverride => {
                    let msg = rc_override(
                        (self.cfg.target_sysid, AUTOPILOT_COMPONENT),
                        &[(servos.rudder_channel, rudder), (servos.sail_channel, sail)],
                    );
                    self.send(msg)?;
                    self.servo_commands += 1;
                }
                ServoMode::Script => {
                    self.held = Some((rudder, sail));
                    self.send_held()?;
                }
                ServoMode::FcOutputs => {
                    let msg = fc_outputs(
                        self.view.time_ms() as u32,
                        &[(servos.rudder_channel, rudder), (servos.sail_channel, sail)],
                    );
                    self.send(msg)?;
                    self.servo_commands += 1;
                }
            }
        }
        self.answer_marker()
    }

    /// Between control periods: renews the hold on the servos in [`ServoMode::Script`] (the
    /// other modes set a servo once and it stays), then answers the lockstep marker.
    pub async fn keep(&mut self) -> Result<(), VehicleLinkError> {
        if self.held.is_some() {
            self.send_held()?;
        }
        self.answer_marker()
    }

    fn send_held(&mut self) -> Result<(), VehicleLinkError> {
        let Some((rudder, sail)) = self.held else {
            return Ok(());
        };
        let p = [
            f32::from(rudder),
            f32::from(sail),
            f32::from(SERVO_HOLD_MS),
            0.0,
            0.0,
            0.0,
            0.0,
        ];
        self.send_command(SERVO_COMMAND, p, 0)?;
        self.servo_commands += 1;
        Ok(())
    }

    fn answer_marker(&mut self) -> Result<(), VehicleLinkError> {
        if let Some(m) = self.unanswered.take() {
            self.answer(m, self.period_ms)?;
        }
        Ok(())
    }

    async fn next_message(&mut self) -> Result<(MavHeader, MavMessage), VehicleLinkError> {
        loop {
            if let Some(m) = self.pop_decoded() {
                return Ok(m);
            }
            self.fill().await?;
        }
    }

    fn pop_decoded(&mut self) -> Option<(MavHeader, MavMessage)> {
        let (header, msg, bytes) = self.decoder.next_message_with_bytes()?;
        if let Source::Udp {
            peer,
            candidate,
            announce,
            ..
        } = &mut self.source
        {
            if peer.is_none() {
                *peer = *candidate;
                let _ = announce.send(*peer);
            }
        }
        if let Some(tap) = &self.tap {
            let frame = LinkFrame {
                unix_us: unix_us_now(),
                direction: Direction::Inbound,
                bytes,
            };
            if tap.try_send(frame).is_err() {
                self.tap_dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
        Some((header, msg))
    }

    fn io_error(&self, source: io::Error) -> VehicleLinkError {
        VehicleLinkError::Io {
            endpoint: self.endpoint.clone(),
            source,
        }
    }

    /// Waits for bytes from the vehicle and buffers them.
    async fn fill(&mut self) -> Result<(), VehicleLinkError> {
        let n = match &mut self.source {
            Source::Tcp(r) => {
                r.readable().await.map_err(|e| VehicleLinkError::Io {
                    endpoint: self.endpoint.clone(),
                    source: e,
                })?;
                match r.try_read(&mut self.buf) {
                    Ok(0) => {
                        return Err(VehicleLinkError::Closed {
                            endpoint: self.endpoint.clone(),
                        })
                    }
                    Ok(n) => n,
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(()),
                    Err(e) => return Err(self.io_error(e)),
                }
            }
            Source::Udp { socket, .. } => {
                let socket = socket.clone();
                let (n, from) = socket
                    .recv_from(&mut self.buf)
                    .await
                    .map_err(|e| self.io_error(e))?;
                if !self.accept_datagram(from) {
                    return Ok(());
                }
                n
            }
        };
        let bytes = &self.buf[..n];
        self.decoder.push(bytes);
        Ok(())
    }

    /// Buffers whatever has already arrived without waiting; false when nothing had.
    fn try_fill(&mut self) -> Result<bool, VehicleLinkError> {
        let got = match &mut self.source {
            Source::Tcp(r) => match r.try_read(&mut self.buf) {
                Ok(0) => {
                    return Err(VehicleLinkError::Closed {
                        endpoint: self.endpoint.clone(),
                    })
                }
                Ok(n) => Some(n),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => None,
                Err(e) => return Err(self.io_error(e)),
            },
            Source::Udp { socket, .. } => match socket.clone().try_recv_from(&mut self.buf) {
                Ok((n, from)) => self.accept_datagram(from).then_some(n).or(Some(0)),
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => None,
                Err(e) => return Err(self.io_error(e)),
            },
        };
        match got {
            None => Ok(false),
            Some(n) => {
                let bytes = &self.buf[..n];
                self.decoder.push(bytes);
                Ok(true)
            }
        }
    }

    /// Whether a datagram from `from` is the vehicle's (the first sender of valid MAVLink
    /// becomes the vehicle on udpin).
    fn accept_datagram(&mut self, from: SocketAddr) -> bool {
        match &mut self.source {
            Source::Udp { peer: Some(p), .. } => *p == from,
            Source::Udp { candidate, .. } => {
                *candidate = Some(from);
                true
            }
            Source::Tcp(_) => true,
        }
    }

    /// Folds everything already received, without waiting.
    fn drain(&mut self) -> Result<(), VehicleLinkError> {
        for _ in 0..DRAIN_MAX {
            while let Some((h, m)) = self.pop_decoded() {
                self.absorb(h, m)?;
            }
            if !self.try_fill()? {
                break;
            }
        }
        Ok(())
    }

    fn absorb(&mut self, header: MavHeader, msg: MavMessage) -> Result<(), VehicleLinkError> {
        let from = (header.system_id as u8, header.component_id);
        self.view.fold(from, &msg);
        let own = match &msg {
            MavMessage::COMMAND_ACK(ack) if self.for_us(ack) => self.on_ack(ack)?,
            _ => false,
        };
        let worth = matches!(msg, MavMessage::STATUSTEXT(_) | MavMessage::COMMAND_ACK(_));
        if worth && !own {
            self.forward.push((header, msg));
        } else if !worth
            && (self.addressed_to_us(&msg)
                || (matches!(msg, MavMessage::MISSION_CURRENT(_))
                    && self.view.is_from_vehicle(from)))
        {
            // Bounded: a caller that never ticks (a test) must not grow it without end.
            if self.inbox.len() < PENDING_MAX {
                self.inbox.push((header, msg));
            }
        }
        Ok(())
    }

    /// Whether `msg` names the companion's own component as its target (not a broadcast:
    /// those are the flight controller's to answer).
    fn addressed_to_us(&self, msg: &MavMessage) -> bool {
        use mavlink::Message;
        msg.target_system_id() == Some(self.cfg.own.0)
            && msg.target_component_id() == Some(self.cfg.own.1)
    }

    fn for_us(&self, ack: &COMMAND_ACK_DATA) -> bool {
        // Old firmware leaves the target fields 0.
        (ack.target_system == 0 || ack.target_system == self.cfg.own.0)
            && (ack.target_component == 0 || ack.target_component == self.cfg.own.1)
    }

    /// Handles an ACK for one of the link's own commands; false if it was not one.
    fn on_ack(&mut self, ack: &COMMAND_ACK_DATA) -> Result<bool, VehicleLinkError> {
        if ack.result == MavResult::MAV_RESULT_IN_PROGRESS {
            return Ok(self.pending.iter().any(|p| p.command == ack.command));
        }
        let Some(i) = self.pending.iter().position(|p| p.command == ack.command) else {
            return Ok(false);
        };
        let Some(cmd) = self.pending.remove(i) else {
            return Ok(false);
        };
        if ack.command == SERVO_COMMAND {
            let path = if ack.result == MavResult::MAV_RESULT_ACCEPTED {
                ServoPath::Accepted
            } else {
                self.refused_servo += 1;
                ServoPath::Refused(ack.result)
            };
            if path != self.servo_path {
                self.servo_path = path;
                self.notices.push(Notice::ServoPath(path));
            }
            return Ok(true);
        }
        if ack.result == MavResult::MAV_RESULT_ACCEPTED {
            return Ok(true);
        }
        match ack.command {
            MavCmd::MAV_CMD_DO_SET_SERVO => {
                self.refused_servo += 1;
                let channel = cmd.param as u8;
                if !self.refused_channels.contains(&channel) {
                    self.refused_channels.push(channel);
                    self.notices.push(Notice::ServoRefused {
                        channel: Some(channel),
                        result: ack.result,
                        text: servo_refusal_text(channel, ack.result),
                    });
                }
            }
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => {
                if ack.result == MavResult::MAV_RESULT_UNSUPPORTED
                    && self.cfg.streams == StreamRequest::IntervalWithFallback
                {
                    if !self.fell_back {
                        self.fell_back = true;
                        self.request_data_streams()?;
                        self.notices.push(Notice::DataStreamFallback);
                    }
                } else if !self.refused_streams.contains(&cmd.param) {
                    // Said once: the streams are asked for again every STREAM_REFRESH_MS.
                    self.refused_streams.push(cmd.param);
                    let name = STREAM_RATES
                        .iter()
                        .chain([&MISSION_STREAM])
                        .find(|s| s.message_id == cmd.param)
                        .map_or("?", |s| s.name);
                    self.notices.push(Notice::StreamRefused {
                        message_id: Some(cmd.param),
                        result: ack.result,
                        text: format!(
                            "vehicle refused the {name} ({}) stream: {:?}",
                            cmd.param, ack.result
                        ),
                    });
                }
            }
            // HOME_POSITION refused: the first fix stays home.
            _ => {}
        }
        Ok(true)
    }
}

/// What to tell the operator when the flight controller's answer to the servo contract changes
/// (at most 50 bytes: one STATUSTEXT).
pub fn servo_path_text(path: ServoPath) -> &'static str {
    match path {
        ServoPath::Unknown => "Companion steering: no answer yet",
        ServoPath::Accepted => "Companion steering: accepted by the FC",
        ServoPath::Refused(MavResult::MAV_RESULT_TEMPORARILY_REJECTED) => {
            "Companion steering paused: FC mode or disarmed"
        }
        ServoPath::Refused(MavResult::MAV_RESULT_UNSUPPORTED) => {
            "Companion steering refused: no sailmpc_servo.lua"
        }
        ServoPath::Refused(MavResult::MAV_RESULT_DENIED) => {
            "Companion steering refused: pulse out of range"
        }
        ServoPath::Refused(_) => "Companion steering failed: FC servo functions?",
    }
}

/// What to tell the operator when the vehicle refuses DO_SET_SERVO on `channel`.
pub fn servo_refusal_text(channel: u8, result: MavResult) -> String {
    let why = match result {
        MavResult::MAV_RESULT_DENIED => "DENIED",
        MavResult::MAV_RESULT_FAILED => "FAILED",
        MavResult::MAV_RESULT_UNSUPPORTED => "UNSUPPORTED",
        MavResult::MAV_RESULT_TEMPORARILY_REJECTED => "REJECTED",
        _ => "refused",
    };
    // ArduPilot only lets DO_SET_SERVO drive outputs with no function (0) or RC passthrough (1).
    // (The other way out, SERVO_MODE=1, is in the documentation: a STATUSTEXT holds 50 bytes.)
    format!("SERVO{channel} {why}: needs SERVO{channel}_FUNCTION 0 or 1")
}

/// SERVO_OUTPUT_RAW with `channels` (1-based channel, pulse us) set and the others 0, stamped
/// `time_boot_ms`: the emulated flight controller's outputs to its physics.
pub fn fc_outputs(time_boot_ms: u32, channels: &[(u8, u16)]) -> MavMessage {
    let mut raw = [0u16; 8];
    for &(ch, pwm) in channels {
        if let Some(slot) = raw.get_mut(usize::from(ch).wrapping_sub(1)) {
            *slot = pwm;
        }
    }
    MavMessage::SERVO_OUTPUT_RAW(mavlink::dialects::ardupilotmega::SERVO_OUTPUT_RAW_DATA {
        time_usec: time_boot_ms.wrapping_mul(1000),
        servo1_raw: raw[0],
        servo2_raw: raw[1],
        servo3_raw: raw[2],
        servo4_raw: raw[3],
        servo5_raw: raw[4],
        servo6_raw: raw[5],
        servo7_raw: raw[6],
        servo8_raw: raw[7],
        ..Default::default()
    })
}

/// RC_CHANNELS_OVERRIDE setting `channels` = [(channel 1..18, pwm)], leaving the others alone.
pub fn rc_override(target: (u8, u8), channels: &[(u8, u16)]) -> MavMessage {
    // Channels 1-8: UINT16_MAX leaves a channel alone (0 would release it); 9-18: 0 does.
    let mut chan = [u16::MAX; 8]
        .into_iter()
        .chain([0u16; 10])
        .collect::<Vec<_>>();
    for &(ch, pwm) in channels {
        if (1..=18).contains(&ch) {
            chan[usize::from(ch) - 1] = pwm;
        }
    }
    MavMessage::RC_CHANNELS_OVERRIDE(RC_CHANNELS_OVERRIDE_DATA {
        chan1_raw: chan[0],
        chan2_raw: chan[1],
        chan3_raw: chan[2],
        chan4_raw: chan[3],
        chan5_raw: chan[4],
        chan6_raw: chan[5],
        chan7_raw: chan[6],
        chan8_raw: chan[7],
        target_system: target.0,
        target_component: target.1,
        chan9_raw: chan[8],
        chan10_raw: chan[9],
        chan11_raw: chan[10],
        chan12_raw: chan[11],
        chan13_raw: chan[12],
        chan14_raw: chan[13],
        chan15_raw: chan[14],
        chan16_raw: chan[15],
        chan17_raw: chan[16],
        chan18_raw: chan[17],
    })
}

/// The companion's HEARTBEAT on the vehicle link.
pub fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

async fn open(endpoint: &Endpoint, timeout: Duration) -> Result<(Source, Sink), VehicleLinkError> {
    let name = endpoint.to_string();
    let started = Instant::now();
    let deadline = started + timeout;
    let failed = |reason: String| VehicleLinkError::Connect {
        endpoint: name.clone(),
        waited_s: started.elapsed().as_secs_f64(),
        reason,
    };
    let tcp = |stream: TcpStream| {
        // Commands and markers are small frames; Nagle would hold them back.
        let _ = stream.set_nodelay(true);
        let (r, w) = stream.into_split();
        (Source::Tcp(r), Sink::Tcp(w))
    };
    match endpoint {
        Endpoint::TcpOut(addr) => {
            let mut last = String::from("timed out");
            loop {
                match tokio::time::timeout_at(deadline, TcpStream::connect(addr.as_str())).await {
                    Ok(Ok(stream)) => return Ok(tcp(stream)),
                    Ok(Err(e)) => last = e.to_string(),
                    Err(_) => return Err(failed(last)),
                }
                if Instant::now() + RETRY >= deadline {
                    return Err(failed(last));
                }
                tokio::time::sleep(RETRY).await;
            }
        }
        Endpoint::TcpIn(addr) => {
            let listener = TcpListener::bind(addr.as_str())
                .await
                .map_err(|e| failed(format!("cannot listen: {e}")))?;
            match tokio::time::timeout_at(deadline, listener.accept()).await {
                Ok(Ok((stream, _))) => Ok(tcp(stream)),
                Ok(Err(e)) => Err(failed(e.to_string())),
                Err(_) => Err(failed("the vehicle did not connect".into())),
            }
        }
        Endpoint::UdpIn(addr) | Endpoint::UdpOut(addr) => {
            let fixed = if let Endpoint::UdpOut(_) = endpoint {
                let peer = tokio::net::lookup_host(addr.as_str())
                    .await
                    .map_err(|e| failed(e.to_string()))?
                    .next()
                    .ok_or_else(|| failed("no address".into()))?;
                Some(peer)
            } else {
                None
            };
            let bind: SocketAddr = match fixed {
                Some(p) if p.is_ipv6() => ([0u16; 8], 0).into(),
                Some(_) => ([0, 0, 0, 0], 0).into(),
                None => addr
                    .parse()
                    .map_err(|e| failed(format!("cannot listen on {addr}: {e}")))?,
            };
            let socket = Arc::new(
                UdpSocket::bind(bind)
                    .await
                    .map_err(|e| failed(format!("cannot bind {bind}: {e}")))?,
            );
            let (announce, peer) = watch::channel(fixed);
            Ok((
                Source::Udp {
                    socket: socket.clone(),
                    peer: fixed,
                    candidate: None,
                    announce,
                },
                Sink::Udp { socket, peer },
            ))
        }
    }
}

/// The writer task: frames what the link sends, adds a HEARTBEAT every wall-clock second,
/// copies the frames to the tap, and writes them, batching what is queued.
async fn write_frames(
    mut sink: Sink,
    mut framer: Framer,
    mut rx: mpsc::UnboundedReceiver<Out>,
    dropped: Arc<AtomicU64>,
) {
    let second = Duration::from_secs(1);
    let mut beat = tokio::time::interval_at(Instant::now() + second, second);
    beat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    let mut tap: Option<mpsc::Sender<LinkFrame>> = None;
    let mut batch: Vec<MavMessage> = Vec::new();
    loop {
        batch.clear();
        tokio::select! {
            o = rx.recv() => match o {
                None => return,
                Some(Out::Tap(t)) => tap = Some(t),
                Some(Out::Msg(m)) => batch.push(*m),
            },
            _ = beat.tick() => batch.push(heartbeat()),
        }
        while let Ok(o) = rx.try_recv() {
            match o {
                Out::Tap(t) => tap = Some(t),
                Out::Msg(m) => batch.push(*m),
            }
        }
        if batch.is_empty() {
            continue;
        }
        let frames: Vec<Vec<u8>> = batch.iter().map(|m| framer.frame(m)).collect();
        if let Some(t) = &tap {
            let unix_us = unix_us_now();
            for f in &frames {
                let frame = LinkFrame {
                    unix_us,
                    direction: Direction::Outbound,
                    bytes: f.clone(),
                };
                if t.try_send(frame).is_err() {
                    dropped.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
        if sink.send(&frames).await.is_err() {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sitl::servo::ServoMap as EmulatorServo;

    #[test]
    fn parameters_join_a_store_and_default_to_the_emulators_wiring() {
        let store = ParamStore::new(&[VEHICLE_LINK_PARAMS]).expect("table");
        assert_eq!(store.len(), 9);
        let c = ServoConfig::from_params(&store).expect("defaults");
        assert_eq!((c.rudder_channel, c.sail_channel), (1, 4));
        assert_eq!(c.mode, ServoMode::Script);
        assert_eq!(c.rudder, EmulatorServo::rudder());
        assert_eq!(c.sail, EmulatorServo::mainsail());
        let cfg = LinkConfig::from_params(&store, (1, 191), true).expect("cfg");
        assert_eq!(cfg.target_sysid, 1);
    }

    #[test]
    fn pulses_are_the_exact_inverse_of_the_emulators_servos() {
        let c = ServoConfig::default();
        let (rud, sail) = (EmulatorServo::rudder(), EmulatorServo::mainsail());
        for deg in [-40.0, -35.0, -17.5, -5.0, 0.0, 0.01, 5.0, 20.0, 35.0] {
            let a = f64::to_radians(deg);
            let pwm = c.rudder_pwm(a);
            let back = rud.angle(f64::from(pwm)).to_degrees();
            assert!(
                (back - deg.clamp(-35.0, 35.0)).abs() <= 0.035 + 1e-9,
                "{deg}: {back}"
            );
        }
        assert_eq!(c.rudder_pwm(5f64.to_radians()), 1571);
        assert_eq!(c.rudder_pwm(0.0), 1500);
        for deg in [0.0, 9.0, 20.0, 45.0, 90.0, 100.0] {
            let pwm = c.sail_pwm(f64::to_radians(deg));
            let back = sail.angle(f64::from(pwm)).to_degrees();
            assert!(
                (back - deg.min(90.0)).abs() <= 0.045 + 1e-9,
                "{deg}: {back}"
            );
        }
        assert_eq!(c.sail_pwm(9f64.to_radians()), 1100);
    }

    #[test]
    fn inconsistent_servo_settings_are_refused() {
        let mut store = ParamStore::new(&[VEHICLE_LINK_PARAMS]).expect("table");
        store.set("SERVO_SAIL_CH", 1.0).expect("in range");
        assert!(ServoConfig::from_params(&store).is_err());
        store.set("SERVO_SAIL_CH", 3.0).expect("in range");
        store.set("SERVO_RUD_TRIM", 2100.0).expect("in range");
        let err = ServoConfig::from_params(&store).unwrap_err().to_string();
        assert!(err.contains("SERVO_RUD_TRIM"), "{err}");
        store.set("SERVO_RUD_TRIM", 1500.0).expect("in range");
        store.set("SERVO_MODE", 1.0).expect("in range");
        let c = ServoConfig::from_params(&store).expect("ok");
        assert_eq!((c.sail_channel, c.mode), (3, ServoMode::RcOverride));
    }

    #[test]
    fn rc_override_leaves_other_channels_alone() {
        let MavMessage::RC_CHANNELS_OVERRIDE(m) = rc_override((1, 1), &[(1, 1600), (4, 1200)])
        else {
            unreachable!()
        };
        assert_eq!((m.chan1_raw, m.chan4_raw), (1600, 1200));
        assert_eq!(
            (m.chan2_raw, m.chan8_raw, m.chan9_raw),
            (u16::MAX, u16::MAX, 0)
        );
        assert_eq!((m.target_system, m.target_component), (1, 1));
    }

    #[test]
    fn tlog_records_are_a_big_endian_time_then_the_frame() {
        let mut framer = Framer::new(1, 191);
        let frame = framer.frame(&heartbeat());
        let rec = tlog_record(0x0102_0304_0506_0708, &frame);
        assert_eq!(&rec[..8], &[1, 2, 3, 4, 5, 6, 7, 8]);
        assert_eq!(&rec[8..], &frame[..]);
        let mut d = Decoder::new();
        d.push(&[0x55, 0x00]);
        d.push(&frame);
        let (h, m, bytes) = d.next_message_with_bytes().expect("frame");
        assert_eq!((h.system_id, h.component_id), (1, 191));
        assert_eq!(m, heartbeat());
        assert_eq!(bytes, frame, "raw bytes exactly as sent");
    }

    #[test]
    fn the_refusal_text_says_what_to_change_and_fits_a_statustext() {
        let t = servo_refusal_text(16, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
        assert!(t.contains("SERVO16_FUNCTION"), "{t}");
        assert!(t.len() <= 50, "{} bytes: {t}", t.len());
    }
}
