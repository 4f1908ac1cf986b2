//! Reads the project's own CSV (`TimeSeries::write_csv`: `scenario run`, `experiment`,
//! `manoeuvre`, the companion's track) into the fit's log. Columns are found by name, so a
//! log with extra or reordered columns reads the same; a missing column is named in the error.

use crate::model::{wrap_2pi, Input, State, TrueWind};

use super::log::{FitLog, LogSample};

/// Why a CSV log was refused.
#[derive(Debug, thiserror::Error)]
pub enum CsvLogError {
    /// Not CSV, or a row that does not parse.
    #[error("CSV log: {0}")]
    Csv(String),
    /// A column the fit needs is absent.
    #[error("CSV log has no `{column}` column: {what} is missing{hint}")]
    MissingColumn {
        /// The column.
        column: &'static str,
        /// What it measures.
        what: &'static str,
        /// What to do.
        hint: &'static str,
    },
}

/// The columns read, what they measure, and the hint given when one is missing.
const COLUMNS: [(&str, &str, &str); 11] = [
    ("t_s", "time", ""),
    ("heading_deg", "heading", " (compass)"),
    ("heel_deg", "heel", " (attitude)"),
    ("surge_m_s", "surge speed", " (velocity)"),
    ("sway_m_s", "sway speed", " (velocity)"),
    ("yaw_rate_deg_s", "yaw rate", " (gyro)"),
    ("roll_rate_deg_s", "roll rate", " (gyro)"),
    ("sail_deg", "sail angle", " (servo)"),
    ("rudder_deg", "rudder angle", " (servo)"),
    (
        "tws_m_s",
        "true wind speed",
        ": the wind sensor is missing from this log",
    ),
    (
        "twd_deg",
        "true wind direction",
        ": the wind sensor is missing from this log",
    ),
];

/// Parses CSV text in the project's log format (an empty cell reads as missing, NaN).
pub fn parse_csv_log(text: &str) -> Result<FitLog, CsvLogError> {
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let headers = reader
        .headers()
        .map_err(|e| CsvLogError::Csv(e.to_string()))?
        .clone();
    let mut index = [0usize; 11];
    for (k, (column, what, hint)) in COLUMNS.iter().enumerate() {
        index[k] = headers
            .iter()
            .position(|h| h.trim() == *column)
            .ok_or(CsvLogError::MissingColumn { column, what, hint })?;
    }
    let mut samples = Vec::new();
    for (row, record) in reader.records().enumerate() {
        let record = record.map_err(|e| CsvLogError::Csv(e.to_string()))?;
        let mut v = [f64::NAN; 11];
        for (k, &i) in index.iter().enumerate() {
            let cell = record.get(i).unwrap_or("").trim();
            if !cell.is_empty() {
                v[k] = cell.parse().map_err(|_| {
                    CsvLogError::Csv(format!(
                        "row {}: `{}` = {cell:?} is not a number",
                        row + 2,
                        COLUMNS[k].0
                    ))
                })?;
            }
        }
        let rad = f64::to_radians;
        samples.push(LogSample {
            t: v[0],
            state: State {
                north: 0.0,
                east: 0.0,
                heading: wrap_2pi(rad(v[1])),
                heel: rad(v[2]),
                surge: v[3],
                sway: v[4],
                yaw_rate: rad(v[5]),
                roll_rate: rad(v[6]),
            },
            input: Input {
                sail: rad(v[7]),
                rudder: rad(v[8]),
            },
            wind: TrueWind {
                speed: v[9],
                from: wrap_2pi(rad(v[10])),
            },
        });
    }
    Ok(FitLog { samples })
}
