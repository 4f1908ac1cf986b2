//! The one telemetry stream scheduler of every MAVLink face here (the flight controller's links,
//! the boat physics' own face): a table of streamed messages, each with its default interval
//! and the REQUEST_DATA_STREAM group ArduPilot Rover puts it in, and a [`Schedule`] over it
//! that keeps ArduPilot's rules, measured on its Rover SITL (ArduRover 4.7.0-dev, SCHED_LOOP_RATE
//! 50) and read in `libraries/GCS_MAVLink/GCS_Common.cpp`:
//!
//! - MAV_CMD_SET_MESSAGE_INTERVAL (`GCS_MAVLINK::set_message_interval`): -1 disables, 0 restores
//!   the default, other negatives are DENIED, else whole milliseconds (below 1 ms: 1 ms; above
//!   60 s: 60 s); an interval the main loop cannot keep (below [`MIN_INTERVAL_MS`]) is DENIED
//!   with ArduPilot's "too fast" text, a message it has no `ap_message` for is DENIED (with its
//!   SITL text for those in [`outputs::NO_AP_MESSAGE`]).
//! - REQUEST_DATA_STREAM (`GCS_MAVLINK::handle_request_data_stream`): the group's messages (every
//!   group's for MAV_DATA_STREAM_ALL) at 1000 / rate ms, 0 stopping them, capped silently at the
//!   minimum; the rate becomes the group's default, which a later SET_MESSAGE_INTERVAL 0 restores.
//! - MAV_CMD_GET_MESSAGE_INTERVAL (`handle_command_get_message_interval`): the interval in force,
//!   -1 when not streaming, 0 and FAILED for a message it has no stream for.
//! - Due times (`GCS_MAVLINK::update_send`): each message one interval after the last, on its own
//!   phase, but never catching up more than one interval after a gap.
//!
//! Times are whole microseconds of the caller's clock (the vehicle's), so a lockstep schedule
//! repeats exactly. Each role passes its own table.

// REQUEST_DATA_STREAM's MAV_DATA_STREAM is deprecated in the spec but still what QGC,
// Mission Planner, MAVProxy and pymavlink send to ArduPilot.
#![allow(deprecated)]

use mavlink::dialects::ardupilotmega::{
    MavDataStream, MavMessage, MavResult, MESSAGE_INTERVAL_DATA,
};
use mavlink::MessageData;

use super::outputs;

/// One streamed message of a role's table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamDef {
    /// Message id.
    pub id: u32,
    /// Message name.
    pub name: &'static str,
    /// Default interval, us; None: sent only once asked for.
    pub default_us: Option<u64>,
    /// The REQUEST_DATA_STREAM group it belongs to in ArduPilot Rover (`all_stream_entries` in
    /// Rover/GCS_Mavlink.cpp); None: no group, only SET_MESSAGE_INTERVAL changes it.
    pub group: Option<MavDataStream>,
}

/// The entry of message `M` (its id and name are the `mavlink` crate's) at `default_ms`.
pub const fn stream<M: MessageData>(
    default_ms: Option<u64>,
    group: Option<MavDataStream>,
) -> StreamDef {
    StreamDef {
        id: M::ID,
        name: M::NAME,
        default_us: match default_ms {
            Some(ms) => Some(ms * 1000),
            None => None,
        },
        group,
    }
}

/// ArduPilot Rover's main loop rate, Hz (SCHED_LOOP_RATE's default, 50 on its SITL).
pub const LOOP_RATE_HZ: u64 = 50;

/// The shortest interval ArduPilot streams at, ms: 80 % of the main loop rate
/// (`GCS_MAVLINK::cap_message_interval`: `interval_ms * 800 < loop_period_us` is too fast).
pub const MIN_INTERVAL_MS: u64 = 1_000_000 / LOOP_RATE_HZ / 800;

