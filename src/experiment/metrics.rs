//! The numbers the paper reports, computed from our time series with the definitions written
//! beside each one (the report repeats them). Means over time are sample means of the 10 Hz log.

use crate::model::wrap_pi;
use crate::scenario::{Sample, TimeSeries};

use super::pilot::Arrival;

/// Length of the settled window at the end of each side-wind phase, s.
pub const SETTLED_WINDOW_S: f64 = 20.0;
/// Band around the settled yaw error that counts as converged, deg.
pub const SETTLING_BAND_DEG: f64 = 2.0;

/// The mean of `values` (NaN when there are none).
pub fn mean(values: impl Iterator<Item = f64>) -> f64 {
    let (sum, n) = values.fold((0.0, 0usize), |(s, n), v| (s + v, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        sum / n as f64
    }
}

fn yaw_error_deg(s: &Sample) -> f64 {
    s.notes
        .heading_ref
        .map(|r| wrap_pi(s.state.heading - r).to_degrees())
        .unwrap_or(f64::NAN)
}

/// ∫|v| dt over the series (trapezoidal), m.
pub fn lateral_distance(series: &TimeSeries) -> f64 {
    series
        .samples
        .windows(2)
        .map(|w| 0.5 * (w[0].state.sway.abs() + w[1].state.sway.abs()) * (w[1].t - w[0].t))
        .sum()
}

/// Side-wind metrics of one run; angles in degrees.
#[derive(Debug, Clone, PartialEq)]
pub struct SidewindMetrics {
    /// Steady roll per phase: mean |phi| over the last 20 s of the phase.
    pub roll: Vec<f64>,
    /// Steady yaw error per phase: mean |psi - psi_d| over the last 20 s of the phase.
    pub yaw_error: Vec<f64>,
    /// Yaw settling time in the first phase: from the start, the time after which the yaw
    /// error stays within 2 deg of its settled (signed mean) value to the end of the phase, s.
    pub yaw_settling_s: f64,
    /// Lateral speed: mean |v| over the whole run, m/s.
    pub lateral_speed: f64,
    /// Lateral displacement: ∫|v| dt over the whole run, m.
    pub lateral_displacement: f64,
    /// Mean sail yaw moment N_sail over 0-12 s, N m.
    pub n_sail_mean_0_12s: f64,
    /// Mean sail thrust X_sail over each whole phase, N.
    pub x_sail_mean: Vec<f64>,
    /// Converged surge per phase: mean u over the last 20 s of the phase, m/s.
    pub surge_converged: Vec<f64>,
    /// Max |phi| over each phase.
    pub roll_max: Vec<f64>,
    /// Mean sail angle over the last 20 s of each phase.
    pub sail_mean: Vec<f64>,
    /// Mean rudder angle over the last 20 s of each phase.
    pub rudder_mean: Vec<f64>,
}

impl SidewindMetrics {
    /// Computes the metrics for phases starting at `phase_starts` and ending at `end`.
    pub fn compute(series: &TimeSeries, phase_starts: &[f64], end: f64) -> Self {
        let mut bounds: Vec<(f64, f64)> = Vec::new();
        for (i, &a) in phase_starts.iter().enumerate() {
            bounds.push((a, phase_starts.get(i + 1).copied().unwrap_or(end)));
        }
        let settled = |&(_, b): &(f64, f64)| series.window(b - SETTLED_WINDOW_S, b);
        let per_phase = |f: &dyn Fn(&Sample) -> f64| -> Vec<f64> {
            bounds.iter().map(|p| mean(settled(p).map(f))).collect()
        };
        let roll = per_phase(&|s| s.state.heel.abs().to_degrees());
        let yaw_error = per_phase(&|s| yaw_error_deg(s).abs());
        let (a0, b0) = bounds[0];
        let settled_signed = mean(settled(&bounds[0]).map(yaw_error_deg));
        let mut settling = a0;
        for s in series.window(a0, b0) {
            if (yaw_error_deg(s) - settled_signed).abs() > SETTLING_BAND_DEG {
                settling = s.t;
            }
        }
        SidewindMetrics {
            roll,
            yaw_error,
            yaw_settling_s: settling - a0,
            lateral_speed: mean(series.samples.iter().map(|s| s.state.sway.abs())),
            lateral_displacement: lateral_distance(series),
            n_sail_mean_0_12s: mean(series.window(0.0, 12.0).map(|s| s.forces.sail.n)),
            x_sail_mean: bounds
                .iter()
                .map(|&(a, b)| mean(series.window(a, b).map(|s| s.forces.sail.x)))
                .collect(),
            surge_converged: per_phase(&|s| s.state.surge),
            roll_max: bounds
                .iter()
                .map(|&(a, b)| {
                    series
                        .window(a, b)
                        .map(|s| s.state.heel.abs().to_degrees())
                        .fold(0.0, f64::max)
                })
                .collect(),
            sail_mean: per_phase(&|s| s.input.sail.to_degrees()),
            rudder_mean: per_phase(&|s| s.input.rudder.to_degrees()),
        }
    }
}

/// Four-point metrics of one run; angles in degrees, lengths in m.
#[derive(Debug, Clone, PartialEq)]
pub struct FourPointMetrics {
    /// Mean surge over the run (start to last arrival or end), m/s.
    pub mean_surge: f64,
    /// Total lateral shift: ∫|v| dt over the run, m.
    pub total_lateral_shift: f64,
    /// Max |cross-track error| on each leg (IV-I, I-II, II-III, III-IV).
    pub max_deviation: Vec<f64>,
    /// Mean |cross-track error| on each leg.
    pub mean_deviation: Vec<f64>,
    /// Arrival time at each waypoint (NaN if never reached), s.
    pub arrival_s: Vec<f64>,
    /// Max |phi| over the run.
    pub roll_max: f64,
    /// Mean |phi| over the run.
    pub roll_mean: f64,
}

impl FourPointMetrics {
    /// Computes the metrics for a run over `legs` legs.
    pub fn compute(series: &TimeSeries, arrivals: &[Arrival], legs: usize) -> Self {
        let on_leg = |leg: usize| {
            series
                .samples
                .iter()
                .filter(move |s| s.notes.target == Some(leg))
        };
        let dev = |s: &Sample| s.notes.cross_track.map(f64::abs).unwrap_or(f64::NAN);
        FourPointMetrics {
            mean_surge: mean(series.samples.iter().map(|s| s.state.surge)),
            total_lateral_shift: lateral_distance(series),
            max_deviation: (0..legs)
                .map(|l| on_leg(l).map(dev).fold(0.0, f64::max))
                .collect(),
            mean_deviation: (0..legs).map(|l| mean(on_leg(l).map(dev))).collect(),
            arrival_s: (0..legs)
                .map(|l| {
                    arrivals
                        .iter()
                        .find(|a| a.waypoint == l)
                        .map(|a| a.t)
                        .unwrap_or(f64::NAN)
                })
                .collect(),
            roll_max: series
                .samples
                .iter()
                .map(|s| s.state.heel.abs().to_degrees())
                .fold(0.0, f64::max),
            roll_mean: mean(
                series
                    .samples
                    .iter()
                    .map(|s| s.state.heel.abs().to_degrees()),
            ),
        }
    }

    /// True when every waypoint was reached.
    pub fn complete(&self) -> bool {
        self.arrival_s.iter().all(|t| t.is_finite())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Forces, Input, State, TrueWind};
    use crate::scenario::Annotations;

    fn sample(t: f64, heading_deg: f64, heel_deg: f64, sway: f64) -> Sample {
        Sample {
            t,
            state: State {
                heading: heading_deg.to_radians(),
                heel: heel_deg.to_radians(),
                sway,
                surge: 2.0,
                ..Default::default()
            },
            input: Input::default(),
            wind: TrueWind::default(),
            forces: Forces::default(),
            notes: Annotations {
                heading_ref: Some(90f64.to_radians()),
                ..Default::default()
            },
        }
    }

    #[test]
    fn sidewind_metrics_follow_their_definitions() {
        // Yaw error 30 deg until t = 10, then a steady 5 deg; heel -4 deg; sway -0.1 m/s.
        let samples = (0..=500)
            .map(|k| {
                let t = k as f64 * 0.1;
                sample(t, if t < 10.0 { 120.0 } else { 95.0 }, -4.0, -0.1)
            })
            .collect();
        let series = TimeSeries { samples };
        let m = SidewindMetrics::compute(&series, &[0.0], 50.0);
        assert!((m.roll[0] - 4.0).abs() < 1e-9);
        assert!((m.yaw_error[0] - 5.0).abs() < 1e-9);
        assert!(
            (m.yaw_settling_s - 9.9).abs() < 1e-9,
            "{}",
            m.yaw_settling_s
        );
        assert!((m.lateral_speed - 0.1).abs() < 1e-12);
        assert!((m.lateral_displacement - 5.0).abs() < 1e-9);
    }
}
