//! The simulation loop shared by every in-process run: integrate the model at its fixed step,
//! ask a control law for new inputs every control period (zero-order hold in between), and log
//! a sample every logging interval. Time is simulated; nothing here reads a clock.

use crate::model::{forces, rk4_step, Input, State, TrueWind, DEFAULT_STEP_S};

use super::timeseries::{Annotations, Sample, TimeSeries};
use super::{Scenario, WindField};

/// Timing of a run.
#[derive(Debug, Clone, Copy)]
pub struct Timing {
    /// Integration step, s.
    pub step_s: f64,
    /// Control period (zero-order hold of the inputs), s.
    pub control_period_s: f64,
    /// Logging interval, s.
    pub log_interval_s: f64,
}

impl Default for Timing {
    fn default() -> Self {
        Timing {
            step_s: DEFAULT_STEP_S,
            control_period_s: 0.5,
            log_interval_s: 0.1,
        }
    }
}

/// What a control law decides each period, given the time, the state and the wind it measures.
pub trait ControlLaw {
    /// New inputs (and what to log about them).
    fn control(&mut self, t: f64, state: &State, wind: &TrueWind) -> (Input, Annotations);
    /// True when the law has nothing left to do (mission complete), which ends the run early.
    fn finished(&self) -> bool {
        false
    }
}

/// Runs `law` from the scenario's initial state for up to `duration_s`, calling `progress`
/// with the fraction done (for a progress bar at the edge).
pub fn simulate(
    scenario: &Scenario,
    field: &WindField,
    timing: Timing,
    duration_s: f64,
    law: &mut dyn ControlLaw,
    progress: &mut dyn FnMut(f64),
) -> TimeSeries {
    let boat = &scenario.boat;
    let steps_per_control = (timing.control_period_s / timing.step_s).round().max(1.0) as usize;
    let steps_per_log = (timing.log_interval_s / timing.step_s).round().max(1.0) as usize;
    let total = (duration_s / timing.step_s).round() as usize;
    let mut state = scenario.initial.state();
    let mut input = Input::default();
    let mut notes = Annotations::default();
    let mut series = TimeSeries::default();
    for k in 0..=total {
        // Integer step counts keep control and logging instants exact (no float drift).
        let t = k as f64 * timing.step_s;
        let wind = field.at(t);
        if k % steps_per_control == 0 {
            let (u, n) = law.control(t, &state, &wind);
            input = u.clamped(boat);
            notes = n;
        }
        if k % steps_per_log == 0 {
            series.samples.push(Sample {
                t,
                state,
                input,
                wind,
                forces: forces(boat, &state, &input, &wind),
                notes,
            });
            progress(k as f64 / total.max(1) as f64);
        }
        if k == total || law.finished() || !state.is_finite() {
            break;
        }
        state = rk4_step(boat, &state, &input, &wind, timing.step_s);
    }
    progress(1.0);
    series
}

/// A control law that holds one input.
pub struct FixedRun(pub Input);

impl ControlLaw for FixedRun {
    fn control(&mut self, _t: f64, _state: &State, _wind: &TrueWind) -> (Input, Annotations) {
        (self.0, Annotations::default())
    }
}

/// Runs a scenario with its fixed sail and rudder (or `input`, when given).
pub fn run_fixed_input(
    scenario: &Scenario,
    input: Input,
    progress: &mut dyn FnMut(f64),
) -> TimeSeries {
    let field = scenario.wind.field();
    simulate(
        scenario,
        &field,
        Timing::default(),
        scenario.duration_s,
        &mut FixedRun(input),
        progress,
    )
}
