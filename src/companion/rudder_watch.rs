//! The guard against a controller that does not know its boat: a rudder driven from one stop to
//! the other and back, again and again, is what an MPC predicting with the wrong model does
//! (measured beside ArduPilot's SITL sailboat, whose kinematic yaw is nothing like Fujin's: the
//! rudder went 1000 / 2000 us alternately for 25 s). Pure: the loop hands it each commanded
//! rudder angle with its time; it says when to give the boat back to the flight controller.
//!
//! The rule: a *swing* is a commanded rudder at one stop (|rudder| >= 90 % of RUD_MAX) after the
//! last commanded stop was the other one. [`SWINGS`] swings within [`WINDOW_S`] trip the guard.
//! A tack puts the rudder hard over once or twice, never four times in 20 s.

use std::collections::VecDeque;

/// Swings within the window that trip the guard.
pub const SWINGS: usize = 4;
/// The window, s.
pub const WINDOW_S: f64 = 20.0;
/// Fraction of the rudder's travel that counts as a stop.
pub const STOP_FRACTION: f64 = 0.9;

/// The watch over the commanded rudder.
#[derive(Debug, Clone)]
pub struct RudderWatch {
    rudder_max: f64,
    /// The side (+1 starboard, -1 port) of the last stop commanded.
    last_stop: Option<f64>,
    /// Times of the swings still inside the window, s.
    swings: VecDeque<f64>,
    tripped: bool,
}

impl RudderWatch {
    /// A watch over a rudder of travel +-`rudder_max` rad.
    pub fn new(rudder_max: f64) -> Self {
        RudderWatch {
            rudder_max,
            last_stop: None,
            swings: VecDeque::new(),
            tripped: false,
        }
    }

    /// Folds in the rudder commanded at `t` s; true exactly once, when the guard trips.
    pub fn observe(&mut self, t: f64, rudder: f64) -> bool {
        if self.tripped {
            return false;
        }
        while self.swings.front().is_some_and(|&t0| t - t0 > WINDOW_S) {
            self.swings.pop_front();
        }
        if rudder.abs() >= STOP_FRACTION * self.rudder_max {
            let side = rudder.signum();
            if self.last_stop.is_some_and(|s| s != side) {
                self.swings.push_back(t);
            }
            self.last_stop = Some(side);
        }
        self.tripped = self.swings.len() >= SWINGS;
        self.tripped
    }

    /// Whether the guard has tripped (until [`RudderWatch::reset`]).
    pub fn tripped(&self) -> bool {
        self.tripped
    }

    /// Starts afresh: the pilot or the ground station engaged the companion again.
    pub fn reset(&mut self) {
        *self = RudderWatch::new(self.rudder_max);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MAX: f64 = 0.61;

    #[test]
    fn stop_to_stop_every_half_second_trips_within_two_seconds() {
        let mut w = RudderWatch::new(MAX);
        let mut tripped_at = None;
        for k in 0..40 {
            let t = 0.5 * f64::from(k);
            let rudder = if k % 2 == 0 { MAX } else { -MAX };
            if w.observe(t, rudder) {
                tripped_at = Some(t);
                break;
            }
        }
        // The first stop is no swing; the next four are.
        assert_eq!(tripped_at, Some(2.0));
        assert!(w.tripped());
        assert!(!w.observe(2.5, -MAX), "trips once");
    }

    #[test]
    fn tacks_and_a_busy_but_unsaturated_rudder_do_not_trip() {
        let mut w = RudderWatch::new(MAX);
        // Tacks every 30 s, hard over one way then the other, with gentle steering between.
        for k in 0..600 {
            let t = 0.5 * f64::from(k);
            let phase = t % 30.0;
            let rudder = if phase < 3.0 {
                if ((t / 30.0) as u32).is_multiple_of(2) {
                    MAX
                } else {
                    -MAX
                }
            } else {
                0.8 * MAX * (t * 2.0).sin()
            };
            assert!(!w.observe(t, rudder), "tripped at {t} s");
        }
    }

    #[test]
    fn swings_older_than_the_window_are_forgotten() {
        let mut w = RudderWatch::new(MAX);
        for (k, t) in [0.0, 8.0, 16.0, 24.0, 32.0, 40.0].into_iter().enumerate() {
            let rudder = if k % 2 == 0 { MAX } else { -MAX };
            assert!(!w.observe(t, rudder), "at {t}");
        }
        w.reset();
        assert!(!w.tripped());
    }
}
