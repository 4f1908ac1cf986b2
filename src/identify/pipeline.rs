//! The whole identification as one pure function: check the log, fit every coefficient, and
//! when the log leaves some undetermined, hold those at the base boat's value and fit the rest
//! again (and again while a refit leaves one undetermined), so that what the fitted boat file
//! changes is only what the log showed. A log that determines nothing is refused: a boat file
//! of guesses is worse than the base boat.
//! Whatever is held or refused comes with what the log lacked to see it (`needs`): the spread
//! of the motions and inputs that excite that coefficient, and the manoeuvre that would.
//! A coefficient whose motion the log does not show at all (`unseen`: a boat that never heels
//! says nothing of its righting moment) is not fitted in the first place: on ArduPilot's SITL
//! sailboat, which has no roll, a free gm came out "identified" at 1.305 from heel noise of
//! under 0.2 deg (README "System identification").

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
    /// Coefficients held at the base boat's value, and why.
    pub held: Vec<(Coefficient, Held)>,
    /// The first pass's uncertainty (every coefficient free), for the report.
    pub first_pass: Uncertainty,
    /// For each held coefficient, what the log lacked to see it (`needs`).
    pub missing: Vec<(Coefficient, String)>,
}

/// Why a coefficient was held at the base boat's value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Held {
    /// Never fitted: the log does not show its motion at all ([`unseen`]).
    Unseen,
    /// The first pass (every other coefficient free) left its interval too wide.
    FirstPass,
    /// Determined by the first pass, but its interval grew too wide in a refit with the
    /// undetermined ones held; the refit's 95 % interval.
    Refit((f64, f64)),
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
    /// Every coefficient asked for is one the log's motion does not show at all.
    #[error("the log cannot show any of the coefficients asked for: {0}")]
    NothingSeen(String),
    /// The log moves the boat but determines none of the coefficients.
    #[error("the log determines none of the coefficients (the last fit: {0}). What the log lacks: {1}. Sail the identification manoeuvre (`sailmpc manoeuvre`) for a log worth fitting")]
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
    // Held before the first pass, not after it: fitted to noise, such a coefficient can come
    // out with a narrow interval and pass as identified.
    let unseen_why: Vec<(Coefficient, String)> = cfg
        .free
        .iter()
        .filter_map(|&c| unseen(log, c).map(|why| (c, why)))
        .collect();
    let free: Vec<Coefficient> = cfg
        .free
        .iter()
        .copied()
        .filter(|c| !unseen_why.iter().any(|(u, _)| u == c))
        .collect();
    if free.is_empty() {
        let why: Vec<&str> = unseen_why.iter().map(|(_, w)| w.as_str()).collect();
        return Err(IdentifyError::NothingSeen(why.join("; ")));
    }
    let cfg = &FitConfig {
        free,
        ..cfg.clone()
    };
    let first = fit(base, log, cfg, progress)?;
    let first_unc = uncertainty(&first);
    let identified: Vec<Coefficient> = first_unc
        .estimates
        .iter()
        .filter(|e| e.identified)
        .map(|e| e.coefficient)
        .collect();
    let nothing = |unc: &Uncertainty| {
        let summary: Vec<String> = unc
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
        let lacks: Vec<String> = unseen_why
            .iter()
            .map(|(_, w)| w.clone())
            .chain(cfg.free.iter().map(|&c| needs(log, c)))
            .collect();
        IdentifyError::NothingIdentified(summary.join(", "), lacks.join("; "))
    };
    if identified.is_empty() {
        return Err(nothing(&first_unc));
    }
    let mut held: Vec<(Coefficient, Held)> = unseen_why
        .iter()
        .map(|(c, _)| (*c, Held::Unseen))
        .chain(
            cfg.free
                .iter()
                .filter(|c| !identified.contains(c))
                .map(|&c| (c, Held::FirstPass)),
        )
        .collect();
    let (mut fit_now, mut unc_now, mut free) = (first, first_unc.clone(), identified);
    // Refit with only the identified ones until every free one stays identified: held back,
    // the others move, and one the first pass pinned down can lose it (on ArduPilot's SITL
    // sailboat `--only rudder,yaw_damping`, read with the tlog reader's earlier input timing,
    // left rudder at 0.874 with 0.23 - 3.29, written to the boat file; now `--only
    // hull_side_force,yaw_damping` there loses the side force, 35.5 pinned, 0.19 alone).
    // The free set shrinks each time, so this ends.
    if free.len() < cfg.free.len() {
        loop {
            let pass_cfg = FitConfig {
                free: free.clone(),
                ..cfg.clone()
            };
            fit_now = fit(base, log, &pass_cfg, progress)?;
            unc_now = uncertainty(&fit_now);
            let lost: Vec<(Coefficient, Held)> = unc_now
                .estimates
                .iter()
                .filter(|e| !e.identified)
                .map(|e| (e.coefficient, Held::Refit(e.interval)))
                .collect();
            if lost.is_empty() {
                break;
            }
            if lost.len() == free.len() {
                return Err(nothing(&unc_now));
            }
            free.retain(|c| !lost.iter().any(|(l, _)| l == c));
            held.extend(lost);
        }
    }
    let missing = unseen_why
        .iter()
        .cloned()
        .chain(
            held.iter()
                .filter(|(_, why)| *why != Held::Unseen)
                .map(|&(c, _)| (c, needs(log, c))),
        )
        .collect();
    Ok(Identification {
        fit: fit_now,
        uncertainty: unc_now,
        held,
        first_pass: first_unc,
        missing,
    })
}

/// Smallest heel span (max - min over the log) that shows the righting moment and roll
/// damping, rad: below it the heel is within an attitude sensor's noise and bias (ArduPilot's
/// SITL sailboat, which does not roll, logged -0.04 to 0.17 deg in 240 s of zig-zags).
pub const MIN_HEEL_SPAN: f64 = 1.0 * std::f64::consts::PI / 180.0;

