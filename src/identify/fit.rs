//! The fit: Levenberg-Marquardt (the `levenberg-marquardt` crate, on nalgebra) on the
//! multi-step prediction error of the log, over the logarithms of the free scale factors (so a
//! scale stays positive and 0.7 and 1/0.7 are equally far from 1). A weak prior row per
//! coefficient, (ln s) / prior_sigma, keeps the problem well posed when the log cannot see a
//! coefficient: it then stays near the base boat's value instead of wandering, and the report
//! says so. The Jacobian is by forward differences of the same prediction, columns in parallel.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};

use super::coefficients::{BaseBoat, Coefficient, Scales};
use super::log::FitLog;
use super::predict::{predict, residuals, window_starts, PredictionConfig};

/// What to fit and how.
#[derive(Debug, Clone)]
pub struct FitConfig {
    /// The coefficients fitted; the others stay at `fixed`.
    pub free: Vec<Coefficient>,
    /// Values of the coefficients that are not fitted (and the starting point of those that are).
    pub start: Scales,
    /// The prediction windows.
    pub prediction: PredictionConfig,
    /// Standard deviation of the prior on ln(scale) (0.5: a factor 1.65 either way is 1 sigma).
    pub prior_sigma: f64,
    /// Forward-difference step in ln(scale).
    pub fd_step: f64,
    /// Span of the centred moving average applied to the logged wind, s (0: none).
    pub wind_smoothing_s: f64,
    /// Bound on the solver's work: at most patience * (free + 1) residual evaluations.
    pub patience: usize,
}

impl Default for FitConfig {
    fn default() -> Self {
        FitConfig {
            free: Coefficient::ALL.to_vec(),
            start: Scales::default(),
            prediction: PredictionConfig::default(),
            prior_sigma: 0.5,
            fd_step: 1e-3,
            wind_smoothing_s: 10.0,
            patience: 12,
        }
    }
}

/// The fitted scales and what the solver saw at the end.
#[derive(Debug, Clone)]
pub struct FitResult {
    /// Every coefficient's value (the fixed ones as given).
    pub scales: Scales,
    /// The fitted ones, in the order of the Jacobian's columns.
    pub free: Vec<Coefficient>,
    /// Jacobian of the data residuals in ln(scale) at the solution (rows: residuals).
    pub data_jacobian: DMatrix<f64>,
    /// Prior standard deviation used (ln scale).
    pub prior_sigma: f64,
    /// The weighted data residuals at the solution (channel-interleaved, see `CHANNELS`).
    pub data_residuals: Vec<f64>,
    /// The prediction window each data residual belongs to (0, 1, ... in time order): the
    /// residuals of one window share its start state's error, those of two windows do not.
    pub data_windows: Vec<usize>,
    /// RMS of the weighted data residuals at the start (base boat) and at the solution.
    pub rms_start: f64,
    /// RMS at the solution.
    pub rms_end: f64,
    /// Number of data residuals.
    pub residual_count: usize,
    /// Residual evaluations the solver used.
    pub evaluations: usize,
    /// Why the solver stopped.
    pub termination: String,
}

/// Why a fit could not run.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    /// Nothing to fit.
    #[error("no coefficient to fit")]
    NothingFree,
    /// The base boat itself could not be evaluated.
    #[error("the base boat: {0}")]
    Base(String),
    /// The solver failed.
    #[error("the fit failed: {0}")]
    Solver(String),
}

struct Problem<'a> {
    base: &'a BaseBoat,
    log: &'a FitLog,
    cfg: &'a FitConfig,
    starts: Vec<bool>,
    theta: DVector<f64>,
    progress: &'a (dyn Fn(usize) + Sync),
    evaluations: std::sync::atomic::AtomicUsize,
}

