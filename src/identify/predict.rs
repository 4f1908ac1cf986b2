//! Multi-step prediction: the log is cut into windows; each starts from the logged state and
//! the model is integrated through the window with the logged sail, rudder and wind only, so
//! an error in a coefficient grows over the window as it would in the MPC's horizon. Fitting
//! one-step derivatives instead would reward a model that is right for 0.1 s and wrong over
//! the seconds the controller plans for.

use crate::model::{rk4_step, wrap_pi, Boat, State};

use super::log::FitLog;

/// How the log is predicted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictionConfig {
    /// Length of one prediction window, s (about two roll periods and a yaw response).
    pub window_s: f64,
    /// Largest integration step, s (RK4; the log's interval is cut into equal steps).
    pub max_step_s: f64,
}

impl Default for PredictionConfig {
    fn default() -> Self {
        PredictionConfig {
            window_s: 10.0,
            max_step_s: 0.05,
        }
    }
}

/// The measured channels compared with the prediction, and their noise scales: a residual is
/// (logged - predicted) / scale, so channels of different units weigh alike.
pub const CHANNELS: [(&str, f64); 6] = [
    ("heading", 0.0174533),   // 1 deg
    ("heel", 0.0087266),      // 0.5 deg
    ("surge", 0.05),          // m/s
    ("sway", 0.05),           // m/s
    ("yaw_rate", 0.0087266),  // 0.5 deg/s
    ("roll_rate", 0.0087266), // 0.5 deg/s
];

/// Residual given to a sample whose prediction diverged (finite, so the solver can go on).
const DIVERGED: f64 = 1.0e3;

/// The predicted state at every sample (the window starts hold the logged state).
pub fn predict(boat: &Boat, log: &FitLog, cfg: &PredictionConfig) -> Vec<State> {
    let s = &log.samples;
    let mut out = Vec::with_capacity(s.len());
    let mut window_start = f64::NEG_INFINITY;
    let mut state = State::default();
    for (i, sample) in s.iter().enumerate() {
        if sample.t - window_start >= cfg.window_s - 1e-9 || i == 0 {
            window_start = sample.t;
            state = sample.state;
        }
        out.push(state);
        if let Some(next) = s.get(i + 1) {
            let dt = next.t - sample.t;
            let n = (dt / cfg.max_step_s).ceil().max(1.0) as usize;
            for _ in 0..n {
                if !state.is_finite() {
                    break;
                }
                state = rk4_step(boat, &state, &sample.input, &sample.wind, dt / n as f64);
            }
        }
    }
    out
}

/// True when sample `i` starts a window (its prediction is the log itself).
pub fn window_starts(log: &FitLog, cfg: &PredictionConfig) -> Vec<bool> {
    let mut window_start = f64::NEG_INFINITY;
    log.samples
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let start = s.t - window_start >= cfg.window_s - 1e-9 || i == 0;
            if start {
                window_start = s.t;
            }
            start
        })
        .collect()
}

/// The weighted residuals of a prediction, channel by channel for each predicted sample.
pub fn residuals(log: &FitLog, predicted: &[State], starts: &[bool]) -> Vec<f64> {
    let mut r = Vec::with_capacity(log.samples.len() * CHANNELS.len());
    for ((s, p), &start) in log.samples.iter().zip(predicted).zip(starts) {
        if start {
            continue;
        }
        let m = &s.state;
        let diffs = [
            wrap_pi(m.heading - p.heading),
            m.heel - p.heel,
            m.surge - p.surge,
            m.sway - p.sway,
            m.yaw_rate - p.yaw_rate,
            m.roll_rate - p.roll_rate,
        ];
        for (d, (_, scale)) in diffs.iter().zip(CHANNELS) {
            let v = d / scale;
            r.push(if v.is_finite() {
                v.clamp(-DIVERGED, DIVERGED)
            } else {
                DIVERGED
            });
        }
    }
    r
}
