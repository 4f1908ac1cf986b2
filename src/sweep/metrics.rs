//! What one run of one cell achieved, from its time series and arrival log: whether and when
//! it reached the waypoint, how far off the leg it strayed, how far it heeled, how often the
//! controller fell back, and how many times it tacked or gybed. SI units and radians.

use crate::experiment::{mean, Run};
use crate::scenario::{TimeSeries, Waypoint};

/// The apparent wind must be this far off the bow and the stern to say which side it is on,
/// rad (15 deg): a boat head to wind, or running dead downwind in a shifty breeze, has it
/// flicking from side to side without any manoeuvre.
pub const MANOEUVRE_HYSTERESIS: f64 = 15.0 * std::f64::consts::PI / 180.0;
/// ...and stay on the new side this long before the change counts, s: a tack is a new course
/// held, not a swing through the wind and back.
pub const MANOEUVRE_HOLD_S: f64 = 10.0;

/// Metrics of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunMetrics {
    /// Simulated time of arrival at the waypoint, s; None when not reached within the limit.
    pub arrival_s: Option<f64>,
    /// Mean |cross-track error| from the leg over the run, m.
    pub mean_cross_track_m: f64,
    /// Max |cross-track error| over the run, m.
    pub max_cross_track_m: f64,
    /// Max |heel| over the run, rad.
    pub max_heel: f64,
    /// Control periods in which the controller fell back to its baseline.
    pub fallbacks: u64,
    /// Tacks: the apparent wind changing side across the bow.
    pub tacks: u32,
    /// Gybes: the apparent wind changing side across the stern.
    pub gybes: u32,
    /// Mean speed over the ground: the path's length over the run's duration, m/s.
    pub mean_speed_m_s: f64,
    /// Straight-line distance from the waypoint when the run ended, m.
    pub distance_left_m: f64,
    /// How long the run lasted (to arrival or to the limit), s.
    pub duration_s: f64,
    /// The boat was knocked flat (|heel| reached 90 deg, or the state stopped being finite
    /// past the model's range) and the run ended there.
    pub capsized: bool,
}

impl RunMetrics {
    /// The metrics of `run`, a single leg ending at `goal`.
    pub fn compute(run: &Run, goal: Waypoint) -> Self {
        let samples = &run.series.samples;
        let xtrack: Vec<f64> = samples
            .iter()
            .filter_map(|s| s.notes.cross_track.map(f64::abs))
            .collect();
        let (tacks, gybes) = manoeuvres(&run.series);
        let path: f64 = samples
            .windows(2)
            .map(|w| {
                let (a, b) = (&w[0].state, &w[1].state);
                (b.north - a.north).hypot(b.east - a.east)
            })
            .sum();
        let duration_s = match (samples.first(), samples.last()) {
            (Some(a), Some(b)) => b.t - a.t,
            _ => 0.0,
        };
        let distance_left_m = samples
            .last()
            .map(|s| (goal.north - s.state.north).hypot(goal.east - s.state.east))
            .unwrap_or(f64::NAN);
        let capsized = samples
            .iter()
            .any(|s| !s.state.is_finite() || s.state.heel.abs() >= std::f64::consts::FRAC_PI_2);
        RunMetrics {
            capsized,
            arrival_s: run.arrivals.iter().find(|a| a.waypoint == 0).map(|a| a.t),
            mean_cross_track_m: mean(xtrack.iter().copied()),
            max_cross_track_m: xtrack.iter().copied().fold(0.0, f64::max),
            max_heel: samples
                .iter()
                .map(|s| s.state.heel.abs())
                .fold(0.0, f64::max),
            fallbacks: run.fallbacks,
            tacks,
            gybes,
            mean_speed_m_s: if duration_s > 0.0 {
                path / duration_s
            } else {
                0.0
            },
            distance_left_m,
            duration_s,
        }
    }

    /// True when the waypoint was reached within the limit.
    pub fn completed(&self) -> bool {
        self.arrival_s.is_some()
    }
}

