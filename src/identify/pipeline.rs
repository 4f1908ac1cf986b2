//! The whole identification as one pure function: check the log, fit every coefficient, and
//! when the log leaves some undetermined, hold those at the base boat's value and fit the rest
//! again, so that what the fitted boat file changes is only what the log showed. A log that
//! determines nothing is refused: a boat file of guesses is worse than the base boat.
//! Whatever is held or refused comes with what the log lacked to see it (`needs`): the spread
//! of the motions and inputs that excite that coefficient, and the manoeuvre that would.

use super::coefficients::{BaseBoat, Coefficient};
use super::fit::{fit, FitConfig, FitError, FitResult};
use super::log::{FitLog, LogProblem, LogRequirements, LogSample};
use super::uncertainty::{uncertainty, Uncertainty};
use crate::model::apparent_wind;

/// A finished identification.
#[derive(Debug, Clone)]
pub struct Identification {
    /// The final fit (only the identified coefficients free).
    pub fit: FitResult,
    /// Its uncertainty.
    pub uncertainty: Uncertainty,
    /// Coefficients the first pass could not determine, held at the base boat's value.
    pub held: Vec<Coefficient>,
    /// The first pass's uncertainty (every coefficient free), for the report.
    pub first_pass: Uncertainty,
    /// For each held coefficient, what the log lacked to see it (`needs`).
    pub missing: Vec<(Coefficient, String)>,
}

/// Why an identification was refused.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    /// The log cannot identify the boat.
    #[error(transparent)]
    Log(#[from] LogProblem),
    /// The fit failed.
    #[error(transparent)]
    Fit(#[from] FitError),
    /// The log moves the boat but determines none of the coefficients.
    #[error("the log determines none of the coefficients (first pass: {0}). What the log lacks: {1}. Sail the identification manoeuvre (`sailmpc manoeuvre`) for a log worth fitting")]
    NothingIdentified(String, String),
}

/// Identifies `cfg.free` of `base` from `log`; `progress` gets the model runs so far.
pub fn identify(
    base: &BaseBoat,
    log: &FitLog,
    req: &LogRequirements,
    cfg: &FitConfig,
    progress: &(dyn Fn(usize) + Sync),
) -> Result<Identification, IdentifyError> {
    log.check(req)?;
    let first = fit(base, log, cfg, progress)?;
    let first_unc = uncertainty(&first);
    let identified: Vec<Coefficient> = first_unc
        .estimates
        .iter()
        .filter(|e| e.identified)
        .map(|e| e.coefficient)
        .collect();
    if identified.is_empty() {
        let summary: Vec<String> = first_unc
            .estimates
            .iter()
            .map(|e| {
                format!(
                    "{} {:.2} [{:.2}, {:.2}]",
                    e.coefficient.slug(),
                    e.value,
                    e.interval.0,
                    e.interval.1
                )
            })
            .collect();
        let lacks: Vec<String> = cfg.free.iter().map(|&c| needs(log, c)).collect();
        return Err(IdentifyError::NothingIdentified(
            summary.join(", "),
            lacks.join("; "),
        ));
    }
    let held: Vec<Coefficient> = cfg
        .free
        .iter()
        .copied()
        .filter(|c| !identified.contains(c))
        .collect();
    let missing = held.iter().map(|&c| (c, needs(log, c))).collect();
    if held.is_empty() {
        return Ok(Identification {
            fit: first,
            uncertainty: first_unc.clone(),
            held,
            first_pass: first_unc,
            missing,
        });
    }
    let second_cfg = FitConfig {
        free: identified,
        ..cfg.clone()
    };
    let second = fit(base, log, &second_cfg, progress)?;
    Ok(Identification {
        uncertainty: uncertainty(&second),
        fit: second,
        held,
        first_pass: first_unc,
        missing,
    })
}

/// What `log` shows of the motion that excites `c`, and what would show more: for a
/// coefficient the fit could not determine, the reason in the log's own numbers.
pub fn needs(log: &FitLog, c: Coefficient) -> String {
    let s = &log.samples;
    let deg = |x: f64| x.to_degrees();
    let span = |f: &dyn Fn(&LogSample) -> f64| {
        let (lo, hi) = s
            .iter()
            .map(f)
            .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
        if lo <= hi {
            (lo, hi)
        } else {
            (0.0, 0.0)
        }
    };
    let std = |f: &dyn Fn(&LogSample) -> f64| {
        let n = s.len().max(1) as f64;
        let m = s.iter().map(f).sum::<f64>() / n;
        (s.iter().map(|x| (f(x) - m).powi(2)).sum::<f64>() / n).sqrt()
    };
    let what = match c {
        Coefficient::SailLift | Coefficient::SailDrag => {
            let (a, b) = span(&|x| x.input.sail);
            let (wa, wb) = span(&|x| apparent_wind(&x.state, &x.wind).angle.abs());
            format!(
                "the sail spans {:.0} to {:.0} deg at apparent wind angles {:.0} to {:.0} deg;                  sail sweeps at several wind angles show the sail's lift and drag",
                deg(a),
                deg(b),
                deg(wa),
                deg(wb)
            )
        }
        Coefficient::Resistance => {
            let (a, b) = span(&|x| x.state.surge);
            format!(
                "the surge speed spans {a:.2} to {b:.2} m/s; sailing at two wind speeds or                  easing the sail shows the hull's resistance"
            )
        }
        Coefficient::HullSideForce | Coefficient::HullYawMoment => format!(
            "sway varies by {:.2} m/s and yaw rate by {:.1} deg/s (std); zig-zags at speed              show the hull's side force and yaw moment",
            std(&|x| x.state.sway),
            deg(std(&|x| x.state.yaw_rate))
        ),
        Coefficient::Rudder | Coefficient::YawDamping => format!(
            "the rudder varies by {:.1} deg and the yaw rate by {:.1} deg/s (std); rudder              zig-zags show the rudder and the yaw damping",
            deg(std(&|x| x.input.rudder)),
            deg(std(&|x| x.state.yaw_rate))
        ),
        Coefficient::Gm | Coefficient::RollDamping => {
            let (a, b) = span(&|x| x.state.heel);
            format!(
                "the heel spans {:.1} to {:.1} deg and the roll rate varies by {:.1} deg/s                  (std); sail steps that heel the boat show its righting moment and roll damping",
                deg(a),
                deg(b),
                deg(std(&|x| x.state.roll_rate))
            )
        }
    };
    format!("{}: {what}", c.slug())
}
