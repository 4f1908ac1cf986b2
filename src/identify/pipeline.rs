//! The whole identification as one pure function: check the log, fit every coefficient, and
//! when the log leaves some undetermined, hold those at the base boat's value and fit the rest
//! again, so that what the fitted boat file changes is only what the log showed. A log that
//! determines nothing is refused: a boat file of guesses is worse than the base boat.

use super::coefficients::{BaseBoat, Coefficient};
use super::fit::{fit, FitConfig, FitError, FitResult};
use super::log::{FitLog, LogProblem, LogRequirements};
use super::uncertainty::{uncertainty, Uncertainty};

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
    #[error("the log determines none of the coefficients (first pass: {0}); sail the identification manoeuvre (`sailmpc manoeuvre`) for a log worth fitting")]
    NothingIdentified(String),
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
        return Err(IdentifyError::NothingIdentified(summary.join(", ")));
    }
    let held: Vec<Coefficient> = cfg
        .free
        .iter()
        .copied()
        .filter(|c| !identified.contains(c))
        .collect();
    if held.is_empty() {
        return Ok(Identification {
            fit: first,
            uncertainty: first_unc.clone(),
            held,
            first_pass: first_unc,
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
    })
}
