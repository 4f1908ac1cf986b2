//! The paper's experiments, in process: every controller on the side-wind and four-point
//! scenarios, through the same guidance, controller and model code the companion uses, with
//! the paper's metrics, figures and a comparison report.

mod figures;
pub mod firmware;
mod leeway;
mod metrics;
mod pilot;
mod reference;
mod report;
mod tradeoff;

pub use figures::{four_point_figures, sidewind_figures};
pub use leeway::{integral_los_markdown, integral_los_study, LosPair};
pub use metrics::{
    lateral_distance, mean, FourPointMetrics, SidewindMetrics, SETTLED_WINDOW_S, SETTLING_BAND_DEG,
};
pub use pilot::{Arrival, Pilot};
pub use reference::PaperResults;
pub use report::{comparisons, report_markdown, Comparison};
pub use tradeoff::{
    knobs, targets, tradeoff, tradeoff_figure, tradeoff_markdown, Curve, Knob, Targets,
    TradeoffPoint,
};

use crate::control::ControllerKind;
use crate::params::ParamStore;
use crate::scenario::{simulate, Scenario, TimeSeries, Timing};

/// One controller's run of one scenario.
#[derive(Debug, Clone)]
pub struct Run {
    /// The controller.
    pub controller: ControllerKind,
    /// Its time series.
    pub series: TimeSeries,
    /// Waypoints reached, in order.
    pub arrivals: Vec<Arrival>,
    /// Periods that fell back to the baseline.
    pub fallbacks: u64,
}

/// Runs `kind` on `scenario` (a waypoint course ends when the last waypoint is reached).
pub fn run(
    scenario: &Scenario,
    kind: ControllerKind,
    params: &ParamStore,
    progress: &mut dyn FnMut(f64),
) -> Run {
    run_with_stats(scenario, kind, params, progress).0
}

/// As [`run`], with what the sailing guidance did (tacks, gybes, irons).
pub fn run_with_stats(
    scenario: &Scenario,
    kind: ControllerKind,
    params: &ParamStore,
    progress: &mut dyn FnMut(f64),
) -> (Run, crate::guidance::SailingStats) {
    let mut pilot = Pilot::new(scenario, kind, params);
    let field = scenario.wind.field();
    let timing = Timing {
        control_period_s: params.read(&crate::control::MPC_T),
        ..Timing::default()
    };
    let series = simulate(
        scenario,
        &field,
        timing,
        scenario.duration_s,
        &mut pilot,
        progress,
    );
    let run = Run {
        controller: kind,
        series,
        arrivals: pilot.arrivals.clone(),
        fallbacks: pilot.fallbacks(),
    };
    (run, pilot.sailing_stats())
}

/// A side-wind run with its metrics.
#[derive(Debug, Clone)]
pub struct SidewindResult {
    /// The run.
    pub run: Run,
    /// Its metrics.
    pub metrics: SidewindMetrics,
}

/// A four-point run with its metrics.
#[derive(Debug, Clone)]
pub struct FourPointResult {
    /// The run.
    pub run: Run,
    /// Its metrics.
    pub metrics: FourPointMetrics,
}

/// Runs every controller in `kinds` on `scenario`, one thread per controller, reporting the
/// overall fraction done through `progress`.
pub fn run_all(
    scenario: &Scenario,
    kinds: &[ControllerKind],
    params: &ParamStore,
    progress: &(dyn Fn(f64) + Sync),
) -> Vec<Run> {
    let done: Vec<std::sync::atomic::AtomicU32> =
        kinds.iter().map(|_| Default::default()).collect();
    let report = |i: usize, f: f64| {
        done[i].store((f * 1000.0) as u32, std::sync::atomic::Ordering::Relaxed);
        let total: u32 = done
            .iter()
            .map(|d| d.load(std::sync::atomic::Ordering::Relaxed))
            .sum();
        progress(total as f64 / (1000.0 * kinds.len() as f64));
    };
    std::thread::scope(|s| {
        let handles: Vec<_> = kinds
            .iter()
            .enumerate()
            .map(|(i, &k)| {
                let report = &report;
                s.spawn(move || run(scenario, k, params, &mut |f| report(i, f)))
            })
            .collect();
        handles
            .into_iter()
            .zip(kinds)
            .map(|(h, &k)| match h.join() {
                Ok(r) => r,
                Err(_) => panic!("the {} run panicked", k.slug()),
            })
            .collect()
    })
}

/// The side-wind experiment for `kinds`.
pub fn sidewind(
    scenario: &Scenario,
    kinds: &[ControllerKind],
    params: &ParamStore,
    progress: &(dyn Fn(f64) + Sync),
) -> Vec<SidewindResult> {
    let field = scenario.wind.field();
    let mut starts = vec![0.0];
    starts.extend(field.changes());
    run_all(scenario, kinds, params, progress)
        .into_iter()
        .map(|run| {
            let metrics = SidewindMetrics::compute(&run.series, &starts, scenario.duration_s);
            SidewindResult { run, metrics }
        })
        .collect()
}

/// The four-point experiment for `kinds`.
pub fn four_point(
    scenario: &Scenario,
    kinds: &[ControllerKind],
    params: &ParamStore,
    progress: &(dyn Fn(f64) + Sync),
) -> Vec<FourPointResult> {
    let legs = scenario.course.waypoints.len();
    run_all(scenario, kinds, params, progress)
        .into_iter()
        .map(|run| {
            let metrics = FourPointMetrics::compute(&run.series, &run.arrivals, legs);
            FourPointResult { run, metrics }
        })
        .collect()
}
