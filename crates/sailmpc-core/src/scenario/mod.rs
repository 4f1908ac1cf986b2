//! Scenario files (`scenarios/*.toml`): the boat, its initial state, the wind schedule, the course
//! (a fixed heading or waypoints) and the duration. The experiment runner, `scenario run` and
//! the emulator all start from one of these.

mod run;
mod timeseries;
pub mod wind;

pub use run::{run_fixed_input, simulate, ControlLaw, FixedRun, Timing};
pub use timeseries::{Annotations, Sample, TimeSeries};
// The CSV number formats, shared with the sweep's CSV in the `sailmpc` crate.
pub use timeseries::{Fixed, Plain};
pub use wind::{WindField, WindSpec};

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::model::{Boat, Input, State};

/// Initial state as written in the file (degrees at the edge).
#[derive(Debug, Clone, Deserialize, PartialEq, Default)]
#[serde(deny_unknown_fields)]
pub struct InitialState {
    /// North position, m.
    #[serde(default)]
    pub north_m: f64,
    /// East position, m.
    #[serde(default)]
    pub east_m: f64,
    /// Compass heading, deg.
    pub heading_deg: f64,
    /// Heel, deg (positive starboard side down).
    #[serde(default)]
    pub heel_deg: f64,
    /// Surge speed, m/s.
    #[serde(default)]
    pub surge_m_s: f64,
    /// Sway speed, m/s.
    #[serde(default)]
    pub sway_m_s: f64,
    /// Yaw rate, deg/s.
    #[serde(default)]
    pub yaw_rate_deg_s: f64,
    /// Roll rate, deg/s.
    #[serde(default)]
    pub roll_rate_deg_s: f64,
}

impl InitialState {
    /// The model state (SI, radians).
    pub fn state(&self) -> State {
        State {
            north: self.north_m,
            east: self.east_m,
            heading: crate::model::wrap_2pi(self.heading_deg.to_radians()),
            heel: self.heel_deg.to_radians(),
            surge: self.surge_m_s,
            sway: self.sway_m_s,
            yaw_rate: self.yaw_rate_deg_s.to_radians(),
            roll_rate: self.roll_rate_deg_s.to_radians(),
        }
    }
}

/// A waypoint in the local north-east frame, m.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Waypoint {
    /// North of the origin, m.
    pub north: f64,
    /// East of the origin, m.
    pub east: f64,
}

/// What the boat is asked to do.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Course {
    /// Hold this compass heading, deg (the side-wind experiment).
    pub heading_deg: Option<f64>,
    /// Sail these waypoints in order, starting from the initial position.
    #[serde(default)]
    pub waypoints: Vec<Waypoint>,
    /// Radius inside which a waypoint counts as reached, m.
    #[serde(default = "default_radius")]
    pub acceptance_radius_m: f64,
}

fn default_radius() -> f64 {
    10.0
}

impl Default for Course {
    /// No heading, no waypoints, the default acceptance radius (a scenario without `[course]`).
    fn default() -> Self {
        Course {
            heading_deg: None,
            waypoints: Vec::new(),
            acceptance_radius_m: default_radius(),
        }
    }
}

/// Sail and rudder held fixed, for runs without a controller.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct FixedInput {
    /// Boom angle, deg.
    pub sail_deg: f64,
    /// Rudder angle, deg.
    pub rudder_deg: f64,
}

/// Where the local origin is on the globe (for the emulator's GPS).
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Home {
    /// Latitude, deg.
    pub lat_deg: f64,
    /// Longitude, deg.
    pub lon_deg: f64,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    #[serde(default)]
    description: String,
    duration_s: f64,
    boat: Option<PathBuf>,
    initial: InitialState,
    wind: WindSpec,
    #[serde(default)]
    course: Course,
    fixed_input: Option<FixedInput>,
    home: Option<Home>,
    #[serde(default)]
    params: std::collections::BTreeMap<String, f64>,
    #[serde(default = "yes")]
    wind_speed_sensor: bool,
}

fn yes() -> bool {
    true
}

/// A checked scenario with its boat loaded.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Short name (used for output files).
    pub name: String,
    /// One-paragraph description.
    pub description: String,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// The boat.
    pub boat: Boat,
    /// Initial state.
    pub initial: InitialState,
    /// Wind schedule.
    pub wind: WindSpec,
    /// Course to sail.
    pub course: Course,
    /// Fixed sail and rudder for runs without a controller.
    pub fixed_input: Option<FixedInput>,
    /// Geographic origin, if given.
    pub home: Option<Home>,
    /// Guidance and controller parameter settings the scenario is defined with (its
    /// `[params]` table; only the core's parameters, [`crate::core_params`]), as
    /// `NAME=VALUE`: the paper's experiments fix the paper's guidance and roll reference here.
    pub params: Vec<String>,
    /// Whether the emulated wind vane has a wind speed sensor (`wind_speed_sensor`, default
    /// true). Without one ArduPilot's WIND carries speed 0 (`AP_WindVane`).
    pub wind_speed_sensor: bool,
}

