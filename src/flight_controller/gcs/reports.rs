//! What the ground-station session sends of its own accord: the autopilot's events as
//! messages (MISSION_ITEM_REACHED, STATUSTEXTs), each link's streams at their rates, and the
//! one message a REQUEST_MESSAGE asks for.

use super::*;

impl GcsSession {
    /// After a control step: the autopilot's events as messages, then the streams due at the
    /// snapshot's vehicle time.
    pub fn telemetry(
        &mut self,
        snap: &Snapshot,
        ap: &Autopilot,
        events: &[Event],
    ) -> Vec<Outgoing> {
        let mut out = self.events(snap, ap, events);
        out.extend(self.streams(Link::Gcs, snap, ap));
        out
    }

    /// The messages `events` and the mission status call for, for every link.
    pub fn events(&mut self, snap: &Snapshot, ap: &Autopilot, events: &[Event]) -> Vec<Outgoing> {
        let mut out = Vec::new();
        let info = |text: String| status_text(MavSeverity::MAV_SEVERITY_INFO, &text);
        for e in events {
            match e {
                Event::ItemReached(seq) => {
                    out.push(MissionServer::item_reached(*seq));
                    out.push(info(format!("Reached waypoint #{seq}")));
                }
                Event::CurrentItem(seq) => {
                    if let Ok(current) = self.missions.set_current(*seq) {
                        out.push(current);
                    }
                }
                Event::MissionComplete => out.push(info("Mission complete".into())),
                Event::Holding { seq, seconds } => out.push(info(format!(
                    "Holding station at #{seq} for {seconds:.0} s"
                ))),
                Event::ModeChanged(m) => out.push(info(format!("Mode {}", m.name()))),
                Event::Armed(true) => out.push(info("Armed".into())),
                Event::Armed(false) => out.push(info("Disarmed".into())),
                Event::Arrived => out.push(info("Arrived".into())),
                Event::Sail(e) => {
                    let now = snap.time_ms as f64 / 1000.0;
                    if self.sail_texts.allow(&format!("{e:?}"), now) {
                        out.push(sail_status(e));
                    }
                }
                Event::Fallback => {
                    // Once at the first fallback and then at every hundredth, not every period.
                    let n = ap.fallbacks();
                    if self.fallbacks_reported == 0 || n >= self.fallbacks_reported + 100 {
                        self.fallbacks_reported = n;
                        out.push(status_text(
                            MavSeverity::MAV_SEVERITY_WARNING,
                            &format!("MPC fallback engaged ({n} periods)"),
                        ));
                    }
                }
            }
        }
        let (state, mode) = match ap.progress() {
            Progress::NoMission => (
                MissionState::MISSION_STATE_NO_MISSION,
                MissionMode::Suspended,
            ),
            Progress::NotStarted => (
                MissionState::MISSION_STATE_NOT_STARTED,
                MissionMode::Suspended,
            ),
            Progress::Active => (
                MissionState::MISSION_STATE_ACTIVE,
                MissionMode::InMissionMode,
            ),
            Progress::Paused => (MissionState::MISSION_STATE_PAUSED, MissionMode::Suspended),
            Progress::Complete => (MissionState::MISSION_STATE_COMPLETE, MissionMode::Suspended),
        };
        self.missions.set_status(
            state,
            if ap.mode() == Mode::Auto {
                MissionMode::InMissionMode
            } else {
                mode
            },
        );
        if !self.home_sent {
            if let Some(h) = ap.home() {
                out.push(Outgoing::broadcast(telemetry::home_position(
                    &h,
                    snap.time_ms,
                )));
                self.home_sent = true;
            }
        }
        out
    }

    /// The streams due on `link` at the vehicle time (each link has its own rates).
    pub fn streams(&mut self, link: Link, snap: &Snapshot, ap: &Autopilot) -> Vec<Outgoing> {
        let mut out = Vec::new();
        let schedule = match link {
            Link::Gcs => &mut self.schedule,
            Link::Companion => &mut self.port_schedule,
        };
        for id in schedule.due(snap.time_ms * 1000) {
            if id == MISSION_CURRENT_DATA::ID {
                out.push(self.missions.mission_current());
            } else if id == HOME_POSITION_DATA::ID {
                // Streamed once asked for (SET_MESSAGE_INTERVAL), and only once home is set.
                if let Some(h) = ap.home() {
                    out.push(Outgoing::broadcast(telemetry::home_position(
                        &h,
                        snap.time_ms,
                    )));
                }
            } else {
                out.extend(
                    telemetry::stream(id, snap, ap)
                        .into_iter()
                        .map(Outgoing::broadcast),
                );
            }
        }
        out
    }

    /// The messages REQUEST_MESSAGE `id` asks for, if this vehicle has them.
    pub(super) fn one_message(
        &self,
        id: u32,
        ap: &Autopilot,
        snap: &Snapshot,
    ) -> Option<Vec<Outgoing>> {
        let msgs = match id {
            HEARTBEAT_DATA::ID => vec![telemetry::heartbeat(ap)],
            AUTOPILOT_VERSION_DATA::ID => vec![telemetry::autopilot_version()],
            HOME_POSITION_DATA::ID => vec![telemetry::home_position(&ap.home()?, snap.time_ms)],
            MISSION_CURRENT_DATA::ID => return Some(vec![self.missions.mission_current()]),
            id if self.schedule.streams(id) => telemetry::stream(id, snap, ap),
            _ => return None,
        };
        Some(msgs.into_iter().map(Outgoing::broadcast).collect())
    }
}

/// The STATUSTEXT for a sailing-guidance event ("Tacking to port", "In irons: bearing away").
fn sail_status(e: &crate::guidance::SailEvent) -> Outgoing {
    use crate::guidance::SailEvent;
    let (severity, text) = match e {
        SailEvent::StartedBeat { tack, upwind: true } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("Beating upwind on {} tack", tack.name()),
        ),
        SailEvent::StartedBeat {
            tack,
            upwind: false,
        } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("Gybing downwind, {} gybe", tack.name()),
        ),
        SailEvent::Turn { to, upwind: true } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("Tacking to {}", to.name()),
        ),
        SailEvent::Turn { to, upwind: false } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("Gybing to {}", to.name()),
        ),
        SailEvent::TurnDone { seconds } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("Tack complete in {seconds:.1} s"),
        ),
        SailEvent::InIrons => (
            MavSeverity::MAV_SEVERITY_WARNING,
            "In irons: bearing away".to_string(),
        ),
        SailEvent::Recovered { seconds } => (
            MavSeverity::MAV_SEVERITY_INFO,
            format!("Out of irons after {seconds:.1} s"),
        ),
    };
    status_text(severity, &text)
}