/// ArduPilot's longest interval, ms (SET_MESSAGE_INTERVAL and stream rates alike).
pub const MAX_INTERVAL_MS: u64 = 60_000;

/// How often a stream goes out, as the rules below set it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interval {
    /// The stream's default (its group's rate once REQUEST_DATA_STREAM has set one).
    Default,
    /// Not at all.
    Disabled,
    /// Every this many microseconds.
    Every(u64),
}

/// One stream's interval in force (None: disabled) and its next due time, us.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Entry {
    interval_us: Option<u64>,
    next_due_us: u64,
}

/// The interval table and the next due time of each stream of one link.
#[derive(Debug, Clone)]
pub struct Schedule {
    table: &'static [StreamDef],
    entries: Vec<Entry>,
    /// The interval of each group REQUEST_DATA_STREAM has set, ms (0: stopped): ArduPilot's
    /// default for the group's messages from then on (its SRn_ parameters).
    group_ms: Vec<(MavDataStream, u64)>,
}

impl Schedule {
    /// Every stream of `table` at its default interval, first due one interval after a boot at
    /// `boot_us` (ArduPilot starts each interval when it is set).
    pub fn new(table: &'static [StreamDef], boot_us: u64) -> Self {
        let entries = table
            .iter()
            .map(|s| Entry {
                interval_us: s.default_us,
                next_due_us: boot_us.saturating_add(s.default_us.unwrap_or(0)),
            })
            .collect();
        Schedule {
            table,
            entries,
            group_ms: Vec::new(),
        }
    }

