//! The wind field of a scenario: a schedule of speeds and directions over time (the paper's
//! stepped 3 / 5 / 8 m/s side wind, direction shifts), optional linear ramps between segments,
//! and seeded gusts. `WindField::at(t)` is a pure function of time, so a run repeats exactly.

use std::f64::consts::TAU;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;

use crate::model::{wrap_2pi, wrap_pi, TrueWind};

/// One segment of the schedule, in force from `start_s` until the next segment starts.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WindSegment {
    /// Start time, s.
    pub start_s: f64,
    /// Mean true wind speed, m/s.
    pub speed: f64,
    /// Direction the wind comes from, compass deg.
    pub from_deg: f64,
}

/// Gusts: zero-mean random fluctuations of speed and direction, repeatable from a seed.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct GustSpec {
    /// Random seed; the same seed gives the same gusts.
    pub seed: u64,
    /// Standard deviation of the speed fluctuation, m/s.
    pub speed_std: f64,
    /// Standard deviation of the direction fluctuation, deg.
    #[serde(default)]
    pub direction_std_deg: f64,
    /// Typical gust duration, s.
    #[serde(default = "default_gust_time")]
    pub time_scale_s: f64,
}

fn default_gust_time() -> f64 {
    8.0
}

/// The wind section of a scenario file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct WindSpec {
    /// Schedule segments, in time order; the first starts at 0.
    pub segments: Vec<WindSegment>,
    /// Duration of the linear transition into each new segment, s (0 = a step).
    #[serde(default)]
    pub ramp_s: f64,
    /// Optional gusts on top of the schedule.
    pub gusts: Option<GustSpec>,
}

/// A ready-to-evaluate wind field.
#[derive(Debug, Clone)]
pub struct WindField {
    segments: Vec<WindSegment>,
    ramp_s: f64,
    speed_gust: Vec<Harmonic>,
    direction_gust: Vec<Harmonic>,
}

/// One sinusoid of a gust process: amplitude, angular frequency (rad/s), phase (rad).
#[derive(Debug, Clone, Copy)]
struct Harmonic {
    amplitude: f64,
    omega: f64,
    phase: f64,
}

/// Sinusoids per gust process: enough for an irregular-looking signal, cheap to evaluate.
const HARMONICS: usize = 24;

impl WindSpec {
    /// A constant wind.
    pub fn constant(speed: f64, from_deg: f64) -> Self {
        WindSpec {
            segments: vec![WindSegment {
                start_s: 0.0,
                speed,
                from_deg,
            }],
            ramp_s: 0.0,
            gusts: None,
        }
    }

    /// Checks the schedule; the error names the offending field.
    pub fn validate(&self) -> Result<(), String> {
        if self.segments.is_empty() {
            return Err("wind.segments: at least one segment is needed".into());
        }
        for (i, s) in self.segments.iter().enumerate() {
            let field = |name: &str| format!("wind.segments[{i}].{name}");
            if !s.start_s.is_finite() || s.start_s < 0.0 {
                return Err(format!(
                    "{} = {}: must be a time >= 0 s",
                    field("start_s"),
                    s.start_s
                ));
            }
            if !s.speed.is_finite() || s.speed < 0.0 || s.speed > 60.0 {
                return Err(format!(
                    "{} = {}: must be 0..60 m/s",
                    field("speed"),
                    s.speed
                ));
            }
            if !s.from_deg.is_finite() {
                return Err(format!(
                    "{} = {}: must be a finite angle",
                    field("from_deg"),
                    s.from_deg
                ));
            }
            if i == 0 && s.start_s != 0.0 {
                return Err(format!(
                    "{} = {}: the first segment must start at 0",
                    field("start_s"),
                    s.start_s
                ));
            }
            if i > 0 && s.start_s <= self.segments[i - 1].start_s {
                return Err(format!(
                    "{} = {}: segments must be in increasing time",
                    field("start_s"),
                    s.start_s
                ));
            }
        }
        if !self.ramp_s.is_finite() || self.ramp_s < 0.0 {
            return Err(format!("wind.ramp_s = {}: must be >= 0 s", self.ramp_s));
        }
        if let Some(g) = &self.gusts {
            if !g.speed_std.is_finite() || g.speed_std < 0.0 {
                return Err(format!(
                    "wind.gusts.speed_std = {}: must be >= 0 m/s",
                    g.speed_std
                ));
            }
            if !g.direction_std_deg.is_finite() || g.direction_std_deg < 0.0 {
                return Err(format!(
                    "wind.gusts.direction_std_deg = {}: must be >= 0 deg",
                    g.direction_std_deg
                ));
            }
            if !g.time_scale_s.is_finite() || g.time_scale_s <= 0.0 {
                return Err(format!(
                    "wind.gusts.time_scale_s = {}: must be > 0 s",
                    g.time_scale_s
                ));
            }
        }
        Ok(())
    }

    /// Builds the field (the gust harmonics are drawn once, here, from the seed).
    pub fn field(&self) -> WindField {
        let (speed_gust, direction_gust) = match &self.gusts {
            Some(g) => {
                let mut rng = ChaCha8Rng::seed_from_u64(g.seed);
                (
                    harmonics(&mut rng, g.speed_std, g.time_scale_s),
                    harmonics(&mut rng, g.direction_std_deg.to_radians(), g.time_scale_s),
                )
            }
            None => (Vec::new(), Vec::new()),
        };
        WindField {
            segments: self.segments.clone(),
            ramp_s: self.ramp_s,
            speed_gust,
            direction_gust,
        }
    }
}

