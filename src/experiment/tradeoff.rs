//! The trade-off each controller makes between speed and heel, as its main knob sweeps: the
//! heel bound (MPC_HEEL_MAX) or the roll weight (MPC_QY_ROLL) for the MPCs, the heel limit
//! (SAIL_HEEL_MAX) for ArduPilot-style. Each setting sails the four-point mission (arrival
//! time at IV against mean and max |roll|) and the side wind (converged surge against steady
//! roll in the 8 m/s phase), and the report gives the curves as a table and a figure, with the
//! issue's targets checked against them.

use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use crate::control::ControllerKind;
use crate::params::ParamStore;
use crate::plot::{Figure, Panel, Series};
use crate::scenario::Scenario;

use super::{four_point, sidewind};

/// One knob of one controller and the values it sweeps.
#[derive(Debug, Clone, PartialEq)]
pub struct Knob {
    /// The controller.
    pub controller: ControllerKind,
    /// A short name for the curve (table, legend).
    pub label: &'static str,
    /// The swept parameter (None: a single point at the base settings).
    pub param: Option<&'static str>,
    /// Its values.
    pub values: Vec<f64>,
    /// Assignments made for the whole curve, `NAME=VALUE`.
    pub fixed: Vec<String>,
}

/// One setting's outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TradeoffPoint {
    /// The knob's value (NaN for a single-point curve).
    pub value: f64,
    /// Four points: arrival at the last waypoint, s (NaN if not reached).
    pub arrival_s: f64,
    /// Four points: mean |roll|, deg.
    pub roll_mean: f64,
    /// Four points: max |roll|, deg.
    pub roll_max: f64,
    /// Side wind 8 m/s: steady roll, deg.
    pub sidewind_roll: f64,
    /// Side wind 8 m/s: converged surge, m/s.
    pub sidewind_surge: f64,
    /// Fallbacks over both runs.
    pub fallbacks: u64,
}

/// A knob with its points, in the order of its values.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    /// The knob.
    pub knob: Knob,
    /// Its points.
    pub points: Vec<TradeoffPoint>,
}

/// Every MPC parameter at its default: undoes the paper's form that the scenarios set.
fn mpc_defaults() -> Vec<String> {
    crate::control::MPC_PARAMS
        .iter()
        .map(|d| format!("{}={}", d.name, d.default_value()))
        .collect()
}

