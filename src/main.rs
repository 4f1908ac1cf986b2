//! The `sailmpc` binary: parses the command line and hands over to `cli`.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    match cli::Cli::parse().run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if e.is::<sailmpc::flight_controller::outcome::NotComplete>() => {
            eprintln!("sailmpc: {e}");
            std::process::ExitCode::from(cli::EXIT_NOT_COMPLETE)
        }
        Err(e) => {
            eprintln!("sailmpc: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
