//! The angles to the true wind that sailing guidance works with, taken from the boat's own
//! speed polar (model::SpeedPolar) at the present wind speed rather than fixed numbers:
//! - the beat angle, the close-hauled angle of best velocity made good to windward;
//! - the tack limit, the closest angle at which sailing straight at a mark is still faster
//!   than beating toward it (inside it, tack);
//! - downwind, the best-VMG broad-reach angle and the gybe limit, when gybing downwind pays.
//!
//! Each wind speed's polar is computed on first use (about 1.5 ms) and kept.

use crate::model::{Boat, PolarCurve};

/// How much faster gybing downwind must be than running straight before it is worth the
/// gybes, as a fraction.
const GYBE_GAIN: f64 = 0.05;
/// How much faster sailing straight at a mark inside the beat angle must be than beating to
/// it, as a fraction: pinching costs more speed in a real boat (and under a heel-limiting
/// controller) than the steady polar shows.
const PINCH_GAIN: f64 = 0.05;
/// Run angles this close to dead downwind (rad) mean a straight run is best.
const DEAD_RUN_MARGIN: f64 = 0.09;

/// The guidance's angles at one wind speed, rad off the true wind.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointsOfSail {
    /// Close-hauled angle of best windward VMG.
    pub beat: f64,
    /// Speed over the ground close-hauled, m/s.
    pub beat_speed: f64,
    /// Marks closer to the wind than this are beaten to.
    pub tack_limit: f64,
    /// Downwind: the broad-reach angle of best VMG, and the angle beyond which a mark is
    /// reached faster by gybing; None when running straight is as good.
    pub run: Option<(f64, f64)>,
}

impl PointsOfSail {
    /// The angles of one polar curve, never closer to the wind than `no_go` rad.
    pub fn of_curve(curve: &PolarCurve, no_go: f64) -> Option<Self> {
        let beat_point = curve.best_vmg(true)?;
        let beat = beat_point.twa.max(no_go);
        let beat_speed = curve.speed(beat);
        // Beating at `beat` makes good beat_speed cos(beat) / cos(b) along a mark b off the
        // wind (the two tacks' sideways legs cancel); sailing straight makes speed(b).
        let mut tack_limit = beat;
        let mut b = beat;
        while b > no_go {
            let beating = beat_speed * beat.cos() / b.cos();
            if (1.0 + PINCH_GAIN) * beating > curve.speed(b) {
                break;
            }
            tack_limit = b;
            b -= 0.5f64.to_radians();
        }
        let run = curve.best_vmg(false).and_then(|p| {
            if p.twa > std::f64::consts::PI - DEAD_RUN_MARGIN {
                return None;
            }
            let run_speed = curve.speed(p.twa);
            // The first angle toward dead downwind where gybing is clearly faster.
            let mut b = p.twa;
            while b < std::f64::consts::PI {
                let gybing = run_speed * p.twa.cos().abs() / b.cos().abs();
                if gybing > (1.0 + GYBE_GAIN) * curve.speed(b) {
                    return Some((p.twa, b));
                }
                b += 0.5f64.to_radians();
            }
            None
        });
        Some(PointsOfSail {
            beat,
            beat_speed,
            tack_limit,
            run,
        })
    }
}

/// Wind speeds tabulated, m/s: 1, 2, ... 16.
const TABLE_SPEEDS: usize = 16;

/// Points of sail by wind speed, computed lazily from the boat's polar.
#[derive(Debug, Clone)]
pub struct PointsOfSailTable {
    boat: Boat,
    heel_max: Option<f64>,
    no_go: f64,
    rows: Vec<Option<Option<PointsOfSail>>>,
}

impl PointsOfSailTable {
    /// A table for `boat` with the heel held to `heel_max` rad and nothing closer to the wind
    /// than `no_go` rad.
    pub fn new(boat: Boat, heel_max: Option<f64>, no_go: f64) -> Self {
        PointsOfSailTable {
            boat,
            heel_max,
            no_go,
            rows: vec![None; TABLE_SPEEDS],
        }
    }

