//! One file per subcommand: each turns its validated arguments into calls of the library
//! and writes the report. Errors go back to `main`, which prints them once and picks the
//! exit code.

use clap::ArgMatches;

use crate::cli::{Cli, Command};

mod adapters;
mod bench;
mod export;
mod info;
mod inspect;
mod merge;
mod plot;
mod reclassify;
mod reduce;
mod scan;
mod validate;
mod view;

/// Run a parsed command line; what it has to say on stdout goes to `out`, which the caller
/// prints once the command's files are written (so a closed stdout never stops a scan or
/// its figures). `matches` (when given) tells which flags were typed, so a `--config` file
/// can fill in the others.
pub fn run(cli: Cli, matches: Option<&ArgMatches>, out: &mut String) -> anyhow::Result<()> {
    match cli.command {
        Command::Scan(a) => scan::run(a, matches.and_then(|m| m.subcommand_matches("scan")), out),
        Command::Validate(a) => validate::run(a, out),
        Command::Inspect(a) => inspect::run(a, out),
        Command::Bench(a) => bench::run(a, out),
        Command::Merge(a) => merge::run(a, out),
        Command::Plot(a) => plot::run(a, out),
        Command::Info(a) => info::run(a, out),
        Command::Reclassify(a) => reclassify::run(a, out),
        Command::Reduce(a) => reduce::run(a, out),
        Command::Export(a) => export::run(a, out),
        Command::View(a) => view::run(a, out),
        Command::Adapters => adapters::run(out),
    }
}
