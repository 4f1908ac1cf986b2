//! The words the autopilot speaks: ArduPilot Rover's modes (with their `custom_mode`
//! numbers), the events of a step or a request, mission progress as MISSION_CURRENT reports
//! it, and one step's answer.

use serde::{Deserialize, Serialize};

use crate::guidance::SailEvent;
use crate::model::Input;

/// ArduPilot Rover's flight modes (the numbers are its `custom_mode` values, which is also how
/// a stored checkpoint writes them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(into = "u32", try_from = "u32")]
pub enum Mode {
    /// 0: the companion does not command.
    Manual,
    /// 4: sail eased, rudder centred.
    Hold,
    /// 5: stay near a point.
    Loiter,
    /// 10: sail the mission.
    Auto,
    /// 11: return to launch.
    Rtl,
    /// 15: sail to a commanded point.
    Guided,
}

impl Mode {
    /// Rover's custom_mode number.
    pub fn number(self) -> u32 {
        match self {
            Mode::Manual => 0,
            Mode::Hold => 4,
            Mode::Loiter => 5,
            Mode::Auto => 10,
            Mode::Rtl => 11,
            Mode::Guided => 15,
        }
    }

    /// The mode with Rover's number `n`, if this companion flies it.
    pub fn from_number(n: u32) -> Option<Mode> {
        [
            Mode::Manual,
            Mode::Hold,
            Mode::Loiter,
            Mode::Auto,
            Mode::Rtl,
            Mode::Guided,
        ]
        .into_iter()
        .find(|m| m.number() == n)
    }

    /// Upper-case name, as ground stations print it.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Manual => "MANUAL",
            Mode::Hold => "HOLD",
            Mode::Loiter => "LOITER",
            Mode::Auto => "AUTO",
            Mode::Rtl => "RTL",
            Mode::Guided => "GUIDED",
        }
    }
}

impl From<Mode> for u32 {
    fn from(mode: Mode) -> u32 {
        mode.number()
    }
}

impl TryFrom<u32> for Mode {
    type Error = String;

    fn try_from(n: u32) -> Result<Mode, String> {
        Mode::from_number(n).ok_or(format!("mode {n} is not one flown"))
    }
}

/// What happened during a step or a request, for STATUSTEXT, MISSION_ITEM_REACHED and logs.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// The mode changed.
    ModeChanged(Mode),
    /// Armed (true) or disarmed.
    Armed(bool),
    /// Mission item `seq` was reached.
    ItemReached(u16),
    /// The mission's current item moved to `seq`.
    CurrentItem(u16),
    /// The last mission item is done.
    MissionComplete,
    /// AUTO holds station at item `seq` for `seconds` (LOITER_TIME, a waypoint's hold time,
    /// NAV_DELAY) before going on.
    Holding {
        /// The item.
        seq: u16,
        /// How long, s.
        seconds: f64,
    },
    /// RTL or GUIDED arrived at its target.
    Arrived,
    /// The controller fell back to its baseline this period.
    Fallback,
    /// The sailing guidance tacked, gybed, or found the boat in irons.
    Sail(SailEvent),
}

/// Mission progress, as MISSION_CURRENT reports it (a stored checkpoint names it in snake
/// case: `not_started`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Progress {
    /// No mission loaded.
    NoMission,
    /// A mission is loaded but not started.
    NotStarted,
    /// AUTO is sailing it.
    Active,
    /// Started, but the mode is not AUTO.
    Paused,
    /// Every item done.
    Complete,
}

/// What the navigator steers for this period, for NAV_CONTROLLER_OUTPUT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavStatus {
    /// Heading asked of the controller, rad.
    pub heading_ref: f64,
    /// Bearing to the target, rad.
    pub target_bearing: f64,
    /// Distance to the target, m.
    pub distance: f64,
    /// Cross-track error from the leg, m (positive = right of it).
    pub cross_track: f64,
}

/// One step's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// Sail and rudder to command, or None to command nothing.
    pub input: Option<Input>,
    /// Navigation, when steering for a target.
    pub nav: Option<NavStatus>,
    /// Events, oldest first.
    pub events: Vec<Event>,
}
