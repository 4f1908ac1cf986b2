//! A sailing log as the fit needs it: at each instant the measured motion (heading, heel,
//! surge, sway, yaw and roll rate), the applied sail and rudder, and the measured true wind.
//! Readers of the project's CSV and of `.tlog` files produce one of these; `check` refuses a
//! log that cannot identify anything and says what is missing.

use crate::model::{wrap_pi, Input, State, TrueWind};

/// One instant of a log, SI units and radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogSample {
    /// Time, s.
    pub t: f64,
    /// Measured motion (positions are not used by the fit).
    pub state: State,
    /// Sail and rudder applied from this instant on.
    pub input: Input,
    /// Measured true wind (NaN speed when the sensor gave nothing).
    pub wind: TrueWind,
}

/// A log in time order.
#[derive(Debug, Clone, Default)]
pub struct FitLog {
    /// The samples.
    pub samples: Vec<LogSample>,
}

/// What the fit needs from a log (the thresholds `check` applies).
#[derive(Debug, Clone, Copy)]
pub struct LogRequirements {
    /// Shortest usable log, s.
    pub min_duration_s: f64,
    /// Largest time between two samples, s.
    pub max_gap_s: f64,
    /// Smallest rudder standard deviation, rad (zig-zags move the rudder).
    pub min_rudder_std: f64,
    /// Smallest sail range (max - min), rad (sail sweeps move the sail).
    pub min_sail_range: f64,
    /// Smallest heading range, rad (turns at several wind angles).
    pub min_heading_range: f64,
    /// Smallest mean boat speed, m/s (a boat at rest shows no hydrodynamics).
    pub min_mean_speed: f64,
}

impl Default for LogRequirements {
    fn default() -> Self {
        LogRequirements {
            min_duration_s: 120.0,
            max_gap_s: 2.0,
            min_rudder_std: 3f64.to_radians(),
            min_sail_range: 15f64.to_radians(),
            min_heading_range: 60f64.to_radians(),
            min_mean_speed: 0.5,
        }
    }
}

/// Why a log cannot be fitted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LogProblem {
    /// Too few samples or too short in time.
    #[error("log too short: {duration_s:.0} s with {samples} samples; at least {min_s:.0} s of sailing is needed (sail `sailmpc manoeuvre` for a log worth fitting)")]
    TooShort {
        /// Its length, s.
        duration_s: f64,
        /// Its samples.
        samples: usize,
        /// The minimum, s.
        min_s: f64,
    },
    /// A hole in time.
    #[error("log has a gap of {gap_s:.1} s at t = {at_s:.1} s (at most {max_s:.1} s between samples); cut the log there or log without dropouts")]
    Gap {
        /// Start of the gap, s.
        at_s: f64,
        /// Its length, s.
        gap_s: f64,
        /// The largest allowed, s.
        max_s: f64,
    },
    /// A channel is absent or not finite.
    #[error("log has no {channel} in {missing} of {samples} samples{hint}")]
    Missing {
        /// Which channel.
        channel: &'static str,
        /// How many samples lack it.
        missing: usize,
        /// Of how many.
        samples: usize,
        /// What to do about it.
        hint: &'static str,
    },
    /// The inputs hardly move, so effects cannot be told apart.
    #[error("log has no manoeuvres: {what}; sail rudder zig-zags and sail sweeps at a few wind angles (`sailmpc manoeuvre`)")]
    NoManoeuvres {
        /// What was measured and what is needed.
        what: String,
    },
}

impl FitLog {
    /// Duration from the first to the last sample, s.
    pub fn duration(&self) -> f64 {
        match (self.samples.first(), self.samples.last()) {
            (Some(a), Some(b)) => b.t - a.t,
            _ => 0.0,
        }
    }

