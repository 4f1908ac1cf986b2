//! The boat's speed polar, computed from the model itself: for each true wind speed and true
//! wind angle, the steady state the boat settles into with the sail at `delta_s_opt` and the
//! rudder holding the heading. From it come the velocity-made-good optima that tacking guidance
//! sails at (the close-hauled angle upwind, the broad-reach angle downwind) and the polar
//! diagram in the sweep report.
//!
//! A steady state is a root of four accelerations (surge, sway, roll, yaw) in four unknowns
//! (surge, sway, heel, rudder) with the yaw and roll rates zero. Newton's method with a
//! finite-difference Jacobian of the same `derivatives` the simulator integrates finds it in a
//! few iterations; continuation along the wind angle (each solution seeds the next) keeps it on
//! the physical branch. Where no steady state moves the boat forward (in irons) the polar has
//! no point.

use super::{apparent_wind, derivatives, Boat, Input, State, TrueWind};
use nalgebra::{SMatrix, SVector};
use std::f64::consts::PI;

/// One steady state of the boat on a point of sail.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolarPoint {
    /// True wind angle off the bow, rad, in (0, pi].
    pub twa: f64,
    /// Speed over the ground, m/s (surge and leeway together).
    pub speed: f64,
    /// Surge, m/s.
    pub surge: f64,
    /// Leeway angle (course over ground minus heading, toward leeward), rad.
    pub leeway: f64,
    /// Heel, rad (positive to leeward).
    pub heel: f64,
    /// Rudder that holds the heading, rad.
    pub rudder: f64,
    /// Sail angle, rad (delta_s_opt at the apparent wind).
    pub sail: f64,
    /// Velocity made good toward the wind, m/s (negative downwind).
    pub vmg: f64,
}

/// The polar at one true wind speed.
#[derive(Debug, Clone, PartialEq)]
pub struct PolarCurve {
    /// True wind speed, m/s.
    pub tws: f64,
    /// Steady states in increasing wind angle; angles without one are left out.
    pub points: Vec<PolarPoint>,
}

/// Speed polars at a set of wind speeds.
#[derive(Debug, Clone, PartialEq)]
pub struct SpeedPolar {
    /// One curve per wind speed, in increasing speed.
    pub curves: Vec<PolarCurve>,
}

/// Wind-angle step of the computed polar, deg.
const TWA_STEP_DEG: f64 = 2.0;
/// Smallest wind angle tried, deg (nothing sails closer).
const TWA_MIN_DEG: f64 = 20.0;
/// Surge below which a state does not count as sailing, m/s.
const MIN_SURGE: f64 = 0.05;

impl SpeedPolar {
    /// The polar of `boat` at each of `wind_speeds` (m/s, increasing), every 2 deg of wind
    /// angle, about a millisecond per wind speed (bench `polar_curve_8mps`). `heel_max` (rad), when given, eases the sail
    /// wherever the optimum trim would heel the boat further, as the controllers do.
    pub fn compute(boat: &Boat, wind_speeds: &[f64], heel_max: Option<f64>) -> Self {
        SpeedPolar {
            curves: wind_speeds
                .iter()
                .map(|&tws| PolarCurve::compute(boat, tws, heel_max))
                .collect(),
        }
    }
}

impl PolarCurve {
    /// Steady states at `tws` m/s from 20 to 180 deg of true wind angle, heel held to
    /// `heel_max` rad when given.
    pub fn compute(boat: &Boat, tws: f64, heel_max: Option<f64>) -> Self {
        let n = ((180.0 - TWA_MIN_DEG) / TWA_STEP_DEG).round() as usize;
        let angle = |i: usize| (TWA_MIN_DEG + i as f64 * TWA_STEP_DEG).to_radians();
        let start = ((90.0 - TWA_MIN_DEG) / TWA_STEP_DEG).round() as usize;
        let guess = Unknowns::new((0.5 * tws).min(4.0), 0.0, 0.0, 0.0, 0.5);
        let mut points = Vec::new();
        // From the beam out to a run, then from the beam up toward the wind: each solve starts
        // from its neighbour (the last one found, across angles with no steady state).
        let mut seed = guess;
        for i in start..=n {
            if let Some(z) = steady_state(boat, tws, angle(i), heel_max, seed) {
                seed = z;
                points.push(point(boat, tws, angle(i), z));
            }
        }
        seed = points.first().map(unknowns).unwrap_or(guess);
        for i in (0..start).rev() {
            if let Some(z) = steady_state(boat, tws, angle(i), heel_max, seed) {
                seed = z;
                points.push(point(boat, tws, angle(i), z));
            }
        }
        points.sort_by(|a, b| a.twa.total_cmp(&b.twa));
        PolarCurve { tws, points }
    }

