//! Which messages the companion streams to ground stations and how often, on the vehicle's
//! clock (so rates hold in lockstep too): a default interval per message id, changed by
//! MAV_CMD_SET_MESSAGE_INTERVAL (-1 disables, 0 restores the default) or REQUEST_DATA_STREAM.
//! HEARTBEAT is not here: it goes at 1 Hz of wall time, so a GCS sees the vehicle even while
//! the boat's own data has stopped.

use std::collections::BTreeMap;

/// The streamed messages: (message id, name, default interval in ms).
pub const STREAMS: &[(u32, &str, u64)] = &[
    (1, "SYS_STATUS", 1000),
    (30, "ATTITUDE", 250),
    (33, "GLOBAL_POSITION_INT", 500),
    (36, "SERVO_OUTPUT_RAW", 1000),
    (42, "MISSION_CURRENT", 1000),
    (62, "NAV_CONTROLLER_OUTPUT", 500),
    (74, "VFR_HUD", 500),
    (168, "WIND", 1000),
    (251, "NAMED_VALUE_FLOAT", 1000),
];

/// The interval table and the next due time of each stream.
#[derive(Debug, Clone)]
pub struct Schedule {
    /// Message id -> (interval ms, None = disabled; next due ms).
    entries: BTreeMap<u32, (Option<u64>, u64)>,
}

impl Default for Schedule {
    fn default() -> Self {
        Schedule {
            entries: STREAMS
                .iter()
                .map(|&(id, _, ms)| (id, (Some(ms), 0)))
                .collect(),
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
        let Some(default) = STREAMS.iter().find(|s| s.0 == id).map(|s| s.2) else {
            return false;
        };
        let interval = match interval_us {
            -1 => None,
            0 => Some(default),
            us if us > 0 => Some((us as u64 / 1000).max(10)),
            _ => return false,
        };
        self.entries.insert(id, (interval, now_ms));
        true
    }

    /// Sets every stream to `rate_hz` (0 disables) — REQUEST_DATA_STREAM with MAV_DATA_STREAM_ALL.
    pub fn set_all(&mut self, rate_hz: u16, now_ms: u64) {
        for e in self.entries.values_mut() {
            *e = (
                if rate_hz == 0 {
                    None
                } else {
                    Some((1000 / u64::from(rate_hz)).max(10))
                },
                now_ms,
            );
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
        s.set_all(2, 0);
        assert_eq!(s.interval_ms(33), Some(500));
    }
}
