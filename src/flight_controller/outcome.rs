//! How a run ended, and, for a mission not complete, why as far as the flight controller
//! knows: its sailing guidance in irons (and since when), the companion's rudder guard handing
//! the boat back (its STATUSTEXT, the one thing the flight controller hears of it), a failsafe
//! in force, a mode that is not AUTO, or only the time limit. Pure: the control loop hands
//! [`Watch`] each period's guidance phase and failsafe changes with their times, the GCS task
//! the companion's texts; at the stop [`Watch::verdict`] says it in one line.

use std::fmt;

use crate::autopilot::failsafe::{Change, GcsAction};
use crate::autopilot::{Mode, Progress};
use crate::guidance::Phase;
use crate::protocol::outputs::{COMPANION_SAILING_TEXT, HANDED_BACK_TEXT};

/// What ended a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Stop {
    /// The mission completed, and the run was to stop then.
    Completed,
    /// The run's time limit (`--duration`, or the scenario's `duration_s` under `--auto`).
    TimeLimit,
    /// Ctrl-C.
    #[default]
    Interrupted,
}

/// A run whose mission did not complete: where it was, when, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct NotComplete {
    /// The mission item it was on (its seq; 0 is home).
    pub item: u16,
    /// The mission's items, home not counted.
    pub items: u16,
    /// Vehicle time at the stop, s.
    pub time_s: f64,
    /// Why, most telling first ("in irons since 512.5 s; time limit reached").
    pub reason: String,
    /// What ended the run.
    pub stop: Stop,
}

impl NotComplete {
    /// Where, when and why: "on item 2 of 4 at 600.0 s; in irons since 512.5 s; ...".
    pub fn details(&self) -> String {
        format!(
            "on item {} of {} at {:.1} s; {}",
            self.item, self.items, self.time_s, self.reason
        )
    }
}

impl fmt::Display for NotComplete {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "mission not complete: {}", self.details())
    }
}

impl std::error::Error for NotComplete {}

/// What the flight controller has seen that bears on a mission not completing.
#[derive(Debug, Clone, Default)]
pub struct Watch {
    /// Since when its guidance has been in irons without a break, s.
    irons_since: Option<f64>,
    /// Spells in irons so far.
    irons: u32,
    /// When the latest spell began, s.
    last_irons: Option<f64>,
    /// When the companion's rudder guard handed the boat back (until it sails again), s.
    handed_back: Option<f64>,
    /// Failsafes in force that stop a mission, with the time each acted, s.
    failsafes: Vec<(Change, f64)>,
}

impl Watch {
    /// A control period at `t` s in which the guidance was in `phase` (None: it steered
    /// nothing).
    pub fn period(&mut self, t: f64, phase: Option<Phase>) {
        match phase {
            Some(Phase::InIrons { since, .. }) => {
                if self.irons_since.is_none() {
                    let start = since.min(t);
                    self.irons_since = Some(start);
                    self.last_irons = Some(start);
                    self.irons += 1;
                }
            }
            _ => self.irons_since = None,
        }
    }

    /// A failsafe changed at `t` s.
    pub fn failsafe(&mut self, t: f64, change: Change) {
        let clears = |c: &Change| match change {
            Change::SensorsBack => *c == Change::SensorsStale,
            Change::HeelCleared => *c == Change::HeelLimit,
            Change::GcsBack => matches!(c, Change::GcsLost(_)),
            _ => false,
        };
        match change {
            Change::SensorsBack | Change::HeelCleared | Change::GcsBack => {
                self.failsafes.retain(|(c, _)| !clears(c))
            }
            // The mission goes on: no reason for it to stop.
            Change::GcsLost(GcsAction::Continue) => {}
            acting => {
                if !self.failsafes.iter().any(|(c, _)| *c == acting) {
                    self.failsafes.push((acting, t));
                }
            }
        }
    }

    /// A STATUSTEXT from the companion at `t` s.
    pub fn companion_text(&mut self, t: f64, text: &str) {
        if text == HANDED_BACK_TEXT {
            self.handed_back.get_or_insert(t);
        } else if text == COMPANION_SAILING_TEXT {
            self.handed_back = None;
        }
    }

    /// Times found in irons so far.
    pub fn irons(&self) -> u32 {
        self.irons
    }

