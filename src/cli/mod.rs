//! The command line: one subcommand per job. Parsing and printing live here; the work is
//! done by the library's layers below.

mod companion;
mod controllers;
mod experiment;
mod experiment_firmware;
mod identify;
mod params;
mod physics;
mod progress;
mod scenario;
mod signing;
mod sim;
mod sim_firmware;
mod sweep;

use clap::{Parser, Subcommand};

/// The exit status of a `sim` whose mission did not complete (unattended, or at its time
/// limit): 0 is a mission complete (or a run its user ended with Ctrl-C), 1 an error, 2 a bad
/// command line.
pub const EXIT_NOT_COMPLETE: u8 = 3;

/// sailmpc: sail a boat along a waypoint mission with a sail-and-rudder MPC.
#[derive(Debug, Parser)]
#[command(name = "sailmpc", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Work with scenario files (scenarios/*.toml).
    #[command(subcommand)]
    Scenario(scenario::ScenarioCommand),
    /// Run the paper's experiments for every controller and write CSVs, SVGs and REPORT.md.
    Experiment(experiment::ExperimentArgs),
    /// List or save the parameters (ArduPilot-style names, `.parm` files).
    #[command(subcommand)]
    Params(params::ParamsCommand),
    /// Sail every controller over a matrix of wind directions, speeds and gusts on one leg;
    /// write sweep.csv, SWEEP.md and the model's polar.svg.
    Sweep(sweep::SweepArgs),
    /// Run the emulator and the companion together: the paper's mission, GCS on UDP 14550.
    #[command(
        after_help = "Exit status: 0 the mission completed (or, without --auto, you \
stopped the run with Ctrl-C); 3 the mission did not complete (--auto, or the time limit), said \
on stderr and in the summary with the item, the time and why; 1 an error. No output file \
grows past LOG_FILE_MAX_MB (--set LOG_FILE_MAX_MB=N): past it, logging stops, sailing goes on."
    )]
    Sim(sim::SimArgs),
    /// Run the companion against a flight controller (ArduPilot Rover or `sailmpc physics`).
    Companion(companion::CompanionArgs),
    /// Run the boat's physics: an ArduPilot Rover sailboat on a MAVLink endpoint, or the
    /// physics behind ArduPilot's own SITL firmware (--json).
    Physics(physics::PhysicsArgs),
    /// The old spelling of `physics`: an error naming the new one.
    #[command(hide = true)]
    Sitl {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Fit the boat file's coefficients to a log (.tlog or CSV); write the boat, a report, a figure.
    Identify(identify::IdentifyArgs),
    /// Sail the identification manoeuvre (zig-zags, sail sweeps) on the emulator; write its log.
    Manoeuvre(identify::ManoeuvreArgs),
}

impl Cli {
    /// Runs the chosen subcommand.
    pub fn run(self) -> anyhow::Result<()> {
        match self.command {
            Command::Scenario(cmd) => cmd.run(),
            Command::Experiment(args) => args.run(),
            Command::Sweep(args) => args.run(),
            Command::Params(cmd) => cmd.run(),
            Command::Physics(args) => args.run(),
            Command::Sitl { .. } => Err(renamed("sitl", "physics")),
            Command::Sim(args) => args.run(),
            Command::Companion(args) => args.run(),
            Command::Identify(args) => args.run(),
            Command::Manoeuvre(args) => args.run(),
        }
    }
}

/// The error for a command spelling that changed: names the new one.
fn renamed(old: &str, new: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "`sailmpc {old}` is now `sailmpc {new}` (same options); run `sailmpc {new} --help`"
    )
}
