//! The optimal-thrust sail angle: for each apparent wind angle, the boom angle that maximises
//! the forward drive coefficient Cx. This is the paper's "maximum thrust" sail law and the MPC's
//! desired sail input, computed once per boat from the same sail model the dynamics use.

use super::lift_drag::LiftDrag;
use std::f64::consts::PI;

/// Table steps per degree of apparent wind angle.
const STEPS_PER_DEG: usize = 2;

/// `delta_s_opt(gamma)` tabulated every half degree of |awa| from 0 to 180 deg.
#[derive(Debug, Clone)]
pub struct TrimTable {
    sail: Vec<f64>,
}

/// Drive (forward) and heeling (to leeward) coefficients for a wind angle and sail angle, rad.
pub fn drive_and_heel(lift_drag: &LiftDrag, gamma: f64, sail: f64) -> (f64, f64) {
    let (cl, cd) = lift_drag.coefficients(gamma - sail);
    let (s, c) = gamma.sin_cos();
    (cl * s - cd * c, cl * c + cd * s)
}

impl TrimTable {
    /// Tabulates the optimum over sail angles in [0, sail_max].
    pub fn new(lift_drag: &LiftDrag, sail_max: f64) -> Self {
        let n = 180 * STEPS_PER_DEG + 1;
        let sail = (0..n)
            .map(|i| {
                let gamma = (i as f64 / STEPS_PER_DEG as f64).to_radians();
                best_sail(lift_drag, gamma, sail_max)
            })
            .collect();
        TrimTable { sail }
    }

    /// Optimal sail angle (rad) for an apparent wind angle (rad, either side).
    pub fn optimal_sail(&self, awa: f64) -> f64 {
        let g = (awa.abs().min(PI).to_degrees()) * STEPS_PER_DEG as f64;
        let i = (g.floor() as usize).min(self.sail.len() - 2);
        let t = g - i as f64;
        self.sail[i] * (1.0 - t) + self.sail[i + 1] * t
    }
}

/// Grid search at 1 deg, then golden-section refinement around the best grid point.
fn best_sail(lift_drag: &LiftDrag, gamma: f64, sail_max: f64) -> f64 {
    let drive = |s: f64| drive_and_heel(lift_drag, gamma, s).0;
    let grid = sail_max.to_degrees().ceil() as usize;
    let step = sail_max / grid as f64;
    let best = (0..=grid)
        .map(|i| i as f64 * step)
        .fold((0.0, f64::MIN), |acc, s| {
            let c = drive(s);
            if c > acc.1 {
                (s, c)
            } else {
                acc
            }
        })
        .0;
    let (mut a, mut b) = ((best - step).max(0.0), (best + step).min(sail_max));
    let ratio = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..40 {
        let c = b - ratio * (b - a);
        let d = a + ratio * (b - a);
        if drive(c) > drive(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let mid = 0.5 * (a + b);
    // Keep the grid optimum if refinement wandered onto a worse point (flat or bumpy Cx).
    if drive(mid) >= drive(best) {
        mid
    } else {
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Boat;

    #[test]
    fn optimum_beats_every_other_sail_angle() {
        let boat = Boat::fujin();
        for awa_deg in [30.0, 49.0, 60.0, 90.0, 120.0, 150.0, 175.0] {
            let awa = f64::to_radians(awa_deg);
            let opt = boat.trim.optimal_sail(awa);
            let best = drive_and_heel(&boat.lift_drag, awa, opt).0;
            for i in 0..=900 {
                let s = (i as f64 * 0.1).to_radians();
                let c = drive_and_heel(&boat.lift_drag, awa, s).0;
                assert!(
                    c <= best + 2e-3,
                    "awa {awa_deg}: sail {} gives {c} > {best}",
                    i as f64 * 0.1
                );
            }
        }
    }

    #[test]
    fn matches_the_check_values_and_eases_as_the_wind_goes_aft() {
        let boat = Boat::fujin();
        // docs/model.md, reference values: 14, 19 and 23 deg of sail at 49, 54 and 58 deg apparent wind.
        for (awa, sail) in [(49.0, 14.0), (54.0, 19.0), (58.0, 23.0)] {
            let got = boat.trim.optimal_sail(f64::to_radians(awa)).to_degrees();
            assert!((got - sail).abs() < 2.0, "awa {awa}: {got} deg");
        }
        // Up to a broad reach the boom goes out with the wind; further aft the table's drag peak
        // makes the optimum jump about, so the check stops at 120 deg.
        let mut last = 0.0;
        for awa in (40..=120).step_by(5) {
            let s = boat.trim.optimal_sail(f64::to_radians(awa as f64));
            assert!(
                s >= last - 1e-9,
                "sail must not sheet in as the wind goes aft ({awa} deg)"
            );
            last = s;
        }
    }
}
