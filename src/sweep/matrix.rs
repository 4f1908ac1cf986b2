//! The sweep's matrix: every combination of a wind direction relative to the leg, a true wind
//! speed and gusts on or off, checked and listed in one fixed order so that every output of a
//! sweep comes out in the same order however the runs were scheduled.

/// Largest number of wind directions (one a degree).
pub const MAX_DIRECTIONS: usize = 360;
/// Largest true wind speed a cell may have, m/s (the scenario files' limit).
pub const MAX_WIND_SPEED: f64 = 60.0;

/// One cell of the matrix: the wind the boat meets on its leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    /// Direction the true wind comes from, deg clockwise from the leg's direction (0 = dead
    /// upwind, 180 = a run). Degrees because it labels the cell and goes into the scenario's
    /// wind schedule, which is in degrees as its file format is.
    pub wind_from_deg: f64,
    /// Mean true wind speed, m/s.
    pub tws: f64,
    /// True when the wind has the sweep's seeded gusts on top of its mean.
    pub gusts: bool,
}

impl Cell {
    /// Angle between the leg and the direction the wind comes from, deg in [0, 180].
    pub fn off_the_wind_deg(&self) -> f64 {
        let a = self.wind_from_deg.rem_euclid(360.0);
        a.min(360.0 - a)
    }

    /// True when the leg points within `deg` of the wind (a beat is needed below ~45 deg).
    pub fn is_within_deg_of_the_wind(&self, deg: f64) -> bool {
        self.off_the_wind_deg() < deg
    }

    /// A short human label, e.g. `wind from 45 deg at 4 m/s, gusts`.
    pub fn label(&self) -> String {
        format!(
            "wind from {} deg at {} m/s, {}",
            format_deg(self.wind_from_deg),
            self.tws,
            if self.gusts { "gusts" } else { "steady" }
        )
    }
}

/// Which gust settings the sweep covers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gusts {
    /// Steady wind only.
    Off,
    /// Gusty wind only.
    On,
    /// Both, steady first.
    Both,
}

impl Gusts {
    /// The gust settings, in report order (steady first).
    pub fn settings(self) -> &'static [bool] {
        match self {
            Gusts::Off => &[false],
            Gusts::On => &[true],
            Gusts::Both => &[false, true],
        }
    }

    /// A short word for reports: `off`, `on` or `both`.
    pub fn word(self) -> &'static str {
        match self {
            Gusts::Off => "off",
            Gusts::On => "on",
            Gusts::Both => "both",
        }
    }
}

/// Why a matrix (or a sweep) was refused; each message names the bad value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MatrixError {
    /// No directions, or more than one a degree.
    #[error("--directions {0}: must be 1 to {MAX_DIRECTIONS} wind directions")]
    DirectionCount(usize),
    /// No wind speeds at all.
    #[error("--speeds: at least one wind speed is needed")]
    NoSpeeds,
    /// A wind speed that is not a number in (0, 60] m/s.
    #[error("--speeds {0}: a wind speed must be a number > 0 and <= {MAX_WIND_SPEED} m/s")]
    Speed(f64),
    /// The same wind speed twice.
    #[error("--speeds {0}: listed twice")]
    DuplicateSpeed(f64),
    /// No controllers at all.
    #[error("--controllers: at least one controller is needed")]
    NoControllers,
    /// The same controller twice.
    #[error("--controllers {0}: listed twice")]
    DuplicateController(&'static str),
}

/// The matrix of a sweep: directions x speeds x gust settings.
#[derive(Debug, Clone, PartialEq)]
pub struct Matrix {
    /// Wind directions relative to the leg, deg, evenly spaced from 0.
    pub directions_deg: Vec<f64>,
    /// True wind speeds, m/s, in the order given.
    pub speeds: Vec<f64>,
    /// Gust settings.
    pub gusts: Gusts,
}

