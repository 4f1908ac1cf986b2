//! The boat description: every physical number of one boat, read from a TOML file
//! (`boats/fujin.toml`) and checked before any of it reaches the equations.
//!
//! A boat file that is missing a field, has a field of the wrong type, or holds a value that
//! cannot be physical (non-finite, a negative mass, a zero length) is refused with an error that
//! names the file and the field. Another boat is another file, not a code change.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::lift_drag::LiftDrag;
use super::sail_trim::TrimTable;
use super::servos::{Servos, ServosFile};

/// Main dimensions and mass of the hull.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hull {
    /// Length L, m.
    pub length: f64,
    /// Beam B, m.
    pub beam: f64,
    /// Draft D, m.
    pub draft: f64,
    /// Displacement mass m, kg.
    pub mass: f64,
    /// Metacentric height GM, m.
    pub gm: f64,
    /// Longitudinal CG position, m (kept for completeness; the equations do not use it).
    pub x_cg: f64,
    /// Wetted surface S_w, m2 (kept for completeness; the equations do not use it).
    pub wetted_area: f64,
}

/// Added masses and moments of inertia, rigid (I) and added (J).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inertia {
    /// Added mass in surge mx, kg.
    pub added_mass_x: f64,
    /// Added mass in sway my, kg.
    pub added_mass_y: f64,
    /// Added mass in heave mz, kg (enters the heeled sway inertia).
    pub added_mass_z: f64,
    /// Roll moment of inertia, kg m2.
    pub ixx: f64,
    /// Pitch moment of inertia, kg m2.
    pub iyy: f64,
    /// Yaw moment of inertia, kg m2.
    pub izz: f64,
    /// Added roll moment of inertia, kg m2.
    pub jxx: f64,
    /// Added pitch moment of inertia, kg m2.
    pub jyy: f64,
    /// Added yaw moment of inertia, kg m2.
    pub jzz: f64,
}

/// Fluid densities and gravity.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Environment {
    /// Air density, kg/m3.
    pub rho_air: f64,
    /// Water density, kg/m3.
    pub rho_water: f64,
    /// Gravitational acceleration, m/s2.
    pub gravity: f64,
}

/// Dimensionless hull lift/drag coefficients of the paper's eq. 3 (vp = v / V_B, phi in rad).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct HullCoefficients {
    /// Drift angle beyond which the polynomial arguments are held, deg.
    pub max_drift_deg: f64,
    pub x_vv: f64,
    pub x_phiphi: f64,
    pub x_vvvv: f64,
    pub y_v: f64,
    pub y_phi: f64,
    pub y_vphiphi: f64,
    pub y_vvphi: f64,
    pub y_vvv: f64,
    pub k_v: f64,
    pub k_phi: f64,
    pub k_vphiphi: f64,
    pub k_vvphi: f64,
    pub k_vvv: f64,
    pub n_v: f64,
    pub n_phi: f64,
    pub n_vphiphi: f64,
    pub n_vvphi: f64,
    pub n_vvv: f64,
}

/// Rate-dependent hull damping (dimensionless) and still-water damping (N m s).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Damping {
    /// Surge force from v r, on 0.5 rho_w L^2 D.
    pub x_vr: f64,
    /// Sway force from roll rate, on 0.5 rho_w L^2 D V_B.
    pub y_rp: f64,
    /// Sway force from yaw rate, on 0.5 rho_w L^2 D V_B.
    pub y_rr: f64,
    /// Roll damping, on 0.5 rho_w L^2 D^2 V_B.
    pub k_rp: f64,
    /// Yaw damping, on 0.5 rho_w L^3 D V_B.
    pub n_rr: f64,
    /// Linear roll damping that stays at zero speed, N m s.
    pub roll_still_water: f64,
    /// Linear yaw damping that stays at zero speed, N m s.
    pub yaw_still_water: f64,
}

/// Residuary resistance curve C_T(Fn).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Resistance {
    /// Polynomial coefficients of C_T in the Froude number, highest power first.
    pub ct_polynomial: Vec<f64>,
    /// Froude number above which C_T is held constant (the fit's range).
    pub fn_max: f64,
}

