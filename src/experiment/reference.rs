//! The paper's reported figures (`reference/paper_results.toml`, copied from
//! `../shared/reference/`), compiled in so that a report can always show them beside ours.

use serde::Deserialize;

/// A collaborative/separated pair of one scalar figure.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct Pair {
    /// The paper's collaborative MPC.
    pub collaborative: f64,
    /// The paper's separation control.
    pub separated: f64,
}

/// A collaborative/separated pair of per-phase or per-leg figures.
#[derive(Debug, Clone, Deserialize)]
pub struct Pairs {
    /// The paper's collaborative MPC.
    pub collaborative: Vec<f64>,
    /// The paper's separation control.
    pub separated: Vec<f64>,
}

/// Lateral speed and displacement.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct Lateral {
    /// m/s.
    pub speed: f64,
    /// m.
    pub displacement: f64,
}

/// Max and mean roll.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct Roll {
    /// deg.
    pub max: f64,
    /// deg.
    pub mean: f64,
}

/// A collaborative/separated pair of structured figures.
#[derive(Debug, Clone, Copy, Deserialize)]
pub struct PairOf<T> {
    /// The paper's collaborative MPC.
    pub collaborative: T,
    /// The paper's separation control.
    pub separated: T,
}

/// Side-wind figures (Tables 2-4 and the text).
#[derive(Debug, Clone, Deserialize)]
#[allow(missing_docs)]
pub struct Sidewind {
    pub wind_speeds: Vec<f64>,
    pub roll: Pairs,
    pub yaw_error: Pairs,
    pub yaw_settling_s: Pair,
    pub lateral: PairOf<Lateral>,
    pub n_sail_mean_0_12s: Pair,
    pub x_sail_mean: Pairs,
    pub surge_converged: Pairs,
}

/// Four-point figures (Tables 5-8 and the text).
#[derive(Debug, Clone, Deserialize)]
#[allow(missing_docs)]
pub struct FourPoint {
    pub mean_surge: Pair,
    pub total_lateral_shift: Pair,
    pub max_deviation: Pairs,
    pub mean_deviation: Pairs,
    pub arrival_s: Pairs,
    pub roll: PairOf<Roll>,
}

/// Everything the paper reports.
#[derive(Debug, Clone, Deserialize)]
pub struct PaperResults {
    /// Section 4.1-4.2.
    pub sidewind: Sidewind,
    /// Section 4.3.
    pub four_point: FourPoint,
}

impl PaperResults {
    /// The compiled-in copy.
    pub fn load() -> Self {
        const TEXT: &str = include_str!("../../reference/paper_results.toml");
        match toml::from_str(TEXT) {
            Ok(r) => r,
            // The file is part of the source tree and a test parses it: failing is a build bug.
            Err(e) => panic!("reference/paper_results.toml does not parse: {e}"),
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_reference_parses() {
        let r = super::PaperResults::load();
        assert_eq!(r.sidewind.roll.collaborative, vec![2.32, 4.43, 12.58]);
        assert_eq!(r.four_point.arrival_s.separated.len(), 4);
    }
}