/// Why a scenario file was refused.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// Unreadable file.
    #[error("cannot read scenario file {path}: {error}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// Bad TOML or fields.
    #[error("scenario file {path}: {message}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the field.
        message: String,
    },
    /// The boat file it names was refused.
    #[error("scenario file {path}: {error}")]
    Boat {
        /// The scenario file.
        path: PathBuf,
        /// The boat file's error.
        error: crate::model::BoatError,
    },
}

/// The scenarios compiled into the binary, by the path they have in the source tree: an
/// installed `sailmpc` (`cargo install --path .`) run from any folder still has its main job.
const BUILT_IN: &[(&str, &str)] = &[
    (
        "scenarios/four_point.toml",
        include_str!("../../../../scenarios/four_point.toml"),
    ),
    (
        "scenarios/sidewind.toml",
        include_str!("../../../../scenarios/sidewind.toml"),
    ),
    (
        "scenarios/upwind.toml",
        include_str!("../../../../scenarios/upwind.toml"),
    ),
];

impl Scenario {
    /// Reads the scenario file at `path`; when there is no such file and `path` names one of
    /// the scenarios the binary carries (`scenarios/four_point.toml`, ...), that one. A file on
    /// disk always wins.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        if !path.exists() {
            if let Some((_, text)) = BUILT_IN.iter().find(|(name, _)| Path::new(name) == path) {
                return Self::from_toml(text, path);
            }
        }
        Self::from_file(path)
    }

    /// Reads a scenario file; a `boat` path in it is relative to the file's folder.
    pub fn from_file(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|error| ScenarioError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        Self::from_toml(&text, path)
    }

    /// Parses a scenario; `path` labels errors and anchors the boat path.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let invalid = |message: String| ScenarioError::Invalid {
            path: path.to_path_buf(),
            message,
        };
        let f: ScenarioFile = toml::from_str(text).map_err(|e| invalid(e.to_string()))?;
        validate(&f).map_err(invalid)?;
        let params: Vec<String> = f.params.iter().map(|(k, v)| format!("{k}={v}")).collect();
        // The guidance and controller parameters a scenario is defined with: the core's.
        crate::core_params()
            .apply_assignments(&params)
            .map_err(|e| invalid(format!("[params]: {e}")))?;
        let boat = match &f.boat {
            Some(rel) => {
                let dir = path.parent().unwrap_or(Path::new("."));
                Boat::from_file(&dir.join(rel)).map_err(|error| ScenarioError::Boat {
                    path: path.to_path_buf(),
                    error,
                })?
            }
            None => Boat::fujin(),
        };
        Ok(Scenario {
            name: f.name,
            description: f.description,
            duration_s: f.duration_s,
            boat,
            initial: f.initial,
            wind: f.wind,
            course: f.course,
            fixed_input: f.fixed_input,
            home: f.home,
            params,
            wind_speed_sensor: f.wind_speed_sensor,
        })
    }

    /// `base` with the scenario's `[params]` applied (checked when the file was read).
    pub fn params_over(&self, base: &crate::params::ParamStore) -> crate::params::ParamStore {
        let mut store = base.clone();
        // Validated against the same tables in from_toml, so this cannot fail; keep the base
        // rather than panic if it somehow did.
        if store.apply_assignments(&self.params).is_err() {
            return base.clone();
        }
        store
    }

    /// The fixed input (sail and rudder) in radians, if the file gives one.
    pub fn fixed(&self) -> Option<Input> {
        self.fixed_input
            .map(|f| Input::from_degrees(f.sail_deg, f.rudder_deg))
    }
}