/// Tacks and gybes in a series: each time the apparent wind settles on the other side of the
/// boat (more than the hysteresis off the bow and the stern, without coming back for the hold
/// time), the change counts as a tack when it came across the bow and as a gybe when it came
/// across the stern.
pub fn manoeuvres(series: &TimeSeries) -> (u32, u32) {
    use std::f64::consts::PI;
    let (mut tacks, mut gybes) = (0, 0);
    // The side the wind has settled on, with the last angle seen there; and a change to the
    // other side under way: when it started, and whether it came across the bow.
    let mut settled: Option<(f64, f64)> = None;
    let mut change: Option<(f64, bool)> = None;
    for s in &series.samples {
        let a = s.forces.apparent_wind.angle;
        if !(MANOEUVRE_HYSTERESIS..=PI - MANOEUVRE_HYSTERESIS).contains(&a.abs()) {
            continue;
        }
        let side = a.signum();
        match settled {
            None => settled = Some((side, a)),
            Some((old, _)) if old == side => {
                settled = Some((side, a));
                change = None;
            }
            Some((_, last)) => {
                // The short way round between the two angles: across the bow when they add up
                // to less than half a turn.
                let (since, across_bow) = *change.get_or_insert((s.t, last.abs() + a.abs() < PI));
                if s.t - since >= MANOEUVRE_HOLD_S {
                    if across_bow {
                        tacks += 1;
                    } else {
                        gybes += 1;
                    }
                    settled = Some((side, a));
                    change = None;
                }
            }
        }
    }
    (tacks, gybes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::ControllerKind;
    use crate::experiment::Arrival;
    use crate::model::{Forces, Input, State, TrueWind};
    use crate::scenario::{Annotations, Sample};

    /// A sample at `t` at (north, east) with this heel, apparent wind angle and cross-track.
    fn sample(t: f64, north: f64, east: f64, heel_deg: f64, awa_deg: f64, xt: f64) -> Sample {
        let mut forces = Forces::default();
        forces.apparent_wind.angle = awa_deg.to_radians();
        Sample {
            t,
            state: State {
                north,
                east,
                heel: heel_deg.to_radians(),
                ..Default::default()
            },
            input: Input::default(),
            wind: TrueWind::default(),
            forces,
            notes: Annotations {
                cross_track: Some(xt),
                target: Some(0),
                ..Default::default()
            },
        }
    }

    fn run(samples: Vec<Sample>, arrivals: Vec<Arrival>) -> Run {
        Run {
            controller: ControllerKind::Collaborative,
            series: TimeSeries { samples },
            arrivals,
            fallbacks: 3,
        }
    }

    #[test]
    fn a_completed_straight_run() {
        // 100 s north at 2 m/s, 1 m off to the right then 3 m to the left, heeling to 8 deg.
        let samples: Vec<Sample> = (0..=1000)
            .map(|k| {
                let t = k as f64 * 0.1;
                let xt = if k < 500 { 1.0 } else { -3.0 };
                let heel = 8.0 * (t / 100.0);
                sample(t, 2.0 * t, 0.0, -heel, 50.0, xt)
            })
            .collect();
        let m = RunMetrics::compute(
            &run(
                samples,
                vec![Arrival {
                    waypoint: 0,
                    t: 99.5,
                }],
            ),
            Waypoint {
                north: 205.0,
                east: 0.0,
            },
        );
        assert!(m.completed());
        assert_eq!(m.arrival_s, Some(99.5));
        assert!((m.mean_cross_track_m - (500.0 + 3.0 * 501.0) / 1001.0).abs() < 1e-9);
        assert_eq!(m.max_cross_track_m, 3.0);
        assert!((m.max_heel.to_degrees() - 8.0).abs() < 1e-9);
        assert_eq!(m.fallbacks, 3);
        assert_eq!((m.tacks, m.gybes), (0, 0));
        assert!((m.mean_speed_m_s - 2.0).abs() < 1e-9);
        assert!((m.distance_left_m - 5.0).abs() < 1e-9);
        assert!((m.duration_s - 100.0).abs() < 1e-9);
    }

    #[test]
    fn a_run_that_never_arrives() {
        let samples = (0..10)
            .map(|k| sample(k as f64, 0.0, 0.0, 1.0, 2.0, 0.5))
            .collect();
        let m = RunMetrics::compute(
            &run(samples, Vec::new()),
            Waypoint {
                north: 300.0,
                east: 0.0,
            },
        );
        assert!(!m.completed());
        assert_eq!(m.arrival_s, None);
        assert_eq!(m.distance_left_m, 300.0);
        assert_eq!(m.mean_speed_m_s, 0.0);
    }

    #[test]
    fn tacks_and_gybes_are_counted_from_the_apparent_wind() {
        // 20 s on each course (1 s a sample): starboard close-hauled, a tack to port through
        // the bow, a swing to starboard and back within 5 s (no tack), a tack back, then bear
        // away onto a run and gybe through the stern, with flicker round the bow and the stern
        // inside the hysteresis.
        let mut awa: Vec<f64> = Vec::new();
        let hold = |a: f64, n: usize, awa: &mut Vec<f64>| awa.extend(std::iter::repeat_n(a, n));
        hold(35.0, 20, &mut awa);
        awa.extend([10.0, -5.0, 8.0, -12.0]);
        hold(-35.0, 20, &mut awa);
        hold(30.0, 5, &mut awa);
        hold(-35.0, 20, &mut awa);
        hold(35.0, 20, &mut awa);
        hold(120.0, 20, &mut awa);
        awa.extend([170.0, -172.0, 175.0]);
        hold(-150.0, 20, &mut awa);
        let samples: Vec<Sample> = awa
            .iter()
            .enumerate()
            .map(|(k, &a)| sample(k as f64, 0.0, 0.0, 0.0, a, 0.0))
            .collect();
        assert_eq!(manoeuvres(&TimeSeries { samples }), (2, 1));
        // Head to wind all the time: no tack however it flickers.
        let flicker = |a: f64| {
            (0..200)
                .map(|k| {
                    sample(
                        k as f64,
                        0.0,
                        0.0,
                        0.0,
                        if k % 2 == 0 { a } else { -a },
                        0.0,
                    )
                })
                .collect()
        };
        assert_eq!(
            manoeuvres(&TimeSeries {
                samples: flicker(10.0)
            }),
            (0, 0)
        );
        // Wind swinging across the beam every few seconds: never held, never counted.
        assert_eq!(
            manoeuvres(&TimeSeries {
                samples: flicker(90.0)
            }),
            (0, 0)
        );
    }
}
