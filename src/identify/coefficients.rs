//! The coefficients `identify` fits: dimensionless scale factors on groups of the boat file's
//! numbers, one per physical effect. The model's structure stays (grey box); a scale of 1 is
//! the base boat. Scaling is done on the boat file's text (a TOML table), so the fitted boat
//! is written out as an ordinary boat file and the sail polar and optimal-trim table are
//! rebuilt from the scaled lift and drag exactly as for any other boat.

use std::path::Path;

use crate::model::{Boat, BoatError};

/// One scale factor and the boat-file fields it multiplies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Coefficient {
    /// Sail lift coefficient table `sail.cl`.
    SailLift,
    /// Sail drag coefficient table `sail.cd`.
    SailDrag,
    /// Residuary resistance curve `resistance.ct_polynomial`.
    Resistance,
    /// Hull side force and its roll moment (`y_*`, `k_*` of `hull_coefficients`): the keel's
    /// lift acts at one depth, so both scale together.
    HullSideForce,
    /// Hull yaw moment (`n_*` of `hull_coefficients`).
    HullYawMoment,
    /// Rudder force coefficients `rudder.c_xd, c_yd, c_kd, c_nd`.
    Rudder,
    /// Metacentric height `hull.gm` (the righting moment).
    Gm,
    /// Roll damping `damping.k_rp` and `damping.roll_still_water`.
    RollDamping,
    /// Yaw damping `damping.n_rr` and `damping.yaw_still_water`.
    YawDamping,
}

impl Coefficient {
    /// Every coefficient, in report order.
    pub const ALL: [Coefficient; 9] = [
        Coefficient::SailLift,
        Coefficient::SailDrag,
        Coefficient::Resistance,
        Coefficient::HullSideForce,
        Coefficient::HullYawMoment,
        Coefficient::Rudder,
        Coefficient::Gm,
        Coefficient::RollDamping,
        Coefficient::YawDamping,
    ];

    /// Short name used in files, flags and reports.
    pub fn slug(&self) -> &'static str {
        match self {
            Coefficient::SailLift => "sail_lift",
            Coefficient::SailDrag => "sail_drag",
            Coefficient::Resistance => "resistance",
            Coefficient::HullSideForce => "hull_side_force",
            Coefficient::HullYawMoment => "hull_yaw_moment",
            Coefficient::Rudder => "rudder",
            Coefficient::Gm => "gm",
            Coefficient::RollDamping => "roll_damping",
            Coefficient::YawDamping => "yaw_damping",
        }
    }

    /// The coefficient with this slug.
    pub fn from_slug(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.slug() == s)
    }

    /// The boat-file fields it multiplies, as (table, keys).
    pub fn fields(&self) -> (&'static str, &'static [&'static str]) {
        match self {
            Coefficient::SailLift => ("sail", &["cl"]),
            Coefficient::SailDrag => ("sail", &["cd"]),
            Coefficient::Resistance => ("resistance", &["ct_polynomial"]),
            Coefficient::HullSideForce => (
                "hull_coefficients",
                &[
                    "y_v",
                    "y_phi",
                    "y_vphiphi",
                    "y_vvphi",
                    "y_vvv",
                    "k_v",
                    "k_phi",
                    "k_vphiphi",
                    "k_vvphi",
                    "k_vvv",
                ],
            ),
            Coefficient::HullYawMoment => (
                "hull_coefficients",
                &["n_v", "n_phi", "n_vphiphi", "n_vvphi", "n_vvv"],
            ),
            Coefficient::Rudder => ("rudder", &["c_xd", "c_yd", "c_kd", "c_nd"]),
            Coefficient::Gm => ("hull", &["gm"]),
            Coefficient::RollDamping => ("damping", &["k_rp", "roll_still_water"]),
            Coefficient::YawDamping => ("damping", &["n_rr", "yaw_still_water"]),
        }
    }
}

/// A value for each coefficient (1 = the base boat).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scales(pub [f64; 9]);

impl Default for Scales {
    fn default() -> Self {
        Scales([1.0; 9])
    }
}

impl Scales {
    /// The scale of `c`.
    pub fn get(&self, c: Coefficient) -> f64 {
        self.0[c as usize]
    }

    /// Sets the scale of `c`.
    pub fn set(&mut self, c: Coefficient, v: f64) {
        self.0[c as usize] = v;
    }
}

