//! What `identify` tells its user: the fitted boat file (with every scale and its interval in
//! its header), a Markdown report of the coefficients, their intervals, which ones the log
//! cannot tell apart and why, and the fit as an SVG (logged against predicted heading, roll
//! and speed, for the base boat and the fitted one).

use std::fmt::Write as _;

use crate::model::{wrap_pi, Boat};
use crate::plot::{Figure, Panel, Series};

use super::coefficients::{BaseBoat, ScaleError};
use super::fit::FitConfig;
use super::log::FitLog;
use super::pipeline::{Held, Identification};
use super::predict::predict;
use super::uncertainty::{CORRELATION_FLAG, IDENTIFIED_HALF_WIDTH};

/// The fitted boat file: the base boat's numbers scaled, with a header saying how.
pub fn identified_boat_toml(
    base: &BaseBoat,
    ident: &Identification,
    name: &str,
) -> Result<String, ScaleError> {
    let (fit, unc) = (&ident.fit, &ident.uncertainty);
    let mut head = String::new();
    let _ = writeln!(
        head,
        "# Identified by `sailmpc identify` from a log, as scale factors on the boat file of\n\
         # \"{}\" (grey box: the model's structure is kept, see README \"System identification\").\n\
         # scale, 95 % interval, and whether the log determined it (if not, it stays near 1):",
        base.boat.name
    );
    for e in &unc.estimates {
        let _ = writeln!(
            head,
            "#   {:16} {:.3}  [{:.3}, {:.3}]  {}",
            e.coefficient.slug(),
            e.value,
            e.interval.0,
            e.interval.1,
            if e.identified {
                "identified"
            } else {
                "not identified"
            }
        );
    }
    let _ = writeln!(
        head,
        "# prediction error (weighted RMS) {:.3} with the base boat, {:.3} fitted.\n",
        fit.rms_start, fit.rms_end
    );
    Ok(head + &base.scaled_toml(&fit.scales, name)?)
}

/// The Markdown report of a fit.
pub fn report_markdown(ident: &Identification) -> String {
    let (fit, unc) = (&ident.fit, &ident.uncertainty);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# System identification\n\n\
         Weighted RMS prediction error {:.3} with the base boat, {:.3} fitted ({} residuals, \
         {} model runs, solver: {}).\n",
        fit.rms_start, fit.rms_end, fit.residual_count, fit.evaluations, fit.termination
    );
    let _ = writeln!(
        s,
        "| coefficient | scale | 95 % interval | identified |\n|---|---|---|---|"
    );
    for e in &unc.estimates {
        let _ = writeln!(
            s,
            "| {} | {:.3} | {:.3} - {:.3} | {} |",
            e.coefficient.slug(),
            e.value,
            e.interval.0,
            e.interval.1,
            if e.identified { "yes" } else { "no" }
        );
    }
    for (c, why) in &ident.held {
        let interval = match why {
            Held::Unseen => "not fitted: the log does not show it".to_string(),
            Held::FirstPass => ident
                .first_pass
                .estimates
                .iter()
                .find(|e| e.coefficient == *c)
                .map(|e| format!("first pass {:.3} - {:.3}", e.interval.0, e.interval.1))
                .unwrap_or_default(),
            Held::Refit((lo, hi)) => format!("refit {lo:.3} - {hi:.3}"),
        };
        let _ = writeln!(
            s,
            "| {} | {:.3} (held) | {interval} | no |",
            c.slug(),
            fit.scales.get(*c)
        );
    }
    let _ = writeln!(
        s,
        "\nIdentified: the 95 % interval is within +-{:.0} % of the value. Intervals are from \
         the sandwich covariance over the prediction windows (robust to the residuals' \
         correlation in time), on average {:.1}x the variance of the Gauss-Newton formula for \
         independent residuals.\n",
        IDENTIFIED_HALF_WIDTH * 100.0,
        unc.inflation
    );
    let unidentified: Vec<&str> = ident
        .held
        .iter()
        .map(|(c, _)| c.slug())
        .chain(
            unc.estimates
                .iter()
                .filter(|e| !e.identified)
                .map(|e| e.coefficient.slug()),
        )
        .collect();
    if unidentified.is_empty() {
        let _ = writeln!(s, "Every fitted coefficient is identified by this log.\n");
    } else {
        let _ = writeln!(
            s,
            "Not identified by this log: {}. They are held at the base boat's value: {}. What \
             the log lacks to see them:\n",
            unidentified.join(", "),
            held_reasons(ident)
        );
        for (_, why) in &ident.missing {
            let _ = writeln!(s, "- {why}");
        }
        s.push('\n');
    }
    if unc.confounded.is_empty() {
        let _ = writeln!(
            s,
            "No two coefficients correlate above {CORRELATION_FLAG}: the log tells them apart.\n"
        );
    } else {
        let _ = writeln!(
            s,
            "Told apart poorly (|correlation| > {CORRELATION_FLAG}):\n"
        );
        for (a, b, r) in &unc.confounded {
            let _ = writeln!(s, "- {} and {}: {r:+.2}", a.slug(), b.slug());
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "Singular values of the column-normalised Jacobian (a small one is a combination of \
         coefficients the log hardly sees; its largest components name them):\n"
    );
    for (sv, v) in &unc.singular {
        let mut parts: Vec<(f64, &str)> = v
            .iter()
            .zip(&fit.free)
            .map(|(w, c)| (*w, c.slug()))
            .collect();
        parts.sort_by(|a, b| b.0.abs().total_cmp(&a.0.abs()));
        let top: Vec<String> = parts
            .iter()
            .take(3)
            .map(|(w, n)| format!("{w:+.2} {n}"))
            .collect();
        let _ = writeln!(s, "- {sv:.3}: {}", top.join(", "));
    }
    s
}

