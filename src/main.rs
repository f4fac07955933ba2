//! The `rotorsweep` command: parse arguments, run the subcommand, print an error once with
//! its context and exit with its code (2 for bad input, 130 for an interrupted scan).
//!
//! The command line lives here, in the binary: `cli` (clap types, the config file) and
//! `commands` (one file per subcommand). The library knows nothing of clap.

use clap::{CommandFactory, FromArgMatches};

mod cli;
mod commands;

fn main() {
    let matches = cli::Cli::command().get_matches();
    let cli = cli::Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    if let Err(err) = commands::run(cli, Some(&matches)) {
        eprintln!("rotorsweep: error: {err:#}");
        std::process::exit(rotorsweep::exit_code(&err));
    }
}