    /// The point of best velocity made good upwind (`upwind`) or downwind, refined by a
    /// parabola through the best tabulated point and its neighbours.
    pub fn best_vmg(&self, upwind: bool) -> Option<PolarPoint> {
        let sign = if upwind { 1.0 } else { -1.0 };
        let (i, best) = self
            .points
            .iter()
            .enumerate()
            .max_by(|a, b| (sign * a.1.vmg).total_cmp(&(sign * b.1.vmg)))?;
        let mut best = *best;
        if i > 0 && i + 1 < self.points.len() {
            let (a, b, c) = (
                sign * self.points[i - 1].vmg,
                sign * best.vmg,
                sign * self.points[i + 1].vmg,
            );
            let denom = a - 2.0 * b + c;
            if denom < 0.0 {
                let shift = (0.5 * (a - c) / denom).clamp(-0.5, 0.5);
                best.twa += shift * TWA_STEP_DEG.to_radians();
            }
        }
        Some(best)
    }

    /// Speed over the ground at `twa` (either side), linear between points; 0 where the boat
    /// does not sail.
    pub fn speed(&self, twa: f64) -> f64 {
        let twa = super::wrap_pi(twa).abs();
        let pts = &self.points;
        match pts.iter().position(|p| p.twa >= twa) {
            None => pts.last().map(|p| p.speed).unwrap_or(0.0),
            Some(0) => {
                // Closer to the wind than the first sailing point: no steady progress.
                match pts.first() {
                    Some(p) if (p.twa - twa) < 1e-9 => p.speed,
                    _ => 0.0,
                }
            }
            Some(i) => {
                let (a, b) = (&pts[i - 1], &pts[i]);
                let w = (twa - a.twa) / (b.twa - a.twa);
                a.speed + w * (b.speed - a.speed)
            }
        }
    }
}

/// Unknowns of a steady state: surge, sway, heel, rudder, sail (indices below).
type Unknowns = SVector<f64, 5>;
const SURGE: usize = 0;
const SWAY: usize = 1;
const HEEL: usize = 2;
const RUDDER: usize = 3;
const SAIL: usize = 4;
/// Typical scale of each unknown, for the finite-difference steps.
const SCALE: [f64; 5] = [1.0, 1.0, 0.1, 0.1, 0.1];

/// How the sail is trimmed in a steady state.
#[derive(Debug, Clone, Copy)]
enum Trim {
    /// At `delta_s_opt` of the apparent wind.
    Optimal,
    /// Eased until the heel is this much (rad), toward the given side (sign).
    HeelCap(f64, f64),
}

/// The boat sailing at `twa` off a wind from the north, with unknowns `z`.
fn sailing_state(twa: f64, z: &Unknowns) -> State {
    State {
        heading: twa,
        heel: z[HEEL],
        surge: z[SURGE],
        sway: z[SWAY],
        ..State::default()
    }
}

fn north_wind(tws: f64) -> TrueWind {
    TrueWind {
        speed: tws,
        from: 0.0,
    }
}

/// The four accelerations that vanish at a steady state, and the trim condition.
fn residual(boat: &Boat, wind: &TrueWind, twa: f64, trim: Trim, z: &Unknowns) -> Unknowns {
    let s = sailing_state(twa, z);
    let d = derivatives(boat, &s, &input_of(z), wind);
    let trim_error = match trim {
        Trim::Optimal => z[SAIL] - boat.optimal_sail(apparent_wind(&s, wind).angle),
        Trim::HeelCap(cap, side) => z[HEEL] * side - cap,
    };
    Unknowns::new(d.surge, d.sway, d.roll_rate, d.yaw_rate, trim_error)
}

fn input_of(z: &Unknowns) -> Input {
    Input {
        sail: z[SAIL],
        rudder: z[RUDDER],
    }
}

/// The steady state at `twa`, with the sail eased where the heel would pass `heel_max`.
fn steady_state(
    boat: &Boat,
    tws: f64,
    twa: f64,
    heel_max: Option<f64>,
    seed: Unknowns,
) -> Option<Unknowns> {
    let wind = north_wind(tws);
    let free = newton(boat, &wind, twa, Trim::Optimal, seed);
    let Some(cap) = heel_max else {
        return free;
    };
    match free {
        Some(z) if z[HEEL].abs() <= cap => Some(z),
        _ => {
            // Past the cap (or no upright optimum at all, in a strong wind close-hauled): ease
            // until the heel is the cap. The wind is from the north and the boat heads east of
            // it, so it heels to starboard (positive). Easing only: a cap reached by sheeting
            // in past the optimum is not a trim.
            let start = free.unwrap_or(seed);
            let capped = newton(boat, &wind, twa, Trim::HeelCap(cap, 1.0), start)?;
            let optimum = free.map(|z| z[SAIL]).unwrap_or(0.0);
            (capped[SAIL] >= optimum - 1e-9).then_some(capped)
        }
    }
}

