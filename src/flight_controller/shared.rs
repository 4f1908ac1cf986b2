//! What the flight controller's two tasks share behind one lock: the autopilot, its
//! failsafes, the ground-station session, the snapshot of the vehicle, the state directory,
//! what bears on a mission not completing, and the logs that reached their bound.

use std::sync::{Mutex, MutexGuard};
use std::time::Instant;

use crate::autopilot::failsafe::Failsafe;
use crate::autopilot::Autopilot;
use crate::link::Full;

use super::gcs::GcsSession;
use super::outcome::Watch;
use super::persist::StateDir;
use super::resume::Recorder;
use super::telemetry::Snapshot;

/// State shared by the control loop and the GCS task.
pub(super) struct Core {
    pub(super) ap: Autopilot,
    pub(super) gcs: GcsSession,
    pub(super) snap: Snapshot,
    pub(super) store: Option<StateDir>,
    pub(super) progress: Recorder,
    pub(super) failsafe: Failsafe,
    /// The wall clock both tasks measure GCS silence on.
    pub(super) wall0: Instant,
    /// Irons, the companion's rudder guard, failsafes: why a mission may not complete.
    pub(super) watch: Watch,
    /// Output files that reached LOG_FILE_MAX_MB.
    pub(super) logs_full: Vec<Full>,
}

impl Core {
    pub(super) fn wall_ms(&self) -> u64 {
        self.wall0.elapsed().as_millis() as u64
    }

    /// Stores the mission progress if it changed (a restart carries on from it).
    pub(super) fn record_progress(&mut self) {
        if let Some(store) = &self.store {
            if let Err(e) = self.progress.note(store, &self.ap) {
                eprintln!("sailmpc: error: saving the mission progress: {e}");
            }
        }
    }

    /// The run ends on purpose (Ctrl-C, its duration, the mission done): the next start does
    /// not carry it on.
    pub(super) fn stopped_on_purpose(&mut self) {
        if let Some(store) = &self.store {
            if let Err(e) = self.progress.stop(store, &self.ap) {
                eprintln!("sailmpc: error: saving the mission progress: {e}");
            }
        }
    }
}

pub(super) fn lock(core: &Mutex<Core>) -> MutexGuard<'_, Core> {
    // A panic while holding the lock leaves consistent data behind (every update is a plain
    // assignment), so a poisoned lock is still usable.
    core.lock().unwrap_or_else(|p| p.into_inner())
}
