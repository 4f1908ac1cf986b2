//! The telemetry the boat physics' own MAVLink face streams and how often, on simulated time:
//! its table ([`STREAMS`]: HEARTBEAT, the state, the servos, the wind, each with its default
//! and ArduPilot Rover's REQUEST_DATA_STREAM group) over the one scheduler,
//! [`crate::protocol::streams::Schedule`], which keeps ArduPilot's rules (SET_MESSAGE_INTERVAL,
//! REQUEST_DATA_STREAM, GET_MESSAGE_INTERVAL, due times in whole microseconds, so schedules
//! repeat exactly). [`Stream`] names the entries for the telemetry builder; a message goes out
//! at most once per integration step.

// REQUEST_DATA_STREAM is deprecated in the spec but still what MAVProxy and pymavlink send.
#![allow(deprecated)]

use mavlink::dialects::ardupilotmega::{
    MavDataStream, ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA, HEARTBEAT_DATA,
    LOCAL_POSITION_NED_DATA, NAMED_VALUE_FLOAT_DATA, SERVO_OUTPUT_RAW_DATA, SYSTEM_TIME_DATA,
    SYS_STATUS_DATA, WIND_DATA,
};
use mavlink::MessageData;

pub use crate::protocol::streams::Interval;
use crate::protocol::streams::{stream, Schedule, StreamDef};

/// A streamed message (AppWind is the pair of NAMED_VALUE_FLOATs AppWndSpd and AppWndDir,
/// which go out with every WIND as `AP_WindVane::send_wind` sends them, never on their own).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    /// HEARTBEAT (0).
    Heartbeat,
    /// SYS_STATUS (1).
    SysStatus,
    /// SYSTEM_TIME (2).
    SystemTime,
    /// GPS_RAW_INT (24).
    GpsRawInt,
    /// ATTITUDE (30).
    Attitude,
    /// LOCAL_POSITION_NED (32).
    LocalPositionNed,
    /// GLOBAL_POSITION_INT (33).
    GlobalPositionInt,
    /// SERVO_OUTPUT_RAW (36).
    ServoOutputRaw,
    /// WIND (ardupilotmega 168): true wind, direction it comes from.
    Wind,
    /// NAMED_VALUE_FLOAT (251) AppWndSpd and AppWndDir: apparent wind, as ArduPilot's vane;
    /// not scheduled (not in [`Stream::ALL`]): ArduPilot has no interval for message 251.
    AppWind,
}

use MavDataStream::{
    MAV_DATA_STREAM_EXTENDED_STATUS as EXT_STAT, MAV_DATA_STREAM_EXTRA1 as EXTRA1,
    MAV_DATA_STREAM_EXTRA3 as EXTRA3, MAV_DATA_STREAM_POSITION as POSITION,
    MAV_DATA_STREAM_RC_CHANNELS as RC_CHAN,
};

/// The physics face's streams, in [`Stream::ALL`]'s order (a batch due at one instant goes out
/// in this order), with their defaults and ArduPilot Rover's groups (HEARTBEAT: none).
pub const STREAMS: &[StreamDef] = &[
    stream::<HEARTBEAT_DATA>(Some(1000), None),
    stream::<SYS_STATUS_DATA>(Some(1000), Some(EXT_STAT)),
    stream::<SYSTEM_TIME_DATA>(Some(1000), Some(EXTRA3)),
    stream::<GPS_RAW_INT_DATA>(Some(200), Some(EXT_STAT)),
    stream::<ATTITUDE_DATA>(Some(100), Some(EXTRA1)),
    stream::<LOCAL_POSITION_NED_DATA>(Some(200), Some(POSITION)),
    stream::<GLOBAL_POSITION_INT_DATA>(Some(200), Some(POSITION)),
    stream::<SERVO_OUTPUT_RAW_DATA>(Some(200), Some(RC_CHAN)),
    stream::<WIND_DATA>(Some(500), Some(EXTRA3)),
];

impl Stream {
    /// Every scheduled stream, in the order a batch due at one instant is sent.
    pub const ALL: [Stream; 9] = [
        Stream::Heartbeat,
        Stream::SysStatus,
        Stream::SystemTime,
        Stream::GpsRawInt,
        Stream::Attitude,
        Stream::LocalPositionNed,
        Stream::GlobalPositionInt,
        Stream::ServoOutputRaw,
        Stream::Wind,
    ];

    /// The MAVLink message id.
    pub fn message_id(self) -> u32 {
        match self {
            Stream::Heartbeat => HEARTBEAT_DATA::ID,
            Stream::SysStatus => SYS_STATUS_DATA::ID,
            Stream::SystemTime => SYSTEM_TIME_DATA::ID,
            Stream::GpsRawInt => GPS_RAW_INT_DATA::ID,
            Stream::Attitude => ATTITUDE_DATA::ID,
            Stream::LocalPositionNed => LOCAL_POSITION_NED_DATA::ID,
            Stream::GlobalPositionInt => GLOBAL_POSITION_INT_DATA::ID,
            Stream::ServoOutputRaw => SERVO_OUTPUT_RAW_DATA::ID,
            Stream::Wind => WIND_DATA::ID,
            Stream::AppWind => NAMED_VALUE_FLOAT_DATA::ID,
        }
    }

