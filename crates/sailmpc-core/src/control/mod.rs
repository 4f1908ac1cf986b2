//! Control: from a measured state, the wind and the heading guidance asks for, to sail and
//! rudder angles. The collaborative MPC of the paper, its "separation" baseline, an
//! offset-free variant, and the ArduPilot-style sail and rudder laws that boat owners run
//! today. All are pure code: time comes in as an argument, nothing reads a clock.

mod active_set;
mod baseline;
mod condense;
mod config;
mod discretize;
mod linearize;
pub mod motion;
mod mpc;
mod qp;

pub use active_set::ActiveSetSolver;
pub use baseline::{
    ArduPilotConfig, ArduPilotController, HeadingPid, SAILBOAT_PARAMS, SAIL_ANGLE_MAX,
    SAIL_ANGLE_MIN, SAIL_HEEL_MAX,
};
pub use condense::{HeelBound, Layout, Output, Prediction, Targets};
pub use config::{
    MpcConfig, MpcMode, MPC_DISC, MPC_HEEL_MAX, MPC_HEEL_W, MPC_PARAMS, MPC_QD_RUD, MPC_QD_SAIL,
    MPC_QY_ROLL, MPC_ROLL_REF, MPC_SLEW_RUD, MPC_SLEW_SAIL, MPC_T, MPC_TIME_MAX,
};
pub use discretize::{discretise, DiscreteModel, Discretisation};
pub use linearize::{jacobians, Jacobians};
pub use mpc::{Mpc, MpcStep, Period};
pub use qp::{solve_qp, Qp, QpLimits, QpPattern, QpSolution, QpSolver, QpStatus};

use crate::model::{Boat, Input, State, TrueWind};
use crate::params::{ParamDef, ParamStore};

/// CTRL_TYPE: which controller sails the boat.
pub const CTRL_TYPE: ParamDef = ParamDef::int(
    "CTRL_TYPE",
    0.0,
    0.0,
    3.0,
    "Controller: 0 collaborative MPC, 1 separation MPC, 2 offset-free MPC, 3 ArduPilot-style",
);
/// RUD_MAX: rudder travel either side that the controllers may use.
pub const RUD_MAX: ParamDef = ParamDef::real(
    "RUD_MAX",
    35.0,
    1.0,
    60.0,
    "deg",
    "Rudder travel either side the controllers may use (the boat's own limit still applies)",
);

/// The parameters declared here and in the controller modules.
pub const PARAMS: &[ParamDef] = &[CTRL_TYPE, RUD_MAX];

/// What a controller commands for one control period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Sail and rudder, rad, within the boat's limits.
    pub input: Input,
    /// True when the controller fell back to its baseline this period.
    pub fallback: bool,
}

/// A sail-and-rudder controller, called once per control period.
pub trait Controller: Send {
    /// Sail and rudder for the next period, to steer `heading_ref` (rad).
    fn command(&mut self, t: f64, state: &State, wind: &TrueWind, heading_ref: f64) -> Command;
    /// How many periods fell back to the baseline so far.
    fn fallback_count(&self) -> u64 {
        0
    }
}

/// The controllers a user can select (CTRL_TYPE).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControllerKind {
    /// MPC on yaw and roll, sail and rudder together (the paper's method).
    Collaborative,
    /// MPC on yaw only, sail at the maximum-thrust angle (the paper's baseline).
    Separated,
    /// Collaborative MPC with a steady-state rudder target and a yaw disturbance estimate.
    OffsetFree,
    /// ArduPilot Rover's sailboat laws: heading PID on the rudder, sail from the wind angle.
    ArduPilot,
}

impl ControllerKind {
    /// Every controller, in report order.
    pub const ALL: [ControllerKind; 4] = [
        ControllerKind::Collaborative,
        ControllerKind::Separated,
        ControllerKind::OffsetFree,
        ControllerKind::ArduPilot,
    ];

    /// A short machine name (files, flags).
    pub fn slug(&self) -> &'static str {
        match self {
            ControllerKind::Collaborative => "collaborative",
            ControllerKind::Separated => "separated",
            ControllerKind::OffsetFree => "offset-free",
            ControllerKind::ArduPilot => "ardupilot",
        }
    }

    /// A human name (reports, plots).
    pub fn label(&self) -> &'static str {
        match self {
            ControllerKind::Collaborative => "collaborative MPC",
            ControllerKind::Separated => "separation MPC",
            ControllerKind::OffsetFree => "offset-free MPC",
            ControllerKind::ArduPilot => "ArduPilot-style",
        }
    }

    /// The kind with this slug.
    pub fn from_slug(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.slug() == s)
    }

    /// The kind CTRL_TYPE selects in `params`.
    pub fn from_params(params: &ParamStore) -> Self {
        let code = params.read(&CTRL_TYPE) as u8;
        Self::ALL
            .into_iter()
            .find(|k| k.code() == code)
            .unwrap_or(ControllerKind::Collaborative)
    }

    /// The CTRL_TYPE parameter value of this kind.
    pub fn code(&self) -> u8 {
        match self {
            ControllerKind::Collaborative => 0,
            ControllerKind::Separated => 1,
            ControllerKind::OffsetFree => 2,
            ControllerKind::ArduPilot => 3,
        }
    }

    /// Builds the controller for `boat` with the settings in `params`.
    pub fn build(&self, boat: &Boat, params: &ParamStore) -> Box<dyn Controller> {
        let mpc = |mode| {
            Box::new(Mpc::new(boat.clone(), MpcConfig::from_params(params, mode)))
                as Box<dyn Controller>
        };
        match self {
            ControllerKind::Collaborative => mpc(MpcMode::Collaborative),
            ControllerKind::Separated => mpc(MpcMode::Separated),
            ControllerKind::OffsetFree => mpc(MpcMode::OffsetFree),
            ControllerKind::ArduPilot => Box::new(ArduPilotController::new(
                boat.clone(),
                ArduPilotConfig::from_params(params),
            )),
        }
    }
}
