//! The emulated flight controller's side of the companion's servo contract: what
//! `ardupilot/scripts/sailmpc_servo.lua` does on a real ArduPilot, for `sailmpc sim`'s flight
//! controller. A MAV_CMD_USER_1 from the companion (param1 rudder us, param2 mainsail us,
//! param3 hold ms; 0 gives that output back at once) is taken only while the flight
//! controller lets the companion sail (armed in AUTO, [`may_steer`]); the pulses then win over
//! the flight controller's own until their hold runs out, and leaving AUTO or disarming gives
//! both outputs back at once. Pure: the vehicle clock is an argument.
//!
//! The parsing and the hold table are the emulator's ([`crate::protocol::outputs`]), so the two
//! stand-ins for the script cannot disagree on what a command means.

use mavlink::dialects::ardupilotmega::MavResult;

use crate::protocol::outputs::{self, Holds};

use crate::autopilot::Mode;

/// Output slots of the table (the rudder and mainsail outputs are found by the caller).
const RUDDER: u8 = 1;
const SAIL: u8 = 2;

/// Whether the companion may steer: armed in AUTO, the modes the script lets it sail in.
pub fn may_steer(armed: bool, mode: Mode) -> bool {
    armed && mode == Mode::Auto
}

/// The companion's holds on the rudder and mainsail outputs.
#[derive(Debug, Clone, Default)]
pub struct ServoGate {
    holds: Holds,
    steering: bool,
}

/// The pulses in force now: each `None` is the flight controller's own.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pulses {
    /// Rudder, us.
    pub rudder: Option<u16>,
    /// Mainsail, us.
    pub sail: Option<u16>,
}

impl ServoGate {
    /// One MAV_CMD_USER_1 at vehicle time `now_us`: its result and the script's STATUSTEXT,
    /// if one is due.
    pub fn command(
        &mut self,
        p: [f32; 3],
        allowed: bool,
        now_us: u64,
    ) -> (MavResult, Option<&'static str>) {
        let Some(req) = outputs::parse_request(p[0], p[1], p[2]) else {
            return (MavResult::MAV_RESULT_DENIED, None);
        };
        if !allowed {
            return (MavResult::MAV_RESULT_TEMPORARILY_REJECTED, None);
        }
        let until = now_us + req.hold_us;
        for (slot, pulse) in [(RUDDER, req.rudder), (SAIL, req.sail)] {
            match pulse {
                Some(pwm) => self.holds.set(slot, pwm, until),
                None => {
                    self.holds.release(slot);
                }
            }
        }
        let applied = req.rudder.is_some() || req.sail.is_some();
        let text = (applied && !self.steering).then(|| {
            self.steering = true;
            outputs::STEERING_TEXT
        });
        (MavResult::MAV_RESULT_ACCEPTED, text)
    }

    /// The pulses in force at `now_us`, dropping holds that ran out; with the script's
    /// "released" text when the companion no longer holds any output.
    pub fn pulses(&mut self, now_us: u64) -> (Pulses, Option<&'static str>) {
        self.holds.expire(now_us);
        let pulses = Pulses {
            rudder: self.holds.pulse(RUDDER, now_us),
            sail: self.holds.pulse(SAIL, now_us),
        };
        (pulses, self.released_text())
    }

    /// The flight controller takes both outputs back at once (a mode change, a disarm).
    pub fn release(&mut self) -> Option<&'static str> {
        self.holds.clear();
        self.released_text()
    }

    fn released_text(&mut self) -> Option<&'static str> {
        (self.steering && self.holds.is_empty()).then(|| {
            self.steering = false;
            outputs::RELEASED_TEXT
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_armed_auto_lets_the_companion_steer() {
        assert!(may_steer(true, Mode::Auto));
        for mode in [
            Mode::Manual,
            Mode::Hold,
            Mode::Loiter,
            Mode::Rtl,
            Mode::Guided,
        ] {
            assert!(!may_steer(true, mode), "{mode:?}");
        }
        assert!(!may_steer(false, Mode::Auto));
    }

    #[test]
    fn pulses_hold_for_their_time_and_the_texts_come_once() {
        let mut g = ServoGate::default();
        let (r, t) = g.command([1600.0, 1800.0, 300.0], true, 0);
        assert_eq!(
            (r, t),
            (MavResult::MAV_RESULT_ACCEPTED, Some(outputs::STEERING_TEXT))
        );
        assert_eq!(g.command([1600.0, 1800.0, 300.0], true, 100_000).1, None);
        let (p, t) = g.pulses(399_999);
        assert_eq!((p.rudder, p.sail, t), (Some(1600), Some(1800), None));
        let (p, t) = g.pulses(400_000);
        assert_eq!(
            (p.rudder, p.sail, t),
            (None, None, Some(outputs::RELEASED_TEXT))
        );
        assert_eq!(g.pulses(500_000).1, None);
    }

    #[test]
    fn refused_and_denied_commands_apply_nothing() {
        let mut g = ServoGate::default();
        let r = g.command([1600.0, 1800.0, 0.0], false, 0).0;
        assert_eq!(r, MavResult::MAV_RESULT_TEMPORARILY_REJECTED);
        assert_eq!(
            g.command([700.0, 1800.0, 0.0], true, 0).0,
            MavResult::MAV_RESULT_DENIED
        );
        assert_eq!(
            g.pulses(1).0,
            Pulses {
                rudder: None,
                sail: None
            }
        );
    }

    #[test]
    fn a_zero_pulse_or_a_release_gives_outputs_back_at_once() {
        let mut g = ServoGate::default();
        g.command([1600.0, 1800.0, 0.0], true, 0);
        g.command([0.0, 1800.0, 0.0], true, 1000);
        assert_eq!(
            g.pulses(2000).0,
            Pulses {
                rudder: None,
                sail: Some(1800)
            }
        );
        assert_eq!(g.release(), Some(outputs::RELEASED_TEXT));
        assert_eq!(
            g.pulses(3000).0,
            Pulses {
                rudder: None,
                sail: None
            }
        );
        assert_eq!(g.release(), None);
    }
}
