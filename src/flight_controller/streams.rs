//! Which messages the flight controller streams to ground stations and how often: its table
//! ([`STREAMS`]), each message with its default interval and the REQUEST_DATA_STREAM group
//! ArduPilot Rover puts it in (`all_stream_entries` in Rover/GCS_Mavlink.cpp), so that
//! QGroundControl's seven requests in a row each set their own group and the last does not set
//! every rate. The rules (SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM, GET_MESSAGE_INTERVAL, due
//! times) are the one scheduler's, [`crate::protocol::streams::Schedule`], run on the vehicle's
//! clock so rates hold in lockstep too; each link has one ([`schedule`]).
//! HEARTBEAT is not here: it goes at 1 Hz of wall time, so a GCS sees the vehicle even while
//! the boat's own data has stopped.

// REQUEST_DATA_STREAM's MAV_DATA_STREAM is deprecated in the spec but still what QGC,
// Mission Planner and MAVProxy send to ArduPilot.
#![allow(deprecated)]

use mavlink::dialects::ardupilotmega::{
    MavDataStream, ATTITUDE_DATA, GLOBAL_POSITION_INT_DATA, GPS_RAW_INT_DATA, HOME_POSITION_DATA,
    LOCAL_POSITION_NED_DATA, MISSION_CURRENT_DATA, NAV_CONTROLLER_OUTPUT_DATA,
    SERVO_OUTPUT_RAW_DATA, SYSTEM_TIME_DATA, SYS_STATUS_DATA, VFR_HUD_DATA, WIND_DATA,
};

use crate::protocol::streams::{stream, Schedule, StreamDef};

use MavDataStream::{
    MAV_DATA_STREAM_EXTENDED_STATUS as EXT_STAT, MAV_DATA_STREAM_EXTRA1 as EXTRA1,
    MAV_DATA_STREAM_EXTRA2 as EXTRA2, MAV_DATA_STREAM_EXTRA3 as EXTRA3,
    MAV_DATA_STREAM_POSITION as POSITION, MAV_DATA_STREAM_RC_CHANNELS as RC_CHAN,
};

/// The streamed messages, with ArduPilot Rover's group of each, by message id (a batch due at
/// one instant goes out in this order).
pub const STREAMS: &[StreamDef] = &[
    stream::<SYS_STATUS_DATA>(Some(1000), Some(EXT_STAT)),
    stream::<SYSTEM_TIME_DATA>(Some(1000), Some(EXTRA3)),
    stream::<GPS_RAW_INT_DATA>(Some(1000), Some(EXT_STAT)),
    stream::<ATTITUDE_DATA>(Some(250), Some(EXTRA1)),
    stream::<LOCAL_POSITION_NED_DATA>(Some(500), Some(POSITION)),
    stream::<GLOBAL_POSITION_INT_DATA>(Some(500), Some(POSITION)),
    stream::<SERVO_OUTPUT_RAW_DATA>(Some(1000), Some(RC_CHAN)),
    // MSG_CURRENT_WAYPOINT.
    stream::<MISSION_CURRENT_DATA>(Some(1000), Some(EXT_STAT)),
    stream::<NAV_CONTROLLER_OUTPUT_DATA>(Some(500), Some(EXT_STAT)),
    stream::<VFR_HUD_DATA>(Some(500), Some(EXTRA2)),
    stream::<WIND_DATA>(Some(1000), Some(EXTRA3)),
    // ArduPilot sends HOME_POSITION when home is set and when asked; MSG_HOME is in no group,
    // but SET_MESSAGE_INTERVAL streams it (MAVSDK's set_rate_home, QGC's re-requests).
    stream::<HOME_POSITION_DATA>(None, None),
    // No NAMED_VALUE_FLOAT stream: ArduPilot has no ap_message for it (SET_MESSAGE_INTERVAL
    // 251 is DENIED); the apparent wind pair goes out with every WIND (AP_WindVane::send_wind).
];

/// One link's schedule over [`STREAMS`], from a boot at vehicle time 0.
pub fn schedule() -> Schedule {
    Schedule::new(STREAMS, 0)
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use mavlink::dialects::ardupilotmega::MavResult;

    use super::*;

    /// SET_MESSAGE_INTERVAL's rule, true when accepted (the ms-clock tests below).
    fn set_interval(s: &mut Schedule, id: u32, interval_us: i32, now_ms: u64) -> bool {
        s.set_message_interval(id, interval_us, now_ms * 1000).0 == MavResult::MAV_RESULT_ACCEPTED
    }

    fn set_group(s: &mut Schedule, group: MavDataStream, rate_hz: u16, now_ms: u64) {
        s.request_data_stream(group, rate_hz, true, now_ms * 1000);
    }

    fn ms_of(s: &Schedule, id: u32) -> Option<u64> {
        s.interval_us(id).map(|us| us / 1000)
    }

    #[test]
    fn rates_hold_on_the_given_clock() {
        let mut s = schedule();
        let mut count = BTreeMap::new();
        // The first of each goes out one interval after boot (ArduPilot's phase), so ten
        // seconds are (0, 10 s].
        for ms in (50..=10_000).step_by(50) {
            for id in s.due(ms * 1000) {
                *count.entry(id).or_insert(0) += 1;
            }
        }
        assert_eq!(count[&30], 40, "ATTITUDE at 4 Hz for 10 s");
        assert_eq!(count[&42], 10, "MISSION_CURRENT at 1 Hz");
    }

    #[test]
    fn intervals_change_disable_and_restore() {
        let mut s = schedule();
        assert!(set_interval(&mut s, 30, 100_000, 0));
        assert_eq!(ms_of(&s, 30), Some(100));
        assert!(set_interval(&mut s, 30, -1, 0));
        assert_eq!(ms_of(&s, 30), None);
        assert!(!s.due(1_000_000).contains(&30));
        assert!(set_interval(&mut s, 30, 0, 0));
        assert_eq!(ms_of(&s, 30), Some(250));
        assert!(
            !set_interval(&mut s, 9999, 1000, 0),
            "not a streamed message"
        );
        assert!(!set_interval(&mut s, 30, -7, 0));
        set_group(&mut s, MavDataStream::MAV_DATA_STREAM_ALL, 2, 0);
        assert_eq!(ms_of(&s, 33), Some(500));
        assert_eq!(ms_of(&s, 242), None, "HOME_POSITION is in no group");
    }

    #[test]
    fn each_data_stream_group_sets_only_its_own_messages() {
        use MavDataStream::*;
        let mut s = schedule();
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
            set_group(&mut s, group, hz, 0);
        }
        let ms = |id| ms_of(&s, id);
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
        set_group(&mut s, MAV_DATA_STREAM_POSITION, 0, 0);
        assert_eq!(ms_of(&s, 33), None, "rate 0 stops the group");
        assert_eq!(ms_of(&s, 30), Some(100), "and only that group");
        assert!(set_interval(&mut s, 242, 2_000_000, 0));
        assert_eq!(ms_of(&s, 242), Some(2000), "HOME_POSITION set by interval");
        assert!(set_interval(&mut s, 242, 0, 0));
        assert_eq!(ms_of(&s, 242), None, "its default is not streamed");
    }

    #[test]
    fn the_table_is_in_message_id_order() {
        // The old schedule sent a batch in id order; the table keeps it.
        let ids: Vec<u32> = STREAMS.iter().map(|s| s.id).collect();
        let mut sorted = ids.clone();
        sorted.sort_unstable();
        assert_eq!(ids, sorted);
    }
}