    /// The table this schedule runs over.
    pub fn table(&self) -> &'static [StreamDef] {
        self.table
    }

    fn index(&self, id: u32) -> Option<usize> {
        self.table.iter().position(|s| s.id == id)
    }

    /// True when `id` is a message this schedule streams.
    pub fn streams(&self, id: u32) -> bool {
        self.index(id).is_some()
    }

    /// Interval of `id` in force, us (None when disabled or not streamed).
    pub fn interval_us(&self, id: u32) -> Option<u64> {
        self.index(id).and_then(|i| self.entries[i].interval_us)
    }

    /// The default of stream `i` now: its group's rate once REQUEST_DATA_STREAM set one (as
    /// ArduPilot's `get_default_interval_for_ap_message` reads the group's SRn_ rate), else
    /// the table's.
    fn default_us(&self, i: usize) -> Option<u64> {
        let def = &self.table[i];
        let set = def
            .group
            .and_then(|g| self.group_ms.iter().find(|(own, _)| *own == g));
        match set {
            Some(&(_, 0)) => None,
            Some(&(_, ms)) => Some(ms * 1000),
            None => def.default_us,
        }
    }

    /// Sets stream `id`'s interval at `now_us`, its next one an interval later; false when
    /// `id` is not streamed. The primitive the rules below apply (no limits of its own).
    pub fn set(&mut self, id: u32, interval: Interval, now_us: u64) -> bool {
        let Some(i) = self.index(id) else {
            return false;
        };
        let us = match interval {
            Interval::Default => self.default_us(i),
            Interval::Disabled => None,
            Interval::Every(us) => Some(us.max(1)),
        };
        self.entries[i] = Entry {
            interval_us: us,
            next_due_us: now_us.saturating_add(us.unwrap_or(0)),
        };
        true
    }

    /// MAV_CMD_SET_MESSAGE_INTERVAL for `id` at `interval_us` (the command's param 2 as
    /// ArduPilot's `(int32_t)` cast reads it), at `now_us`: the ACK's result and any STATUSTEXT
    /// ArduPilot sends with it.
    pub fn set_message_interval(
        &mut self,
        id: u32,
        interval_us: i32,
        now_us: u64,
    ) -> (MavResult, Option<String>) {
        use MavResult::*;
        if let Some(text) = outputs::no_ap_message_text(id) {
            return (MAV_RESULT_DENIED, Some(text));
        }
        if !self.streams(id) {
            return (MAV_RESULT_DENIED, None);
        }
        let interval = match interval_us {
            0 => Interval::Default,
            -1 => Interval::Disabled,
            us if us < 0 => return (MAV_RESULT_DENIED, None),
            // ArduPilot keeps whole milliseconds: below one is one, not zero (disabled).
            us => {
                let ms = (u64::from(us.unsigned_abs()) / 1000).clamp(1, MAX_INTERVAL_MS);
                if ms < MIN_INTERVAL_MS {
                    return (MAV_RESULT_DENIED, Some(too_fast_text(id)));
                }
                Interval::Every(ms * 1000)
            }
        };
        self.set(id, interval, now_us);
        (MAV_RESULT_ACCEPTED, None)
    }

    /// REQUEST_DATA_STREAM `group` at `rate_hz` (`start` false stops it) at `now_us`, as
    /// ArduPilot's `handle_request_data_stream`: every message of the group (of every group for
    /// MAV_DATA_STREAM_ALL) at the group's new interval; messages in no group keep theirs, and
    /// a group with none of this table's messages changes nothing but its rate.
    pub fn request_data_stream(
        &mut self,
        group: MavDataStream,
        rate_hz: u16,
        start: bool,
        now_us: u64,
    ) {
        let ms = stream_interval_ms(if start { rate_hz } else { 0 });
        let groups: Vec<MavDataStream> = match group {
            MavDataStream::MAV_DATA_STREAM_ALL => ALL_GROUPS.to_vec(),
            g => vec![g],
        };
        for g in groups {
            match self.group_ms.iter_mut().find(|(own, _)| *own == g) {
                Some(entry) => entry.1 = ms,
                None => self.group_ms.push((g, ms)),
            }
            for i in 0..self.table.len() {
                if self.table[i].group == Some(g) {
                    self.entries[i] = Entry {
                        interval_us: (ms > 0).then_some(ms * 1000),
                        next_due_us: now_us.saturating_add(ms * 1000),
                    };
                }
            }
        }
    }

    /// MAV_CMD_GET_MESSAGE_INTERVAL for `id`: the ACK's result and the MESSAGE_INTERVAL reply
    /// (which ArduPilot sends before the ACK). A message this table does not stream is "not
    /// available" (0) and FAILED, as ArduPilot answers for a message it has no stream for; one
    /// disabled is -1.
    pub fn message_interval(&self, id: u32) -> (MavResult, MavMessage) {
        let reply = |interval_us: i32| {
            MavMessage::MESSAGE_INTERVAL(MESSAGE_INTERVAL_DATA {
                interval_us,
                // The reply's field is 16 bits; ArduPilot sends the id cut to them.
                message_id: id as u16,
            })
        };
        if id > u32::from(u16::MAX) || !self.streams(id) {
            return (MavResult::MAV_RESULT_FAILED, reply(0));
        }
        let us = self
            .interval_us(id)
            .map_or(-1, |us| i32::try_from(us).unwrap_or(i32::MAX));
        (MavResult::MAV_RESULT_ACCEPTED, reply(us))
    }

    /// The message ids due at `now_us`, in table order, each then due one interval after its
    /// last (ArduPilot's rule: keep the phase, but after a gap of more than one interval start
    /// again from now rather than send a burst).
    pub fn due(&mut self, now_us: u64) -> Vec<u32> {
        let mut out = Vec::new();
        for (def, e) in self.table.iter().zip(self.entries.iter_mut()) {
            let Some(us) = e.interval_us else { continue };
            if now_us < e.next_due_us {
                continue;
            }
            out.push(def.id);
            e.next_due_us = if now_us - e.next_due_us > us {
                now_us + us
            } else {
                e.next_due_us + us
            };
        }
        out
    }

    /// The enabled streams' ids, in table order (a snapshot for a newly connected peer).
    pub fn enabled(&self) -> Vec<u32> {
        self.table
            .iter()
            .zip(&self.entries)
            .filter(|(_, e)| e.interval_us.is_some())
            .map(|(s, _)| s.id)
            .collect()
    }
}