fn strings(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// The knobs the report sweeps: the paper's form with its roll weight, the heel bound alone
/// and with the rudder-rate weight, and single points at the program's defaults.
pub fn knobs() -> Vec<Knob> {
    use ControllerKind::{ArduPilot, Collaborative, OffsetFree, Separated};
    let heel_bounds = vec![3.0, 4.0, 4.1, 5.0, 6.0, 8.0, 10.0, 12.0, 13.0, 14.0, 16.0];
    let single = |controller, label, fixed| Knob {
        controller,
        label,
        param: None,
        values: vec![f64::NAN],
        fixed,
    };
    let swept = |controller, label, param, values: &Vec<f64>, fixed: &[&str]| Knob {
        controller,
        label,
        param: Some(param),
        values: values.clone(),
        fixed: strings(fixed),
    };
    vec![
        swept(
            Collaborative,
            "roll weight (the paper's form)",
            "MPC_QY_ROLL",
            &vec![0.25, 0.5, 1.0, 2.0, 4.0, 8.0],
            &[],
        ),
        swept(
            Collaborative,
            "heel bound, no roll weight",
            "MPC_HEEL_MAX",
            &heel_bounds,
            &["MPC_QY_ROLL=0"],
        ),
        swept(
            Collaborative,
            "heel bound, no roll weight, rudder rate weight 10",
            "MPC_HEEL_MAX",
            &heel_bounds,
            &["MPC_QY_ROLL=0", "MPC_QD_RUD=10"],
        ),
        single(Collaborative, "the defaults", mpc_defaults()),
        swept(
            OffsetFree,
            "heel bound, no roll weight",
            "MPC_HEEL_MAX",
            &heel_bounds,
            &["MPC_QY_ROLL=0"],
        ),
        single(OffsetFree, "the defaults", mpc_defaults()),
        single(Separated, "no heel knob (the paper's form)", vec![]),
        single(
            Separated,
            "no heel knob, rudder rate weight 10",
            strings(&["MPC_QD_RUD=10"]),
        ),
        single(Separated, "the defaults", mpc_defaults()),
        swept(
            ArduPilot,
            "heel limit",
            "SAIL_HEEL_MAX",
            &vec![4.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0],
            &[],
        ),
    ]
}

fn with_setting(base: &ParamStore, knob: &Knob, value: f64) -> Result<ParamStore, String> {
    let mut store = base.clone();
    let mut assignments = knob.fixed.clone();
    if let Some(p) = knob.param {
        assignments.push(format!("{p}={value}"));
    }
    store.apply_assignments(&assignments)?;
    Ok(store)
}

/// One setting on both scenarios.
fn point(
    scenarios: (&Scenario, &Scenario),
    params: (&ParamStore, &ParamStore),
    knob: &Knob,
    value: f64,
) -> Result<TradeoffPoint, String> {
    let kind = [knob.controller];
    let side = sidewind(
        scenarios.0,
        &kind,
        &with_setting(params.0, knob, value)?,
        &|_| {},
    );
    let four = four_point(
        scenarios.1,
        &kind,
        &with_setting(params.1, knob, value)?,
        &|_| {},
    );
    let (Some(s), Some(f)) = (side.first(), four.first()) else {
        return Err("a run is missing".into());
    };
    let last = |v: &[f64]| v.last().copied().unwrap_or(f64::NAN);
    Ok(TradeoffPoint {
        value,
        arrival_s: if f.metrics.complete() {
            last(&f.metrics.arrival_s)
        } else {
            f64::NAN
        },
        roll_mean: f.metrics.roll_mean,
        roll_max: f.metrics.roll_max,
        sidewind_roll: last(&s.metrics.roll),
        sidewind_surge: last(&s.metrics.surge_converged),
        fallbacks: s.run.fallbacks + f.run.fallbacks,
    })
}

/// Sweeps every knob: side wind on `sidewind_sc` with `sidewind_params`, four points on
/// `four_point_sc` with `four_point_params` (each knob's settings applied over them), the
/// settings spread over the machine's cores.
pub fn tradeoff(
    sidewind_sc: &Scenario,
    four_point_sc: &Scenario,
    sidewind_params: &ParamStore,
    four_point_params: &ParamStore,
    knobs: &[Knob],
) -> Result<Vec<Curve>, String> {
    let jobs: Vec<(usize, usize)> = knobs
        .iter()
        .enumerate()
        .flat_map(|(k, knob)| (0..knob.values.len()).map(move |v| (k, v)))
        .collect();
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::with_capacity(jobs.len()));
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get());
    std::thread::scope(|s| {
        for _ in 0..workers {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(k, v)) = jobs.get(i) else { break };
                let knob = &knobs[k];
                let p = point(
                    (sidewind_sc, four_point_sc),
                    (sidewind_params, four_point_params),
                    knob,
                    knob.values[v],
                );
                if let Ok(mut r) = results.lock() {
                    r.push((k, v, p));
                }
            });
        }
    });
    let mut results = results.into_inner().map_err(|e| e.to_string())?;
    results.sort_by_key(|(k, v, _)| (*k, *v));
    let mut curves: Vec<Curve> = knobs
        .iter()
        .map(|k| Curve {
            knob: k.clone(),
            points: Vec::new(),
        })
        .collect();
    for (k, _, p) in results {
        curves[k].points.push(p?);
    }
    Ok(curves)
}

/// Collaborative settings, as (curve label, knob value).
pub type Settings = Vec<(String, f64)>;

/// A separated point (label, arrival s, max roll deg) and the collaborative settings that meet
/// the four-point target against it.
pub type Against = (String, f64, f64, Settings);

/// The targets on our model, from the curves.
#[derive(Debug, Clone, PartialEq)]
pub struct Targets {
    /// The paper's collaborative side-wind point at 8 m/s: roll (deg), surge (m/s).
    pub paper_point: (f64, f64),
    /// Collaborative settings that reach it: (curve label, value).
    pub sidewind_met: Settings,
    /// Separated on the four points as the paper runs it: arrival (s), max roll (deg).
    pub separated: Option<(f64, f64)>,
    /// Separated's other settings (label, arrival, max roll) with the collaborative settings
    /// that meet the four-point target against each.
    pub against_others: Vec<Against>,
    /// Collaborative settings as fast as separated with at most 80 % of its max roll.
    pub four_point_met: Settings,
    /// The model's limit: the steady surge on a beam reach in 8 m/s with the sail eased until
    /// the heel is the paper's (speed polar with a heel cap), m/s.
    pub frontier_surge: Option<f64>,
}

