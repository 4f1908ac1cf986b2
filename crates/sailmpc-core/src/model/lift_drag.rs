//! Smooth sail lift and drag coefficients from the boat file's 5-degree table.
//!
//! The MPC differentiates the model, so the coefficients must not have the kinks that linear
//! interpolation puts at every table point. We use a monotone piecewise-cubic Hermite
//! interpolant (PCHIP, Fritsch and Carlson 1980): continuous first derivative, passes through
//! every table value, and never overshoots between them (a natural cubic spline would invent a
//! lift peak above the table's 1.30 near stall). The table covers 0..180 deg; it is extended to
//! -180..0 with Cl odd and Cd even before fitting, so the fit is symmetric about alpha = 0.

use std::f64::consts::PI;

/// Lift and drag coefficients as smooth functions of the angle of attack.
#[derive(Debug, Clone)]
pub struct LiftDrag {
    alpha0: f64,
    step: f64,
    cl: Pchip,
    cd: Pchip,
}

impl LiftDrag {
    /// Builds the interpolants from tables at alpha = 0, step, ..., 180 deg.
    pub fn from_table(step_deg: f64, cl: &[f64], cd: &[f64]) -> Self {
        let n = cl.len();
        let mirror = |table: &[f64], sign: f64| -> Vec<f64> {
            let mut full: Vec<f64> = (1..n).rev().map(|i| sign * table[i]).collect();
            full.extend_from_slice(table);
            full
        };
        LiftDrag {
            alpha0: -PI,
            step: step_deg.to_radians(),
            cl: Pchip::new(mirror(cl, -1.0)),
            cd: Pchip::new(mirror(cd, 1.0)),
        }
    }

    /// (Cl, Cd) at angle of attack `alpha` (rad, any value; wrapped to [-pi, pi]).
    pub fn coefficients(&self, alpha: f64) -> (f64, f64) {
        let (i, t) = self.locate(alpha);
        (self.cl.eval(i, t), self.cd.eval(i, t))
    }

    fn locate(&self, alpha: f64) -> (usize, f64) {
        let a = crate::model::wrap_pi(alpha);
        let s = ((a - self.alpha0) / self.step).clamp(0.0, (self.cl.y.len() - 1) as f64);
        let i = (s.floor() as usize).min(self.cl.y.len() - 2);
        (i, s - i as f64)
    }
}

/// A monotone cubic Hermite interpolant on a uniform grid.
#[derive(Debug, Clone)]
struct Pchip {
    y: Vec<f64>,
    /// Slopes per grid step (dy per unit of the normalised coordinate).
    d: Vec<f64>,
}

impl Pchip {
    fn new(y: Vec<f64>) -> Self {
        let n = y.len();
        let delta: Vec<f64> = y.windows(2).map(|w| w[1] - w[0]).collect();
        let mut d = vec![0.0; n];
        for i in 1..n - 1 {
            let (a, b) = (delta[i - 1], delta[i]);
            // Harmonic mean where the secants agree in sign, flat at local extrema: this is what
            // keeps the curve inside the data.
            d[i] = if a * b > 0.0 {
                2.0 * a * b / (a + b)
            } else {
                0.0
            };
        }
        d[0] = end_slope(delta[0], delta[1]);
        d[n - 1] = end_slope(delta[n - 2], delta[n - 3]);
        Pchip { y, d }
    }

    fn eval(&self, i: usize, t: f64) -> f64 {
        let (y0, y1, d0, d1) = (self.y[i], self.y[i + 1], self.d[i], self.d[i + 1]);
        let t2 = t * t;
        let t3 = t2 * t;
        (2.0 * t3 - 3.0 * t2 + 1.0) * y0
            + (t3 - 2.0 * t2 + t) * d0
            + (-2.0 * t3 + 3.0 * t2) * y1
            + (t3 - t2) * d1
    }
}

/// Three-point one-sided end slope, limited so the end interval stays monotone.
fn end_slope(first: f64, second: f64) -> f64 {
    let d = (3.0 * first - second) / 2.0;
    if d * first <= 0.0 {
        0.0
    } else if first * second <= 0.0 && d.abs() > 3.0 * first.abs() {
        3.0 * first
    } else {
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Boat;

    fn fitted() -> (LiftDrag, Boat) {
        let boat = Boat::fujin();
        (boat.lift_drag.clone(), boat)
    }

    #[test]
    fn passes_through_every_table_point() {
        let (p, boat) = fitted();
        for (i, (cl, cd)) in boat.sail.cl.iter().zip(&boat.sail.cd).enumerate() {
            let alpha = (i as f64 * 5.0).to_radians();
            let (l, d) = p.coefficients(alpha);
            assert!(
                (l - cl).abs() < 1e-9 && (d - cd).abs() < 1e-9,
                "alpha {} deg",
                i * 5
            );
        }
    }

    #[test]
    fn lift_is_odd_and_drag_even() {
        let (p, _) = fitted();
        for deg in [1.0, 7.5, 33.0, 90.0, 151.0] {
            let a: f64 = f64::to_radians(deg);
            let (lp, dp) = p.coefficients(a);
            let (lm, dm) = p.coefficients(-a);
            assert!((lp + lm).abs() < 1e-12 && (dp - dm).abs() < 1e-12, "{deg}");
        }
    }

    #[test]
    fn never_overshoots_the_stall_peak() {
        let (p, _) = fitted();
        let max = (0..=1800)
            .map(|i| p.coefficients((i as f64 * 0.1).to_radians()).0)
            .fold(f64::MIN, f64::max);
        assert!(max <= 1.30 + 1e-12, "{max}");
    }

    #[test]
    fn first_derivative_is_continuous_at_table_points() {
        let (p, _) = fitted();
        let h = 1e-6;
        for deg in [5.0, 30.0, 35.0, 60.0, 100.0] {
            let a: f64 = f64::to_radians(deg);
            let left = (p.coefficients(a).0 - p.coefficients(a - h).0) / h;
            let right = (p.coefficients(a + h).0 - p.coefficients(a).0) / h;
            assert!(
                (left - right).abs() < 1e-3 * (1.0 + left.abs()),
                "{deg}: {left} vs {right}"
            );
        }
    }
}