/// The groups MAV_DATA_STREAM_ALL sets (ArduPilot's streams but STREAM_PARAMS, which it keeps).
const ALL_GROUPS: [MavDataStream; 8] = [
    MavDataStream::MAV_DATA_STREAM_RAW_SENSORS,
    MavDataStream::MAV_DATA_STREAM_EXTENDED_STATUS,
    MavDataStream::MAV_DATA_STREAM_RC_CHANNELS,
    MavDataStream::MAV_DATA_STREAM_RAW_CONTROLLER,
    MavDataStream::MAV_DATA_STREAM_POSITION,
    MavDataStream::MAV_DATA_STREAM_EXTRA1,
    MavDataStream::MAV_DATA_STREAM_EXTRA2,
    MavDataStream::MAV_DATA_STREAM_EXTRA3,
];

/// A stream rate's interval, ms, 0 stopping the stream, as ArduPilot computes it: the rate is
/// its int16 SRn_ parameter (so 32768 Hz and up are negative), the interval `1000 / rate` in C's
/// integer arithmetic (0 above 1000 Hz: stopped; a negative one, as uint32, past the 60 s cap),
/// then capped at the main loop's [`MIN_INTERVAL_MS`].
fn stream_interval_ms(rate_hz: u16) -> u64 {
    let rate = i32::from(rate_hz as i16);
    if rate == 0 {
        return 0;
    }
    let ms = match 1000 / rate {
        0 => return 0,
        ms if ms < 0 => MAX_INTERVAL_MS,
        ms => u64::from(ms.unsigned_abs()).min(MAX_INTERVAL_MS),
    };
    ms.max(MIN_INTERVAL_MS)
}

