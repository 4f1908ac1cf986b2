//! Mission sequencing as ArduPilot's AP_Mission does it (libraries/AP_Mission/AP_Mission.cpp,
//! `advance_current_nav_cmd` and `get_next_cmd`): from an item, the next one AUTO sails or
//! waits at, passing over do-commands and following DO_JUMPs with their repeat counts; and the
//! timer of a station hold (LOITER_TIME, a waypoint's hold time, NAV_DELAY).
//!
//! AP_Mission's rules kept here: a DO_JUMP whose target is 0 or past the end ends the mission;
//! repeat -1 jumps for ever; a jump taken `repeat` times is passed over; more than 64 jumps in
//! one search (a loop with nothing to sail in it) ends the mission. The counts start afresh
//! when the mission is replaced or restarted, as AP_Mission's `init_jump_tracking`.

use super::mission::MissionItem;
use super::mission_commands::{role, Role};

/// ArduPilot's `max_loops` in `get_next_cmd`: jumps followed in one search before giving up.
const MAX_JUMPS_PER_SEARCH: u32 = 64;

/// How often each DO_JUMP (by seq) has been taken.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct JumpCounts {
    taken: Vec<(u16, u32)>,
}

impl JumpCounts {
    /// Times the DO_JUMP at `seq` was taken.
    pub fn taken(&self, seq: u16) -> u32 {
        self.taken
            .iter()
            .find(|(s, _)| *s == seq)
            .map_or(0, |(_, n)| *n)
    }

    fn take(&mut self, seq: u16) {
        match self.taken.iter_mut().find(|(s, _)| *s == seq) {
            Some((_, n)) => *n += 1,
            None => self.taken.push((seq, 1)),
        }
    }
}

/// The first item at or after `from` that AUTO sails or waits at, counting the jumps taken on
/// the way into `jumps`; None when the mission is over.
pub fn next_sailed(items: &[MissionItem], from: u16, jumps: &mut JumpCounts) -> Option<u16> {
    let mut seq = from;
    let mut followed = 0;
    while let Some(item) = items.get(usize::from(seq)) {
        match role(item.command) {
            Some(r) if r.is_sailed() => return Some(seq),
            Some(Role::Jump) => {
                followed += 1;
                if followed > MAX_JUMPS_PER_SEARCH {
                    return None;
                }
                let target = jump_target(item, items.len())?;
                // Repeat counts are int16 in ArduPilot: -1 is for ever, other negatives never.
                let repeat = item.param2;
                if repeat == -1.0 {
                    seq = target;
                } else if f64::from(jumps.taken(seq)) < f64::from(repeat).floor() {
                    jumps.take(seq);
                    seq = target;
                } else {
                    seq += 1;
                }
            }
            _ => seq += 1,
        }
    }
    None
}

/// The item a DO_JUMP continues at: param1 as a seq within the mission and not home.
fn jump_target(item: &MissionItem, len: usize) -> Option<u16> {
    let target = item.param1;
    let whole = target.is_finite() && target.fract() == 0.0 && target >= 1.0;
    (whole && (target as usize) < len).then_some(target as u16)
}

/// A station hold at mission item `seq`: it starts counting at the first period it is asked
/// about, and is over `seconds` later.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StationHold {
    /// The item being held at.
    pub seq: u16,
    /// How long, s.
    pub seconds: f64,
    until: Option<f64>,
}

impl StationHold {
    /// A hold of `seconds` at item `seq`, not started yet.
    pub fn new(seq: u16, seconds: f64) -> Self {
        StationHold {
            seq,
            seconds,
            until: None,
        }
    }

    /// Whether the hold is over at time `t` (s); the first call starts it.
    pub fn is_over(&mut self, t: f64) -> bool {
        t >= *self.until.get_or_insert(t + self.seconds)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::MavCmd;

    fn wp(seq: u16) -> MissionItem {
        MissionItem::waypoint(seq, 360_000_000 + i32::from(seq) * 1000, 1_200_000_000)
    }

    fn command(seq: u16, command: MavCmd, param1: f32, param2: f32) -> MissionItem {
        MissionItem {
            command,
            param1,
            param2,
            x: 0,
            y: 0,
            ..wp(seq)
        }
    }

    /// The seqs AUTO sails, in order, from item 1 to the end.
    fn sailed(items: &[MissionItem]) -> Vec<u16> {
        let mut jumps = JumpCounts::default();
        let mut out = Vec::new();
        let mut from = 1;
        while let Some(seq) = next_sailed(items, from, &mut jumps) {
            out.push(seq);
            assert!(out.len() < 100, "runaway: {out:?}");
            from = seq + 1;
        }
        out
    }

    #[test]
    fn do_commands_are_passed_over() {
        let items = vec![
            wp(0),
            command(1, MavCmd::MAV_CMD_DO_CHANGE_SPEED, 1.0, 2.0),
            wp(2),
            command(3, MavCmd::MAV_CMD_NAV_TAKEOFF, 0.0, 0.0),
            command(4, MavCmd::MAV_CMD_NAV_DELAY, 5.0, 0.0),
            command(5, MavCmd::MAV_CMD_CONDITION_DELAY, 5.0, 0.0),
        ];
        assert_eq!(sailed(&items), vec![2, 4]);
    }

    #[test]
    fn a_jump_repeats_its_loop_the_given_number_of_times() {
        // 1 2 then jump to 1 twice: 1 2 1 2 1 2 3, as AP_Mission's jump tracking counts.
        let items = vec![
            wp(0),
            wp(1),
            wp(2),
            command(3, MavCmd::MAV_CMD_DO_JUMP, 1.0, 2.0),
            wp(4),
        ];
        assert_eq!(sailed(&items), vec![1, 2, 1, 2, 1, 2, 4]);
        let mut jumps = JumpCounts::default();
        next_sailed(&items, 3, &mut jumps);
        assert_eq!(jumps.taken(3), 1);
    }

    #[test]
    fn bad_targets_and_empty_loops_end_the_mission_and_zero_repeats_pass() {
        let to = |target: f32, repeat: f32| {
            vec![
                wp(0),
                wp(1),
                command(2, MavCmd::MAV_CMD_DO_JUMP, target, repeat),
                wp(3),
            ]
        };
        assert_eq!(
            sailed(&to(0.0, 1.0)),
            vec![1],
            "target home ends the mission"
        );
        assert_eq!(sailed(&to(9.0, 1.0)), vec![1], "target past the end");
        assert_eq!(sailed(&to(1.0, 0.0)), vec![1, 3], "repeat 0 passes");
        assert_eq!(sailed(&to(1.0, -2.0)), vec![1, 3], "negative repeat passes");
        // A jump to itself for ever has nothing to sail: the search gives up, the mission ends.
        let mut jumps = JumpCounts::default();
        assert_eq!(next_sailed(&to(2.0, -1.0), 2, &mut jumps), None);
    }

    #[test]
    fn a_jump_for_ever_keeps_looping() {
        let items = vec![wp(0), wp(1), command(2, MavCmd::MAV_CMD_DO_JUMP, 1.0, -1.0)];
        let mut jumps = JumpCounts::default();
        for _ in 0..200 {
            assert_eq!(next_sailed(&items, 2, &mut jumps), Some(1));
        }
    }

    #[test]
    fn a_hold_starts_when_first_asked_and_ends_after_its_time() {
        let mut hold = StationHold::new(3, 10.0);
        assert!(!hold.is_over(100.0));
        assert!(!hold.is_over(109.9));
        assert!(hold.is_over(110.0));
    }
}
