//! What the log says about each coefficient: 95 % confidence intervals from a cluster-robust
//! (sandwich) covariance at the solution, the correlations between coefficients, and the
//! singular values of the (column-normalised) data Jacobian, whose small ones name the
//! combinations of coefficients the log cannot tell apart.
//!
//! Multi-step prediction residuals are not independent: every residual of one window inherits
//! the error of the logged state the window starts from, and that error grows through the
//! window. The Gauss-Newton covariance sigma^2 (J'J)^-1 assumes independent residuals and on
//! the hidden boats' logs was about 10 times too narrow (mean half-width 0.29 % against
//! 3.0 %). The windows are independent of each other (each restarts from the log), so the
//! covariance is the sandwich over windows,
//! B M B with B = (J'J)^-1 and M = sum over windows w of (J_w' r_w)(J_w' r_w)', scaled by
//! G / (G - 1) for G windows: it holds whatever the correlation inside a window is, with no
//! model of it. The data rows alone are used (the prior is left out, so an interval says what
//! the log knows).
//!
//! Measured on the hidden boats (the default manoeuvre, 5 noise seeds each, 135 coefficients):
//! the truth fell inside 131 of these intervals (97 %), half-widths 0.8 to 18.4 %, mean 3.0 %;
//! the Gauss-Newton intervals held it 23 times (17 %). Blocks of 2, 4 or 8 windows held it 127,
//! 124 and 120 times. What is left is a bias the sandwich cannot see: noise in a window's start
//! state is an error in the model's input, and the fit absorbs part of it (the yaw damping and
//! yaw moment come out 1-3 % off), so a truth can sit just outside its interval (at most 1.22
//! half-widths in those runs).

use nalgebra::{DMatrix, DVector};

use super::coefficients::Coefficient;
use super::fit::FitResult;

/// One fitted coefficient as the report gives it.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    /// Which.
    pub coefficient: Coefficient,
    /// Fitted scale.
    pub value: f64,
    /// 95 % interval (lower, upper) of the scale.
    pub interval: (f64, f64),
    /// Whether the log determines it (interval within `IDENTIFIED_HALF_WIDTH` of the value).
    pub identified: bool,
}

/// Half-width of the 95 % interval in ln(scale) below which a coefficient counts as identified
/// (0.25: about +-28 %, less than the 20-40 % a boat may differ from its base). A coefficient
/// known to +-15 % is still far better fitted than held at the base value: holding a
/// resistance that is truly 0.70 at 1 bent the sail and roll coefficients of the hidden boats
/// by 6-9 %.
pub const IDENTIFIED_HALF_WIDTH: f64 = 0.25;
/// Correlation above which two coefficients are reported as not told apart.
pub const CORRELATION_FLAG: f64 = 0.9;

/// Consecutive prediction windows grouped into one block of the sandwich (1: each window is
/// its own; larger blocks allow for correlation between neighbours, and covered no better).
pub const BLOCK_WINDOWS: usize = 1;

/// Intervals, correlations and singular values of a fit.
#[derive(Debug, Clone)]
pub struct Uncertainty {
    /// One per fitted coefficient.
    pub estimates: Vec<Estimate>,
    /// Correlation matrix of the fitted coefficients (order of `estimates`).
    pub correlation: DMatrix<f64>,
    /// Singular values of the column-normalised data Jacobian, largest first, with the
    /// right singular vector of each (the combination of ln-scales it measures).
    pub singular: Vec<(f64, Vec<f64>)>,
    /// Mean ratio of the robust variance to the independent-residual (Gauss-Newton) one over
    /// the coefficients: how much the residuals' correlation in time widens the intervals.
    pub inflation: f64,
    /// Pairs whose |correlation| exceeds `CORRELATION_FLAG`.
    pub confounded: Vec<(Coefficient, Coefficient, f64)>,
}