/// Fraction of separated's max roll the four-point target allows.
pub const MAX_ROLL_FRACTION: f64 = 0.8;

/// Checks the targets against `curves`; `paper_point` is the paper's collaborative steady roll
/// and converged surge at 8 m/s, and `boat` the model the frontier is computed on.
pub fn targets(curves: &[Curve], paper_point: (f64, f64), boat: &crate::model::Boat) -> Targets {
    // Separated as the paper runs it: the first separated curve.
    let separated = curves
        .iter()
        .find(|c| c.knob.controller == ControllerKind::Separated)
        .and_then(|c| c.points.first())
        .map(|p| (p.arrival_s, p.roll_max));
    let collaborative = || {
        curves
            .iter()
            .filter(|c| c.knob.controller == ControllerKind::Collaborative)
            .flat_map(|c| c.points.iter().map(move |p| (c.knob.label.to_string(), p)))
    };
    let sidewind_met = collaborative()
        .filter(|(_, p)| p.sidewind_roll <= paper_point.0 && p.sidewind_surge >= paper_point.1)
        .map(|(l, p)| (l, p.value))
        .collect();
    let meeting = |time: f64, roll: f64| -> Settings {
        collaborative()
            .filter(|(_, p)| p.arrival_s <= time && p.roll_max <= MAX_ROLL_FRACTION * roll)
            .map(|(l, p)| (l, p.value))
            .collect()
    };
    let four_point_met = separated.map_or(Vec::new(), |(time, roll)| meeting(time, roll));
    let against_others = curves
        .iter()
        .filter(|c| c.knob.controller == ControllerKind::Separated)
        .skip(1)
        .filter_map(|c| c.points.first().map(|p| (c.knob.label, p)))
        .map(|(l, p)| {
            let met = meeting(p.arrival_s, p.roll_max);
            (l.to_string(), p.arrival_s, p.roll_max, met)
        })
        .collect();
    let beam = crate::model::PolarCurve::compute(boat, 8.0, Some(paper_point.0.to_radians()));
    let frontier_surge = beam
        .points
        .iter()
        .find(|p| (p.twa.to_degrees() - 90.0).abs() < 1e-6)
        .map(|p| p.surge);
    Targets {
        paper_point,
        sidewind_met,
        separated,
        against_others,
        four_point_met,
        frontier_surge,
    }
}

fn cell(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "-".into()
    }
}

/// The trade-off section of REPORT.md.
pub fn tradeoff_markdown(curves: &[Curve], t: &Targets) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "## Speed against heel: each controller's trade-off\n");
    let _ = writeln!(
        s,
        "Each controller with its main knob swept (figure `tradeoff.svg`): the four-point mission (arrival at IV, mean and max |roll| over the run) and the side wind's 8 m/s phase (converged surge, steady roll). Settings are applied over each scenario's `[params]`. Generated by the same `sailmpc experiment all`.\n"
    );
    let _ = writeln!(
        s,
        "| controller | knob | value | arrival IV (s) | time / separated | mean roll (deg) | max roll (deg) | side wind 8 m/s roll (deg) | surge (m/s) | fallbacks |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|---|---|");
    let sep_time = t.separated.map_or(f64::NAN, |(time, _)| time);
    for c in curves {
        let knob = match c.knob.param {
            Some(p) => format!("{} ({p})", c.knob.label),
            None => c.knob.label.to_string(),
        };
        for p in &c.points {
            let _ = writeln!(
                s,
                "| {} | {knob} | {} | {} | {} | {} | {} | {} | {} | {} |",
                c.knob.controller.label(),
                cell(p.value),
                cell(p.arrival_s),
                cell(p.arrival_s / sep_time),
                cell(p.roll_mean),
                cell(p.roll_max),
                cell(p.sidewind_roll),
                cell(p.sidewind_surge),
                p.fallbacks
            );
        }
    }
    let _ = writeln!(s, "\nTargets on our model:\n");
    let list = |v: &[(String, f64)]| {
        if v.is_empty() {
            "**not met** by any setting swept".to_string()
        } else {
            let names: Vec<String> = v.iter().map(|(l, x)| format!("{l} = {x}")).collect();
            format!("met by {}", names.join("; "))
        }
    };
    let _ = writeln!(
        s,
        "- side wind 8 m/s, a collaborative setting with roll <= {:.2} deg and surge >= {:.2} m/s (the paper's point): {}",
        t.paper_point.0,
        t.paper_point.1,
        list(&t.sidewind_met)
    );
    if let Some(surge) = t.frontier_surge {
        let _ = writeln!(
            s,
            "  - what limits it: on our model a beam reach in 8 m/s with the sail eased until the heel is {:.2} deg settles at {surge:.3} m/s (the speed polar with that heel cap); a controller that holds that heel by easing the sail cannot sail faster there",
            t.paper_point.0
        );
    }
    if let Some((time, roll)) = t.separated {
        let _ = writeln!(
            s,
            "- four points, a collaborative setting at least as fast as separated ({time:.1} s) with max roll <= {:.0} % of separated's ({roll:.2} deg, so <= {:.2} deg): {}",
            MAX_ROLL_FRACTION * 100.0,
            MAX_ROLL_FRACTION * roll,
            list(&t.four_point_met)
        );
    }
    for (label, time, roll, met) in &t.against_others {
        let _ = writeln!(
            s,
            "  - against separated with {label} ({time:.1} s, max roll {roll:.2} deg, so <= {:.2} deg): {}",
            MAX_ROLL_FRACTION * roll,
            list(met)
        );
    }
    s.push_str(&defaults_note(curves));
    s
}

