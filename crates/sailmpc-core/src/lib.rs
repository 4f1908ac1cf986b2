//! sailmpc's core: the boat model, the guidance, the controllers, the parameter tables and
//! the scenarios. Pure functions of their inputs (time is an argument) and no I/O beyond
//! reading boat and scenario files: no sockets, no MAVLink, no async runtime (this crate does
//! not depend on them, so the compiler keeps it so). The `sailmpc` crate builds the emulator,
//! the flight controller, the companion and the experiments on top.
//!
//! Layers, top to bottom (each depends only on those below it): `scenario` (scenario files
//! and the in-process simulation loop), `guidance` (LOS, waypoints, tacking), `control` (MPC
//! and baselines), `params` (parameter tables and `.parm` files), `model` (the 4-DOF boat,
//! docs/model.md).

pub mod control;
pub mod guidance;
pub mod model;
pub mod params;
pub mod scenario;

/// The core's parameter tables (controllers and guidance), in the order they are served. The
/// program's whole table (`sailmpc::param_tables`) adds the flight controller's and the
/// companion's around them.
pub fn core_param_tables() -> Vec<&'static [params::ParamDef]> {
    vec![
        control::PARAMS,
        control::MPC_PARAMS,
        control::SAILBOAT_PARAMS,
        guidance::GUIDANCE_PARAMS,
        guidance::NAVIGATOR_PARAMS,
        guidance::SAILING_PARAMS,
    ]
}

/// A store of the core's parameters at their defaults: what a scenario's `[params]` may set.
pub fn core_params() -> params::ParamStore {
    match params::ParamStore::new(&core_param_tables()) {
        Ok(store) => store,
        // The tables are constants checked by a test; a bad one is a build bug.
        Err(e) => panic!("the core parameter tables are inconsistent: {e}"),
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_core_tables_join() {
        assert!(super::core_params().len() >= 10);
    }
}