impl Problem<'_> {
    fn scales(&self, theta: &DVector<f64>) -> Scales {
        let mut s = self.cfg.start;
        for (c, t) in self.cfg.free.iter().zip(theta.iter()) {
            s.set(*c, t.exp());
        }
        s
    }

    /// Data residuals for ln-scales `theta` (None when the scaled boat is refused).
    fn data_residuals(&self, theta: &DVector<f64>) -> Option<Vec<f64>> {
        let n = self
            .evaluations
            .fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        (self.progress)(n + 1);
        let boat = self.base.scaled(&self.scales(theta)).ok()?;
        let predicted = predict(&boat, self.log, &self.cfg.prediction);
        Some(residuals(self.log, &predicted, &self.starts))
    }

    fn all_residuals(&self, theta: &DVector<f64>) -> Option<DVector<f64>> {
        let mut r = self.data_residuals(theta)?;
        r.extend(theta.iter().map(|t| t / self.cfg.prior_sigma));
        Some(DVector::from_vec(r))
    }

    fn data_jacobian(&self, theta: &DVector<f64>) -> Option<DMatrix<f64>> {
        let r0 = self.data_residuals(theta)?;
        let p = theta.len();
        let h = self.cfg.fd_step;
        let threads = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
            .min(p);
        let columns: Vec<Option<Vec<f64>>> = std::thread::scope(|s| {
            let chunks: Vec<_> = (0..threads)
                .map(|k| {
                    s.spawn(move || {
                        (0..p)
                            .filter(|j| j % threads == k)
                            .map(|j| {
                                let mut t = theta.clone();
                                t[j] += h;
                                let r = self.data_residuals(&t)?;
                                Some((j, r))
                            })
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            let mut cols = vec![None; p];
            for c in chunks {
                if let Ok(list) = c.join() {
                    for (j, r) in list.into_iter().flatten() {
                        cols[j] = Some(r);
                    }
                }
            }
            cols
        });
        let mut jac = DMatrix::zeros(r0.len(), p);
        for (j, col) in columns.into_iter().enumerate() {
            let col = col?;
            for (i, (a, b)) in col.iter().zip(&r0).enumerate() {
                jac[(i, j)] = (a - b) / h;
            }
        }
        Some(jac)
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.theta.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.theta.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        self.all_residuals(&self.theta)
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let d = self.data_jacobian(&self.theta)?;
        let p = self.theta.len();
        let mut j = DMatrix::zeros(d.nrows() + p, p);
        j.rows_mut(0, d.nrows()).copy_from(&d);
        for k in 0..p {
            j[(d.nrows() + k, k)] = 1.0 / self.cfg.prior_sigma;
        }
        Some(j)
    }
}

/// The window of each data residual, as `residuals` lays them out (the window's first sample
/// is the logged state itself and has none; every other sample has one per channel).
fn residual_windows(starts: &[bool]) -> Vec<usize> {
    let k = super::predict::CHANNELS.len();
    let mut window = 0usize;
    let mut out = Vec::with_capacity(starts.len() * k);
    for (i, &start) in starts.iter().enumerate() {
        if start {
            window += usize::from(i > 0);
            continue;
        }
        out.extend(std::iter::repeat_n(window, k));
    }
    out
}

fn rms(r: &[f64]) -> f64 {
    if r.is_empty() {
        return 0.0;
    }
    (r.iter().map(|v| v * v).sum::<f64>() / r.len() as f64).sqrt()
}

/// Fits the free coefficients of `cfg` to `log` (a checked log: see `FitLog::check`), calling
/// `progress` with the number of model evaluations so far.
pub fn fit(
    base: &BaseBoat,
    log: &FitLog,
    cfg: &FitConfig,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<FitResult, FitError> {
    if cfg.free.is_empty() {
        return Err(FitError::NothingFree);
    }
    let theta0 = DVector::from_iterator(
        cfg.free.len(),
        cfg.free.iter().map(|c| cfg.start.get(*c).ln()),
    );
    let smoothed;
    let log = if cfg.wind_smoothing_s > 0.0 {
        smoothed = log.with_smoothed_wind(cfg.wind_smoothing_s);
        &smoothed
    } else {
        log
    };
    let problem = Problem {
        base,
        log,
        cfg,
        starts: window_starts(log, &cfg.prediction),
        theta: theta0.clone(),
        progress,
        evaluations: Default::default(),
    };
    let r_start = problem
        .data_residuals(&theta0)
        .ok_or_else(|| FitError::Base("the starting boat file is refused".into()))?;
    let (problem, report) = LevenbergMarquardt::new()
        .with_patience(cfg.patience)
        .minimize(problem);
    if report.termination.was_usage_issue() {
        return Err(FitError::Solver(format!("{:?}", report.termination)));
    }
    let theta = problem.theta.clone();
    let r_end = problem
        .data_residuals(&theta)
        .ok_or_else(|| FitError::Solver("the fitted boat is refused".into()))?;
    let data_windows = residual_windows(&problem.starts);
    let data_jacobian = problem
        .data_jacobian(&theta)
        .ok_or_else(|| FitError::Solver("no Jacobian at the solution".into()))?;
    Ok(FitResult {
        scales: problem.scales(&theta),
        free: cfg.free.clone(),
        data_jacobian,
        prior_sigma: cfg.prior_sigma,
        rms_start: rms(&r_start),
        rms_end: rms(&r_end),
        residual_count: r_end.len(),
        data_residuals: r_end,
        data_windows,
        evaluations: problem
            .evaluations
            .load(std::sync::atomic::Ordering::Relaxed),
        termination: format!("{:?}", report.termination),
    })
}