/// Why the defaults are what they are, with the defaults' own point from the curves.
fn defaults_note(curves: &[Curve]) -> String {
    let point = curves
        .iter()
        .find(|c| c.knob.controller == ControllerKind::Collaborative && c.knob.param.is_none())
        .and_then(|c| c.points.first());
    let Some(p) = point else {
        return String::new();
    };
    format!(
        "\nThe defaults, chosen from these curves: MPC_QY_ROLL = 0, MPC_HEEL_MAX = 12 deg, MPC_QD_RUD = 0, MPC_QD_SAIL = 3 (the curves are run with both rate weights at 0, the scenarios' paper form, but for the rudder-rate curve). \
         On the roll-weight curve (the paper's form) every setting pays for less heel with speed even where the heel is small (the four points in 3 m/s, and the side wind at 3 and 5 m/s); \
         the heel bound costs nothing until the heel reaches it and then holds it on the model's speed-against-heel frontier (compare the 8 m/s surge with the polar's above). \
         12 deg is the paper's collaborative heel at 8 m/s, so the default keeps the paper's heel where it matters and sails as fast as the model allows there. \
         The rudder-rate weight (MPC_QD_RUD = 10) is the one change that moved the four-point curve, faster at every heel bound, but it speeds separated up as much, and it widens the companion's final approach to a loiter point past that test's 10.5 m (10.6-10.7 m at MPC_QD_RUD = 5-10), so it is there to set and off by default. The sail-rate weight costs a little on these steady tests (the defaults' point, with it, against the heel-bound curve at 12 deg, without) but keeps the QP near its linearisation in gusts, where at 0 it threw the sail from stop to stop and lost four gusty beats of the sweep (docs/mpc.md). \
         A boat that must stay flatter in light air sets MPC_HEEL_MAX lower: the settings that meet the four-point target are listed above. \
         The defaults' point: four points {:.1} s, max |roll| {:.2} deg; side wind 8 m/s {:.2} deg at {:.2} m/s.\n",
        p.arrival_s, p.roll_max, p.sidewind_roll, p.sidewind_surge
    )
}

fn knob_series(c: &Curve, f: impl Fn(&TradeoffPoint) -> (f64, f64)) -> Series {
    let pts: Vec<(f64, f64)> = c
        .points
        .iter()
        .map(f)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .collect();
    Series::line(
        format!("{}: {}", c.knob.controller.label(), c.knob.label),
        pts,
    )
    .with_markers()
}