fn validate(f: &ScenarioFile) -> Result<(), String> {
    let finite = |name: &str, v: f64| {
        if v.is_finite() {
            Ok(())
        } else {
            Err(format!("{name} = {v}: must be a finite number"))
        }
    };
    if !f.duration_s.is_finite() || f.duration_s <= 0.0 || f.duration_s > 1e6 {
        return Err(format!(
            "duration_s = {}: must be 0 < duration <= 1e6 s",
            f.duration_s
        ));
    }
    let i = &f.initial;
    for (name, v) in [
        ("initial.north_m", i.north_m),
        ("initial.east_m", i.east_m),
        ("initial.heading_deg", i.heading_deg),
        ("initial.heel_deg", i.heel_deg),
        ("initial.surge_m_s", i.surge_m_s),
        ("initial.sway_m_s", i.sway_m_s),
        ("initial.yaw_rate_deg_s", i.yaw_rate_deg_s),
        ("initial.roll_rate_deg_s", i.roll_rate_deg_s),
    ] {
        finite(name, v)?;
    }
    if i.heel_deg.abs() >= 90.0 {
        return Err(format!(
            "initial.heel_deg = {}: must be within +-90 deg",
            i.heel_deg
        ));
    }
    f.wind.validate()?;
    if let Some(h) = f.course.heading_deg {
        finite("course.heading_deg", h)?;
    }
    for (k, w) in f.course.waypoints.iter().enumerate() {
        finite(&format!("course.waypoints[{k}].north"), w.north)?;
        finite(&format!("course.waypoints[{k}].east"), w.east)?;
    }
    let r = f.course.acceptance_radius_m;
    if !r.is_finite() || r <= 0.0 {
        return Err(format!("course.acceptance_radius_m = {r}: must be > 0 m"));
    }
    if let Some(x) = &f.fixed_input {
        finite("fixed_input.sail_deg", x.sail_deg)?;
        finite("fixed_input.rudder_deg", x.rudder_deg)?;
    }
    if let Some(h) = &f.home {
        if !(h.lat_deg.is_finite() && h.lat_deg.abs() <= 90.0) {
            return Err(format!(
                "home.lat_deg = {}: must be within +-90 deg",
                h.lat_deg
            ));
        }
        if !(h.lon_deg.is_finite() && h.lon_deg.abs() <= 180.0) {
            return Err(format!(
                "home.lon_deg = {}: must be within +-180 deg",
                h.lon_deg
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const SIDEWIND: &str = include_str!("../../../../scenarios/sidewind.toml");
    const FOUR_POINT: &str = include_str!("../../../../scenarios/four_point.toml");

    fn refuse(text: &str) -> String {
        match Scenario::from_toml(text, Path::new("scenarios/x.toml")) {
            Ok(_) => panic!("accepted a bad scenario"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn the_papers_scenarios_load() {
        let s =
            Scenario::from_toml(SIDEWIND, Path::new("scenarios/sidewind.toml")).expect("sidewind");
        assert_eq!(s.course.heading_deg, Some(90.0));
        let f = s.wind.field();
        assert_eq!(
            (f.at(10.0).speed, f.at(60.0).speed, f.at(120.0).speed),
            (3.0, 5.0, 8.0)
        );
        let s = Scenario::from_toml(FOUR_POINT, Path::new("scenarios/four_point.toml"))
            .expect("four point");
        let wps: Vec<(f64, f64)> = s
            .course
            .waypoints
            .iter()
            .map(|w| (w.north, w.east))
            .collect();
        assert_eq!(
            wps,
            vec![(100.0, 100.0), (200.0, 0.0), (100.0, -100.0), (0.0, 0.0)]
        );
    }

    #[test]
    fn a_scenario_without_a_course_is_accepted() {
        let text = SIDEWIND.replace("[course]\nheading_deg = 90.0\n", "");
        assert_ne!(text, SIDEWIND);
        let s =
            Scenario::from_toml(&text, Path::new("scenarios/x.toml")).expect("no course is fine");
        assert_eq!(s.course.acceptance_radius_m, 10.0);
    }

    #[test]
    fn malformed_files_name_the_field() {
        assert!(refuse(&SIDEWIND.replace("duration_s = 150.0", "")).contains("duration_s"));
        assert!(
            refuse(&SIDEWIND.replace("heading_deg = 180.0", "heading_deg = \"south\""))
                .contains("heading_deg")
        );
        assert!(refuse(&SIDEWIND.replace("speed = 5.0", "speed = -5.0"))
            .contains("wind.segments[1].speed"));
        assert!(
            refuse(&SIDEWIND.replace("surge_m_s = 2.0", "surge_m_s = nan"))
                .contains("initial.surge_m_s")
        );
        assert!(refuse(
            &FOUR_POINT.replace("acceptance_radius_m = 10.0", "acceptance_radius_m = 0.0")
        )
        .contains("course.acceptance_radius_m"));
        assert!(refuse(&format!(
            "{SIDEWIND}\nboat = \"../params/nonexistent.toml\""
        ))
        .contains("nonexistent"));
        assert!(
            refuse(&SIDEWIND.replace("[initial]", "[initial]\nkeel_deg = 3.0"))
                .contains("keel_deg")
        );
    }
}