/// Draws sinusoids whose sum has standard deviation `std` and periods spread around `time_scale`.
fn harmonics(rng: &mut ChaCha8Rng, std: f64, time_scale: f64) -> Vec<Harmonic> {
    // Equal amplitudes a with K a^2 / 2 = std^2; frequencies log-uniform over two decades
    // centred on the gust time scale, which gives a broad, irregular spectrum.
    let amplitude = std * (2.0 / HARMONICS as f64).sqrt();
    let centre = TAU / time_scale;
    (0..HARMONICS)
        .map(|_| Harmonic {
            amplitude,
            omega: centre * 10f64.powf(rng.gen_range(-1.0..1.0)),
            phase: rng.gen_range(0.0..TAU),
        })
        .collect()
}

fn gust(h: &[Harmonic], t: f64) -> f64 {
    h.iter()
        .map(|c| c.amplitude * (c.omega * t + c.phase).sin())
        .sum()
}

impl WindField {
    /// The true wind at time `t` seconds.
    pub fn at(&self, t: f64) -> TrueWind {
        let i = self
            .segments
            .iter()
            .rposition(|s| s.start_s <= t)
            .unwrap_or(0);
        let seg = &self.segments[i];
        let (mut speed, mut from) = (seg.speed, seg.from_deg.to_radians());
        if i > 0 && self.ramp_s > 0.0 && t < seg.start_s + self.ramp_s {
            let prev = &self.segments[i - 1];
            let k = (t - seg.start_s) / self.ramp_s;
            let prev_from = prev.from_deg.to_radians();
            speed = prev.speed + k * (seg.speed - prev.speed);
            // Veer or back through the smaller angle.
            from = prev_from + k * wrap_pi(from - prev_from);
        }
        speed = (speed + gust(&self.speed_gust, t)).max(0.0);
        from = wrap_2pi(from + gust(&self.direction_gust, t));
        TrueWind { speed, from }
    }

    /// The times at which the schedule changes segment (after the start), s.
    pub fn changes(&self) -> Vec<f64> {
        self.segments.iter().skip(1).map(|s| s.start_s).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sidewind() -> WindSpec {
        WindSpec {
            segments: vec![
                WindSegment {
                    start_s: 0.0,
                    speed: 3.0,
                    from_deg: 180.0,
                },
                WindSegment {
                    start_s: 50.0,
                    speed: 5.0,
                    from_deg: 180.0,
                },
                WindSegment {
                    start_s: 100.0,
                    speed: 8.0,
                    from_deg: 180.0,
                },
            ],
            ramp_s: 0.0,
            gusts: None,
        }
    }

    #[test]
    fn stepped_schedule() {
        let f = sidewind().field();
        assert_eq!(f.at(0.0).speed, 3.0);
        assert_eq!(f.at(49.99).speed, 3.0);
        assert_eq!(f.at(50.0).speed, 5.0);
        assert_eq!(f.at(149.0).speed, 8.0);
        assert!((f.at(10.0).from.to_degrees() - 180.0).abs() < 1e-9);
        assert_eq!(f.changes(), vec![50.0, 100.0]);
    }

    #[test]
    fn ramps_turn_through_the_smaller_angle() {
        let spec = WindSpec {
            segments: vec![
                WindSegment {
                    start_s: 0.0,
                    speed: 4.0,
                    from_deg: 350.0,
                },
                WindSegment {
                    start_s: 10.0,
                    speed: 6.0,
                    from_deg: 30.0,
                },
            ],
            ramp_s: 10.0,
            gusts: None,
        };
        let mid = spec.field().at(15.0);
        assert!((mid.speed - 5.0).abs() < 1e-9);
        assert!(
            (mid.from.to_degrees() - 10.0).abs() < 1e-9,
            "{}",
            mid.from.to_degrees()
        );
    }

    #[test]
    fn gusts_repeat_with_the_seed_and_have_the_stated_spread() {
        let mut spec = WindSpec::constant(6.0, 270.0);
        spec.gusts = Some(GustSpec {
            seed: 7,
            speed_std: 1.0,
            direction_std_deg: 10.0,
            time_scale_s: 8.0,
        });
        let (a, b) = (spec.field(), spec.field());
        let samples: Vec<f64> = (0..20000).map(|k| a.at(k as f64 * 0.1).speed).collect();
        for k in (0..20000).step_by(997) {
            assert_eq!(a.at(k as f64 * 0.1), b.at(k as f64 * 0.1));
        }
        let mean = samples.iter().sum::<f64>() / samples.len() as f64;
        let var = samples.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / samples.len() as f64;
        assert!(
            (mean - 6.0).abs() < 0.3 && (var.sqrt() - 1.0).abs() < 0.3,
            "mean {mean} std {}",
            var.sqrt()
        );
        if let Some(g) = spec.gusts.as_mut() {
            g.seed = 8;
        }
        assert_ne!(
            spec.field().at(12.3),
            a.at(12.3),
            "another seed, other gusts"
        );
    }

    #[test]
    fn bad_schedule_names_the_field() {
        let mut spec = sidewind();
        spec.segments[1].speed = -5.0;
        assert!(spec
            .validate()
            .unwrap_err()
            .contains("wind.segments[1].speed"));
        let mut spec = sidewind();
        spec.segments[2].start_s = 20.0;
        assert!(spec
            .validate()
            .unwrap_err()
            .contains("wind.segments[2].start_s"));
    }
}
