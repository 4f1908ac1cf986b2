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
//! - **Lockstep** (the emulator's `--lockstep`, see src/physics/lockstep.rs): a tick is the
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
//! [`crate::link::tlog::record`]). STATUSTEXT and COMMAND_ACKs for commands the link did not send itself are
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
use tokio::net::{TcpStream, UdpSocket};
use tokio::sync::{mpsc, watch};
use tokio::time::Instant;

use crate::link::{Endpoint, Framer};
use crate::model::Input;
use crate::params::{ParamDef, ParamKind, ParamStore};
use crate::protocol::lockstep::Marker;
use crate::protocol::servo::ServoMap;

mod clock;
mod config;
mod messages;
mod pacing;
mod streams;
mod ticks;
mod transport;
pub mod view;

pub use config::*;
pub use messages::*;
pub use pacing::*;
pub use streams::*;
pub use transport::*;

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
    /// Ticks paced from outside ([`pacing`]), when set.
    pacer: Option<Pacer>,
    /// The sync that gave the last tick, answered after its commands.
    unanswered_sync: Option<u64>,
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
            pacer: None,
            unanswered_sync: None,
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
    /// caller writes them to a `.tlog` with [`crate::link::Tlog::frame_at`]); a full channel loses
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
        if let Some(seq) = self.unanswered_sync.take() {
            self.answer_sync(seq)?;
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

#[cfg(test)]
mod tests;