    /// A table that answers `points` at every wind speed (for exercising the guidance on a
    /// polar other than the boat's).
    pub fn fixed(boat: Boat, points: PointsOfSail) -> Self {
        PointsOfSailTable {
            boat,
            heel_max: None,
            no_go: 0.0,
            rows: vec![Some(Some(points)); TABLE_SPEEDS],
        }
    }

    fn row(&mut self, i: usize) -> Option<PointsOfSail> {
        let i = i.min(TABLE_SPEEDS - 1);
        if self.rows[i].is_none() {
            let curve = PolarCurve::compute(&self.boat, (i + 1) as f64, self.heel_max);
            self.rows[i] = Some(PointsOfSail::of_curve(&curve, self.no_go));
        }
        self.rows[i].flatten()
    }

    /// The points of sail at `tws` m/s, interpolated between whole metres per second.
    pub fn at(&mut self, tws: f64) -> Option<PointsOfSail> {
        let x = (tws - 1.0).clamp(0.0, (TABLE_SPEEDS - 1) as f64);
        let i = x.floor() as usize;
        let w = x - i as f64;
        let lo = self.row(i);
        if w < 1e-9 {
            return lo;
        }
        let hi = self.row(i + 1);
        let mix = |a: f64, b: f64| a + w * (b - a);
        match (lo, hi) {
            (Some(a), Some(b)) => Some(PointsOfSail {
                beat: mix(a.beat, b.beat),
                beat_speed: mix(a.beat_speed, b.beat_speed),
                tack_limit: mix(a.tack_limit, b.tack_limit),
                // Gybe downwind only where both neighbours say it pays.
                run: match (a.run, b.run) {
                    (Some(ra), Some(rb)) => Some((mix(ra.0, rb.0), mix(ra.1, rb.1))),
                    _ => None,
                },
            }),
            (a, b) => a.or(b),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_beat_lies_between_the_no_go_angle_and_a_reach() {
        let mut table = PointsOfSailTable::new(Boat::fujin(), Some(15f64.to_radians()), 0.6);
        for tws in [2.0, 4.0, 6.5, 8.0, 11.0] {
            let p = table.at(tws).expect("points of sail");
            let (beat, limit) = (p.beat.to_degrees(), p.tack_limit.to_degrees());
            assert!(beat > 34.0 && beat < 60.0, "beat {beat} at {tws} m/s");
            assert!(limit <= beat + 1e-9 && limit >= 0.6f64.to_degrees() - 1e-9);
        }
        // A no-go angle wider than the polar's optimum wins.
        let mut wide = PointsOfSailTable::new(Boat::fujin(), None, 55f64.to_radians());
        let p = wide.at(5.0).expect("points of sail");
        assert!((p.beat.to_degrees() - 55.0).abs() < 1e-9);
    }

    #[test]
    fn gybing_downwind_does_not_pay_for_this_boat() {
        // In 3 m/s the Fujin's best downwind VMG is on a broad reach (144 deg), but only 0.3 %
        // better than a dead run: not worth gybes. A 5 % gain would be needed.
        let boat = Boat::fujin();
        let curve = PolarCurve::compute(&boat, 3.0, Some(15f64.to_radians()));
        let run = curve.best_vmg(false).expect("a run");
        assert!(run.twa.to_degrees() > 130.0 && run.twa.to_degrees() < 160.0);
        let dead_run = curve.speed(179f64.to_radians());
        assert!(-run.vmg > dead_run && -run.vmg < 1.01 * dead_run);
        let mut table = PointsOfSailTable::new(boat, Some(15f64.to_radians()), 0.6);
        for tws in [2.0, 3.0, 4.0, 8.0] {
            assert_eq!(table.at(tws).expect("points").run, None, "{tws} m/s");
        }
    }
}
