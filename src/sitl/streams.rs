//! The telemetry the emulator streams and how often, on simulated time: a default interval per
//! message, changed by MAV_CMD_SET_MESSAGE_INTERVAL (-1 disables, 0 restores the default) or by
//! the legacy REQUEST_DATA_STREAM groups of ArduPilot Rover. Due times are whole microseconds,
//! so schedules repeat exactly; a message goes out at most once per integration step.

// REQUEST_DATA_STREAM is deprecated in the spec but still what MAVProxy and pymavlink send.
#![allow(deprecated)]

use mavlink::dialects::ardupilotmega::MavDataStream;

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

/// How often a stream goes out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interval {
    /// The stream's default.
    Default,
    /// Not at all.
    Disabled,
    /// Every this many microseconds.
    Every(u64),
}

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
            Stream::Heartbeat => 0,
            Stream::SysStatus => 1,
            Stream::SystemTime => 2,
            Stream::GpsRawInt => 24,
            Stream::Attitude => 30,
            Stream::LocalPositionNed => 32,
            Stream::GlobalPositionInt => 33,
            Stream::ServoOutputRaw => 36,
            Stream::Wind => 168,
            Stream::AppWind => 251,
        }
    }

    /// The stream sending message `id`, if any.
    pub fn from_message_id(id: u32) -> Option<Stream> {
        Stream::ALL.into_iter().find(|s| s.message_id() == id)
    }

    /// The default interval, us.
    pub fn default_interval_us(self) -> u64 {
        let hz = match self {
            Stream::Heartbeat | Stream::SysStatus | Stream::SystemTime => 1,
            Stream::Wind | Stream::AppWind => 2,
            Stream::GpsRawInt
            | Stream::LocalPositionNed
            | Stream::GlobalPositionInt
            | Stream::ServoOutputRaw => 5,
            Stream::Attitude => 10,
        };
        1_000_000 / hz
    }

    /// The REQUEST_DATA_STREAM group that carries it, as in ArduPilot Rover (HEARTBEAT: none).
    pub fn data_stream(self) -> Option<MavDataStream> {
        use MavDataStream::*;
        match self {
            Stream::Heartbeat => None,
            Stream::SysStatus | Stream::GpsRawInt => Some(MAV_DATA_STREAM_EXTENDED_STATUS),
            Stream::ServoOutputRaw => Some(MAV_DATA_STREAM_RC_CHANNELS),
            Stream::LocalPositionNed | Stream::GlobalPositionInt => Some(MAV_DATA_STREAM_POSITION),
            Stream::Attitude => Some(MAV_DATA_STREAM_EXTRA1),
            Stream::SystemTime | Stream::Wind | Stream::AppWind => Some(MAV_DATA_STREAM_EXTRA3),
        }
    }

    fn index(self) -> usize {
        // AppWind rides on WIND's schedule.
        let s = if self == Stream::AppWind {
            Stream::Wind
        } else {
            self
        };
        Stream::ALL.iter().position(|&x| x == s).unwrap_or(0)
    }
}

/// The stream-rate table and the next due time of each stream.
#[derive(Debug, Clone)]
pub struct Streams {
    interval_us: [Option<u64>; Stream::ALL.len()],
    next_due_us: [u64; Stream::ALL.len()],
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
        let interval_us = Stream::ALL.map(|s| Some(s.default_interval_us()));
        let next_due_us = Stream::ALL.map(|s| boot_us + s.default_interval_us());
        Streams {
            interval_us,
            next_due_us,
        }
    }

    /// The interval in force, us; `None` when disabled.
    pub fn interval_us(&self, stream: Stream) -> Option<u64> {
        self.interval_us[stream.index()]
    }

    /// Changes a stream's interval at time `now_us`; the next one goes out an interval later.
    pub fn set(&mut self, stream: Stream, interval: Interval, now_us: u64) {
        let us = match interval {
            Interval::Default => Some(stream.default_interval_us()),
            Interval::Disabled => None,
            Interval::Every(us) => Some(us.max(1)),
        };
        let i = stream.index();
        self.interval_us[i] = us;
        if let Some(us) = us {
            self.next_due_us[i] = now_us.saturating_add(us);
        }
    }

    /// Applies REQUEST_DATA_STREAM: `rate_hz` 0 or `start` false stops the group.
    pub fn request_data_stream(
        &mut self,
        group: MavDataStream,
        rate_hz: u16,
        start: bool,
        now_us: u64,
    ) {
        let interval = if start && rate_hz > 0 {
            Interval::Every(1_000_000 / u64::from(rate_hz))
        } else {
            Interval::Disabled
        };
        for s in Stream::ALL {
            let Some(g) = s.data_stream() else { continue };
            if group == MavDataStream::MAV_DATA_STREAM_ALL || g == group {
                self.set(s, interval, now_us);
            }
        }
    }

    /// The streams due at `now_us`, each rescheduled on its own grid (missed slots skipped).
    pub fn due(&mut self, now_us: u64) -> Vec<Stream> {
        let mut out = Vec::new();
        for s in Stream::ALL {
            let i = s.index();
            let Some(us) = self.interval_us[i] else {
                continue;
            };
            if self.next_due_us[i] <= now_us {
                out.push(s);
                let behind = (now_us - self.next_due_us[i]) / us + 1;
                self.next_due_us[i] += behind * us;
            }
        }
        out
    }

    /// The enabled streams, for a snapshot to a newly connected peer.
    pub fn enabled(&self) -> Vec<Stream> {
        Stream::ALL
            .into_iter()
            .filter(|s| self.interval_us(*s).is_some())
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
        st.request_data_stream(MavDataStream::MAV_DATA_STREAM_POSITION, 20, true, 0);
        assert_eq!(st.interval_us(Stream::GlobalPositionInt), Some(50_000));
        assert_eq!(st.interval_us(Stream::LocalPositionNed), Some(50_000));
        assert_eq!(st.interval_us(Stream::Attitude), Some(100_000));
        st.request_data_stream(MavDataStream::MAV_DATA_STREAM_ALL, 0, true, 0);
        assert_eq!(st.enabled(), vec![Stream::Heartbeat]);
    }
}
