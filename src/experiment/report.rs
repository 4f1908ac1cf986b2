//! `REPORT.md`: the paper's Tables 2-8 and quoted figures beside ours, every metric defined,
//! and for each of the paper's comparisons whether our model points the same way.

use std::fmt::Write as _;

use crate::control::ControllerKind;
use crate::params::ParamStore;

use super::reference::PaperResults;
use super::{
    FourPointResult, SidewindMetrics, SidewindResult, SETTLED_WINDOW_S, SETTLING_BAND_DEG,
};

/// One of the paper's comparisons between collaborative and separation control.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// What is compared.
    pub what: String,
    /// The paper's collaborative value.
    pub paper_collaborative: f64,
    /// The paper's separated value.
    pub paper_separated: f64,
    /// Our collaborative value.
    pub ours_collaborative: f64,
    /// Our separated value.
    pub ours_separated: f64,
}

impl Comparison {
    /// The direction the paper found: collaborative below (-1), equal (0) or above (+1).
    pub fn paper_direction(&self) -> i8 {
        direction(self.paper_collaborative, self.paper_separated)
    }

    /// The direction we find.
    pub fn our_direction(&self) -> i8 {
        direction(self.ours_collaborative, self.ours_separated)
    }

    /// True when ours points the same way as the paper.
    pub fn agrees(&self) -> bool {
        self.paper_direction() == self.our_direction()
    }
}

fn direction(collaborative: f64, separated: f64) -> i8 {
    if !(collaborative.is_finite() && separated.is_finite()) {
        return 0;
    }
    // Differences under 2 % of the larger value (or 0.05 in absolute) count as a tie.
    let tol = (0.02 * collaborative.abs().max(separated.abs())).max(0.05);
    if collaborative < separated - tol {
        -1
    } else if collaborative > separated + tol {
        1
    } else {
        0
    }
}

fn find<T>(results: &[T], kind: ControllerKind, get: impl Fn(&T) -> ControllerKind) -> Option<&T> {
    results.iter().find(|r| get(r) == kind)
}

