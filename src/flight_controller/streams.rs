//! Which messages the flight controller streams to ground stations and how often, on the vehicle's
//! clock (so rates hold in lockstep too): a default interval per message id, changed by
//! MAV_CMD_SET_MESSAGE_INTERVAL (-1 disables, 0 restores the default) or by REQUEST_DATA_STREAM,
//! which sets the rate of one legacy group's messages only, grouped as ArduPilot Rover groups
//! them (`all_stream_entries` in Rover/GCS_Mavlink.cpp), so that QGroundControl's seven requests
//! in a row each set their own group and the last does not set every rate.
//! HEARTBEAT is not here: it goes at 1 Hz of wall time, so a GCS sees the vehicle even while
//! the boat's own data has stopped.

// REQUEST_DATA_STREAM's MAV_DATA_STREAM is deprecated in the spec but still what QGC,
// Mission Planner and MAVProxy send to ArduPilot.
#![allow(deprecated)]

use std::collections::BTreeMap;

use mavlink::dialects::ardupilotmega::{
    MavDataStream, ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA, HOME_POSITION_DATA,
    LOCAL_POSITION_NED_DATA, MISSION_CURRENT_DATA, NAV_CONTROLLER_OUTPUT_DATA,
    SERVO_OUTPUT_RAW_DATA, SYSTEM_TIME_DATA, SYS_STATUS_DATA, VFR_HUD_DATA, WIND_DATA,
};
use mavlink::MessageData;

/// One streamed message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamDef {
    /// Message id.
    pub id: u32,
    /// Message name.
    pub name: &'static str,
    /// Default interval, ms; None: sent only once asked for.
    pub default_ms: Option<u64>,
    /// The REQUEST_DATA_STREAM group it belongs to in ArduPilot Rover (None: no group, only
    /// SET_MESSAGE_INTERVAL changes it).
    pub group: Option<MavDataStream>,
}

/// The entry of message `M`: its id and name are the `mavlink` crate's.
const fn def<M: MessageData>(default_ms: Option<u64>, group: Option<MavDataStream>) -> StreamDef {
    StreamDef {
        id: M::ID,
        name: M::NAME,
        default_ms,
        group,
    }
}

use MavDataStream::{
    MAV_DATA_STREAM_EXTENDED_STATUS as EXT_STAT, MAV_DATA_STREAM_EXTRA1 as EXTRA1,
    MAV_DATA_STREAM_EXTRA2 as EXTRA2, MAV_DATA_STREAM_EXTRA3 as EXTRA3,
    MAV_DATA_STREAM_POSITION as POSITION, MAV_DATA_STREAM_RC_CHANNELS as RC_CHAN,
};

/// The streamed messages, with ArduPilot Rover's group of each.
pub const STREAMS: &[StreamDef] = &[
    def::<SYS_STATUS_DATA>(Some(1000), Some(EXT_STAT)),
    def::<SYSTEM_TIME_DATA>(Some(1000), Some(EXTRA3)),
    def::<GPS_RAW_INT_DATA>(Some(1000), Some(EXT_STAT)),
    def::<ATTITUDE_DATA>(Some(250), Some(EXTRA1)),
    def::<GLOBAL_POSITION_INT_DATA>(Some(500), Some(POSITION)),
    def::<LOCAL_POSITION_NED_DATA>(Some(500), Some(POSITION)),
    def::<SERVO_OUTPUT_RAW_DATA>(Some(1000), Some(RC_CHAN)),
    // MSG_CURRENT_WAYPOINT.
    def::<MISSION_CURRENT_DATA>(Some(1000), Some(EXT_STAT)),
    def::<NAV_CONTROLLER_OUTPUT_DATA>(Some(500), Some(EXT_STAT)),
    def::<VFR_HUD_DATA>(Some(500), Some(EXTRA2)),
    def::<WIND_DATA>(Some(1000), Some(EXTRA3)),
    // ArduPilot sends HOME_POSITION when home is set and when asked; MSG_HOME is in no group,
    // but SET_MESSAGE_INTERVAL streams it (MAVSDK's set_rate_home, QGC's re-requests).
    def::<HOME_POSITION_DATA>(None, None),
    // No NAMED_VALUE_FLOAT stream: ArduPilot has no ap_message for it (SET_MESSAGE_INTERVAL
    // 251 is DENIED); the apparent wind pair goes out with every WIND (AP_WindVane::send_wind).
];

fn find(id: u32) -> Option<&'static StreamDef> {
    STREAMS.iter().find(|s| s.id == id)
}

/// The interval table and the next due time of each stream.
#[derive(Debug, Clone)]
pub struct Schedule {
    /// Message id -> (interval ms, None = disabled; next due ms).
    entries: BTreeMap<u32, (Option<u64>, u64)>,
}

impl Default for Schedule {
    fn default() -> Self {
        Schedule {
            entries: STREAMS.iter().map(|s| (s.id, (s.default_ms, 0))).collect(),
        }
    }
}

impl Schedule {
    /// True when `id` is a message this schedule streams.
    pub fn streams(&self, id: u32) -> bool {
        self.entries.contains_key(&id)
    }

    /// Interval of `id` in ms (None when disabled or not streamed).
    pub fn interval_ms(&self, id: u32) -> Option<u64> {
        self.entries.get(&id).and_then(|e| e.0)
    }