    /// Checks that the log can identify the boat; the first problem found, by importance.
    pub fn check(&self, req: &LogRequirements) -> Result<(), LogProblem> {
        let n = self.samples.len();
        if n < 10 || self.duration() < req.min_duration_s {
            return Err(LogProblem::TooShort {
                duration_s: self.duration(),
                samples: n,
                min_s: req.min_duration_s,
            });
        }
        let missing = |channel, hint, bad: &dyn Fn(&LogSample) -> bool| {
            let m = self.samples.iter().filter(|s| bad(s)).count();
            if m > 0 {
                Err(LogProblem::Missing {
                    channel,
                    missing: m,
                    samples: n,
                    hint,
                })
            } else {
                Ok(())
            }
        };
        let wind_hint = ": the sail's forces cannot be modelled without the true wind (log WIND or the apparent wind and a speed sensor)";
        missing("wind speed", wind_hint, &|s| {
            !(s.wind.speed.is_finite() && s.wind.speed > 0.0)
        })?;
        missing("wind direction", wind_hint, &|s| !s.wind.from.is_finite())?;
        missing(
            "sail and rudder",
            " (SERVO_OUTPUT_RAW or the CSV's sail_deg, rudder_deg)",
            &|s| !(s.input.sail.is_finite() && s.input.rudder.is_finite()),
        )?;
        missing("attitude", " (ATTITUDE or heading_deg, heel_deg)", &|s| {
            !(s.state.heading.is_finite()
                && s.state.heel.is_finite()
                && s.state.yaw_rate.is_finite()
                && s.state.roll_rate.is_finite())
        })?;
        missing(
            "velocity",
            " (GLOBAL_POSITION_INT or surge_m_s, sway_m_s)",
            &|s| !(s.state.surge.is_finite() && s.state.sway.is_finite()),
        )?;
        if let Some(w) = self
            .samples
            .windows(2)
            .find(|w| w[1].t - w[0].t > req.max_gap_s)
        {
            return Err(LogProblem::Gap {
                at_s: w[0].t,
                gap_s: w[1].t - w[0].t,
                max_s: req.max_gap_s,
            });
        }
        if let Some(w) = self.samples.windows(2).find(|w| w[1].t <= w[0].t) {
            return Err(LogProblem::Gap {
                at_s: w[0].t,
                gap_s: w[1].t - w[0].t,
                max_s: req.max_gap_s,
            });
        }
        let rudder: Vec<f64> = self.samples.iter().map(|s| s.input.rudder).collect();
        let sail_min = self
            .samples
            .iter()
            .map(|s| s.input.sail)
            .fold(f64::MAX, f64::min);
        let sail_max = self
            .samples
            .iter()
            .map(|s| s.input.sail)
            .fold(f64::MIN, f64::max);
        let mean_speed = self.samples.iter().map(|s| s.state.surge).sum::<f64>() / n as f64;
        let mut lacks = Vec::new();
        if std_dev(&rudder) < req.min_rudder_std {
            lacks.push(format!(
                "rudder varies by {:.1} deg (std), at least {:.1} deg needed",
                std_dev(&rudder).to_degrees(),
                req.min_rudder_std.to_degrees()
            ));
        }
        if sail_max - sail_min < req.min_sail_range {
            lacks.push(format!(
                "sail spans {:.1} deg, at least {:.1} deg needed",
                (sail_max - sail_min).to_degrees(),
                req.min_sail_range.to_degrees()
            ));
        }
        let heading_range = self.heading_range();
        if heading_range < req.min_heading_range {
            lacks.push(format!(
                "heading spans {:.0} deg, at least {:.0} deg needed",
                heading_range.to_degrees(),
                req.min_heading_range.to_degrees()
            ));
        }
        if mean_speed < req.min_mean_speed {
            lacks.push(format!(
                "mean surge {mean_speed:.2} m/s, at least {:.1} m/s needed",
                req.min_mean_speed
            ));
        }
        if !lacks.is_empty() {
            return Err(LogProblem::NoManoeuvres {
                what: lacks.join("; "),
            });
        }
        Ok(())
    }

    /// Range of the unwrapped heading, rad.
    fn heading_range(&self) -> f64 {
        let mut h = match self.samples.first() {
            Some(s) => s.state.heading,
            None => return 0.0,
        };
        let (mut lo, mut hi) = (h, h);
        for w in self.samples.windows(2) {
            h += wrap_pi(w[1].state.heading - w[0].state.heading);
            lo = lo.min(h);
            hi = hi.max(h);
        }
        hi - lo
    }
}

fn std_dev(x: &[f64]) -> f64 {
    if x.is_empty() {
        return 0.0;
    }
    let m = x.iter().sum::<f64>() / x.len() as f64;
    (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64).sqrt()
}

impl FitLog {
    /// The log with its wind averaged over a centred window of `span_s` seconds (as a vector,
    /// so directions near north average right). A vane and an anemometer are noisy at the
    /// sample rate while the wind the sail feels over a second is the mean; fitting through the
    /// raw noise biases the sail coefficients (noise in an input is not noise in an output).
    pub fn with_smoothed_wind(&self, span_s: f64) -> FitLog {
        let s = &self.samples;
        let (mut lo, mut hi) = (0usize, 0usize);
        let (mut sn, mut se) = (0.0, 0.0);
        let mut out = s.clone();
        for (i, o) in out.iter_mut().enumerate() {
            let t = s[i].t;
            while hi < s.len() && s[hi].t <= t + span_s / 2.0 {
                let (n, e) = s[hi].wind.velocity_ned();
                sn += n;
                se += e;
                hi += 1;
            }
            while s[lo].t < t - span_s / 2.0 {
                let (n, e) = s[lo].wind.velocity_ned();
                sn -= n;
                se -= e;
                lo += 1;
            }
            let k = (hi - lo) as f64;
            let (n, e) = (sn / k, se / k);
            // The air moves towards (n, e); it comes from the opposite direction.
            o.wind = TrueWind {
                speed: n.hypot(e),
                from: crate::model::wrap_2pi((-e).atan2(-n)),
            };
        }
        FitLog { samples: out }
    }
}