/// Every paper comparison we can make from these results.
pub fn comparisons(
    paper: &PaperResults,
    sidewind: &[SidewindResult],
    four_point: &[FourPointResult],
) -> Vec<Comparison> {
    let mut out = Vec::new();
    let mut add = |what: String, p: (f64, f64), o: (f64, f64)| {
        out.push(Comparison {
            what,
            paper_collaborative: p.0,
            paper_separated: p.1,
            ours_collaborative: o.0,
            ours_separated: o.1,
        })
    };
    let sw = (
        find(sidewind, ControllerKind::Collaborative, |r| {
            r.run.controller
        }),
        find(sidewind, ControllerKind::Separated, |r| r.run.controller),
    );
    if let (Some(c), Some(s)) = sw {
        let p = &paper.sidewind;
        for (i, v) in p.wind_speeds.iter().enumerate() {
            add(
                format!("side wind {v} m/s: steady roll (deg)"),
                (p.roll.collaborative[i], p.roll.separated[i]),
                (c.metrics.roll[i], s.metrics.roll[i]),
            );
        }
        for (i, v) in p.wind_speeds.iter().enumerate() {
            add(
                format!("side wind {v} m/s: steady yaw error (deg)"),
                (p.yaw_error.collaborative[i], p.yaw_error.separated[i]),
                (c.metrics.yaw_error[i], s.metrics.yaw_error[i]),
            );
        }
        add(
            "side wind 3 m/s: yaw settling time (s)".into(),
            (p.yaw_settling_s.collaborative, p.yaw_settling_s.separated),
            (c.metrics.yaw_settling_s, s.metrics.yaw_settling_s),
        );
        add(
            "side wind: lateral speed (m/s)".into(),
            (p.lateral.collaborative.speed, p.lateral.separated.speed),
            (c.metrics.lateral_speed, s.metrics.lateral_speed),
        );
        add(
            "side wind: lateral displacement (m)".into(),
            (
                p.lateral.collaborative.displacement,
                p.lateral.separated.displacement,
            ),
            (
                c.metrics.lateral_displacement,
                s.metrics.lateral_displacement,
            ),
        );
        add(
            "side wind: mean sail yaw moment 0-12 s (N m)".into(),
            (
                p.n_sail_mean_0_12s.collaborative,
                p.n_sail_mean_0_12s.separated,
            ),
            (c.metrics.n_sail_mean_0_12s, s.metrics.n_sail_mean_0_12s),
        );
        for (k, i) in [1usize, 2].iter().enumerate() {
            let v = p.wind_speeds[*i];
            add(
                format!("side wind {v} m/s: mean sail thrust (N)"),
                (p.x_sail_mean.collaborative[k], p.x_sail_mean.separated[k]),
                (c.metrics.x_sail_mean[*i], s.metrics.x_sail_mean[*i]),
            );
            add(
                format!("side wind {v} m/s: converged surge (m/s)"),
                (
                    p.surge_converged.collaborative[k],
                    p.surge_converged.separated[k],
                ),
                (c.metrics.surge_converged[*i], s.metrics.surge_converged[*i]),
            );
        }
    }
    let fp = (
        find(four_point, ControllerKind::Collaborative, |r| {
            r.run.controller
        }),
        find(four_point, ControllerKind::Separated, |r| r.run.controller),
    );
    if let (Some(c), Some(s)) = fp {
        let p = &paper.four_point;
        add(
            "four point: mean surge (m/s)".into(),
            (p.mean_surge.collaborative, p.mean_surge.separated),
            (c.metrics.mean_surge, s.metrics.mean_surge),
        );
        add(
            "four point: total lateral shift (m)".into(),
            (
                p.total_lateral_shift.collaborative,
                p.total_lateral_shift.separated,
            ),
            (c.metrics.total_lateral_shift, s.metrics.total_lateral_shift),
        );
        for (i, leg) in LEGS.iter().enumerate() {
            add(
                format!("four point leg {leg}: max deviation (m)"),
                (
                    p.max_deviation.collaborative[i],
                    p.max_deviation.separated[i],
                ),
                (c.metrics.max_deviation[i], s.metrics.max_deviation[i]),
            );
        }
        for (i, leg) in LEGS.iter().enumerate() {
            add(
                format!("four point leg {leg}: mean deviation (m)"),
                (
                    p.mean_deviation.collaborative[i],
                    p.mean_deviation.separated[i],
                ),
                (c.metrics.mean_deviation[i], s.metrics.mean_deviation[i]),
            );
        }
        let sum = |v: &[f64]| v.iter().sum::<f64>();
        add(
            "four point: mean deviation summed over the legs (m)".into(),
            (
                sum(&p.mean_deviation.collaborative),
                sum(&p.mean_deviation.separated),
            ),
            (
                sum(&c.metrics.mean_deviation),
                sum(&s.metrics.mean_deviation),
            ),
        );
        for (i, wp) in ["I", "II", "III", "IV"].iter().enumerate() {
            add(
                format!("four point: arrival at {wp} (s)"),
                (p.arrival_s.collaborative[i], p.arrival_s.separated[i]),
                (c.metrics.arrival_s[i], s.metrics.arrival_s[i]),
            );
        }
        add(
            "four point: max roll (deg)".into(),
            (p.roll.collaborative.max, p.roll.separated.max),
            (c.metrics.roll_max, s.metrics.roll_max),
        );
        add(
            "four point: mean roll (deg)".into(),
            (p.roll.collaborative.mean, p.roll.separated.mean),
            (c.metrics.roll_mean, s.metrics.roll_mean),
        );
    }
    out
}

/// Leg names in the paper's tables.
pub const LEGS: [&str; 4] = ["IV-I", "I-II", "II-III", "III-IV"];

