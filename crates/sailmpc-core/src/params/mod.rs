//! Parameters, ArduPilot style: each module declares its own (`pub const PARAMS: &[ParamDef]`,
//! beside the code that uses them, with unit, range and a one-line description); a
//! [`ParamStore`] joins the tables and refuses out-of-range values instead of clamping them.
//! Nothing here knows MAVLink: the protocol layer serves a store, the experiment runner and the
//! companion read their settings from one, and `parm_file` loads and saves `.parm` files.

pub mod parm_file;

use std::collections::HashMap;

use thiserror::Error;

/// Longest parameter name the 16-byte `param_id` holds.
pub const NAME_MAX: usize = 16;

/// Largest integer magnitude an f32 holds exactly.
const INT_EXACT: f32 = 16_777_216.0;

/// An f32 value as the f64 its shortest decimal form names, so that 0.1 reads as 0.1 and not
/// 0.100000001 (what a user typed is what the controller uses).
pub fn widen(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(f64::from(v))
}

/// Whether a parameter is a real number or an integer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParamKind {
    /// A real number, MAV_PARAM_TYPE_REAL32 on the wire.
    Real32,
    /// A whole number, MAV_PARAM_TYPE_INT32 (C-cast into the float field) on the wire.
    Int,
}

/// A parameter's definition: name (1-16 of A-Z, 0-9, _), default, range, unit, meaning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamDef {
    /// Name as sent in `param_id` and written to `.parm` files.
    pub name: &'static str,
    /// Value until set otherwise.
    pub default: f32,
    /// Smallest accepted value.
    pub min: f32,
    /// Largest accepted value.
    pub max: f32,
    /// Unit of the value, e.g. "m" or "deg"; empty when unitless.
    pub unit: &'static str,
    /// One line saying what the parameter does.
    pub description: &'static str,
    /// Real or integer.
    pub kind: ParamKind,
}

impl ParamDef {
    /// A real-valued parameter.
    pub const fn real(
        name: &'static str,
        default: f32,
        min: f32,
        max: f32,
        unit: &'static str,
        description: &'static str,
    ) -> Self {
        ParamDef {
            name,
            default,
            min,
            max,
            unit,
            description,
            kind: ParamKind::Real32,
        }
    }

    /// The default as f64 (see [`widen`]).
    pub fn default_value(&self) -> f64 {
        widen(self.default)
    }

    /// An integer parameter.
    pub const fn int(
        name: &'static str,
        default: f32,
        min: f32,
        max: f32,
        description: &'static str,
    ) -> Self {
        ParamDef {
            name,
            default,
            min,
            max,
            unit: "",
            description,
            kind: ParamKind::Int,
        }
    }

    /// Checks that `value` is one this parameter may take.
    pub fn check(&self, value: f32) -> Result<(), ParamError> {
        let name = self.name.to_string();
        if !value.is_finite() {
            return Err(ParamError::NotFinite { name, value });
        }
        if self.kind == ParamKind::Int && value.fract() != 0.0 {
            return Err(ParamError::NotInteger { name, value });
        }
        if value < self.min || value > self.max {
            let (min, max) = (self.min, self.max);
            return Err(ParamError::OutOfRange {
                name,
                value,
                min,
                max,
            });
        }
        Ok(())
    }

    /// Checks the definition itself: name, range and default.
    fn check_definition(&self) -> Result<(), ParamError> {
        let name = self.name.to_string();
        let name_ok = (1..=NAME_MAX).contains(&self.name.len())
            && self
                .name
                .bytes()
                .all(|b| b.is_ascii_uppercase() || b.is_ascii_digit() || b == b'_');
        if !name_ok {
            return Err(ParamError::BadName { name });
        }
        let exact =
            |v: f32| self.kind == ParamKind::Real32 || (v.fract() == 0.0 && v.abs() <= INT_EXACT);
        let range_ok = self.min.is_finite()
            && self.max.is_finite()
            && self.min <= self.max
            && exact(self.min)
            && exact(self.max);
        if !range_ok {
            let (min, max) = (self.min, self.max);
            return Err(ParamError::BadRange { name, min, max });
        }
        self.check(self.default)
            .map_err(|_| ParamError::BadDefault {
                name,
                default: self.default,
                min: self.min,
                max: self.max,
            })
    }
}