    /// SET_MESSAGE_INTERVAL: -1 disables, 0 restores the default, else microseconds. False when
    /// `id` is not a streamed message or the interval is invalid.
    pub fn set_interval(&mut self, id: u32, interval_us: i64, now_ms: u64) -> bool {
        let Some(default) = find(id).map(|s| s.default_ms) else {
            return false;
        };
        let interval = match interval_us {
            -1 => None,
            0 => default,
            us if us > 0 => Some((us as u64 / 1000).max(10)),
            _ => return false,
        };
        self.entries.insert(id, (interval, now_ms));
        true
    }

    /// REQUEST_DATA_STREAM: the messages of `group` (every group's for MAV_DATA_STREAM_ALL)
    /// at `rate_hz`, 0 disabling them, as ArduPilot's `handle_request_data_stream`. Messages
    /// in no group keep their interval; a group with none of this vehicle's messages (raw
    /// sensors, raw controller) or an unknown one changes nothing.
    pub fn set_group(&mut self, group: MavDataStream, rate_hz: u16, now_ms: u64) {
        let interval = (rate_hz > 0).then(|| (1000 / u64::from(rate_hz)).max(10));
        for s in STREAMS {
            let member = match (group, s.group) {
                (_, None) => false,
                (MavDataStream::MAV_DATA_STREAM_ALL, Some(_)) => true,
                (g, Some(own)) => g == own,
            };
            if member {
                self.entries.insert(s.id, (interval, now_ms));
            }
        }
    }

    /// The message ids due at `now_ms` (vehicle time), each then scheduled one interval on.
    pub fn due(&mut self, now_ms: u64) -> Vec<u32> {
        let mut out = Vec::new();
        for (id, (interval, next)) in self.entries.iter_mut() {
            if let Some(i) = *interval {
                if now_ms >= *next {
                    out.push(*id);
                    // Keep the phase, but do not try to catch up a gap of many intervals.
                    *next = if now_ms - *next > i {
                        now_ms + i
                    } else {
                        *next + i
                    };
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_hold_on_the_given_clock() {
        let mut s = Schedule::default();
        let mut count = BTreeMap::new();
        for ms in (0..10_000).step_by(50) {
            for id in s.due(ms) {
                *count.entry(id).or_insert(0) += 1;
            }
        }
        assert_eq!(count[&30], 40, "ATTITUDE at 4 Hz for 10 s");
        assert_eq!(count[&42], 10, "MISSION_CURRENT at 1 Hz");
    }

    #[test]
    fn intervals_change_disable_and_restore() {
        let mut s = Schedule::default();
        assert!(s.set_interval(30, 100_000, 0));
        assert_eq!(s.interval_ms(30), Some(100));
        assert!(s.set_interval(30, -1, 0));
        assert_eq!(s.interval_ms(30), None);
        assert!(!s.due(1000).contains(&30));
        assert!(s.set_interval(30, 0, 0));
        assert_eq!(s.interval_ms(30), Some(250));
        assert!(!s.set_interval(9999, 1000, 0), "not a streamed message");
        assert!(!s.set_interval(30, -7, 0));
        s.set_group(MavDataStream::MAV_DATA_STREAM_ALL, 2, 0);
        assert_eq!(s.interval_ms(33), Some(500));
        assert_eq!(s.interval_ms(242), None, "HOME_POSITION is in no group");
    }

    #[test]
    fn each_data_stream_group_sets_only_its_own_messages() {
        use MavDataStream::*;
        let mut s = Schedule::default();
        // Seven groups in a row, as QGroundControl asks an ArduPilot vehicle on connect; the
        // last (EXTRA3) must not set the others.
        for (group, hz) in [
            (MAV_DATA_STREAM_RAW_SENSORS, 2),
            (MAV_DATA_STREAM_EXTENDED_STATUS, 2),
            (MAV_DATA_STREAM_RC_CHANNELS, 2),
            (MAV_DATA_STREAM_POSITION, 3),
            (MAV_DATA_STREAM_EXTRA1, 10),
            (MAV_DATA_STREAM_EXTRA2, 10),
            (MAV_DATA_STREAM_EXTRA3, 3),
        ] {
            s.set_group(group, hz, 0);
        }
        let ms = |id| s.interval_ms(id);
        assert_eq!(
            (ms(1), ms(24), ms(42), ms(62)),
            (Some(500), Some(500), Some(500), Some(500))
        );
        assert_eq!(ms(36), Some(500), "RC_CHANNELS");
        assert_eq!(ms(33), Some(333), "POSITION");
        assert_eq!((ms(30), ms(74)), (Some(100), Some(100)), "EXTRA1, EXTRA2");
        assert_eq!(ms(168), Some(333), "EXTRA3");
        assert_eq!(ms(251), None, "NAMED_VALUE_FLOAT is no stream");
        assert_eq!(ms(242), None, "no group");
        s.set_group(MAV_DATA_STREAM_POSITION, 0, 0);
        assert_eq!(ms_of(&s, 33), None, "rate 0 stops the group");
        assert_eq!(ms_of(&s, 30), Some(100), "and only that group");
        assert!(s.set_interval(242, 2_000_000, 0));
        assert_eq!(ms_of(&s, 242), Some(2000), "HOME_POSITION set by interval");
        assert!(s.set_interval(242, 0, 0));
        assert_eq!(ms_of(&s, 242), None, "its default is not streamed");
    }

    fn ms_of(s: &Schedule, id: u32) -> Option<u64> {
        s.interval_ms(id)
    }
}