/// Rudder force coefficients and limits (paper eq. 4).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct Rudder {
    pub c_xd: f64,
    pub c_yd: f64,
    pub c_kd: f64,
    pub c_nd: f64,
    /// Flow-straightening factor per degree of drift angle.
    pub flow_straightening_per_deg: f64,
    /// Upper bound of the flow-straightening factor.
    pub flow_straightening_max: f64,
    /// Rudder travel either side of centre, deg.
    pub max_angle_deg: f64,
}

/// Sail geometry and its lift/drag table.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sail {
    /// Sail area S_A, m2.
    pub area: f64,
    /// Centre of effort ahead of the CG, m.
    pub x_ce: f64,
    /// Centre of effort below the CG (negative = above), m.
    pub z_ce: f64,
    /// Largest boom angle, deg.
    pub max_angle_deg: f64,
    /// Angle-of-attack spacing of the tables, deg (tables start at 0 and end at 180).
    pub alpha_step_deg: f64,
    /// Lift coefficient at alpha = 0, step, ..., 180 deg.
    pub cl: Vec<f64>,
    /// Drag coefficient at alpha = 0, step, ..., 180 deg.
    pub cd: Vec<f64>,
}

/// What a boat file holds, as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
struct BoatFile {
    name: String,
    hull: Hull,
    inertia: Inertia,
    environment: Environment,
    hull_coefficients: HullCoefficients,
    damping: Damping,
    resistance: Resistance,
    rudder: Rudder,
    sail: Sail,
    #[serde(default)]
    servos: ServosFile,
    #[serde(default)]
    wind_vane: WindVaneFile,
}

/// The `[wind_vane]` section as written: where the vane and its anemometer sit.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct WindVaneFile {
    /// Height of the masthead vane above the CG along the mast, m; absent: twice the sail's
    /// centre of effort (a triangular sail's centre of effort is near a third of its height).
    height: Option<f64>,
    /// The vane's distance ahead of the CG, m; absent: the sail's centre of effort's.
    x: Option<f64>,
}

/// Where the wind vane is on the boat, in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindVane {
    /// Height above the CG along the mast (the body's -z), m.
    pub height: f64,
    /// Distance ahead of the CG (the body's x), m.
    pub x: f64,
}

/// A boat, checked and with its derived tables (smooth sail lift and drag, optimal sail trim).
#[derive(Debug, Clone)]
pub struct Boat {
    /// Human-readable name of the boat.
    pub name: String,
    /// Main dimensions and mass.
    pub hull: Hull,
    /// Added masses and inertias.
    pub inertia: Inertia,
    /// Densities and gravity.
    pub environment: Environment,
    /// Hull coefficients.
    pub hull_coefficients: HullCoefficients,
    /// Damping terms.
    pub damping: Damping,
    /// Residuary resistance.
    pub resistance: Resistance,
    /// Rudder.
    pub rudder: Rudder,
    /// Sail.
    pub sail: Sail,
    /// Which flight-controller outputs drive the rudder and the sail, and their pulse maps.
    pub servos: Servos,
    /// Where the masthead wind vane is.
    pub wind_vane: WindVane,
    /// Rudder travel either side, rad.
    pub rudder_max: f64,
    /// Largest boom angle, rad.
    pub sail_max: f64,
    pub(crate) lift_drag: LiftDrag,
    pub(crate) trim: TrimTable,
}

/// Why a boat file was refused.
#[derive(Debug, thiserror::Error)]
pub enum BoatError {
    /// The file could not be read.
    #[error("cannot read boat file {path}: {error}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The TOML did not parse or did not match the expected fields.
    #[error("boat file {path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The parser's message, which names the field and line.
        message: String,
    },
    /// A field holds a value no boat can have.
    #[error("boat file {path}: field `{field}` = {value}: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Dotted field name, e.g. `hull.mass`.
        field: String,
        /// The offending value, as written.
        value: String,
        /// What it must be instead.
        reason: String,
    },
}

/// Where the reference boat's file is in the source tree (and the default of `--boat`).
pub const FUJIN_PATH: &str = "boats/fujin.toml";

