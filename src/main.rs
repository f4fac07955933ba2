//! The `rotorsweep` command: parse arguments, run, print errors with their context.

use clap::Parser;

fn main() {
    let cli = rotorsweep::cli::Cli::parse();
    if let Err(err) = rotorsweep::cli::run(cli) {
        eprintln!("rotorsweep: error: {err:#}");
        std::process::exit(rotorsweep::exit_code(&err));
    }
}
