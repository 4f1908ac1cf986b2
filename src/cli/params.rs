//! Parameter options shared by the commands (`--params FILE.parm`, `--set NAME=VALUE`), and
//! `sailmpc params list | save FILE`.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Subcommand};

use std::io::Write;

use sailmpc::params::{parm_file, ParamStore};

/// Where a command's parameters come from: defaults, then files, then single assignments.
#[derive(Debug, Args, Default)]
pub struct ParamArgs {
    /// Load parameters from a `.parm` file (ArduPilot/MAVProxy format); repeatable.
    #[arg(long = "params", value_name = "FILE")]
    files: Vec<PathBuf>,
    /// Set one parameter, e.g. `--set MPC_QY_ROLL=4`; repeatable, applied after the files.
    #[arg(long = "set", value_name = "NAME=VALUE")]
    assignments: Vec<String>,
}

impl ParamArgs {
    /// The defaults with the files and assignments applied; any bad line or value is an error
    /// naming it, and nothing is half applied.
    pub fn store(&self) -> anyhow::Result<ParamStore> {
        self.store_over(sailmpc::default_params())
    }

    /// As `store`, on top of the defaults with `scenario`'s `[params]` (the files and
    /// assignments still win).
    pub fn store_for(&self, scenario: &sailmpc::scenario::Scenario) -> anyhow::Result<ParamStore> {
        self.store_over(scenario.params_over(&sailmpc::default_params()))
    }

    /// `sailmpc sim`'s flight controller: the program's parameters and ArduPilot's output and
    /// ground-station ones, with the files and assignments applied, sailing with the
    /// ArduPilot-style controller (CTRL_TYPE 3) whatever CTRL_TYPE says for the companion.
    pub fn flight_controller_store(&self) -> anyhow::Result<ParamStore> {
        let mut store = self.store_over(sailmpc::flight_controller_params())?;
        store
            .set(sailmpc::control::CTRL_TYPE.name, 3.0)
            .map_err(|e| anyhow::anyhow!("CTRL_TYPE 3: {e}"))?;
        Ok(store)
    }

    fn store_over(&self, mut store: ParamStore) -> anyhow::Result<ParamStore> {
        for file in &self.files {
            let entries = parm_file::load(file)?;
            parm_file::apply(&mut store, &entries)
                .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
        }
        store
            .apply_assignments(&self.assignments)
            .map_err(|e| anyhow::anyhow!("--set {e}"))?;
        Ok(store)
    }
}

/// Parameter subcommands.
#[derive(Debug, Subcommand)]
pub enum ParamsCommand {
    /// Print every parameter: name, value, unit, range and description.
    List {
        /// The parameters of `sailmpc sim`'s flight controller instead of the companion's.
        #[arg(long)]
        flight_controller: bool,
        #[command(flatten)]
        params: ParamArgs,
    },
    /// Write every parameter to a `.parm` file.
    Save {
        /// The file to write.
        file: PathBuf,
        #[command(flatten)]
        params: ParamArgs,
    },
}

impl ParamsCommand {
    /// Runs the subcommand.
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            ParamsCommand::List {
                flight_controller,
                params,
            } => {
                let store = if flight_controller {
                    params.flight_controller_store()?
                } else {
                    params.store()?
                };
                let mut text = format!(
                    "{:<16} {:>10} {:<5} {:>18}  description\n",
                    "name", "value", "unit", "range"
                );
                for (def, value) in store.iter() {
                    let range = format!("{}..{}", def.min, def.max);
                    text.push_str(&format!(
                        "{:<16} {:>10} {:<5} {:>18}  {}\n",
                        def.name, value, def.unit, range, def.description
                    ));
                }
                // `params list | head` closes the pipe early: that is the reader's choice, not an error.
                match std::io::stdout().lock().write_all(text.as_bytes()) {
                    Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
                    r => r.context("writing to stdout"),
                }
            }
            ParamsCommand::Save { file, params } => {
                let store = params.store()?;
                parm_file::save(&file, &store)
                    .with_context(|| format!("writing {}", file.display()))?;
                println!("{} parameters -> {}", store.len(), file.display());
                Ok(())
            }
        }
    }
}
