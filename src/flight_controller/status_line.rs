//! The flight controller's live status line on stderr (`--status`): mode, arming, waypoint,
//! speed, heading error, heel, cross-track; rewritten in place on a terminal, every 10 s in a
//! log.

use std::io::IsTerminal;
use std::time::{Duration, Instant};

use crate::autopilot::Autopilot;
use crate::model::wrap_pi;

use super::telemetry::Snapshot;

/// The live status line: mode, waypoint, speed, heading error, heel, cross-track.
pub(super) struct StatusLine {
    enabled: bool,
    tty: bool,
    last: Option<Instant>,
}

impl StatusLine {
    pub(super) fn new(enabled: bool) -> Self {
        StatusLine {
            enabled,
            tty: std::io::stderr().is_terminal(),
            last: None,
        }
    }

    pub(super) fn show(&mut self, ap: &Autopilot, snap: &Snapshot) {
        // A terminal gets a line rewritten five times a second; a log a line every 10 s.
        let every = if self.tty {
            Duration::from_millis(200)
        } else {
            Duration::from_secs(10)
        };
        if !self.enabled || self.last.is_some_and(|l| l.elapsed() < every) {
            return;
        }
        self.last = Some(Instant::now());
        let (speed, heel, err) = match (snap.state, snap.nav) {
            (Some(s), Some(n)) => (
                s.surge,
                s.heel.to_degrees(),
                wrap_pi(s.heading - n.heading_ref).to_degrees(),
            ),
            (Some(s), None) => (s.surge, s.heel.to_degrees(), f64::NAN),
            _ => (f64::NAN, f64::NAN, f64::NAN),
        };
        let xtrack = snap.nav.map(|n| n.cross_track).unwrap_or(f64::NAN);
        let line = format!(
            "t {:7.1} s  {:<6} {}  wp {}  speed {:4.2} m/s  hdg err {:6.1} deg  heel {:5.1} deg  xtrack {:6.1} m",
            snap.time_ms as f64 / 1000.0,
            ap.mode().name(),
            if ap.armed() { "ARMED   " } else { "disarmed" },
            ap.current_item(),
            speed,
            err,
            heel,
            xtrack
        );
        if self.tty {
            eprint!("\r{line}\x1b[K");
        } else {
            eprintln!("{line}");
        }
    }

    pub(super) fn finish(&self) {
        if self.enabled && self.tty {
            eprintln!();
        }
    }
}