/// The uncertainty of `fit`.
pub fn uncertainty(fit: &FitResult) -> Uncertainty {
    let j = &fit.data_jacobian;
    let (n, p) = (j.nrows(), j.ncols());
    let blocks: Vec<usize> = fit.data_windows.iter().map(|w| w / BLOCK_WINDOWS).collect();
    let cov = robust_covariance(j, &fit.data_residuals, &blocks);
    // The independent-residual covariance, for the report's comparison only.
    let dof = n.saturating_sub(p).max(1) as f64;
    let sigma2 = fit.rms_end * fit.rms_end * n as f64 / dof;
    let naive = pseudo_inverse(&(j.transpose() * j)).0 * sigma2;
    let ratios: Vec<f64> = (0..p)
        .map(|k| cov[(k, k)] / naive[(k, k)])
        .filter(|r| r.is_finite())
        .collect();
    let inflation = if ratios.is_empty() {
        1.0
    } else {
        ratios.iter().sum::<f64>() / ratios.len() as f64
    };
    let estimates = fit
        .free
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            let value = fit.scales.get(c);
            let half = 1.96 * cov[(k, k)].max(0.0).sqrt();
            Estimate {
                coefficient: c,
                value,
                interval: (value * (-half).exp(), value * half.exp()),
                identified: half.is_finite() && half < IDENTIFIED_HALF_WIDTH,
            }
        })
        .collect();
    let mut correlation = DMatrix::zeros(p, p);
    for a in 0..p {
        for b in 0..p {
            let d = (cov[(a, a)] * cov[(b, b)]).sqrt();
            correlation[(a, b)] = if d > 0.0 && d.is_finite() {
                cov[(a, b)] / d
            } else if a == b {
                1.0
            } else {
                0.0
            };
        }
    }
    let mut confounded = Vec::new();
    for a in 0..p {
        for b in a + 1..p {
            let r = correlation[(a, b)];
            if r.abs() > CORRELATION_FLAG {
                confounded.push((fit.free[a], fit.free[b], r));
            }
        }
    }
    // Normalise columns so the singular values compare sensitivities, not units.
    let mut jn = j.clone();
    for mut col in jn.column_iter_mut() {
        let norm = col.norm();
        if norm > 0.0 {
            col /= norm;
        }
    }
    let svd = jn.svd(false, true);
    let mut singular: Vec<(f64, Vec<f64>)> = match &svd.v_t {
        Some(vt) => svd
            .singular_values
            .iter()
            .enumerate()
            .map(|(i, &s)| (s, vt.row(i).iter().copied().collect()))
            .collect(),
        None => Vec::new(),
    };
    singular.sort_by(|a, b| b.0.total_cmp(&a.0));
    Uncertainty {
        inflation,
        estimates,
        correlation,
        singular,
        confounded,
    }
}

/// The sandwich covariance of the parameters of the least-squares problem with Jacobian `j`
/// and residuals `r`, residuals with the same `cluster` id correlated in any way, different
/// ones independent: B M B * G / (G - 1), B = (J'J)^+, M = sum_g (J_g' r_g)(J_g' r_g)'. A
/// direction the Jacobian cannot see gives its coefficients an infinite variance.
pub fn robust_covariance(j: &DMatrix<f64>, r: &[f64], cluster: &[usize]) -> DMatrix<f64> {
    let p = j.ncols();
    let mut scores: std::collections::BTreeMap<usize, DVector<f64>> = Default::default();
    for (i, (&ri, &g)) in r.iter().zip(cluster).enumerate().take(j.nrows()) {
        let s = scores.entry(g).or_insert_with(|| DVector::zeros(p));
        *s += j.row(i).transpose() * ri;
    }
    let g = scores.len() as f64;
    let mut meat = DMatrix::zeros(p, p);
    for s in scores.values() {
        meat += s * s.transpose();
    }
    if g > 1.0 {
        meat *= g / (g - 1.0);
    }
    let (bread, blind) = pseudo_inverse(&(j.transpose() * j));
    let finite_bread = bread.map(|v| if v.is_finite() { v } else { 0.0 });
    let mut cov = &finite_bread * meat * &finite_bread;
    for k in blind {
        cov[(k, k)] = f64::INFINITY;
    }
    cov
}

/// The pseudo-inverse of the symmetric `m` through its SVD, with an infinite weight on the
/// directions it does not see (rather than a number made of rounding errors), and the indices
/// of the coefficients those directions involve.
fn pseudo_inverse(m: &DMatrix<f64>) -> (DMatrix<f64>, Vec<usize>) {
    let svd = m.clone().svd(true, true);
    let max = svd.singular_values.iter().copied().fold(0.0, f64::max);
    let tol = max * 1e-12;
    match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => {
            let inv = svd
                .singular_values
                .map(|s| if s > tol { 1.0 / s } else { f64::INFINITY });
            let mut out = DMatrix::zeros(m.nrows(), m.ncols());
            let mut blind = Vec::new();
            for k in 0..inv.len() {
                let (uk, vk) = (u.column(k), vt.row(k));
                if inv[k].is_infinite() {
                    blind.extend((0..m.ncols()).filter(|&a| vk[a].abs() > 1e-9));
                }
                for a in 0..m.nrows() {
                    for b in 0..m.ncols() {
                        let w = vk[a] * uk[b];
                        if w != 0.0 {
                            out[(a, b)] += inv[k] * w;
                        }
                    }
                }
            }
            blind.sort_unstable();
            blind.dedup();
            (out, blind)
        }
        _ => (
            DMatrix::from_element(m.nrows(), m.ncols(), f64::INFINITY),
            (0..m.ncols()).collect(),
        ),
    }
}
