//! The inputs of a log that knows them only from the flight controller's SERVO_OUTPUT_RAW
//! reports: what the fit should hold over each sample's interval.
//!
//! The fit holds a sample's input until the next sample (a zero-order hold on the log's own
//! grid). The report last heard before the sample is the wrong value to hold whenever the
//! reports trail the samples: an output that changed just before a sample shows up in a report
//! just after it, and the whole interval then gets the old value, a full sample interval of lag
//! at every change. On the hidden_1 manoeuvre logged at 10 Hz with SERVO_OUTPUT_RAW 20 to 80 ms
//! after each sample, that lag took the fitted yaw damping 43 % off and the resistance 17 %
//! (the same log with the reports at the samples' instants: 0.3 %). So a change is placed
//! midway between the report that first shows it and the one before (the output changed
//! somewhere in between), and each sample gets the time average over its interval of the
//! inputs so placed.

use crate::model::Input;

/// One report's inputs at its vehicle time, ms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Reported {
    /// Vehicle time of the report, ms.
    pub t_ms: u64,
    /// The rudder and sail the report's pulses mean (NaN for a pulse outside the servo's map).
    pub input: Input,
}

/// The inputs over each sample interval: `sample_ms` are the samples' times (increasing), the
/// last one's interval as long as the one before it (or `last_interval_ms` for a single
/// sample). None for a sample before the first report.
pub(crate) fn interval_inputs(
    reports: &[Reported],
    sample_ms: &[u64],
    last_interval_ms: u64,
) -> Vec<Option<Input>> {
    let changes = changes(reports);
    sample_ms
        .iter()
        .enumerate()
        .map(|(k, &from)| {
            let to = match sample_ms.get(k + 1) {
                Some(&next) => next,
                None => {
                    let before = k.checked_sub(1).map(|j| from - sample_ms[j]);
                    from + before.unwrap_or(last_interval_ms).max(1)
                }
            };
            average(&changes, from as f64, to.max(from + 1) as f64)
        })
        .collect()
}

/// The times (ms, midway between two reports) at which the reported input changed, and the
/// input from then on; the first report's input holds from its own time.
fn changes(reports: &[Reported]) -> Vec<(f64, Input)> {
    let mut out: Vec<(f64, Input)> = Vec::with_capacity(reports.len());
    for (j, r) in reports.iter().enumerate() {
        match j.checked_sub(1).map(|i| &reports[i]) {
            None => out.push((r.t_ms as f64, r.input)),
            Some(prev) if !same(&prev.input, &r.input) => {
                out.push((0.5 * (prev.t_ms + r.t_ms) as f64, r.input))
            }
            Some(_) => {}
        }
    }
    out
}

fn same(a: &Input, b: &Input) -> bool {
    // The same pulses give bit-identical angles; NaN (a pulse off the map) equals NaN here.
    a.rudder.to_bits() == b.rudder.to_bits() && a.sail.to_bits() == b.sail.to_bits()
}

/// The time average over [from, to) of the piecewise-constant input `changes` describe.
fn average(changes: &[(f64, Input)], from: f64, to: f64) -> Option<Input> {
    let first = changes.partition_point(|c| c.0 <= from).checked_sub(1)?;
    let (mut rudder, mut sail) = (0.0, 0.0);
    let mut at = from;
    for (i, &(_, input)) in changes.iter().enumerate().skip(first) {
        let until = changes.get(i + 1).map_or(to, |c| c.0.min(to));
        if until <= at {
            break;
        }
        rudder += input.rudder * (until - at);
        sail += input.sail * (until - at);
        at = until;
        if at >= to {
            break;
        }
    }
    let span = to - from;
    Some(Input {
        rudder: rudder / span,
        sail: sail / span,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(t_ms: u64, rudder_deg: f64) -> Reported {
        Reported {
            t_ms,
            input: Input::from_degrees(30.0, rudder_deg),
        }
    }

    #[test]
    fn a_change_reported_after_a_sample_counts_in_that_samples_interval() {
        // Reports every 100 ms, 40 ms after the samples; the rudder went from 0 to 10 deg at
        // the 500 ms sample, so the report at 540 ms is the first to show it.
        let reports: Vec<Reported> = (0..10)
            .map(|k| report(40 + 100 * k, if k >= 5 { 10.0 } else { 0.0 }))
            .collect();
        let samples: Vec<u64> = (1..10).map(|k| 100 * k).collect();
        let inputs = interval_inputs(&reports, &samples, 100);
        let rudder: Vec<f64> = inputs
            .iter()
            .map(|i| i.map_or(f64::NAN, |i| i.rudder.to_degrees()))
            .collect();
        // Placed at 490 ms (midway between 440 and 540): the 500 ms sample holds 10 deg, the
        // 400 ms one 9/10 of 0 and 1/10 of 10.
        assert!((rudder[3] - 1.0).abs() < 1e-9, "{rudder:?}");
        assert!((rudder[4] - 10.0).abs() < 1e-9, "{rudder:?}");
        assert!(rudder[..3].iter().all(|r| r.abs() < 1e-9), "{rudder:?}");
        assert!(rudder[5..].iter().all(|r| (r - 10.0).abs() < 1e-9));
    }

    #[test]
    fn before_the_first_report_there_is_no_input_and_the_last_holds() {
        let reports = [report(250, 5.0)];
        let inputs = interval_inputs(&reports, &[100, 200, 300, 400], 100);
        assert_eq!(inputs[0], None);
        assert_eq!(
            inputs[1], None,
            "the report at 250 ms is not in force at 200 ms"
        );
        for i in &inputs[2..] {
            let r = i.expect("held").rudder.to_degrees();
            assert!((r - 5.0).abs() < 1e-9);
        }
    }

    #[test]
    fn a_pulse_off_the_map_stays_nan() {
        let mut off = report(200, 0.0);
        off.input.rudder = f64::NAN;
        // The change is placed at 100 ms: the first interval is clean, the others are not.
        let inputs = interval_inputs(&[report(0, 0.0), off], &[0, 100, 200], 100);
        assert!(!inputs[0].expect("a value").rudder.is_nan());
        assert!(inputs[1].expect("a value").rudder.is_nan());
        assert!(inputs[2].expect("a value").rudder.is_nan());
    }
}