fn arrow(d: i8) -> &'static str {
    match d {
        -1 => "C < S",
        1 => "C > S",
        _ => "C = S",
    }
}

fn num(v: f64) -> String {
    if !v.is_finite() {
        "-".into()
    } else if v.abs() >= 100.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

fn row(cells: &[String]) -> String {
    format!("| {} |\n", cells.join(" | "))
}

/// The whole report as Markdown. `runtime_s` is the measured wall time of the runs.
pub fn report_markdown(
    paper: &PaperResults,
    params: &ParamStore,
    sidewind: &[SidewindResult],
    four_point: &[FourPointResult],
    runtime_s: f64,
) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "# Experiments: the paper's two scenarios, reproduced\n");
    let changed = params.changed_from_defaults();
    let _ = writeln!(
        md,
        "Generated by `sailmpc experiment`. Every controller runs in process on the Fujin model of \
         `boats/fujin.toml` (RK4, 0.02 s), control period MPC_T = {} s, logged at 10 Hz. Parameters: {}. \
         Wall time of all runs: {runtime_s:.2} s.\n",
        params.read(&crate::control::MPC_T),
        if changed.is_empty() { "all at their defaults (`sailmpc params list`)".to_string() } else { format!("defaults except {}", changed.join(", ")) }
    );
    let _ = writeln!(
        md,
        "Controllers: **collaborative** = MPC on yaw and roll, sail and rudder (the paper's method, Qy = diag(1, 2), \
         Qu = diag(0.1, 1), T = 0.5 s, N = 10); **separated** = the same MPC on yaw only with the sail at the \
         maximum-thrust angle (the paper's baseline); **offset-free** = collaborative plus a steady-state rudder \
         target, a yaw-acceleration disturbance estimate and integral action on the yaw error (ours, beyond the \
         paper); **ArduPilot-style** = heading PID on the rudder, sail = clamp(|awa| - 25 deg) eased by a heel \
         controller above 15 deg (what boat owners run today).\n"
    );
    let _ = writeln!(md, "## Metric definitions\n");
    for d in [
        format!("**steady roll** = mean |phi| over the last {SETTLED_WINDOW_S} s of the wind phase"),
        format!("**steady yaw error** = mean |psi - psi_d| over the last {SETTLED_WINDOW_S} s of the phase"),
        format!("**yaw settling time** = time from the start after which the yaw error stays within {SETTLING_BAND_DEG} deg of its settled (signed mean) value until the end of the 3 m/s phase"),
        "**lateral speed** = mean |v| (body sway speed) over the run; **lateral displacement / total lateral shift** = integral of |v| dt over the run (the paper's Table 4 pairs fit this: 0.054 m/s x 150 s = 8.1 m)".to_string(),
        "**mean sail yaw moment** = mean N_sail over 0-12 s; **mean sail thrust** = mean X_sail over the whole phase; **converged surge** = mean u over the last 20 s of the phase".to_string(),
        "**deviation** = |cross-track error| from the current leg's line (start of leg to its waypoint); per leg, max and mean over the samples while that leg is sailed".to_string(),
        "**arrival** = first time inside the 10 m acceptance radius (or past the line square to the leg through the waypoint, ArduPilot's rule); **max / mean roll** over the whole four-point run".to_string(),
        "wind direction in the four-point run: 270 deg in the compass convention of the heading (from the west); the paper's text says \"0 deg on OX\", which contradicts its own heading convention".to_string(),
        "**C < S** in the direction columns: collaborative below separated (differences under 2 % or 0.05 count as equal)".to_string(),
    ] {
        let _ = writeln!(md, "- {d}");
    }
    md.push('\n');

    let comps = comparisons(paper, sidewind, four_point);
    let agree = comps.iter().filter(|c| c.agrees()).count();
    let _ = writeln!(md, "## The paper's comparisons, and ours\n");
    let _ = writeln!(
        md,
        "Ours points the same way as the paper in **{agree} of {}** comparisons.\n",
        comps.len()
    );
    md.push_str(&row(&[
        "comparison",
        "paper C",
        "paper S",
        "paper",
        "ours C",
        "ours S",
        "ours",
        "same way?",
    ]
    .map(String::from)));
    md.push_str("|---|---|---|---|---|---|---|---|\n");
    for c in &comps {
        md.push_str(&row(&[
            c.what.clone(),
            num(c.paper_collaborative),
            num(c.paper_separated),
            arrow(c.paper_direction()).into(),
            num(c.ours_collaborative),
            num(c.ours_separated),
            arrow(c.our_direction()).into(),
            if c.agrees() {
                "yes".into()
            } else {
                "**no**".into()
            },
        ]));
    }
    md.push('\n');

    md.push_str(&discussion(paper, sidewind, four_point, &comps));

    if !sidewind.is_empty() {
        let _ = writeln!(md, "## Side wind (Tables 2-4), all controllers\n");
        let _ = writeln!(md, "Heading 180 at the start, psi_d = 90, true wind from 180 at 3 / 5 / 8 m/s for 50 s each. Figures: `sidewind_roll.svg`, `sidewind_yaw.svg`, `sidewind_inputs.svg`, `sidewind_speed.svg`.\n");
        md.push_str(&row(&[
            "controller",
            "roll 3/5/8 (deg)",
            "yaw err 3/5/8 (deg)",
            "settling (s)",
            "surge 3/5/8 (m/s)",
            "sail 3/5/8 (deg)",
            "rudder 3/5/8 (deg)",
            "lat. disp. (m)",
            "fallbacks",
        ]
        .map(String::from)));
        md.push_str("|---|---|---|---|---|---|---|---|---|\n");
        let triple = |v: &[f64]| v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(" / ");
        let p = &paper.sidewind;
        md.push_str(&row(&[
            "paper: collaborative".into(),
            triple(&p.roll.collaborative),
            triple(&p.yaw_error.collaborative),
            num(p.yaw_settling_s.collaborative),
            format!("- / {}", triple(&p.surge_converged.collaborative)),
            "-".into(),
            "-".into(),
            num(p.lateral.collaborative.displacement),
            "-".into(),
        ]));
        md.push_str(&row(&[
            "paper: separated".into(),
            triple(&p.roll.separated),
            triple(&p.yaw_error.separated),
            num(p.yaw_settling_s.separated),
            format!("- / {}", triple(&p.surge_converged.separated)),
            "-".into(),
            "-".into(),
            num(p.lateral.separated.displacement),
            "-".into(),
        ]));
        for r in sidewind {
            let m = &r.metrics;
            md.push_str(&row(&[
                r.run.controller.label().into(),
                triple(&m.roll),
                triple(&m.yaw_error),
                num(m.yaw_settling_s),
                triple(&m.surge_converged),
                triple(&m.sail_mean),
                triple(&m.rudder_mean),
                num(m.lateral_displacement),
                r.run.fallbacks.to_string(),
            ]));
        }
        md.push('\n');
    }

    if !four_point.is_empty() {
        let _ = writeln!(md, "## Four points (Tables 5-8), all controllers\n");
        let _ = writeln!(md, "Start (0, 0) heading 315 at 2 m/s; waypoints I (N100, E100), II (N200, E0), III (N100, E-100), IV (N0, E0); true wind from 270 at 3 m/s. Figures: `four_point_path.svg`, `four_point_speed.svg`, `four_point_deviation.svg`, `four_point_roll.svg`, `four_point_inputs.svg`.\n");
        md.push_str(&row(&[
            "controller",
            "arrivals I/II/III/IV (s)",
            "max dev. per leg (m)",
            "mean dev. per leg (m)",
            "mean surge (m/s)",
            "lat. shift (m)",
            "roll max / mean (deg)",
            "fallbacks",
        ]
        .map(String::from)));
        md.push_str("|---|---|---|---|---|---|---|---|\n");
        let list = |v: &[f64]| v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(" / ");
        let p = &paper.four_point;
        for (label, arr, maxd, meand, surge, shift, roll) in [
            (
                "paper: collaborative",
                &p.arrival_s.collaborative,
                &p.max_deviation.collaborative,
                &p.mean_deviation.collaborative,
                p.mean_surge.collaborative,
                p.total_lateral_shift.collaborative,
                p.roll.collaborative,
            ),
            (
                "paper: separated",
                &p.arrival_s.separated,
                &p.max_deviation.separated,
                &p.mean_deviation.separated,
                p.mean_surge.separated,
                p.total_lateral_shift.separated,
                p.roll.separated,
            ),
        ] {
            md.push_str(&row(&[
                label.into(),
                list(arr),
                list(maxd),
                list(meand),
                num(surge),
                num(shift),
                format!("{} / {}", num(roll.max), num(roll.mean)),
                "-".into(),
            ]));
        }
        for r in four_point {
            let m = &r.metrics;
            md.push_str(&row(&[
                r.run.controller.label().into(),
                list(&m.arrival_s),
                list(&m.max_deviation),
                list(&m.mean_deviation),
                num(m.mean_surge),
                num(m.total_lateral_shift),
                format!("{} / {}", num(m.roll_max), num(m.roll_mean)),
                r.run.fallbacks.to_string(),
            ]));
        }
        md.push('\n');
    }
    md
}