    /// The stream sending message `id`, if any.
    pub fn from_message_id(id: u32) -> Option<Stream> {
        Stream::ALL.into_iter().find(|s| s.message_id() == id)
    }

    /// The id whose schedule the stream follows: AppWind rides on WIND's.
    fn scheduled_id(self) -> u32 {
        match self {
            Stream::AppWind => WIND_DATA::ID,
            s => s.message_id(),
        }
    }
}

/// The physics face's schedule, by [`Stream`]: a thin wrapper of [`Schedule`] over
/// [`STREAMS`].
#[derive(Debug, Clone)]
pub struct Streams {
    schedule: Schedule,
}

impl Default for Streams {
    fn default() -> Self {
        Self::new()
    }
}

impl Streams {
    /// Every stream at its default interval, first due one interval after boot.
    pub fn new() -> Self {
        Self::booted_at(0)
    }

    /// Every stream at its default interval, first due one interval after a boot at `boot_us`
    /// (simulated time): what a flight controller restarts with.
    pub fn booted_at(boot_us: u64) -> Self {
        Streams {
            schedule: Schedule::new(STREAMS, boot_us),
        }
    }

    /// The schedule by message id, for the protocol's rules (SET_MESSAGE_INTERVAL,
    /// REQUEST_DATA_STREAM, GET_MESSAGE_INTERVAL).
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// The same, to change.
    pub fn schedule_mut(&mut self) -> &mut Schedule {
        &mut self.schedule
    }

    /// The interval in force, us; `None` when disabled.
    pub fn interval_us(&self, stream: Stream) -> Option<u64> {
        self.schedule.interval_us(stream.scheduled_id())
    }

    /// Changes a stream's interval at time `now_us`; the next one goes out an interval later.
    pub fn set(&mut self, stream: Stream, interval: Interval, now_us: u64) {
        self.schedule.set(stream.scheduled_id(), interval, now_us);
    }

    /// The streams due at `now_us`.
    pub fn due(&mut self, now_us: u64) -> Vec<Stream> {
        let due = self.schedule.due(now_us);
        due.into_iter()
            .filter_map(Stream::from_message_id)
            .collect()
    }

    /// The enabled streams, for a snapshot to a newly connected peer.
    pub fn enabled(&self) -> Vec<Stream> {
        let enabled = self.schedule.enabled();
        enabled
            .into_iter()
            .filter_map(Stream::from_message_id)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(streams: &mut Streams, s: Stream, seconds: u64) -> usize {
        let step = 20_000;
        (1..=seconds * 1_000_000 / step)
            .map(|k| streams.due(k * step))
            .filter(|d| d.contains(&s))
            .count()
    }

    #[test]
    fn defaults_and_ids() {
        let mut st = Streams::new();
        assert_eq!(count(&mut st, Stream::Attitude, 10), 100);
        let mut st = Streams::new();
        assert_eq!(count(&mut st, Stream::Heartbeat, 10), 10);
        assert_eq!(Stream::from_message_id(168), Some(Stream::Wind));
        assert_eq!(Stream::from_message_id(74), None);
        assert_eq!(Stream::from_message_id(251), None, "no interval of its own");
    }

    #[test]
    fn the_table_is_the_enums_order() {
        let ids: Vec<u32> = STREAMS.iter().map(|s| s.id).collect();
        let all: Vec<u32> = Stream::ALL.iter().map(|s| s.message_id()).collect();
        assert_eq!(ids, all);
    }

    #[test]
    fn a_reboot_restores_the_defaults_from_the_boot() {
        let st = Streams::booted_at(7_000_000);
        let mut fresh = st.clone();
        assert!(fresh.due(7_000_000).is_empty());
        assert!(fresh.due(7_100_000).contains(&Stream::Attitude));
        assert_eq!(st.interval_us(Stream::Wind), Some(500_000));
    }

    #[test]
    fn intervals_change_disable_and_restore() {
        let mut st = Streams::new();
        st.set(Stream::Attitude, Interval::Every(50_000), 0);
        assert_eq!(count(&mut st, Stream::Attitude, 10), 200);
        st.set(Stream::Attitude, Interval::Disabled, 0);
        assert_eq!(count(&mut st, Stream::Attitude, 10), 0);
        st.set(Stream::Attitude, Interval::Default, 0);
        assert_eq!(st.interval_us(Stream::Attitude), Some(100_000));
        // Faster than the integration step: once per step, never a burst.
        st.set(Stream::Attitude, Interval::Every(1_000), 0);
        assert_eq!(count(&mut st, Stream::Attitude, 1), 50);
    }

    #[test]
    fn data_stream_groups_follow_rover() {
        let mut st = Streams::new();
        st.schedule_mut()
            .request_data_stream(MavDataStream::MAV_DATA_STREAM_POSITION, 20, true, 0);
        assert_eq!(st.interval_us(Stream::GlobalPositionInt), Some(50_000));
        assert_eq!(st.interval_us(Stream::LocalPositionNed), Some(50_000));
        assert_eq!(st.interval_us(Stream::Attitude), Some(100_000));
        st.schedule_mut()
            .request_data_stream(MavDataStream::MAV_DATA_STREAM_ALL, 0, true, 0);
        assert_eq!(st.enabled(), vec![Stream::Heartbeat]);
    }
}