/// Damped Newton from `seed`; None when it does not converge to a forward-sailing state
/// within the rudder's travel.
fn newton(boat: &Boat, wind: &TrueWind, twa: f64, trim: Trim, seed: Unknowns) -> Option<Unknowns> {
    let mut z = seed;
    let mut r = residual(boat, wind, twa, trim, &z);
    for _ in 0..60 {
        if r.norm() < 1e-10 {
            break;
        }
        let mut jac = SMatrix::<f64, 5, 5>::zeros();
        for (j, scale) in SCALE.into_iter().enumerate() {
            let h = Unknowns::ith(j, 1e-6 * scale);
            let rp = residual(boat, wind, twa, trim, &(z + h));
            let rm = residual(boat, wind, twa, trim, &(z - h));
            jac.set_column(j, &((rp - rm) / (2.0 * h[j])));
        }
        let step = jac.lu().solve(&(-r))?;
        // Halve the step until the residual falls (at most 20 times).
        let accepted = (0..20).map(|k| 0.5f64.powi(k)).find_map(|lambda| {
            let trial = z + step * lambda;
            let rt = residual(boat, wind, twa, trim, &trial);
            (rt.norm() < r.norm()).then_some((trial, rt))
        });
        match accepted {
            Some((trial, rt)) => (z, r) = (trial, rt),
            None => break,
        }
    }
    let sailing = z[SURGE] > MIN_SURGE
        && z[HEEL].abs() < 0.5 * PI
        && z[RUDDER].abs() <= boat.rudder_max
        && (0.0..=boat.sail_max + 1e-9).contains(&z[SAIL]);
    (r.norm() < 1e-7 && sailing && z.iter().all(|v| v.is_finite())).then_some(z)
}

fn unknowns(p: &PolarPoint) -> Unknowns {
    let sway = p.surge * p.leeway.tan() / p.heel.cos();
    Unknowns::new(p.surge, sway, p.heel, p.rudder, p.sail)
}

fn point(boat: &Boat, tws: f64, twa: f64, z: Unknowns) -> PolarPoint {
    let wind = north_wind(tws);
    let s = sailing_state(twa, &z);
    let d = derivatives(boat, &s, &input_of(&z), &wind);
    PolarPoint {
        twa,
        speed: d.north.hypot(d.east),
        surge: z[SURGE],
        leeway: (z[SWAY] * z[HEEL].cos()).atan2(z[SURGE]),
        heel: z[HEEL],
        rudder: z[RUDDER],
        sail: z[SAIL],
        // The wind comes from the north: progress toward it is northward.
        vmg: d.north,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beam_reach_matches_the_time_domain_steady_state() {
        // tests/physics.rs integrates a beam reach in 5 m/s for 150 s: 3.50 m/s, 9.72 deg.
        let boat = Boat::fujin();
        let curve = PolarCurve::compute(&boat, 5.0, None);
        let beam = curve
            .points
            .iter()
            .find(|p| (p.twa.to_degrees() - 90.0).abs() < 1e-6)
            .expect("a beam-reach point");
        assert!((beam.surge - 3.50).abs() < 0.05, "surge {}", beam.surge);
        assert!(
            (beam.heel.to_degrees() - 9.72).abs() < 0.3,
            "heel {}",
            beam.heel.to_degrees()
        );
        // At a steady state the residual accelerations vanish.
        let r = residual(
            &boat,
            &north_wind(5.0),
            beam.twa,
            Trim::Optimal,
            &unknowns(beam),
        );
        assert!(r.norm() < 1e-6, "{r:?}");
    }

    #[test]
    fn no_steady_progress_head_to_wind_and_a_beat_angle_between() {
        let boat = Boat::fujin();
        let polar = SpeedPolar::compute(&boat, &[3.0, 8.0], None);
        for c in &polar.curves {
            let beat = c.best_vmg(true).expect("a beat");
            let run = c.best_vmg(false).expect("a run");
            let (b, r) = (beat.twa.to_degrees(), run.twa.to_degrees());
            assert!(b > 30.0 && b < 70.0, "beat angle {b} at {} m/s", c.tws);
            assert!(r > 120.0 && r <= 180.0, "run angle {r}");
            assert!(beat.vmg > 0.0 && run.vmg < 0.0);
            assert_eq!(c.speed(5f64.to_radians()), 0.0);
        }
        // More wind, more speed on a reach.
        let reach = |i: usize| polar.curves[i].speed(100f64.to_radians());
        assert!(reach(1) > reach(0));
    }
}