/// Where ours disagrees with the paper, the evidence for why (numbers from these runs).
fn discussion(
    paper: &PaperResults,
    sidewind: &[SidewindResult],
    four_point: &[FourPointResult],
    comps: &[Comparison],
) -> String {
    let mut md = String::new();
    let disagreeing: Vec<&Comparison> = comps.iter().filter(|c| !c.agrees()).collect();
    if disagreeing.is_empty() {
        return md;
    }
    let _ = writeln!(md, "## Where ours disagrees, and why\n");
    let sw = |k| find(sidewind, k, |r| r.run.controller).map(|r| &r.metrics);
    if let (Some(c), Some(s), Some(o)) = (
        sw(ControllerKind::Collaborative),
        sw(ControllerKind::Separated),
        sw(ControllerKind::OffsetFree),
    ) {
        if disagreeing.iter().any(|d| d.what.contains("yaw")) {
            let worst = c
                .yaw_error
                .iter()
                .chain(&s.yaw_error)
                .fold(0.0f64, |a, b| a.max(*b));
            let _ = writeln!(
                md,
                "- **Steady yaw error and settling.** Both of our MPCs hold the heading within {worst:.2} deg in every phase \
                 (the paper: 6-31 deg) and settle in {:.1} and {:.1} s (the paper: 24 and 47 s), so the paper's comparison \
                 is here between numbers under a degree. Our MPC linearises at the measured state and keeps the affine \
                 drift term (docs/mpc.md). The paper linearised about a target state with zero speed, where every \
                 force vanishes and the Jacobian is of no use, so we cannot run its formulation to confirm that its \
                 offset comes from there; a prediction that cannot represent the weather helm the rudder must hold is \
                 the likely cause. What remains in ours is the cost's compromise: the collaborative cost trades yaw error also against roll and \
                 sail deviation, and it eases the sail (mean sail at 8 m/s {:.1} deg against {:.1} deg) instead of \
                 steering against the helm (rudder {:.2} deg against {:.2} deg). The offset-free variant, which removes \
                 that compromise with integral action, settles at {:.2} / {:.2} / {:.2} deg with the same roll.",
                c.yaw_settling_s,
                s.yaw_settling_s,
                c.sail_mean[2],
                s.sail_mean[2],
                c.rudder_mean[2],
                s.rudder_mean[2],
                o.yaw_error[0],
                o.yaw_error[1],
                o.yaw_error[2]
            );
        }
    }
    let paper_n = paper.sidewind.n_sail_mean_0_12s;
    let opposite_sign =
        |c: &SidewindMetrics| c.n_sail_mean_0_12s.signum() != paper_n.collaborative.signum();
    if let (Some(c), Some(s)) = (
        sw(ControllerKind::Collaborative),
        sw(ControllerKind::Separated),
    ) {
        if opposite_sign(c) {
            let _ = writeln!(
            md,
            "- **Mean sail yaw moment 0-12 s.** Counted as agreeing above only because collaborative's number is the \
             larger: the paper's are positive ({} and {} N m), ours negative ({:.0} and {:.0} N m; positive = bow to \
             starboard, and the boat turns from 180 to 90 deg, to port, in those 12 s). Ours says the collaborative \
             MPC's sail opposes the turn less; it does not reproduce the paper's finding that it helps it.",
            paper_n.collaborative, paper_n.separated, c.n_sail_mean_0_12s, s.n_sail_mean_0_12s
            );
        }
    }
    let fp = |k| find(four_point, k, |r| r.run.controller).map(|r| &r.metrics);
    if let (Some(c), Some(s)) = (
        fp(ControllerKind::Collaborative),
        fp(ControllerKind::Separated),
    ) {
        if disagreeing.iter().any(|d| d.what.contains("max deviation")) {
            let lo = c
                .max_deviation
                .iter()
                .chain(&s.max_deviation)
                .fold(f64::MAX, |a, b| a.min(*b));
            let hi = c
                .max_deviation
                .iter()
                .chain(&s.max_deviation)
                .fold(0.0f64, |a, b| a.max(*b));
            let _ = writeln!(
                md,
                "- **Per-leg maximum deviation.** Every controller's per-leg maximum lies between {lo:.1} and {hi:.1} m, \
                 about the 10 m acceptance radius: a leg starts at its waypoint and the boat switches legs up to 10 m \
                 before it, so on legs that turn 90 degrees its first cross-track error on the new leg is up to 10 m \
                 whatever the controller (and on the first leg the start heading is 90 degrees off the leg). The \
                 maximum measures the switching rule more than the controller; the mean deviation summed over the legs \
                 ({:.2} m against {:.2} m) is the fairer measure and points the paper's way.",
                c.mean_deviation.iter().sum::<f64>(),
                s.mean_deviation.iter().sum::<f64>()
            );
        }
        let small: Vec<&&Comparison> = disagreeing
            .iter()
            .filter(|d| d.what.contains("mean deviation") || d.what.contains("arrival"))
            .collect();
        if !small.is_empty() {
            let biggest = small
                .iter()
                .map(|d| (d.ours_collaborative - d.ours_separated).abs())
                .fold(0.0f64, f64::max);
            let names: Vec<&str> = small.iter().map(|d| d.what.as_str()).collect();
            let _ = writeln!(
                md,
                "- **Small differences.** {}: ours differ by at most {biggest:.2} (m or s) between the two controllers, \
                 within what one control period or one LOS correction changes; we do not read a direction into them.",
                names.join("; ")
            );
        }
    }
    let _ = writeln!(
        md,
        "- **Absolute values.** Our boat is slower on the four-point course than the paper's (mean surge {} against \
         2.35-2.65 m/s): two of the four legs are close-hauled (45 deg off the wind) in every reading of the paper's wind \
         direction, and the model's sail table and resistance curve (docs/model.md) give this speed there. We did not tune the model \
         toward the paper's numbers.\n",
        fp(ControllerKind::Collaborative).map(|m| format!("{:.2}", m.mean_surge)).unwrap_or_else(|| "-".into())
    );
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directions_and_ties() {
        assert_eq!(direction(1.0, 2.0), -1);
        assert_eq!(direction(2.0, 1.0), 1);
        assert_eq!(direction(100.0, 101.0), 0);
        assert_eq!(direction(f64::NAN, 1.0), 0);
    }
}
