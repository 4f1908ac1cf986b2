//! The command line: one subcommand per job. Parsing and printing live here; the work is
//! done by the library's layers below.

mod experiment;
mod params;
mod progress;
mod scenario;
mod sitl;

use clap::{Parser, Subcommand};

/// sailmpc: sail a boat along a waypoint mission with a sail-and-rudder MPC.
#[derive(Debug, Parser)]
#[command(name = "sailmpc", version, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Work with scenario files (sitl/*.toml).
    #[command(subcommand)]
    Scenario(scenario::ScenarioCommand),
    /// Run the paper's experiments for every controller and write CSVs, SVGs and REPORT.md.
    Experiment(experiment::ExperimentArgs),
    /// List or save the parameters (ArduPilot-style names, `.parm` files).
    #[command(subcommand)]
    Params(params::ParamsCommand),
    /// Run the boat emulator: an ArduPilot Rover sailboat on a MAVLink endpoint.
    Sitl(sitl::SitlArgs),
}

impl Cli {
    /// Runs the chosen subcommand.
    pub fn run(self) -> anyhow::Result<()> {
        match self.command {
            Command::Scenario(cmd) => cmd.run(),
            Command::Experiment(args) => args.run(),
            Command::Params(cmd) => cmd.run(),
            Command::Sitl(args) => args.run(),
        }
    }
}
