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

/// How far from the scenario's start the other starts of the four-point mission lie, m.
///
/// The mission's figures are not a smooth function of the model. A mark is reached in the
/// control period in which the boat is first inside its acceptance circle, so a path a few
/// millimetres different can switch to the next leg one period (0.5 s) earlier, and the whole
/// rest of the mission is sailed from another point. On hidden_1 at the program's defaults the
/// true model's mean deviation is 2.135 m from the scenario's start and 2.239 m from a start
/// 0.2 m further north: 5 %, the size of the differences the models are judged by. So each
/// model sails the mission from the start and from eight starts this far from it, every 45 deg
/// round, and is scored by the mean of the nine.
pub const START_SPREAD_M: f64 = 0.25;

/// The starts of the four-point mission, (north, east) offsets from the scenario's, m.
pub fn four_point_starts() -> Vec<(f64, f64)> {
    std::iter::once((0.0, 0.0))
        .chain((0..8).map(|k| {
            let bearing = f64::from(k) * std::f64::consts::FRAC_PI_4;
            (
                START_SPREAD_M * bearing.cos(),
                START_SPREAD_M * bearing.sin(),
            )
        }))
        .collect()
}

/// What one model achieves on the paper's two scenarios.
#[derive(Debug, Clone, PartialEq)]
pub struct MissionScore {
    /// Four-point: time of the last arrival, mean over the starts, s (NaN unless every start
    /// completes).
    pub four_point_time_s: f64,
    /// Four-point: waypoints reached, the fewest of any start (of the mission's).
    pub four_point_reached: usize,
    /// Four-point: mean |roll| over the run, mean over the starts, deg.
    pub four_point_roll: f64,
    /// Four-point: mean over the legs of the mean |cross-track error|, mean over the starts, m.
    pub four_point_deviation_m: f64,
    /// Four-point: the same deviation, least and greatest of the starts, m.
    pub four_point_deviation_range_m: (f64, f64),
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
    /// Periods that fell back to the baseline, all runs.
    pub fallbacks: u64,
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        f64::NAN
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

/// One four-point run's figures.
struct FourPointRun {
    /// Waypoints reached.
    reached: usize,
    /// Time of the last arrival, s (NaN unless every waypoint was reached).
    time_s: f64,
    /// Mean |roll|, deg.
    roll: f64,
    /// Mean over the legs of the mean |cross-track|, m.
    deviation_m: f64,
    /// Periods that fell back to the baseline.
    fallbacks: u64,
}

fn four_point_run(
    scenario: &Scenario,
    model: &Boat,
    kind: ControllerKind,
    params: &ParamStore,
) -> FourPointRun {
    let run = run_with_model(scenario, model, kind, params, &mut |_| {});
    let legs = scenario.course.waypoints.len();
    let m = FourPointMetrics::compute(&run.series, &run.arrivals, legs);
    FourPointRun {
        reached: run.arrivals.len(),
        time_s: match run.arrivals.last() {
            Some(a) if run.arrivals.len() == legs => a.t,
            _ => f64::NAN,
        },
        roll: m.roll_mean,
        deviation_m: mean(&m.mean_deviation),
        fallbacks: run.fallbacks,
    }
}

/// Scores `model` steering `kind` on `four_point` (sailed from each of
/// [`four_point_starts`]) and `sidewind`, whose boats are the truth.
pub fn score(
    four_point: &Scenario,
    sidewind: &Scenario,
    model: &Boat,
    kind: ControllerKind,
    base_params: &ParamStore,
) -> MissionScore {
    let p4 = four_point.params_over(base_params);
    let runs4: Vec<_> = four_point_starts()
        .into_iter()
        .map(|(north, east)| {
            let mut from = four_point.clone();
            from.initial.north_m += north;
            from.initial.east_m += east;
            four_point_run(&from, model, kind, &p4)
        })
        .collect();
    let column = |f: fn(&FourPointRun) -> f64| -> Vec<f64> { runs4.iter().map(f).collect() };
    let deviations = column(|r| r.deviation_m);
    let ps = sidewind.params_over(base_params);
    let runs = run_with_model(sidewind, model, kind, &ps, &mut |_| {});
    let field = sidewind.wind.field();
    let mut starts = vec![0.0];
    starts.extend(field.changes());
    let ms = SidewindMetrics::compute(&runs.series, &starts, sidewind.duration_s);
    MissionScore {
        four_point_time_s: mean(&column(|r| r.time_s)),
        four_point_reached: runs4.iter().map(|r| r.reached).min().unwrap_or(0),
        four_point_roll: mean(&column(|r| r.roll)),
        four_point_deviation_m: mean(&deviations),
        four_point_deviation_range_m: (
            deviations.iter().copied().fold(f64::INFINITY, f64::min),
            deviations.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        ),
        sidewind_roll: mean(&ms.roll),
        sidewind_yaw_error: mean(&ms.yaw_error),
        sidewind_phase_roll: ms.roll.clone(),
        sidewind_phase_yaw_error: ms.yaw_error.clone(),
        sidewind_lateral_m: ms.lateral_displacement,
        fallbacks: runs4.iter().map(|r| r.fallbacks).sum::<u64>() + runs.fallbacks,
    }
}
