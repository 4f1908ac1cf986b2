//! The emulator's own parameters (ArduPilot SITL's `SIM_` prefix), served over the parameter
//! protocol and loadable from `.parm` files: servo slew limits and sensor noise levels; and
//! the few ArduPilot parameters the emulator obeys as ArduPilot does: the SERVOn_FUNCTION of
//! its outputs (stock sailboat: SERVO1 GroundSteering, SERVO3 Throttle, SERVO4 MainSail) and
//! SYSID_MYGCS, the one system RC_CHANNELS_OVERRIDE is taken from (those are the flight
//! controller's, in [`crate::protocol::outputs`]).

use crate::protocol::params::{ParamDef, ParamKind, ParamStore};

use super::sensors::Noise;
use crate::protocol::outputs::OUTPUT_PARAMS;

/// Rudder servo slew limit.
pub const RUD_SLEW: &str = "SIM_RUD_SLEW";
/// Mainsail servo slew limit.
pub const SAIL_SLEW: &str = "SIM_SAIL_SLEW";
/// Roll/pitch noise.
pub const ATT_NOISE: &str = "SIM_ATT_NOISE";
/// Heading noise.
pub const HDG_NOISE: &str = "SIM_HDG_NOISE";
/// GPS position noise.
pub const GPS_NOISE: &str = "SIM_GPS_NOISE";
/// Wind speed noise.
pub const WSPD_NOISE: &str = "SIM_WSPD_NOISE";
/// Wind direction noise.
pub const WDIR_NOISE: &str = "SIM_WDIR_NOISE";

const fn real(
    name: &'static str,
    default: f32,
    max: f32,
    unit: &'static str,
    description: &'static str,
) -> ParamDef {
    ParamDef {
        name,
        default,
        min: 0.0,
        max,
        unit,
        description,
        kind: ParamKind::Real32,
    }
}

/// The table. Slew defaults are 0 (instant) so a run matches the in-process experiments.
pub const PARAMS: &[ParamDef] = &[
    real(
        RUD_SLEW,
        0.0,
        1000.0,
        "deg/s",
        "Rudder servo slew limit, 0 = instant",
    ),
    real(
        SAIL_SLEW,
        0.0,
        1000.0,
        "deg/s",
        "Mainsail servo slew limit, 0 = instant",
    ),
    real(
        ATT_NOISE,
        0.1,
        10.0,
        "deg",
        "Roll and pitch noise, standard deviation",
    ),
    real(
        HDG_NOISE,
        0.5,
        20.0,
        "deg",
        "Heading noise, standard deviation",
    ),
    real(
        GPS_NOISE,
        0.3,
        50.0,
        "m",
        "GPS horizontal position noise, standard deviation",
    ),
    real(
        WSPD_NOISE,
        0.1,
        5.0,
        "m/s",
        "Wind speed noise, standard deviation",
    ),
    real(
        WDIR_NOISE,
        2.0,
        45.0,
        "deg",
        "Wind direction noise, standard deviation",
    ),
];

/// A store holding the table at its defaults.
pub fn store() -> ParamStore {
    match ParamStore::new(&[PARAMS, OUTPUT_PARAMS]) {
        Ok(s) => s,
        // The table is a constant checked by the tests below.
        Err(e) => unreachable!("SIM parameter table is invalid: {e}"),
    }
}

/// Every noise level set to zero.
pub fn silence(store: &mut ParamStore) {
    for name in [ATT_NOISE, HDG_NOISE, GPS_NOISE, WSPD_NOISE, WDIR_NOISE] {
        // 0 is inside every range of the table.
        let _ = store.set(name, 0.0);
    }
}

/// The noise levels the store holds, in SI units.
pub fn noise(store: &ParamStore) -> Noise {
    let get = |name| f64::from(store.get(name).unwrap_or(0.0));
    Noise {
        attitude: get(ATT_NOISE).to_radians(),
        heading: get(HDG_NOISE).to_radians(),
        position: get(GPS_NOISE),
        wind_speed: get(WSPD_NOISE),
        wind_direction: get(WDIR_NOISE).to_radians(),
    }
}

/// The slew limits (rudder, sail), rad/s.
pub fn slew(store: &ParamStore) -> (f64, f64) {
    let get = |name| f64::from(store.get(name).unwrap_or(0.0)).to_radians();
    (get(RUD_SLEW), get(SAIL_SLEW))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_valid_and_silence_zeroes_the_noise() {
        let mut s = store();
        assert!(noise(&s).heading > 0.0);
        assert_eq!(slew(&s), (0.0, 0.0));
        silence(&mut s);
        assert_eq!(noise(&s), Noise::default());
        let f = crate::protocol::outputs::servo_functions(&s);
        assert_eq!(&f[..5], &[26, 0, 70, 89, 0], "the stock sailboat's outputs");
        assert_eq!(crate::protocol::outputs::sysid_mygcs(&s), 255);
    }

    #[test]
    fn the_shipped_parm_file_holds_the_defaults() {
        let text = include_str!("../../params/physics.parm");
        let entries = crate::protocol::parm_file::parse(text).expect("parses");
        assert_eq!(entries.len(), PARAMS.len() + OUTPUT_PARAMS.len());
        for e in entries {
            let def = PARAMS
                .iter()
                .chain(OUTPUT_PARAMS)
                .find(|d| d.name == e.name)
                .expect("known name");
            assert_eq!(def.default, e.value, "{}", e.name);
        }
    }
}
