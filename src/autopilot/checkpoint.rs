//! Where the autopilot is, as a restart needs it: [`Autopilot::checkpoint`] takes it and
//! [`Autopilot::restore`] carries on from it, refusing one that does not fit the mission.

use crate::guidance::geo::GeoOrigin;
use crate::guidance::Point;

use super::{Autopilot, Event, Mode, Progress};

/// What a restart needs to carry on where the autopilot was: the flight controller's state
/// directory keeps the last one and [`Autopilot::restore`] takes it back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checkpoint {
    /// Whether it was armed.
    pub armed: bool,
    /// The mode.
    pub mode: Mode,
    /// The mission item being sailed to.
    pub current: u16,
    /// Mission progress.
    pub progress: Progress,
    /// The opaque_id of the mission `current` refers to.
    pub mission_id: u32,
    /// Home, the local frame's origin (positions below are measured from it).
    pub home: Option<GeoOrigin>,
    /// The GUIDED target, local frame.
    pub guided: Option<Point>,
    /// The point being loitered at (LOITER, or after RTL, GUIDED or a loiter item), local frame.
    pub loiter: Option<Point>,
}

impl Autopilot {
    /// Where the autopilot is now, for the state directory.
    pub fn checkpoint(&self) -> Checkpoint {
        Checkpoint {
            armed: self.armed,
            mode: self.mode,
            current: self.current,
            progress: self.progress,
            mission_id: self.mission_id,
            home: self.origin,
            guided: self.guided,
            loiter: self.loiter.map(|(p, _)| p),
        }
    }

    /// Carries on from `cp` after a restart, with the mission already installed: armed, mode,
    /// home and targets as they were, and the current item when `cp` belongs to this mission.
    /// Refused with the reason, changing nothing, when AUTO's mission is not the one `cp` was
    /// sailing, its item is not in it, or the mode lacks what it steers for.
    pub fn restore(&mut self, cp: &Checkpoint) -> Result<(), String> {
        let items = self.mission_items();
        let same_mission = cp.mission_id == self.mission_id;
        if cp.mode == Mode::Auto && items == 0 {
            return Err("no mission".into());
        }
        if cp.mode == Mode::Auto && !same_mission {
            return Err("the mission changed".into());
        }
        if same_mission && items > 0 && (cp.current == 0 || usize::from(cp.current) > items) {
            return Err(format!("mission has {items} items"));
        }
        let home = cp.home.or(self.origin);
        if matches!(cp.mode, Mode::Rtl | Mode::Guided) && home.is_none() {
            return Err("home is not known".into());
        }
        if cp.mode == Mode::Guided && cp.guided.is_none() {
            return Err("no GUIDED target".into());
        }
        self.origin = home;
        // Another mission (only RTL, LOITER and GUIDED get here with one) starts at its item 1.
        if same_mission && items > 0 {
            self.current = cp.current;
            self.progress = match cp.progress {
                Progress::NoMission => Progress::NotStarted,
                p => p,
            };
            self.pending.push(Event::CurrentItem(cp.current));
        }
        self.guided = cp.guided;
        self.loiter = cp.loiter.map(|p| (p, false));
        self.target = None;
        if self.armed != cp.armed {
            self.armed = cp.armed;
            self.pending.push(Event::Armed(cp.armed));
        }
        if self.mode != cp.mode {
            self.mode = cp.mode;
            self.pending.push(Event::ModeChanged(cp.mode));
        }
        Ok(())
    }
}
