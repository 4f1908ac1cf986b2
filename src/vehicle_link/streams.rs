//! The streams a vehicle link asks for (MAV_CMD_SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM
//! for firmware without it, HOME_POSITION until it comes), and the asking: at connect, after
//! a reboot, and every [`STREAM_REFRESH_MS`] in real time.

// REQUEST_DATA_STREAM is deprecated but is all that old firmware understands.
#![allow(deprecated)]

use super::*;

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
pub(super) const HOME_POSITION_ID: u32 = HOME_POSITION_DATA::ID;
/// Vehicle time between HOME_POSITION requests until one arrives, ms.
pub(super) const HOME_RETRY_MS: u64 = 5_000;
/// Vehicle time between repeated stream requests in real time, ms. ArduPilot forgets the
/// intervals at a reboot, and a reboot quicker than [`view::REBOOT_BACKSTEP_MS`]
/// does not show on the clock; asking again now and then costs six or seven small commands.
pub const STREAM_REFRESH_MS: u64 = 30_000;
/// HOME_POSITION requests before giving up (the first fix stays home).
pub(super) const HOME_ATTEMPTS: u32 = 10;
/// Wait between TCP connection attempts.
pub(super) const RETRY: Duration = Duration::from_millis(200);
/// Pause between reconnection attempts that failed at once.
pub(super) const RECONNECT_PAUSE: Duration = Duration::from_millis(500);
/// Own commands awaiting an ACK, at most (older ones are forgotten).
pub(super) const PENDING_MAX: usize = 256;
/// Reads folded in before a real-time tick is returned, at most.
pub(super) const DRAIN_MAX: usize = 64;

impl VehicleLink {
    pub(super) fn request_streams(&mut self) -> Result<(), VehicleLinkError> {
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
    pub(super) fn refresh_streams(&mut self, now_ms: u64) -> Result<(), VehicleLinkError> {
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

    pub(super) fn request_data_streams(&mut self) -> Result<(), VehicleLinkError> {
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

    pub(super) fn request_home(&mut self) -> Result<(), VehicleLinkError> {
        self.home_requests += 1;
        self.next_home_request_ms = self.view.time_ms() + HOME_RETRY_MS;
        let p = [HOME_POSITION_ID as f32, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        self.send_command(MavCmd::MAV_CMD_REQUEST_MESSAGE, p, HOME_POSITION_ID)
    }
}
