//! Integral LOS against plain LOS (issue 7, beyond the paper): the four-point mission sailed
//! by each controller twice, with LOS_INTEGRAL = 0 (the paper's LOS) and with an integral gain,
//! and the cross-track figures of both side by side. A sailboat slips to leeward of its heading,
//! so plain LOS settles off the line by about Delta tan(leeway); the integral takes that out.

use std::fmt::Write;

use crate::control::ControllerKind;
use crate::guidance::LOS_INTEGRAL;
use crate::params::ParamStore;
use crate::scenario::Scenario;

use super::{four_point, FourPointResult};

/// One controller's runs with and without the integral.
#[derive(Debug, Clone)]
pub struct LosPair {
    /// The controller.
    pub controller: ControllerKind,
    /// Plain LOS.
    pub plain: FourPointResult,
    /// Integral LOS.
    pub integral: FourPointResult,
}

/// The comparison for `kinds` on `scenario`, with integral gain `kappa`.
pub fn integral_los_study(
    scenario: &Scenario,
    kinds: &[ControllerKind],
    params: &ParamStore,
    kappa: f64,
) -> Result<Vec<LosPair>, String> {
    let with = |k: f64| -> Result<ParamStore, String> {
        let mut p = params.clone();
        p.apply_assignments(&[format!("{}={k}", LOS_INTEGRAL.name)])?;
        Ok(p)
    };
    let plain = four_point(scenario, kinds, &with(0.0)?, &|_| {});
    let integral = four_point(scenario, kinds, &with(kappa)?, &|_| {});
    Ok(plain
        .into_iter()
        .zip(integral)
        .map(|(plain, integral)| LosPair {
            controller: plain.run.controller,
            plain,
            integral,
        })
        .collect())
}

/// Mean |cross-track error| over the second half (in time) of each leg, summed over the legs,
/// m: the steady offset, without the transient of a leg that starts 10 m off its line.
pub fn settled_deviation(r: &FourPointResult) -> f64 {
    let mut start = 0.0;
    let mut total = 0.0;
    for (leg, end) in r.metrics.arrival_s.iter().enumerate() {
        let mid = 0.5 * (start + end);
        let (sum, n) = r
            .run
            .series
            .samples
            .iter()
            .filter(|s| s.t >= mid && s.t < *end && s.notes.target == Some(leg))
            .filter_map(|s| s.notes.cross_track)
            .fold((0.0, 0usize), |(a, n), x| (a + x.abs(), n + 1));
        if n > 0 {
            total += sum / n as f64;
        }
        start = *end;
    }
    total
}

/// The comparison as a markdown section.
pub fn integral_los_markdown(pairs: &[LosPair], kappa: f64) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "## Integral LOS against plain LOS (beyond the paper)\n");
    let _ = writeln!(
        md,
        "The four-point mission again, each controller with LOS_INTEGRAL = 0 (plain LOS, as above) and \
         LOS_INTEGRAL = {kappa} (Borhaug's integral LOS, `psi_d = pi_p - atan((e + kappa y_int) / Delta)`, \
         `y_int' = U Delta e / (Delta^2 + (e + kappa y_int)^2)`, reset on each leg). Deviation = |cross-track \
         error| while the leg is sailed, summed over the four legs; settled = the same over the second half \
         of each leg only, the steady offset without the transient of a leg that starts up to 10 m off its \
         line; the last columns are the arrival at IV.\n"
    );
    let _ = writeln!(
        md,
        "| controller | mean deviation, plain (m) | mean deviation, integral (m) | settled, plain (m) | settled, integral (m) | max deviation, plain (m) | max deviation, integral (m) | arrival IV, plain (s) | arrival IV, integral (s) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    for p in pairs {
        let sum = |r: &FourPointResult| r.metrics.mean_deviation.iter().sum::<f64>();
        let max = |r: &FourPointResult| {
            r.metrics
                .max_deviation
                .iter()
                .fold(0.0_f64, |m, v| m.max(*v))
        };
        let last = |r: &FourPointResult| {
            r.metrics
                .arrival_s
                .last()
                .map(|t| format!("{t:.1}"))
                .unwrap_or_else(|| "not reached".into())
        };
        let _ = writeln!(
            md,
            "| {} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {} | {} |",
            p.controller.label(),
            sum(&p.plain),
            sum(&p.integral),
            settled_deviation(&p.plain),
            settled_deviation(&p.integral),
            max(&p.plain),
            max(&p.integral),
            last(&p.plain),
            last(&p.integral)
        );
    }
    md
}