impl Matrix {
    /// `direction_count` directions evenly round the compass from dead upwind, at each of
    /// `speeds`, with `gusts`.
    pub fn new(direction_count: usize, speeds: &[f64], gusts: Gusts) -> Result<Self, MatrixError> {
        if direction_count == 0 || direction_count > MAX_DIRECTIONS {
            return Err(MatrixError::DirectionCount(direction_count));
        }
        if speeds.is_empty() {
            return Err(MatrixError::NoSpeeds);
        }
        for (i, &v) in speeds.iter().enumerate() {
            if !(v.is_finite() && v > 0.0 && v <= MAX_WIND_SPEED) {
                return Err(MatrixError::Speed(v));
            }
            if speeds[..i].contains(&v) {
                return Err(MatrixError::DuplicateSpeed(v));
            }
        }
        let step = 360.0 / direction_count as f64;
        Ok(Matrix {
            directions_deg: (0..direction_count).map(|k| k as f64 * step).collect(),
            speeds: speeds.to_vec(),
            gusts,
        })
    }

    /// Every cell: steady before gusty, then by speed as given, then by direction.
    pub fn cells(&self) -> Vec<Cell> {
        let mut cells = Vec::new();
        for &gusts in self.gusts.settings() {
            for &tws in &self.speeds {
                for &wind_from_deg in &self.directions_deg {
                    cells.push(Cell {
                        wind_from_deg,
                        tws,
                        gusts,
                    });
                }
            }
        }
        cells
    }
}

/// A direction in degrees as a label: whole degrees without decimals, else one decimal.
pub fn format_deg(deg: f64) -> String {
    if (deg - deg.round()).abs() < 1e-9 {
        format!("{deg:.0}")
    } else {
        format!("{deg:.1}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_matrix_has_eighty_cells_in_a_fixed_order() {
        let m = Matrix::new(8, &[2.0, 4.0, 6.0, 8.0, 11.0], Gusts::Both).expect("valid");
        assert_eq!(
            m.directions_deg,
            vec![0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0]
        );
        let cells = m.cells();
        assert_eq!(cells.len(), 8 * 5 * 2);
        assert_eq!(
            cells[0],
            Cell {
                wind_from_deg: 0.0,
                tws: 2.0,
                gusts: false
            }
        );
        assert_eq!(cells[9].tws, 4.0);
        assert_eq!(cells[9].wind_from_deg, 45.0);
        assert!(cells[..40].iter().all(|c| !c.gusts));
        assert!(cells[40..].iter().all(|c| c.gusts));
        assert_eq!(m.cells(), cells, "the order does not change between calls");
    }

    #[test]
    fn gust_settings_and_odd_direction_counts() {
        assert_eq!(
            Matrix::new(4, &[4.0], Gusts::Off)
                .expect("valid")
                .cells()
                .len(),
            4
        );
        let m = Matrix::new(3, &[4.0], Gusts::On).expect("valid");
        assert_eq!(m.directions_deg, vec![0.0, 120.0, 240.0]);
        assert!(m.cells().iter().all(|c| c.gusts));
        let seven = Matrix::new(7, &[4.0], Gusts::Off).expect("valid");
        assert_eq!(format_deg(seven.directions_deg[1]), "51.4");
    }

    #[test]
    fn angles_off_the_wind_fold_both_sides() {
        let cell = |d: f64| Cell {
            wind_from_deg: d,
            tws: 4.0,
            gusts: false,
        };
        assert_eq!(cell(315.0).off_the_wind_deg(), 45.0);
        assert_eq!(cell(180.0).off_the_wind_deg(), 180.0);
        assert!(cell(30.0).is_within_deg_of_the_wind(45.0));
        assert!(!cell(45.0).is_within_deg_of_the_wind(45.0));
        assert!(cell(225.0).label().contains("from 225 deg at 4 m/s"));
    }

    #[test]
    fn bad_inputs_are_refused_naming_the_value() {
        let err = |d, s: &[f64]| match Matrix::new(d, s, Gusts::Both) {
            Ok(_) => panic!("accepted {d} directions, speeds {s:?}"),
            Err(e) => e.to_string(),
        };
        assert!(err(0, &[4.0]).contains("--directions 0"));
        assert!(err(361, &[4.0]).contains("--directions 361"));
        assert!(err(8, &[]).contains("--speeds"));
        assert!(err(8, &[4.0, 0.0]).contains("--speeds 0:"));
        assert!(err(8, &[-2.0]).contains("--speeds -2"));
        assert!(err(8, &[f64::NAN]).contains("--speeds NaN"));
        assert!(err(8, &[61.0]).contains("--speeds 61"));
        assert!(err(8, &[4.0, 6.0, 4.0]).contains("--speeds 4: listed twice"));
    }
}