/// Why a definition or a value was refused; each names the parameter.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParamError {
    /// Two definitions share a name.
    #[error("parameter {name} is defined twice")]
    Duplicate {
        /// The name.
        name: String,
    },
    /// A name that is not 1-16 of A-Z, 0-9 and _.
    #[error("parameter name `{name}` is not 1-16 of A-Z, 0-9, _")]
    BadName {
        /// The name.
        name: String,
    },
    /// A range that is empty, not finite, or (for Int) not whole numbers within ±2^24.
    #[error("parameter {name}: bad range [{min}, {max}]")]
    BadRange {
        /// The parameter.
        name: String,
        /// Its minimum.
        min: f32,
        /// Its maximum.
        max: f32,
    },
    /// A default outside the range.
    #[error("parameter {name}: default {default} outside [{min}, {max}]")]
    BadDefault {
        /// The parameter.
        name: String,
        /// Its default.
        default: f32,
        /// Its minimum.
        min: f32,
        /// Its maximum.
        max: f32,
    },
    /// More parameters than PARAM_REQUEST_READ's i16 index can address.
    #[error("{count} parameters, more than {max} can be served")]
    TooMany {
        /// Parameters defined.
        count: usize,
        /// Most that can be served.
        max: usize,
    },
    /// No parameter has this name.
    #[error("unknown parameter {name}")]
    Unknown {
        /// The name asked for.
        name: String,
    },
    /// NaN or infinity.
    #[error("{name}: {value} is not a finite number")]
    NotFinite {
        /// The parameter.
        name: String,
        /// The value refused.
        value: f32,
    },
    /// A fraction for an integer parameter.
    #[error("{name}: {value} is not a whole number")]
    NotInteger {
        /// The parameter.
        name: String,
        /// The value refused.
        value: f32,
    },
    /// A value outside the parameter's range.
    #[error("{name}: {value} outside [{min}, {max}]")]
    OutOfRange {
        /// The parameter.
        name: String,
        /// The value refused.
        value: f32,
        /// Its minimum.
        min: f32,
        /// Its maximum.
        max: f32,
    },
}

/// The values of every defined parameter, indexed in the order the tables declare them.
#[derive(Debug, Clone)]
pub struct ParamStore {
    defs: Vec<&'static ParamDef>,
    values: Vec<f32>,
    by_name: HashMap<&'static str, usize>,
}

impl ParamStore {
    /// Joins the tables, each parameter at its default; refuses bad or duplicate definitions.
    pub fn new(tables: &[&'static [ParamDef]]) -> Result<Self, ParamError> {
        let mut store = ParamStore {
            defs: Vec::new(),
            values: Vec::new(),
            by_name: HashMap::new(),
        };
        for def in tables.iter().copied().flatten() {
            def.check_definition()?;
            if store.by_name.insert(def.name, store.defs.len()).is_some() {
                let name = def.name.to_string();
                return Err(ParamError::Duplicate { name });
            }
            store.defs.push(def);
            store.values.push(def.default);
        }
        let max = i16::MAX as usize;
        if store.defs.len() > max {
            let count = store.defs.len();
            return Err(ParamError::TooMany { count, max });
        }
        Ok(store)
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.defs.len()
    }

    /// Whether no parameter is defined.
    pub fn is_empty(&self) -> bool {
        self.defs.is_empty()
    }

    /// The value of `name`.
    pub fn get(&self, name: &str) -> Option<f32> {
        self.index_of(name).map(|index| self.values[index])
    }

    /// The definition of `name`.
    pub fn def(&self, name: &str) -> Option<&'static ParamDef> {
        self.index_of(name).map(|index| self.defs[index])
    }

    /// The index `name` has in PARAM_VALUE.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.by_name.get(name).copied()
    }

    /// The definition and value at `index`.
    pub fn by_index(&self, index: usize) -> Option<(&'static ParamDef, f32)> {
        Some((*self.defs.get(index)?, *self.values.get(index)?))
    }

    /// Checks that `name` exists and may take `value`, without setting it.
    pub fn check(&self, name: &str, value: f32) -> Result<(), ParamError> {
        let def = self.def(name).ok_or_else(|| ParamError::Unknown {
            name: name.to_string(),
        })?;
        def.check(value)
    }

    /// Sets `name` to `value` and returns the previous value; refused values change nothing.
    pub fn set(&mut self, name: &str, value: f32) -> Result<f32, ParamError> {
        let index = self.index_of(name).ok_or_else(|| ParamError::Unknown {
            name: name.to_string(),
        })?;
        self.defs[index].check(value)?;
        Ok(std::mem::replace(&mut self.values[index], value))
    }

    /// Every definition with its value, in index order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static ParamDef, f32)> + '_ {
        self.defs.iter().copied().zip(self.values.iter().copied())
    }

    /// The value of `def` as f64, or its default when this store does not hold that table.
    pub fn read(&self, def: &ParamDef) -> f64 {
        widen(self.get(def.name).unwrap_or(def.default))
    }

    /// `NAME = value` for every parameter not at its default, in index order (for reports).
    pub fn changed_from_defaults(&self) -> Vec<String> {
        self.iter()
            .filter(|(def, value)| *value != def.default)
            .map(|(def, value)| format!("{} = {value}", def.name))
            .collect()
    }

    /// The value of an angle parameter given in degrees, in radians.
    pub fn read_deg(&self, def: &ParamDef) -> f64 {
        self.read(def).to_radians()
    }

    /// Applies `NAME=VALUE` assignments (command-line overrides), all or nothing.
    pub fn apply_assignments(&mut self, assignments: &[String]) -> Result<(), String> {
        let mut trial = self.clone();
        for a in assignments {
            let (name, value) = a
                .split_once('=')
                .ok_or_else(|| format!("`{a}`: expected NAME=VALUE"))?;
            let (name, value) = (name.trim(), value.trim());
            let v: f32 = value
                .parse()
                .map_err(|_| format!("`{a}`: {value} is not a number"))?;
            trial.set(name, v).map_err(|e| e.to_string())?;
        }
        *self = trial;
        Ok(())
    }
}
