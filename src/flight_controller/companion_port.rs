//! The flight controller's side of its companion: in lockstep, waiting (bounded) for the
//! companion's answer to each period's marker; and what goes on the outputs, the companion's
//! pulses where it holds them, the flight controller's own command (or, in MANUAL, the
//! pilot's RC input) elsewhere.

use std::time::Duration;

use crate::autopilot::{Autopilot, Mode};
use crate::model::Input;
use crate::vehicle_link::ServoConfig;

use super::gcs::RcOverride;
use super::servo_gate::Pulses;

/// In lockstep, whether the companion answers the flight controller's markers: it is waited
/// for from its first answer on, and no longer once it misses one (the flight controller's
/// own sailing carries on, as when a companion dies on a boat).
#[derive(Debug, Default)]
pub(super) struct CompanionClock {
    pub(super) answering: bool,
    /// Nothing heard yet: the companion may still be starting.
    pub(super) first: bool,
}

/// How long a lockstep flight controller waits for its companion's answer, wall time.
const COMPANION_ANSWER_WAIT: Duration = Duration::from_secs(2);
/// How long it waits for the companion's first answer (its start, its mission download).
const COMPANION_START_WAIT: Duration = Duration::from_secs(10);
/// How often, while waiting, the marker goes out again.
const COMPANION_MARKER_AGAIN: Duration = Duration::from_millis(100);

impl CompanionClock {
    /// Waits until the companion has answered the marker for `now_ms` (bounded); a text to
    /// send when it stopped answering.
    /// `again` sends the marker once more: every COMPANION_MARKER_AGAIN while waiting, so that
    /// a marker sent before the companion's first message (the port knew no peer yet) or a
    /// lost datagram does not stall the run.
    pub(super) async fn wait(
        &mut self,
        markers: &mut tokio::sync::watch::Receiver<Option<u32>>,
        now_ms: u64,
        again: impl Fn(),
    ) -> Option<&'static str> {
        if !self.answering {
            // Its first answer, or its first since it last missed one.
            self.answering = markers.has_changed().unwrap_or(false);
            if !self.answering {
                return None;
            }
        }
        let wait = if self.first {
            COMPANION_START_WAIT
        } else {
            COMPANION_ANSWER_WAIT
        };
        let deadline = tokio::time::Instant::now() + wait;
        loop {
            if markers
                .borrow_and_update()
                .is_some_and(|t| u64::from(t) >= now_ms)
            {
                self.first = false;
                return None;
            }
            let until = deadline.min(tokio::time::Instant::now() + COMPANION_MARKER_AGAIN);
            match tokio::time::timeout_at(until, markers.changed()).await {
                Ok(Ok(())) => continue,
                Err(_) if until < deadline => again(),
                _ => {
                    self.first = false;
                    // Until it answers again: its next marker makes it count once more.
                    self.answering = false;
                    return Some("Companion not answering: flight controller sails");
                }
            }
        }
    }
}

/// What the flight controller puts on its outputs: the companion's pulses where it holds
/// them, its own controller's elsewhere (None: nothing commanded).
pub(super) fn fc_output(own: Option<Input>, pulses: Pulses, servos: &ServoConfig) -> Option<Input> {
    let own = own?;
    Some(Input {
        rudder: pulses
            .rudder
            .map_or(own.rudder, |p| servos.rudder.angle(f64::from(p))),
        sail: pulses
            .sail
            .map_or(own.sail, |p| servos.sail.angle(f64::from(p))),
    })
}

/// The flight controller's own command for its outputs: armed in MANUAL, the pilot's RC
/// input (the ground station's override), the outputs staying where they are (`last_pwm`)
/// without one; otherwise what its controller commanded (`own`).
pub(super) fn own_output(
    ap: &Autopilot,
    rc: RcOverride,
    last_pwm: Option<(u16, u16)>,
    servos: &ServoConfig,
    own: Option<Input>,
) -> Option<Input> {
    if !(ap.armed() && ap.mode() == Mode::Manual) {
        return own;
    }
    let rudder = rc.rudder.or(last_pwm.map(|l| l.0));
    let sail = rc.sail.or(last_pwm.map(|l| l.1));
    rudder.zip(sail).map(|(r, s)| Input {
        rudder: servos.rudder.angle(f64::from(r)),
        sail: servos.sail.angle(f64::from(s)),
    })
}

/// The pulses (rudder, sail) on the outputs: the companion's where it holds them, those of
/// `output` elsewhere. With nothing commanded yet (disarmed since boot) the outputs stay as
/// they were (`last`), or as the vehicle reports them (`reported`, SERVO_OUTPUT_RAW's
/// channels).
pub(super) fn output_pwm(
    output: Option<Input>,
    pulses: Pulses,
    servos: &ServoConfig,
    last: Option<(u16, u16)>,
    reported: impl FnOnce() -> Option<[u16; 16]>,
) -> Option<(u16, u16)> {
    match output {
        Some(u) => Some((
            pulses.rudder.unwrap_or_else(|| servos.rudder_pwm(u.rudder)),
            pulses.sail.unwrap_or_else(|| servos.sail_pwm(u.sail)),
        )),
        None => last.or_else(|| {
            reported().map(|p| {
                let at = |ch: u8| p[usize::from(ch.max(1) - 1)];
                (at(servos.rudder_channel), at(servos.sail_channel))
            })
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Boat;

    #[test]
    fn manual_follows_the_pilots_rc_and_holds_without_it() {
        let servos = ServoConfig::default();
        let mut ap = Autopilot::new(Boat::fujin(), crate::default_params());
        let own = Some(Input::from_degrees(10.0, 5.0));
        let rc = RcOverride {
            rudder: Some(1500),
            sail: None,
        };
        assert_eq!(
            own_output(&ap, rc, None, &servos, own),
            own,
            "disarmed: own"
        );
        ap.set_home(crate::guidance::geo::GeoOrigin::from_degrees(
            36.0664, 120.37,
        ));
        ap.arm(true, false).expect("arms");
        ap.set_mode(Mode::Manual).expect("manual");
        assert_eq!(
            own_output(&ap, rc, None, &servos, own),
            None,
            "no sail input"
        );
        let held = own_output(&ap, rc, Some((1700, 1300)), &servos, own).expect("held");
        assert_eq!(held.rudder, servos.rudder.angle(1500.0));
        assert_eq!(held.sail, servos.sail.angle(1300.0));
    }

    #[test]
    fn the_companions_pulses_win_and_nothing_commanded_keeps_the_outputs() {
        let servos = ServoConfig::default();
        let u = Input::from_degrees(20.0, 5.0);
        let pulses = Pulses {
            rudder: Some(1600),
            sail: None,
        };
        assert_eq!(
            output_pwm(Some(u), pulses, &servos, None, || None),
            Some((1600, servos.sail_pwm(u.sail)))
        );
        let none = Pulses {
            rudder: None,
            sail: None,
        };
        assert_eq!(
            output_pwm(None, none, &servos, Some((1400, 1100)), || None),
            Some((1400, 1100))
        );
        let mut raw = [0u16; 16];
        raw[usize::from(servos.rudder_channel - 1)] = 1450;
        raw[usize::from(servos.sail_channel - 1)] = 1200;
        assert_eq!(
            output_pwm(None, none, &servos, None, || Some(raw)),
            Some((1450, 1200))
        );
    }
}