/// `tradeoff.svg`: arrival against mean and max roll, surge against roll.
pub fn tradeoff_figure(curves: &[Curve], t: &Targets) -> (String, String) {
    let panel = |title: &str, x: &str, y: &str, f: &dyn Fn(&TradeoffPoint) -> (f64, f64)| {
        curves
            .iter()
            .fold(Panel::new(title, x, y), |p, c| p.series(knob_series(c, f)))
    };
    let mut max_roll = panel(
        "four points: arrival against max |roll|",
        "max |roll| (deg)",
        "arrival at IV (s)",
        &|p| (p.roll_max, p.arrival_s),
    );
    if let Some((time, roll)) = t.separated {
        max_roll = max_roll
            .hline(time, "separated's time")
            .vline(MAX_ROLL_FRACTION * roll, "80 % of separated's max roll");
    }
    let figure = Figure::new("Speed against heel, each controller's knob swept")
        .panel(panel(
            "four points: arrival against mean |roll|",
            "mean |roll| (deg)",
            "arrival at IV (s)",
            &|p| (p.roll_mean, p.arrival_s),
        ))
        .panel(max_roll)
        .panel(
            panel(
                "side wind 8 m/s: surge against roll",
                "steady roll (deg)",
                "converged surge (m/s)",
                &|p| (p.sidewind_roll, p.sidewind_surge),
            )
            .hline(t.paper_point.1, "paper's surge")
            .vline(t.paper_point.0, "paper's roll"),
        )
        .columns(3);
    ("tradeoff.svg".into(), figure.to_svg())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(kind: ControllerKind, points: &[(f64, f64, f64, f64)]) -> Curve {
        Curve {
            knob: Knob {
                controller: kind,
                label: "k",
                param: Some("P"),
                values: points.iter().map(|p| p.0).collect(),
                fixed: vec![],
            },
            points: points
                .iter()
                .map(|&(value, arrival_s, roll_max, surge)| TradeoffPoint {
                    value,
                    arrival_s,
                    roll_mean: 1.0,
                    roll_max,
                    sidewind_roll: roll_max * 2.0,
                    sidewind_surge: surge,
                    fallbacks: 0,
                })
                .collect(),
        }
    }

    #[test]
    fn targets_count_only_collaborative_points_that_meet_both_conditions() {
        let curves = vec![
            curve(ControllerKind::Separated, &[(f64::NAN, 100.0, 5.0, 4.3)]),
            curve(
                ControllerKind::Collaborative,
                // (value, arrival, max roll, surge): too slow; fine; too much roll.
                &[
                    (1.0, 101.0, 3.0, 4.0),
                    (2.0, 100.0, 4.0, 4.2),
                    (3.0, 99.0, 6.5, 4.3),
                ],
            ),
            curve(ControllerKind::ArduPilot, &[(9.0, 90.0, 1.0, 5.0)]),
        ];
        let t = targets(&curves, (12.58, 4.12), &crate::model::Boat::fujin());
        let frontier = t.frontier_surge.expect("a beam reach at 8 m/s");
        assert!(frontier > 3.5 && frontier < 4.3, "{frontier}");
        assert_eq!(t.four_point_met, vec![("k".to_string(), 2.0)]);
        // Side wind: roll (2 x max roll) <= 12.58 and surge >= 4.12: only value 2.
        assert_eq!(t.sidewind_met, vec![("k".to_string(), 2.0)]);
        let md = tradeoff_markdown(&curves, &t);
        assert!(md.contains("met by k = 2"), "{md}");
    }

    #[test]
    fn a_small_sweep_runs_both_scenarios_per_setting() {
        let load = |name: &str| {
            Scenario::from_file(format!("scenarios/{name}.toml").as_ref()).expect("scenario")
        };
        let (side, four) = (load("sidewind"), load("four_point"));
        let base = crate::default_params();
        let knob = Knob {
            controller: ControllerKind::ArduPilot,
            label: "heel limit",
            param: Some("SAIL_HEEL_MAX"),
            values: vec![5.0, 20.0],
            fixed: Vec::new(),
        };
        let curves = tradeoff(
            &side,
            &four,
            &side.params_over(&base),
            &four.params_over(&base),
            &[knob],
        )
        .expect("sweep");
        let p = &curves[0].points;
        assert_eq!(p.len(), 2);
        // A tighter heel limit heels less in the 8 m/s side wind, and sails slower there.
        assert!(p[0].sidewind_roll < p[1].sidewind_roll, "{p:?}");
        assert!(p[0].sidewind_surge < p[1].sidewind_surge, "{p:?}");
        assert!(p.iter().all(|p| p.arrival_s.is_finite()));
    }
}