impl Boat {
    /// Reads and checks a boat file.
    pub fn from_file(path: &Path) -> Result<Self, BoatError> {
        let text = std::fs::read_to_string(path).map_err(|error| BoatError::Read {
            path: path.to_path_buf(),
            error,
        })?;
        Self::from_toml(&text, path)
    }

    /// Reads the boat file at `path`; when there is no such file and `path` is the reference
    /// boat's (`boats/fujin.toml`), the copy compiled into the binary. A file on disk wins.
    pub fn load(path: &Path) -> Result<Self, BoatError> {
        if !path.exists() && path == Path::new(FUJIN_PATH) {
            return Ok(Self::fujin());
        }
        Self::from_file(path)
    }

    /// Parses and checks a boat description; `path` only labels errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, BoatError> {
        let file: BoatFile = toml::from_str(text).map_err(|e| BoatError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        let invalid = |(field, value, reason): Violation| BoatError::Invalid {
            path: path.to_path_buf(),
            field,
            value,
            reason,
        };
        validate(&file).map_err(invalid)?;
        let servos = file.servos.servos().map_err(invalid)?;
        let wind_vane = wind_vane(&file).map_err(invalid)?;
        let lift_drag =
            LiftDrag::from_table(file.sail.alpha_step_deg, &file.sail.cl, &file.sail.cd);
        let sail_max = file.sail.max_angle_deg.to_radians();
        let trim = TrimTable::new(&lift_drag, sail_max);
        Ok(Boat {
            rudder_max: file.rudder.max_angle_deg.to_radians(),
            sail_max,
            name: file.name,
            hull: file.hull,
            inertia: file.inertia,
            environment: file.environment,
            hull_coefficients: file.hull_coefficients,
            damping: file.damping,
            resistance: file.resistance,
            rudder: file.rudder,
            sail: file.sail,
            servos,
            wind_vane,
            lift_drag,
            trim,
        })
    }

    /// The project's reference boat, `boats/fujin.toml`, compiled in.
    pub fn fujin() -> Self {
        const FUJIN: &str = include_str!("../../../../boats/fujin.toml");
        match Self::from_toml(FUJIN, Path::new(FUJIN_PATH)) {
            Ok(boat) => boat,
            // The file is part of the source tree and covered by tests; failing here is a build bug.
            Err(e) => panic!("the built-in Fujin boat file is invalid: {e}"),
        }
    }

    /// Free roll period of small oscillations, 2 pi sqrt((Ixx + Jxx) / (m g GM)), s.
    pub fn roll_period(&self) -> f64 {
        let i = self.inertia.ixx + self.inertia.jxx;
        2.0 * std::f64::consts::PI
            * (i / (self.hull.mass * self.environment.gravity * self.hull.gm)).sqrt()
    }
}

use super::servos::Violation;

fn wind_vane(f: &BoatFile) -> Result<WindVane, Violation> {
    let height = f.wind_vane.height.unwrap_or(-2.0 * f.sail.z_ce);
    check(
        "wind_vane.height",
        height,
        height >= 0.0,
        "must be zero or positive",
    )?;
    let x = f.wind_vane.x.unwrap_or(f.sail.x_ce);
    check("wind_vane.x", x, true, "")?;
    Ok(WindVane { height, x })
}