/// ArduPilot's text for an interval its main loop cannot keep (it sends it in two STATUSTEXT
/// chunks; a one-chunk sender keeps the first 50 bytes).
pub fn too_fast_text(id: u32) -> String {
    format!("Requested rate for message ID {id} too fast. Increase SCHED_LOOP_RATE")
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::{
        ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA, HEARTBEAT_DATA, HOME_POSITION_DATA, WIND_DATA,
    };
    use MavDataStream::*;

    const TABLE: &[StreamDef] = &[
        stream::<HEARTBEAT_DATA>(Some(1000), None),
        stream::<ATTITUDE_DATA>(Some(100), Some(MAV_DATA_STREAM_EXTRA1)),
        stream::<GLOBAL_POSITION_INT_DATA>(Some(200), Some(MAV_DATA_STREAM_POSITION)),
        stream::<WIND_DATA>(Some(500), Some(MAV_DATA_STREAM_EXTRA3)),
        stream::<HOME_POSITION_DATA>(None, None),
    ];
    const ATT: u32 = ATTITUDE_DATA::ID;
    const HOME: u32 = HOME_POSITION_DATA::ID;

    fn count(s: &mut Schedule, id: u32, from_us: u64, to_us: u64, step_us: u64) -> usize {
        (1..=(to_us - from_us) / step_us)
            .filter(|k| s.due(from_us + k * step_us).contains(&id))
            .count()
    }

    #[test]
    fn set_message_interval_keeps_ardupilots_limits() {
        use MavResult::*;
        let mut s = Schedule::new(TABLE, 0);
        // Measured on ArduPilot's Rover SITL (SCHED_LOOP_RATE 50): 25 ms is the fastest.
        assert_eq!(
            s.set_message_interval(ATT, 25_000, 0),
            (MAV_RESULT_ACCEPTED, None)
        );
        assert_eq!(s.interval_us(ATT), Some(25_000));
        for us in [24_999, 10_000, 1500, 500, 1] {
            let (result, text) = s.set_message_interval(ATT, us, 0);
            assert_eq!(result, MAV_RESULT_DENIED, "{us}");
            assert_eq!(
                text.as_deref(),
                Some("Requested rate for message ID 30 too fast. Increase SCHED_LOOP_RATE")
            );
            assert_eq!(s.interval_us(ATT), Some(25_000), "left as it was");
        }
        // Whole milliseconds, at most 60 s; other negatives than -1 are refused.
        s.set_message_interval(ATT, 142_857, 0);
        assert_eq!(s.interval_us(ATT), Some(142_000));
        s.set_message_interval(ATT, 70_000_000, 0);
        assert_eq!(s.interval_us(ATT), Some(60_000_000));
        assert_eq!(
            s.set_message_interval(ATT, -2, 0),
            (MAV_RESULT_DENIED, None)
        );
        assert_eq!(s.set_message_interval(ATT, -1, 0).0, MAV_RESULT_ACCEPTED);
        assert_eq!(s.interval_us(ATT), None);
        assert_eq!(s.set_message_interval(ATT, 0, 0).0, MAV_RESULT_ACCEPTED);
        assert_eq!(s.interval_us(ATT), Some(100_000));
        // Not in the table: DENIED; no ap_message at all: DENIED with ArduPilot's SITL text.
        assert_eq!(
            s.set_message_interval(74, 100_000, 0),
            (MAV_RESULT_DENIED, None)
        );
        let (result, text) = s.set_message_interval(251, 0, 0);
        assert_eq!(result, MAV_RESULT_DENIED);
        assert_eq!(text.as_deref(), Some("No ap_message for mavlink id (251)"));
        // HOME_POSITION has no default: 0 is "not streamed" again.
        s.set_message_interval(HOME, 2_000_000, 0);
        assert_eq!(s.interval_us(HOME), Some(2_000_000));
        s.set_message_interval(HOME, 0, 0);
        assert_eq!(s.interval_us(HOME), None);
    }

    #[test]
    fn request_data_stream_follows_ardupilots_arithmetic() {
        let mut s = Schedule::new(TABLE, 0);
        let rds = |s: &mut Schedule, hz, start| {
            s.request_data_stream(MAV_DATA_STREAM_EXTRA1, hz, start, 0);
            s.interval_us(ATT)
        };
        // As measured on ArduPilot's SITL: 4 Hz 250 ms, 7 Hz 142 ms (integer ms), 100 Hz
        // capped at 25 ms, above 1000 Hz (and as int16 negative) stopped, start 0 stopped.
        assert_eq!(rds(&mut s, 4, true), Some(250_000));
        assert_eq!(rds(&mut s, 7, true), Some(142_000));
        assert_eq!(rds(&mut s, 100, true), Some(25_000));
        assert_eq!(rds(&mut s, 2000, true), None);
        assert_eq!(rds(&mut s, 40_000, true), None);
        assert_eq!(rds(&mut s, 5, false), None);
        assert_eq!(
            rds(&mut s, u16::MAX, true),
            Some(60_000_000),
            "-1 Hz, as uint32"
        );
        assert_eq!(s.interval_us(GLOBAL_POSITION_INT_DATA::ID), Some(200_000));
        // ALL: every group, nothing in none.
        s.set_message_interval(HOME, 2_000_000, 0);
        s.request_data_stream(MAV_DATA_STREAM_ALL, 2, true, 0);
        assert_eq!(s.interval_us(GLOBAL_POSITION_INT_DATA::ID), Some(500_000));
        assert_eq!(s.interval_us(WIND_DATA::ID), Some(500_000));
        assert_eq!(s.interval_us(HOME), Some(2_000_000), "in no group");
        assert_eq!(
            s.interval_us(HEARTBEAT_DATA::ID),
            Some(1_000_000),
            "in no group"
        );
    }

    #[test]
    fn the_default_is_the_groups_rate_once_requested() {
        // ArduPilot's SITL: after REQUEST_DATA_STREAM ALL 0, SET_MESSAGE_INTERVAL ATTITUDE 0
        // leaves it disabled (its default is its group's rate, SR0_EXTRA1, now 0).
        let mut s = Schedule::new(TABLE, 0);
        s.request_data_stream(MAV_DATA_STREAM_ALL, 0, false, 0);
        assert_eq!(s.enabled(), vec![HEARTBEAT_DATA::ID]);
        s.set_message_interval(ATT, 0, 0);
        assert_eq!(s.interval_us(ATT), None);
        s.request_data_stream(MAV_DATA_STREAM_EXTRA1, 5, true, 0);
        s.set_message_interval(ATT, 40_000, 0);
        s.set_message_interval(ATT, 0, 0);
        assert_eq!(s.interval_us(ATT), Some(200_000), "EXTRA1's 5 Hz");
        // The heartbeat, in no group, keeps its own default.
        s.set_message_interval(HEARTBEAT_DATA::ID, -1, 0);
        s.set_message_interval(HEARTBEAT_DATA::ID, 0, 0);
        assert_eq!(s.interval_us(HEARTBEAT_DATA::ID), Some(1_000_000));
    }

    #[test]
    fn get_message_interval_answers_as_ardupilot() {
        let mut s = Schedule::new(TABLE, 0);
        let get = |s: &Schedule, id| match s.message_interval(id) {
            (r, MavMessage::MESSAGE_INTERVAL(m)) => (r, m.message_id, m.interval_us),
            (r, other) => panic!("{r:?} {other:?}"),
        };
        use MavResult::*;
        assert_eq!(get(&s, ATT), (MAV_RESULT_ACCEPTED, 30, 100_000));
        assert_eq!(
            get(&s, HOME),
            (MAV_RESULT_ACCEPTED, 242, -1),
            "not streaming"
        );
        assert_eq!(get(&s, 251), (MAV_RESULT_FAILED, 251, 0), "not available");
        assert_eq!(
            get(&s, 99_999),
            (MAV_RESULT_FAILED, 34_463, 0),
            "cut to 16 bits"
        );
        s.set_message_interval(ATT, -1, 0);
        assert_eq!(get(&s, ATT), (MAV_RESULT_ACCEPTED, 30, -1));
    }

    #[test]
    fn due_times_keep_the_phase_and_never_burst() {
        let mut s = Schedule::new(TABLE, 1_000_000);
        assert!(s.due(1_000_000).is_empty(), "first one interval after boot");
        assert_eq!(count(&mut s, ATT, 1_000_000, 11_000_000, 20_000), 100);
        // Set at 11.01 s: the next one 25 ms later, then every 25 ms on 20 ms steps (never two
        // in one step), 40 a second.
        s.set_message_interval(ATT, 25_000, 11_010_000);
        assert!(!s.due(11_020_000).contains(&ATT));
        assert!(s.due(11_040_000).contains(&ATT));
        assert_eq!(count(&mut s, ATT, 11_040_000, 12_040_000, 20_000), 40);
        // A gap of seconds: one message, then the interval from there.
        assert!(s.due(20_000_000).contains(&ATT));
        assert!(!s.due(20_020_000).contains(&ATT));
        assert!(s.due(20_040_000).contains(&ATT));
        // The same requests give the same due times, to the microsecond.
        let run = || {
            let mut s = Schedule::new(TABLE, 0);
            s.request_data_stream(MAV_DATA_STREAM_EXTRA1, 7, true, 130_000);
            (1..500).map(|k| s.due(k * 20_000)).collect::<Vec<_>>()
        };
        assert_eq!(run(), run());
    }

    #[test]
    fn the_minimum_is_rovers_loop_rate() {
        assert_eq!(MIN_INTERVAL_MS, 25);
    }
}
