//! sailmpc: a MAVLink sailing companion with line-of-sight guidance and a model-predictive
//! controller that sets sail and rudder together, its flight controller and boat emulator for
//! the laptop, and the experiments.
//!
//! Two crates. `sailmpc-core` (crates/sailmpc-core: model, params, control, guidance,
//! scenario) is free of I/O and depends on neither tokio nor mavlink; it is re-exported here
//! under the same paths. This crate adds, top to bottom (each depends only on those below
//! it): `sweep` (every controller on a matrix of winds, and on mismatched boats), `identify`
//! (fit a boat file to a log), `experiment` (the paper's runs and report); on board,
//! `flight_controller` (ArduPilot Rover's role) and `companion` (component 191 behind it),
//! which neither import the other, and `physics` (the physics' MAVLink face) beside them; below
//! them `vehicle_link` (a MAVLink link to a vehicle and the view folded from it) and
//! `autopilot` (modes, mission execution, failsafe rules); then `protocol` (MAVLink
//! microservices as state machines, and the conventions the emulator, the flight controller
//! and the companion share), `link` (endpoints, framing, signing), `plot` (SVG figures).
//! `tests/layers.rs` checks the directions.

pub mod autopilot;
pub mod companion;
pub mod experiment;
pub mod firmware;
pub mod flight_controller;
pub mod identify;
pub mod link;
pub mod physics;
pub mod plot;
pub mod protocol;
pub mod sweep;
pub mod vehicle_link;

// The core crate's modules, at the paths the rest of the program has always used them by.
pub use sailmpc_core::{control, guidance, model, params, scenario};

/// Every parameter table of the program, in the order the parameters are served.
pub fn param_tables() -> Vec<&'static [params::ParamDef]> {
    let mut tables = vec![flight_controller::run::COMPANION_PARAMS];
    tables.extend(sailmpc_core::core_param_tables());
    tables.extend([
        autopilot::AUTOPILOT_PARAMS,
        flight_controller::resume::RESUME_PARAMS,
        autopilot::failsafe::FAILSAFE_PARAMS,
        vehicle_link::VEHICLE_LINK_PARAMS,
        link::capped::LOG_PARAMS,
    ]);
    tables
}

/// The parameters of `sailmpc sim`'s flight controller: the program's, and the output and
/// ground-station parameters ArduPilot has (SERVOn_FUNCTION, SYSID_MYGCS), at their defaults.
pub fn flight_controller_params() -> params::ParamStore {
    let mut tables = param_tables();
    tables.push(protocol::outputs::OUTPUT_PARAMS);
    match params::ParamStore::new(&tables) {
        Ok(store) => store,
        Err(e) => panic!("the parameter tables are inconsistent: {e}"),
    }
}

/// A parameter store with every parameter at its default.
pub fn default_params() -> params::ParamStore {
    match params::ParamStore::new(&param_tables()) {
        Ok(store) => store,
        // The tables are constants checked by a test; a bad one is a build bug.
        Err(e) => panic!("the parameter tables are inconsistent: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_table_joins_and_every_parameter_is_documented() {
        let store = default_params();
        assert!(store.len() >= 20);
        for (def, value) in store.iter() {
            assert_eq!(value, def.default);
            assert!(
                !def.description.is_empty(),
                "{} has no description",
                def.name
            );
        }
    }

    #[test]
    fn parameter_defaults_are_the_papers_settings() {
        let mut store = default_params();
        // The departures by default: heel is a soft bound at 12 deg instead of a roll weight
        // (whose reference, if weighed, is the capped max-thrust heel), and the sail's moves
        // are weighed (MPC_QD_SAIL = 3).
        for mode in [
            control::MpcMode::Collaborative,
            control::MpcMode::Separated,
            control::MpcMode::OffsetFree,
        ] {
            let ours = control::MpcConfig::from_params(&store, mode);
            assert_eq!(ours.roll_ref_cap, Some(15f64.to_radians()));
            assert_eq!(ours.q_roll, 0.0);
            let bound = ours.heel_bound.expect("a heel bound");
            assert!((bound.max.to_degrees() - 12.0).abs() < 1e-9);
            assert_eq!(ours.qd_sail, 3.0);
            assert_eq!(
                control::MpcConfig {
                    roll_ref_cap: None,
                    q_roll: 2.0,
                    heel_bound: None,
                    qd_sail: 0.0,
                    ..ours
                },
                control::MpcConfig::paper(mode)
            );
        }
        // The paper's form, as the experiments' scenarios set it.
        store
            .apply_assignments(&[
                "MPC_ROLL_REF=0".into(),
                "MPC_QY_ROLL=2".into(),
                "MPC_HEEL_MAX=0".into(),
                "MPC_QD_SAIL=0".into(),
                "MPC_QD_RUD=0".into(),
            ])
            .expect("the paper's MPC settings");
        for mode in [
            control::MpcMode::Collaborative,
            control::MpcMode::Separated,
            control::MpcMode::OffsetFree,
        ] {
            assert_eq!(
                control::MpcConfig::from_params(&store, mode),
                control::MpcConfig::paper(mode)
            );
        }
        assert_eq!(
            control::ArduPilotConfig::from_params(&store),
            control::ArduPilotConfig::default()
        );
        assert_eq!(
            guidance::GuidanceConfig::from_params(&store),
            guidance::GuidanceConfig::default()
        );
        assert_eq!(
            control::ControllerKind::from_params(&store),
            control::ControllerKind::Collaborative
        );
    }

    #[test]
    fn assignments_apply_all_or_nothing() {
        let mut store = default_params();
        let err = store
            .apply_assignments(&["MPC_QY_ROLL=4".into(), "MPC_N=100".into()])
            .unwrap_err();
        assert!(err.contains("MPC_N") && err.contains("100"), "{err}");
        assert_eq!(store.get("MPC_QY_ROLL"), Some(0.0), "nothing applied");
        store
            .apply_assignments(&["MPC_QY_ROLL=4".into()])
            .expect("valid");
        assert_eq!(store.get("MPC_QY_ROLL"), Some(4.0));
        assert!(store.apply_assignments(&["MPC_QY_ROLL".into()]).is_err());
        assert!(store
            .apply_assignments(&["NO_SUCH=1".into()])
            .unwrap_err()
            .contains("NO_SUCH"));
    }
}
