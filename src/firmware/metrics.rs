//! What a run on the firmware is judged by, from the physics' truth and the flight
//! controller's arrivals: the time to each mark from the mission's start, the mean |cross-track|
//! of each leg and their sum, heel, tacks and gybes, and the companion's share of the control
//! periods. The same numbers for every flight controller and controller, so a table of them is
//! a fair comparison.

use crate::guidance::{Leg, Point};
use crate::model::wrap_pi;

/// One truth sample of the mission, in the local frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Time since the mission's start, s.
    pub t: f64,
    /// North, m.
    pub north: f64,
    /// East, m.
    pub east: f64,
    /// Heading, rad.
    pub heading: f64,
    /// Heel, rad.
    pub heel: f64,
    /// The true wind's direction (where it comes from), rad.
    pub wind_from: f64,
}

/// The figures of one run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunMetrics {
    /// Time of each mark from the mission's start, s (None: not reached), marks 1.. in order.
    pub marks: Vec<Option<f64>>,
    /// Mean |cross-track| of each leg sailed, m (leg k from mark k-1, or the start, to mark k).
    pub leg_mean_xtrack: Vec<Option<f64>>,
    /// Largest |heel|, deg.
    pub max_heel_deg: f64,
    /// Mean |heel|, deg.
    pub mean_heel_deg: f64,
    /// The heading crossed the wind's direction (a tack).
    pub tacks: u32,
    /// The heading crossed the downwind direction (a gybe).
    pub gybes: u32,
}

impl RunMetrics {
    /// The time to the last mark, s, if every mark was reached.
    pub fn arrival(&self) -> Option<f64> {
        if self.marks.iter().all(Option::is_some) {
            self.marks.last().copied().flatten()
        } else {
            None
        }
    }

    /// The sum of the legs' mean |cross-track|, m, over the legs sailed.
    pub fn summed_xtrack(&self) -> f64 {
        self.leg_mean_xtrack.iter().flatten().sum()
    }
}

/// The figures of `samples` (in time order, from the mission's start) on the mission whose
/// marks are `marks` (local frame, home first), with `reached[k]` the time mark k+1 was
/// reached, s since the start.
pub fn measure(samples: &[Sample], marks: &[Point], reached: &[Option<f64>]) -> RunMetrics {
    let legs: Vec<Leg> = marks
        .windows(2)
        .map(|w| Leg {
            from: w[0],
            to: w[1],
        })
        .collect();
    let mut sums = vec![(0.0, 0usize); legs.len()];
    let (mut max_heel, mut heel_sum) = (0.0f64, 0.0);
    let (mut tacks, mut gybes) = (0, 0);
    let mut prev_off: Option<f64> = None;
    for s in samples {
        // The leg is the one to the first mark not yet reached at this time.
        let leg = reached
            .iter()
            .position(|r| r.is_none_or(|t| s.t < t))
            .unwrap_or(legs.len());
        if leg < legs.len() {
            let pos = legs[leg].locate(&Point::new(s.north, s.east));
            sums[leg].0 += pos.cross_track.abs();
            sums[leg].1 += 1;
        }
        max_heel = max_heel.max(s.heel.abs());
        heel_sum += s.heel.abs();
        let off = wrap_pi(s.heading - s.wind_from);
        if let Some(p) = prev_off {
            let crossed = (off > 0.0) != (p > 0.0) && off != 0.0;
            if crossed
                && off.abs() < std::f64::consts::FRAC_PI_2
                && p.abs() < std::f64::consts::FRAC_PI_2
            {
                tacks += 1;
            }
            if crossed
                && off.abs() > std::f64::consts::FRAC_PI_2
                && p.abs() > std::f64::consts::FRAC_PI_2
            {
                gybes += 1;
            }
        }
        prev_off = Some(off);
    }
    RunMetrics {
        marks: reached.to_vec(),
        leg_mean_xtrack: sums
            .iter()
            .map(|&(sum, n)| (n > 0).then(|| sum / n as f64))
            .collect(),
        max_heel_deg: max_heel.to_degrees(),
        mean_heel_deg: if samples.is_empty() {
            0.0
        } else {
            (heel_sum / samples.len() as f64).to_degrees()
        },
        tacks,
        gybes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legs_switch_at_the_arrivals_and_tacks_are_wind_crossings() {
        let marks = [
            Point::new(0.0, 0.0),
            Point::new(100.0, 0.0),
            Point::new(100.0, 100.0),
        ];
        let wind = 0.0; // from the north
        let mut samples = Vec::new();
        // Leg 1 (north), 2 m east of the line, zig-zagging through the wind every 10 s.
        for i in 0..50 {
            let heading = if (i / 10) % 2 == 0 { 0.7 } else { -0.7 };
            samples.push(Sample {
                t: f64::from(i),
                north: f64::from(i) * 2.0,
                east: 2.0,
                heading,
                heel: 0.1,
                wind_from: wind,
            });
        }
        // Leg 2 (east), 3 m south of it, a beam reach.
        for i in 50..100 {
            samples.push(Sample {
                t: f64::from(i),
                north: 97.0,
                east: f64::from(i - 50) * 2.0,
                heading: std::f64::consts::FRAC_PI_2,
                heel: -0.2,
                wind_from: wind,
            });
        }
        let m = measure(&samples, &marks, &[Some(50.0), Some(99.5)]);
        assert_eq!(m.leg_mean_xtrack.len(), 2);
        assert!((m.leg_mean_xtrack[0].expect("leg 1") - 2.0).abs() < 1e-9);
        assert!((m.leg_mean_xtrack[1].expect("leg 2") - 3.0).abs() < 1e-9);
        assert!((m.summed_xtrack() - 5.0).abs() < 1e-9);
        assert_eq!(m.arrival(), Some(99.5));
        assert_eq!(m.tacks, 4, "four crossings of the wind on the beat");
        assert_eq!(m.gybes, 0);
        assert!((m.max_heel_deg - 0.2f64.to_degrees()).abs() < 1e-9);
        let unfinished = measure(&samples, &marks, &[Some(50.0), None]);
        assert_eq!(unfinished.arrival(), None);
    }
}
