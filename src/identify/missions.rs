//! Sailing with a model that is not the boat: the emulator integrates the true boat while the
//! pilot (guidance, navigator and controller) is built on `model`, the boat the controller
//! believes in. This is how the identified model is judged (the paper's four-point mission
//! and side-wind test, against the controller that knows the true boat and the one that
//! assumes Fujin) and what the sweep's mismatch option sails.

use crate::control::{ControllerKind, MPC_T};
use crate::experiment::{FourPointMetrics, Pilot, Run, SidewindMetrics};
use crate::model::Boat;
use crate::params::ParamStore;
use crate::scenario::{simulate, Scenario, Timing};

/// Runs `kind` on `scenario` (whose boat is the true one) with the pilot built on `model`.
pub fn run_with_model(
    scenario: &Scenario,
    model: &Boat,
    kind: ControllerKind,
    params: &ParamStore,
    progress: &mut dyn FnMut(f64),
) -> Run {
    let believed = Scenario {
        boat: model.clone(),
        ..scenario.clone()
    };
    let mut pilot = Pilot::new(&believed, kind, params);
    let timing = Timing {
        control_period_s: params.read(&MPC_T),
        ..Timing::default()
    };
    let series = simulate(
        scenario,
        &scenario.wind.field(),
        timing,
        scenario.duration_s,
        &mut pilot,
        progress,
    );
    Run {
        controller: kind,
        series,
        arrivals: pilot.arrivals.clone(),
        fallbacks: pilot.fallbacks(),
    }
}

/// What one model achieves on the paper's two scenarios.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionScore {
    /// Four-point mission: time of the last arrival, s (NaN if not completed).
    pub four_point_time_s: f64,
    /// Four-point: waypoints reached (of the mission's).
    pub four_point_reached: usize,
    /// Four-point: mean |roll| over the run, deg.
    pub four_point_roll: f64,
    /// Four-point: mean over the legs of the mean |cross-track error|, m.
    pub four_point_deviation_m: f64,
    /// Side wind: mean over the three phases of the steady |roll|, deg.
    pub sidewind_roll: f64,
    /// Side wind: mean over the phases of the steady |yaw error|, deg.
    pub sidewind_yaw_error: f64,
    /// Side wind: the steady |roll| of each phase, deg.
    pub sidewind_phase_roll: Vec<f64>,
    /// Side wind: the steady |yaw error| of each phase, deg.
    pub sidewind_phase_yaw_error: Vec<f64>,
    /// Side wind: lateral displacement, m.
    pub sidewind_lateral_m: f64,
    /// Periods that fell back to the baseline, both runs.
    pub fallbacks: u64,
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// Scores `model` steering `kind` on `four_point` and `sidewind`, whose boats are the truth.
pub fn score(
    four_point: &Scenario,
    sidewind: &Scenario,
    model: &Boat,
    kind: ControllerKind,
    base_params: &ParamStore,
) -> MissionScore {
    let p4 = four_point.params_over(base_params);
    let run4 = run_with_model(four_point, model, kind, &p4, &mut |_| {});
    let legs = four_point.course.waypoints.len();
    let m4 = FourPointMetrics::compute(&run4.series, &run4.arrivals, legs);
    let ps = sidewind.params_over(base_params);
    let runs = run_with_model(sidewind, model, kind, &ps, &mut |_| {});
    let field = sidewind.wind.field();
    let mut starts = vec![0.0];
    starts.extend(field.changes());
    let ms = SidewindMetrics::compute(&runs.series, &starts, sidewind.duration_s);
    let done = run4.arrivals.len() == legs;
    MissionScore {
        four_point_time_s: if done {
            run4.arrivals.last().map(|a| a.t).unwrap_or(f64::NAN)
        } else {
            f64::NAN
        },
        four_point_reached: run4.arrivals.len(),
        four_point_roll: m4.roll_mean,
        four_point_deviation_m: mean(&m4.mean_deviation),
        sidewind_roll: mean(&ms.roll),
        sidewind_yaw_error: mean(&ms.yaw_error),
        sidewind_phase_roll: ms.roll.clone(),
        sidewind_phase_yaw_error: ms.yaw_error.clone(),
        sidewind_lateral_m: ms.lateral_displacement,
        fallbacks: run4.fallbacks + runs.fallbacks,
    }
}
