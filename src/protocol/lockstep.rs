//! The lockstep handshake: simulated time advances one control period only when the companion
//! says it has consumed the telemetry up to now and sent its commands for the next period.
//!
//! Both directions use one marker, a NAMED_VALUE_FLOAT named `LOCKSTEP`:
//!
//! 1. Emulator -> companion: `LOCKSTEP`, `time_boot_ms` = t_k (the simulated time now),
//!    `value` = t_k in seconds. It is the last message of a batch: every telemetry message
//!    due at or before t_k has been sent before it. A newly connected peer gets a snapshot of
//!    every enabled stream at t_k (HEARTBEAT first) and then this marker, so it can start.
//! 2. Companion -> emulator: any commands for the period [t_k, t_k+1) (DO_SET_SERVO,
//!    RC_CHANNELS_OVERRIDE, SET_MESSAGE_INTERVAL, ...), then `LOCKSTEP` with
//!    `time_boot_ms` = t_k, the time of the marker it answers, and `value` = how far to
//!    advance in seconds (0 or less: the emulator's `--period`, default 0.5 s). Commands are
//!    applied in arrival order, all before the step, so they act from t_k on.
//! 3. The emulator integrates to t_k+1 = t_k + period (whole integration steps, at least
//!    one), sends the telemetry due in (t_k, t_k+1] stamped on the simulated clock, then the
//!    marker for t_k+1, and waits again. Until the first companion marker time stays at 0.
//!
//! A marker for an older time is a duplicate and is ignored; one for a time the emulator has
//! not reached is refused with a STATUSTEXT (the companion is confused about the clock).
//! With the same scenario, noise seed and command sequence the telemetry is identical from
//! run to run. Over UDP, ordering is what the loopback gives; TCP is the lockstep transport.

use mavlink::dialects::ardupilotmega::MavMessage;

use super::named_value::{float_name, named_float};

/// Name of the marker NAMED_VALUE_FLOAT.
pub const MARKER_NAME: &str = "LOCKSTEP";

/// A lockstep marker, either direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Marker {
    /// Simulated time the marker refers to, ms since boot.
    pub time_boot_ms: u32,
    /// Emulator -> companion: the time in s; companion -> emulator: seconds to advance.
    pub value: f32,
}

impl Marker {
    /// The marker as a message.
    pub fn message(&self) -> MavMessage {
        named_float(self.time_boot_ms, MARKER_NAME, self.value)
    }

    /// The marker in `msg`, if it is one.
    pub fn parse(msg: &MavMessage) -> Option<Marker> {
        match msg {
            MavMessage::NAMED_VALUE_FLOAT(m) if float_name(&m.name) == MARKER_NAME => {
                Some(Marker {
                    time_boot_ms: m.time_boot_ms,
                    value: m.value,
                })
            }
            _ => None,
        }
    }
}

/// The marker the emulator sends at simulated time `t_us`.
pub fn emulator_marker(t_us: u64) -> Marker {
    Marker {
        time_boot_ms: (t_us / 1000) as u32,
        value: (t_us as f64 * 1e-6) as f32,
    }
}

/// What to do with a companion's marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Integrate up to this simulated time, us, then send the next marker.
    AdvanceTo(u64),
    /// A repeat of a marker already acted on: nothing to do.
    Stale,
    /// A time the emulator has not reached: refuse.
    Ahead,
}

/// The lockstep rule: the default period and the integration step it is rounded to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Lockstep {
    /// Default advance per marker, us.
    pub period_us: u64,
    /// Integration step, us.
    pub step_us: u64,
}

impl Lockstep {
    /// The rule for `period_s` (rounded to whole steps of `step_us`, at least one).
    pub fn new(period_s: f64, step_us: u64) -> Self {
        let step_us = step_us.max(1);
        Lockstep {
            period_us: round_to_steps(period_s, step_us),
            step_us,
        }
    }

    /// Decides on a companion `marker` when the simulated clock reads `now_us`.
    pub fn decide(&self, marker: &Marker, now_us: u64) -> Decision {
        let now_ms = (now_us / 1000) as u32;
        match marker.time_boot_ms.cmp(&now_ms) {
            std::cmp::Ordering::Less => Decision::Stale,
            std::cmp::Ordering::Greater => Decision::Ahead,
            std::cmp::Ordering::Equal => {
                let value = f64::from(marker.value);
                let span = if value.is_finite() && value > 0.0 {
                    round_to_steps(value, self.step_us)
                } else {
                    self.period_us
                };
                Decision::AdvanceTo(now_us + span)
            }
        }
    }
}

fn round_to_steps(seconds: f64, step_us: u64) -> u64 {
    let steps = (seconds * 1e6 / step_us as f64).round();
    // At most a day per marker: a huge value is a mistake, not a request to hang.
    let steps = if steps.is_finite() {
        steps.clamp(1.0, 86_400e6 / step_us as f64)
    } else {
        1.0
    };
    steps as u64 * step_us
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn markers_round_trip() {
        let m = emulator_marker(1_500_000);
        assert_eq!(m.time_boot_ms, 1500);
        assert_eq!(Marker::parse(&m.message()), Some(m));
        assert_eq!(
            Marker::parse(&named_float(10, "AppWndSpd", 1.0)),
            None,
            "other named values are not markers"
        );
    }

    #[test]
    fn decisions() {
        let ls = Lockstep::new(0.5, 20_000);
        assert_eq!(ls.period_us, 500_000);
        let at = |ms, value| Marker {
            time_boot_ms: ms,
            value,
        };
        assert_eq!(
            ls.decide(&at(1000, 0.0), 1_000_000),
            Decision::AdvanceTo(1_500_000)
        );
        assert_eq!(
            ls.decide(&at(1000, 0.1), 1_000_000),
            Decision::AdvanceTo(1_100_000)
        );
        assert_eq!(
            ls.decide(&at(1000, 0.001), 1_000_000),
            Decision::AdvanceTo(1_020_000),
            "at least one step"
        );
        assert_eq!(
            ls.decide(&at(1000, f32::NAN), 1_000_000),
            Decision::AdvanceTo(1_500_000)
        );
        assert_eq!(ls.decide(&at(500, 0.0), 1_000_000), Decision::Stale);
        assert_eq!(ls.decide(&at(1500, 0.0), 1_000_000), Decision::Ahead);
        assert_eq!(Lockstep::new(0.33, 20_000).period_us, 340_000);
    }
}
