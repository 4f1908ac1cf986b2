//! The paper's experiments, in process: every controller on the side-wind and four-point
//! scenarios, through the same guidance, controller and model code the companion uses.

mod pilot;

pub use pilot::{Arrival, Pilot};

use crate::control::ControllerKind;
use crate::guidance::GuidanceConfig;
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
    guidance: GuidanceConfig,
    progress: &mut dyn FnMut(f64),
) -> Run {
    let mut pilot = Pilot::new(scenario, kind, guidance);
    let field = scenario.wind.field();
    let series = simulate(
        scenario,
        &field,
        Timing::default(),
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
