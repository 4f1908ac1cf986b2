//! The `sailmpc` binary: parses the command line and hands over to `cli`.

mod cli;

use clap::Parser;

fn main() -> std::process::ExitCode {
    match cli::Cli::parse().run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sailmpc: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
