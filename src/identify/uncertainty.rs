//! What the log says about each coefficient: 95 % confidence intervals from the Gauss-Newton
//! covariance at the solution, the correlations between coefficients, and the singular values
//! of the (column-normalised) data Jacobian, whose small ones name the combinations of
//! coefficients the log cannot tell apart.
//!
//! The covariance is sigma^2 (J'J)^-1 with sigma^2 the residual variance per degree of
//! freedom, from the data rows alone (the prior is left out, so an interval says what the log
//! knows). Residuals of one prediction window are strongly correlated in time (an error in the
//! state grows through the window), so the plain formula, which assumes independent residuals,
//! gives intervals far too narrow. The variance is inflated by (1 + rho) / (1 - rho), rho the
//! lag-one autocorrelation of each channel's residuals (the variance of a mean of an AR(1)
//! series): an approximation, and the recovery test on hidden boats, not the interval, is the
//! evidence of accuracy.

use nalgebra::DMatrix;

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
/// (0.05: about +-5 %).
pub const IDENTIFIED_HALF_WIDTH: f64 = 0.05;
/// Correlation above which two coefficients are reported as not told apart.
pub const CORRELATION_FLAG: f64 = 0.9;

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
    /// Factor the residual variance was inflated by for the residuals' correlation in time.
    pub inflation: f64,
    /// Pairs whose |correlation| exceeds `CORRELATION_FLAG`.
    pub confounded: Vec<(Coefficient, Coefficient, f64)>,
}

/// The uncertainty of `fit`.
pub fn uncertainty(fit: &FitResult) -> Uncertainty {
    let j = &fit.data_jacobian;
    let (n, p) = (j.nrows(), j.ncols());
    let dof = n.saturating_sub(p).max(1) as f64;
    let inflation = correlation_inflation(&fit.data_residuals);
    let sigma2 = fit.rms_end * fit.rms_end * n as f64 / dof * inflation;
    let jtj = j.transpose() * j;
    // Pseudo-inverse through the SVD: a direction the log cannot see gets an infinite variance
    // rather than a number made of rounding errors.
    let cov = pseudo_inverse(&jtj) * sigma2;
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

/// (1 + rho) / (1 - rho) for the mean lag-one autocorrelation rho of the channels' residuals.
fn correlation_inflation(r: &[f64]) -> f64 {
    let k = super::predict::CHANNELS.len();
    let mut rhos = Vec::new();
    for c in 0..k {
        let x: Vec<f64> = r.iter().skip(c).step_by(k).copied().collect();
        if x.len() < 3 {
            continue;
        }
        let m = x.iter().sum::<f64>() / x.len() as f64;
        let var: f64 = x.iter().map(|v| (v - m) * (v - m)).sum();
        let cov: f64 = x.windows(2).map(|w| (w[0] - m) * (w[1] - m)).sum();
        if var > 0.0 {
            rhos.push(cov / var);
        }
    }
    if rhos.is_empty() {
        return 1.0;
    }
    let rho = (rhos.iter().sum::<f64>() / rhos.len() as f64).clamp(0.0, 0.999);
    (1.0 + rho) / (1.0 - rho)
}

fn pseudo_inverse(m: &DMatrix<f64>) -> DMatrix<f64> {
    let svd = m.clone().svd(true, true);
    let max = svd.singular_values.iter().copied().fold(0.0, f64::max);
    let tol = max * 1e-12;
    match (svd.u, svd.v_t) {
        (Some(u), Some(vt)) => {
            let inv = svd
                .singular_values
                .map(|s| if s > tol { 1.0 / s } else { f64::INFINITY });
            let mut out = DMatrix::zeros(m.nrows(), m.ncols());
            for k in 0..inv.len() {
                let (uk, vk) = (u.column(k), vt.row(k));
                for a in 0..m.nrows() {
                    for b in 0..m.ncols() {
                        let w = vk[a] * uk[b];
                        if w != 0.0 {
                            out[(a, b)] += inv[k] * w;
                        }
                    }
                }
            }
            out
        }
        _ => DMatrix::from_element(m.nrows(), m.ncols(), f64::INFINITY),
    }
}