/// Why a boat could not be scaled.
#[derive(Debug, thiserror::Error)]
pub enum ScaleError {
    /// The base text is not TOML or lacks a field a coefficient scales.
    #[error("base boat file: {0}")]
    Base(String),
    /// The scaled boat was refused by the boat-file checks.
    #[error(transparent)]
    Boat(#[from] BoatError),
}

/// A base boat file, parsed once, that scaled boats are made from.
#[derive(Debug, Clone)]
pub struct BaseBoat {
    table: toml::Table,
    /// The base boat itself.
    pub boat: Boat,
}

impl BaseBoat {
    /// Parses a boat file's text; `path` labels errors.
    pub fn from_toml(text: &str, path: &Path) -> Result<Self, ScaleError> {
        let boat = Boat::from_toml(text, path)?;
        let table: toml::Table =
            toml::from_str(text).map_err(|e| ScaleError::Base(e.to_string()))?;
        let base = BaseBoat { table, boat };
        // Every field a coefficient scales must be there and numeric.
        base.scaled_table(&Scales::default(), "check")?;
        Ok(base)
    }

    /// The reference boat, `boats/fujin.toml` as compiled in.
    pub fn fujin() -> Self {
        const FUJIN: &str = include_str!("../../boats/fujin.toml");
        match Self::from_toml(FUJIN, Path::new("boats/fujin.toml")) {
            Ok(b) => b,
            Err(e) => panic!("the built-in Fujin boat file cannot be scaled: {e}"),
        }
    }

    fn scaled_table(&self, scales: &Scales, name: &str) -> Result<toml::Table, ScaleError> {
        let mut t = self.table.clone();
        t.insert("name".into(), toml::Value::String(name.into()));
        for c in Coefficient::ALL {
            let (section, keys) = c.fields();
            let s = scales.get(c);
            let table = t
                .get_mut(section)
                .and_then(|v| v.as_table_mut())
                .ok_or_else(|| ScaleError::Base(format!("no [{section}] table")))?;
            for key in keys {
                let v = table
                    .get_mut(*key)
                    .ok_or_else(|| ScaleError::Base(format!("no field {section}.{key}")))?;
                scale_value(v, s)
                    .ok_or_else(|| ScaleError::Base(format!("{section}.{key} is not numeric")))?;
            }
        }
        Ok(t)
    }

    /// The boat file's text with every coefficient scaled, named `name`.
    pub fn scaled_toml(&self, scales: &Scales, name: &str) -> Result<String, ScaleError> {
        let t = self.scaled_table(scales, name)?;
        toml::to_string(&t).map_err(|e| ScaleError::Base(e.to_string()))
    }

    /// The scaled boat, checked like any boat file.
    pub fn scaled(&self, scales: &Scales) -> Result<Boat, ScaleError> {
        let name = format!("{} (scaled)", self.boat.name);
        let text = self.scaled_toml(scales, &name)?;
        Ok(Boat::from_toml(&text, Path::new("scaled boat"))?)
    }
}

/// Multiplies a number or an array of numbers in place; None when it is neither.
fn scale_value(v: &mut toml::Value, s: f64) -> Option<()> {
    match v {
        toml::Value::Float(f) => {
            *f *= s;
            Some(())
        }
        toml::Value::Integer(i) => {
            *v = toml::Value::Float(*i as f64 * s);
            Some(())
        }
        toml::Value::Array(a) => a.iter_mut().try_for_each(|x| scale_value(x, s)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_scales_give_the_base_boat_and_a_scale_reaches_its_fields() {
        let base = BaseBoat::fujin();
        let same = base.scaled(&Scales::default()).expect("unit scales");
        assert_eq!(same.hull.gm, base.boat.hull.gm);
        assert_eq!(same.sail.cl, base.boat.sail.cl);
        let mut s = Scales::default();
        s.set(Coefficient::Gm, 1.3);
        s.set(Coefficient::SailLift, 0.8);
        s.set(Coefficient::YawDamping, 1.25);
        let b = base.scaled(&s).expect("scaled");
        assert!((b.hull.gm - 1.45 * 1.3).abs() < 1e-12);
        assert!((b.sail.cl[7] - 1.30 * 0.8).abs() < 1e-12);
        assert!((b.damping.yaw_still_water - 2500.0).abs() < 1e-9);
        assert_eq!(b.sail.cd, base.boat.sail.cd);
        // The optimal trim is rebuilt from the scaled polar (less lift, relatively more drag).
        assert_ne!(b.optimal_sail(1.0), base.boat.optimal_sail(1.0));
    }

    #[test]
    fn slugs_round_trip() {
        for c in Coefficient::ALL {
            assert_eq!(Coefficient::from_slug(c.slug()), Some(c));
        }
        assert_eq!(Coefficient::from_slug("keel"), None);
    }
}