fn validate(f: &BoatFile) -> Result<(), Violation> {
    let positive = [
        ("hull.length", f.hull.length),
        ("hull.beam", f.hull.beam),
        ("hull.draft", f.hull.draft),
        ("hull.mass", f.hull.mass),
        ("hull.gm", f.hull.gm),
        ("hull.wetted_area", f.hull.wetted_area),
        ("inertia.ixx", f.inertia.ixx),
        ("inertia.iyy", f.inertia.iyy),
        ("inertia.izz", f.inertia.izz),
        ("environment.rho_air", f.environment.rho_air),
        ("environment.rho_water", f.environment.rho_water),
        ("environment.gravity", f.environment.gravity),
        ("sail.area", f.sail.area),
        ("sail.alpha_step_deg", f.sail.alpha_step_deg),
        ("sail.max_angle_deg", f.sail.max_angle_deg),
        ("rudder.max_angle_deg", f.rudder.max_angle_deg),
        (
            "hull_coefficients.max_drift_deg",
            f.hull_coefficients.max_drift_deg,
        ),
        ("resistance.fn_max", f.resistance.fn_max),
    ];
    for (field, value) in positive {
        check(field, value, value > 0.0, "must be a positive number")?;
    }
    let non_negative = [
        ("inertia.added_mass_x", f.inertia.added_mass_x),
        ("inertia.added_mass_y", f.inertia.added_mass_y),
        ("inertia.added_mass_z", f.inertia.added_mass_z),
        ("inertia.jxx", f.inertia.jxx),
        ("inertia.jyy", f.inertia.jyy),
        ("inertia.jzz", f.inertia.jzz),
        ("damping.roll_still_water", f.damping.roll_still_water),
        ("damping.yaw_still_water", f.damping.yaw_still_water),
        (
            "rudder.flow_straightening_per_deg",
            f.rudder.flow_straightening_per_deg,
        ),
        (
            "rudder.flow_straightening_max",
            f.rudder.flow_straightening_max,
        ),
    ];
    for (field, value) in non_negative {
        check(field, value, value >= 0.0, "must be zero or positive")?;
    }
    let h = &f.hull_coefficients;
    let d = &f.damping;
    let r = &f.rudder;
    let finite = [
        ("hull.x_cg", f.hull.x_cg),
        ("sail.x_ce", f.sail.x_ce),
        ("sail.z_ce", f.sail.z_ce),
        ("hull_coefficients.x_vv", h.x_vv),
        ("hull_coefficients.x_phiphi", h.x_phiphi),
        ("hull_coefficients.x_vvvv", h.x_vvvv),
        ("hull_coefficients.y_v", h.y_v),
        ("hull_coefficients.y_phi", h.y_phi),
        ("hull_coefficients.y_vphiphi", h.y_vphiphi),
        ("hull_coefficients.y_vvphi", h.y_vvphi),
        ("hull_coefficients.y_vvv", h.y_vvv),
        ("hull_coefficients.k_v", h.k_v),
        ("hull_coefficients.k_phi", h.k_phi),
        ("hull_coefficients.k_vphiphi", h.k_vphiphi),
        ("hull_coefficients.k_vvphi", h.k_vvphi),
        ("hull_coefficients.k_vvv", h.k_vvv),
        ("hull_coefficients.n_v", h.n_v),
        ("hull_coefficients.n_phi", h.n_phi),
        ("hull_coefficients.n_vphiphi", h.n_vphiphi),
        ("hull_coefficients.n_vvphi", h.n_vvphi),
        ("hull_coefficients.n_vvv", h.n_vvv),
        ("damping.x_vr", d.x_vr),
        ("damping.y_rp", d.y_rp),
        ("damping.y_rr", d.y_rr),
        ("damping.k_rp", d.k_rp),
        ("damping.n_rr", d.n_rr),
        ("rudder.c_xd", r.c_xd),
        ("rudder.c_yd", r.c_yd),
        ("rudder.c_kd", r.c_kd),
        ("rudder.c_nd", r.c_nd),
    ];
    for (field, value) in finite {
        check(field, value, true, "")?;
    }
    check(
        "rudder.max_angle_deg",
        f.rudder.max_angle_deg,
        f.rudder.max_angle_deg < 90.0,
        "must be below 90 deg",
    )?;
    check(
        "hull_coefficients.max_drift_deg",
        f.hull_coefficients.max_drift_deg,
        f.hull_coefficients.max_drift_deg <= 90.0,
        "must be at most 90 deg",
    )?;
    check(
        "sail.max_angle_deg",
        f.sail.max_angle_deg,
        f.sail.max_angle_deg <= 180.0,
        "must be at most 180 deg",
    )?;
    check(
        "environment.rho_water",
        f.environment.rho_water,
        f.environment.rho_water > f.environment.rho_air,
        "must be denser than the air",
    )?;
    if f.resistance.ct_polynomial.is_empty() {
        return Err(violation(
            "resistance.ct_polynomial",
            "[]",
            "needs at least one coefficient",
        ));
    }
    for (i, c) in f.resistance.ct_polynomial.iter().enumerate() {
        check(&format!("resistance.ct_polynomial[{i}]"), *c, true, "")?;
    }
    let step = f.sail.alpha_step_deg;
    let points = 180.0 / step;
    if (points - points.round()).abs() > 1e-9 || points < 2.0 {
        return Err(violation(
            "sail.alpha_step_deg",
            &step.to_string(),
            "must divide 180 deg into at least two steps",
        ));
    }
    let expected = points.round() as usize + 1;
    for (field, table) in [("sail.cl", &f.sail.cl), ("sail.cd", &f.sail.cd)] {
        if table.len() != expected {
            return Err(violation(
                field,
                &format!("{} values", table.len()),
                &format!("needs {expected} values (0 to 180 deg every {step} deg)"),
            ));
        }
        for (i, c) in table.iter().enumerate() {
            check(&format!("{field}[{i}]"), *c, true, "")?;
        }
    }
    for (i, c) in f.sail.cd.iter().enumerate() {
        check(
            &format!("sail.cd[{i}]"),
            *c,
            *c >= 0.0,
            "drag cannot be negative",
        )?;
    }
    if f.sail.cl[0] != 0.0 {
        return Err(violation(
            "sail.cl[0]",
            &f.sail.cl[0].to_string(),
            "lift at zero angle of attack must be 0 (Cl is odd)",
        ));
    }
    Ok(())
}