    /// At the stop: None when the mission is complete, else where the run was and why.
    /// `item` and `items` as in [`NotComplete`]; `armed`, `mode` and `progress` the autopilot's.
    #[allow(clippy::too_many_arguments)]
    pub fn verdict(
        &self,
        stop: Stop,
        time_s: f64,
        item: u16,
        items: u16,
        armed: bool,
        mode: Mode,
        progress: Progress,
    ) -> Option<NotComplete> {
        if progress == Progress::Complete {
            return None;
        }
        let mut why: Vec<String> = Vec::new();
        match progress {
            Progress::NoMission => why.push("no mission loaded".into()),
            Progress::NotStarted => why.push(format!(
                "mission not started ({}, {})",
                if armed { "armed" } else { "disarmed" },
                mode.name()
            )),
            _ if !armed => why.push(format!("disarmed in {}", mode.name())),
            _ if mode != Mode::Auto => why.push(format!("in {}, not AUTO", mode.name())),
            _ => {}
        }
        for (c, t) in &self.failsafes {
            why.push(format!("{} since {t:.1} s", c.text()));
        }
        if let Some(t) = self.handed_back {
            why.push(format!("{HANDED_BACK_TEXT} at {t:.1} s"));
        }
        match (self.irons_since, self.last_irons) {
            (Some(t), _) => why.push(format!(
                "in irons since {t:.1} s ({} time{} in irons)",
                self.irons,
                if self.irons == 1 { "" } else { "s" }
            )),
            (None, Some(t)) => why.push(format!(
                "{} time{} in irons, the last at {t:.1} s",
                self.irons,
                if self.irons == 1 { "" } else { "s" }
            )),
            _ => {}
        }
        why.push(
            match stop {
                Stop::TimeLimit => "time limit reached",
                Stop::Interrupted => "interrupted (Ctrl-C)",
                Stop::Completed => "stopped",
            }
            .into(),
        );
        Some(NotComplete {
            item,
            items,
            time_s,
            reason: why.join("; "),
            stop,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::guidance::Tack;

    fn irons(since: f64) -> Option<Phase> {
        Some(Phase::InIrons {
            tack: Tack::Port,
            since,
        })
    }

    fn at_stop(w: &Watch) -> String {
        w.verdict(
            Stop::TimeLimit,
            600.0,
            2,
            4,
            true,
            Mode::Auto,
            Progress::Active,
        )
        .expect("not complete")
        .to_string()
    }

    #[test]
    fn a_boat_in_irons_at_the_stop_says_since_when() {
        let mut w = Watch::default();
        w.period(100.0, Some(Phase::Direct));
        w.period(500.0, irons(498.0));
        // Bearing away onto the other tack restarts the guidance's own clock, not this one.
        w.period(560.0, irons(560.0));
        w.period(600.0, irons(560.0));
        assert_eq!(
            at_stop(&w),
            "mission not complete: on item 2 of 4 at 600.0 s; in irons since 498.0 s (1 time in irons); time limit reached"
        );
    }

    #[test]
    fn spells_in_irons_before_the_stop_are_counted() {
        let mut w = Watch::default();
        for k in 0..3 {
            let t = 100.0 * f64::from(k);
            w.period(t, irons(t));
            w.period(t + 20.0, Some(Phase::Direct));
        }
        assert_eq!(w.irons(), 3);
        assert!(
            at_stop(&w).ends_with("; 3 times in irons, the last at 200.0 s; time limit reached"),
            "{}",
            at_stop(&w)
        );
    }

    #[test]
    fn the_rudder_guard_and_failsafes_in_force_are_named() {
        let mut w = Watch::default();
        w.companion_text(300.0, HANDED_BACK_TEXT);
        w.failsafe(310.0, Change::HeelLimit);
        w.failsafe(320.0, Change::SensorsStale);
        w.failsafe(330.0, Change::SensorsBack);
        w.failsafe(340.0, Change::GcsLost(GcsAction::Continue));
        let s = at_stop(&w);
        assert!(
            s.contains("Failsafe: heel limit, sail eased since 310.0 s")
                && s.contains(&format!("{HANDED_BACK_TEXT} at 300.0 s"))
                && !s.contains("stale")
                && !s.contains("GCS"),
            "{s}"
        );
        w.companion_text(400.0, COMPANION_SAILING_TEXT);
        w.failsafe(410.0, Change::HeelCleared);
        assert!(at_stop(&w).ends_with("at 600.0 s; time limit reached"));
    }

    #[test]
    fn a_complete_mission_has_no_verdict_and_a_mission_not_sailed_says_so() {
        let w = Watch::default();
        let v = |armed, mode, progress, stop| {
            w.verdict(stop, 10.0, 1, 4, armed, mode, progress)
                .map(|n| n.to_string())
        };
        assert_eq!(
            v(true, Mode::Auto, Progress::Complete, Stop::Completed),
            None
        );
        assert_eq!(
            v(false, Mode::Hold, Progress::NotStarted, Stop::Interrupted).as_deref(),
            Some("mission not complete: on item 1 of 4 at 10.0 s; mission not started (disarmed, HOLD); interrupted (Ctrl-C)")
        );
        assert!(v(true, Mode::Rtl, Progress::Paused, Stop::TimeLimit)
            .is_some_and(|s| s.contains("in RTL, not AUTO")));
    }
}