/// For a coefficient whose motion `log` does not show at all, why (in the log's numbers); None
/// when the fit may try it.
pub fn unseen(log: &FitLog, c: Coefficient) -> Option<String> {
    match c {
        Coefficient::Gm | Coefficient::RollDamping => {
            let (lo, hi) = log
                .samples
                .iter()
                .map(|s| s.state.heel)
                .fold((f64::MAX, f64::MIN), |(lo, hi), v| (lo.min(v), hi.max(v)));
            (lo > hi || hi - lo < MIN_HEEL_SPAN).then(|| {
                let (lo, hi) = if lo > hi { (0.0, 0.0) } else { (lo, hi) };
                format!(
                    "{}: not fitted: the heel spans only {:.1} to {:.1} deg throughout (at least \
                     {:.1} deg of span needed), so the roll coefficients cannot be identified \
                     from this log: the boat (or its simulator) does not heel",
                    c.slug(),
                    lo.to_degrees(),
                    hi.to_degrees(),
                    MIN_HEEL_SPAN.to_degrees()
                )
            })
        }
        _ => None,
    }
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
                "the sail spans {:.0} to {:.0} deg at apparent wind angles {:.0} to {:.0} deg; sail sweeps at several wind angles show the sail's lift and drag",
                deg(a),
                deg(b),
                deg(wa),
                deg(wb)
            )
        }
        Coefficient::Resistance => {
            let (a, b) = span(&|x| x.state.surge);
            format!(
                "the surge speed spans {a:.2} to {b:.2} m/s; sailing at two wind speeds or easing the sail shows the hull's resistance"
            )
        }
        Coefficient::HullSideForce | Coefficient::HullYawMoment => format!(
            "sway varies by {:.2} m/s and yaw rate by {:.1} deg/s (std); zig-zags at speed show the hull's side force and yaw moment",
            std(&|x| x.state.sway),
            deg(std(&|x| x.state.yaw_rate))
        ),
        Coefficient::Rudder | Coefficient::YawDamping => format!(
            "the rudder varies by {:.1} deg and the yaw rate by {:.1} deg/s (std); rudder zig-zags show the rudder and the yaw damping",
            deg(std(&|x| x.input.rudder)),
            deg(std(&|x| x.state.yaw_rate))
        ),
        Coefficient::Gm | Coefficient::RollDamping => {
            let (a, b) = span(&|x| x.state.heel);
            format!(
                "the heel spans {:.1} to {:.1} deg and the roll rate varies by {:.1} deg/s (std); sail steps that heel the boat show its righting moment and roll damping",
                deg(a),
                deg(b),
                deg(std(&|x| x.state.roll_rate))
            )
        }
    };
    format!("{}: {what}", c.slug())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Input, State, TrueWind};

    /// 150 s that pass `check`: a turning boat at 1 m/s with rudder and sail sine waves, its
    /// heel `heel(t)` rad.
    fn log(heel: &dyn Fn(f64) -> f64) -> FitLog {
        let samples = (0..1500)
            .map(|k| {
                let t = k as f64 * 0.1;
                LogSample {
                    t,
                    state: State {
                        heading: 0.02 * t,
                        heel: heel(t),
                        surge: 1.0,
                        yaw_rate: 0.02,
                        ..State::default()
                    },
                    input: Input {
                        rudder: 0.2 * (0.3 * t).sin(),
                        sail: 0.6 + 0.4 * (0.1 * t).sin(),
                    },
                    wind: TrueWind {
                        speed: 3.0,
                        from: 1.0,
                    },
                }
            })
            .collect();
        FitLog { samples }
    }

    #[test]
    fn a_boat_that_does_not_heel_hides_its_roll_coefficients() {
        // ArduPilot's SITL sailboat: ATTITUDE's roll within -0.1 to 0.2 deg.
        let flat = log(&|t| (0.15 * (t * 0.7).sin() + 0.05).to_radians());
        for c in [Coefficient::Gm, Coefficient::RollDamping] {
            let why = unseen(&flat, c).expect("flat heel is unseen");
            assert!(why.starts_with(c.slug()), "{why}");
            assert!(why.contains("heel spans only -0.1 to 0.2 deg"), "{why}");
        }
        for c in [
            Coefficient::Rudder,
            Coefficient::SailLift,
            Coefficient::Resistance,
        ] {
            assert_eq!(unseen(&flat, c), None);
        }
        let heeling = log(&|t| (8.0 * (t * 0.1).sin()).to_radians());
        assert_eq!(unseen(&heeling, Coefficient::Gm), None);
        assert_eq!(unseen(&heeling, Coefficient::RollDamping), None);
    }

    #[test]
    fn asking_only_for_unseen_coefficients_is_refused_before_fitting() {
        let flat = log(&|_| 0.0);
        let cfg = FitConfig {
            free: vec![Coefficient::Gm, Coefficient::RollDamping],
            ..FitConfig::default()
        };
        let runs = std::sync::atomic::AtomicUsize::new(0);
        let r = identify(
            &BaseBoat::fujin(),
            &flat,
            &LogRequirements::default(),
            &cfg,
            &|n| runs.store(n, std::sync::atomic::Ordering::Relaxed),
        );
        match r {
            Err(IdentifyError::NothingSeen(why)) => {
                assert!(why.contains("gm: not fitted: the heel spans only 0.0 to 0.0 deg"));
                assert!(why.contains("roll_damping: not fitted"));
            }
            other => panic!("expected NothingSeen, got {other:?}"),
        }
        assert_eq!(runs.load(std::sync::atomic::Ordering::Relaxed), 0);
    }
}