fn check(field: &str, value: f64, ok: bool, reason: &str) -> Result<(), Violation> {
    if !value.is_finite() {
        return Err(violation(
            field,
            &value.to_string(),
            "must be a finite number",
        ));
    }
    if !ok {
        return Err(violation(field, &value.to_string(), reason));
    }
    Ok(())
}

fn violation(field: &str, value: &str, reason: &str) -> Violation {
    (field.to_string(), value.to_string(), reason.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    const FUJIN: &str = include_str!("../../../../boats/fujin.toml");

    fn refuse(text: &str) -> String {
        match Boat::from_toml(text, Path::new("test.toml")) {
            Ok(_) => panic!("accepted a bad boat file"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn fujin_loads_and_has_the_papers_roll_period() {
        let boat = Boat::fujin();
        assert_eq!(boat.name, "Fujin");
        assert!(
            (boat.roll_period() - 4.56).abs() < 0.01,
            "{}",
            boat.roll_period()
        );
    }

    #[test]
    fn missing_field_is_named() {
        let text = FUJIN.replace("mass = 4410.0", "");
        let msg = refuse(&text);
        assert!(msg.contains("mass") && msg.contains("test.toml"), "{msg}");
    }

    #[test]
    fn wrong_type_is_named() {
        let msg = refuse(&FUJIN.replace("gm = 1.45", "gm = \"tall\""));
        assert!(msg.contains("gm") && msg.contains("test.toml"), "{msg}");
    }

    #[test]
    fn negative_mass_is_refused() {
        let msg = refuse(&FUJIN.replace("mass = 4410.0", "mass = -4410.0"));
        assert!(msg.contains("hull.mass") && msg.contains("-4410"), "{msg}");
    }

    #[test]
    fn zero_length_is_refused() {
        let msg = refuse(&FUJIN.replace("length = 8.80", "length = 0.0"));
        assert!(msg.contains("hull.length"), "{msg}");
    }

    #[test]
    fn non_finite_value_is_refused() {
        let msg = refuse(&FUJIN.replace("y_v = -0.535", "y_v = nan"));
        assert!(
            msg.contains("hull_coefficients.y_v") && msg.contains("finite"),
            "{msg}"
        );
    }

    #[test]
    fn unknown_field_is_named() {
        let msg = refuse(&FUJIN.replace("[hull]\n", "[hull]\nmast_height = 12.0\n"));
        assert!(msg.contains("mast_height"), "{msg}");
    }

    #[test]
    fn short_sail_table_is_refused() {
        let msg = refuse(&FUJIN.replace("cl = [0.0, 0.15,", "cl = [0.0,"));
        assert!(msg.contains("sail.cl") && msg.contains("37"), "{msg}");
    }
}
