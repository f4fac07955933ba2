//! The `rotorsweep` command: parse arguments, run, print errors with their context.

use clap::{CommandFactory, FromArgMatches};

fn main() {
    let matches = rotorsweep::cli::Cli::command().get_matches();
    let cli = rotorsweep::cli::Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    if let Err(err) = rotorsweep::cli::run(cli, Some(&matches)) {
        eprintln!("rotorsweep: error: {err:#}");
        std::process::exit(rotorsweep::exit_code(&err));
    }
}