/// The fit as a figure: logged heading, roll and surge against the multi-step prediction of
/// the base boat and of the fitted one.
pub fn fit_figure_svg(base: &Boat, fitted: &Boat, log: &FitLog, cfg: &FitConfig) -> String {
    let log = if cfg.wind_smoothing_s > 0.0 {
        log.with_smoothed_wind(cfg.wind_smoothing_s)
    } else {
        log.clone()
    };
    let before = predict(base, &log, &cfg.prediction);
    let after = predict(fitted, &log, &cfg.prediction);
    // Heading unwrapped along the log, predictions drawn as offsets from it.
    let mut unwrapped = Vec::with_capacity(log.samples.len());
    let mut h = log.samples.first().map(|s| s.state.heading).unwrap_or(0.0);
    for (i, s) in log.samples.iter().enumerate() {
        if i > 0 {
            h += wrap_pi(s.state.heading - log.samples[i - 1].state.heading);
        }
        unwrapped.push(h);
    }
    let series = |f: &dyn Fn(usize) -> f64| -> Vec<(f64, f64)> {
        log.samples
            .iter()
            .enumerate()
            .map(|(i, s)| (s.t, f(i)))
            .collect()
    };
    let panel = |title: &str, unit: &str, get: &dyn Fn(usize, usize) -> f64| {
        Panel::new(title, "time (s)", unit)
            .series(Series::line("logged", series(&|i| get(i, 0))))
            .series(Series::line("predicted, base boat", series(&|i| get(i, 1))).dotted())
            .series(Series::line("predicted, fitted", series(&|i| get(i, 2))).dashed())
    };
    let heading = |i: usize, k: usize| {
        let logged = log.samples[i].state.heading;
        let p = match k {
            0 => logged,
            1 => before[i].heading,
            _ => after[i].heading,
        };
        (unwrapped[i] + wrap_pi(p - logged)).to_degrees()
    };
    let heel = |i: usize, k: usize| {
        match k {
            0 => log.samples[i].state.heel,
            1 => before[i].heel,
            _ => after[i].heel,
        }
        .to_degrees()
    };
    let surge = |i: usize, k: usize| match k {
        0 => log.samples[i].state.surge,
        1 => before[i].surge,
        _ => after[i].surge,
    };
    Figure::new(format!(
        "Multi-step prediction ({:.0} s windows from the logged state)",
        cfg.prediction.window_s
    ))
    .panel(panel("Heading", "deg (unwrapped)", &heading))
    .panel(panel("Roll", "deg", &heel))
    .panel(panel("Surge speed", "m/s", &surge))
    .columns(1)
    .size(1100.0, 260.0)
    .to_svg()
}

/// Why the held coefficients were held, grouped: "a, b: why; c: why".
fn held_reasons(ident: &Identification) -> String {
    let group = |pick: fn(&Held) -> bool, why: String| {
        let names: Vec<&str> = ident
            .held
            .iter()
            .filter(|(_, h)| pick(h))
            .map(|(c, _)| c.slug())
            .collect();
        (!names.is_empty()).then(|| format!("{}: {why}", names.join(", ")))
    };
    let limit = IDENTIFIED_HALF_WIDTH * 100.0;
    [
        group(
            |h| *h == Held::Unseen,
            "never fitted, the log does not show their motion at all".to_string(),
        ),
        group(
            |h| *h == Held::FirstPass,
            format!("the first pass (every coefficient free) left their intervals wider than +-{limit:.0} %"),
        ),
        group(
            |h| matches!(h, Held::Refit(_)),
            format!(
                "determined by the first pass, but wider than +-{limit:.0} % once the others \
                 were held, so fitted no further"
            ),
        ),
    ]
    .into_iter()
    .flatten()
    .collect::<Vec<_>>()
    .join("; ")
}
