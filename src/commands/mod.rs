//! One file per subcommand: each turns its validated arguments into calls of the library
//! and prints the report. Errors go back to `main`, which prints them once and picks the
//! exit code.

use clap::ArgMatches;

use crate::cli::{Cli, Command};

mod adapters;
mod bench;
mod info;
mod inspect;
mod merge;
mod plot;
mod reclassify;
mod scan;
mod validate;

/// Run a parsed command line. `matches` (when given) tells which flags were typed, so a
/// `--config` file can fill in the others.
pub fn run(cli: Cli, matches: Option<&ArgMatches>) -> anyhow::Result<()> {
    match cli.command {
        Command::Scan(a) => scan::run(a, matches.and_then(|m| m.subcommand_matches("scan"))),
        Command::Validate(a) => validate::run(a),
        Command::Inspect(a) => inspect::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Merge(a) => merge::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Info(a) => info::run(a),
        Command::Reclassify(a) => reclassify::run(a),
        Command::Adapters => adapters::run(),
    }
}
