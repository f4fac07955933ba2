//! The `rotorsweep` command: parse arguments, run the subcommand, print its report and any
//! error once, with its context, and exit with its code (2 for bad input, 130 for an
//! interrupted scan).
//!
//! The command line lives here, in the binary: `cli` (clap types, the config file) and
//! `commands` (one file per subcommand). The library knows nothing of clap.
//!
//! Like ripgrep, a closed stdout (`| head -1`) ends the program quietly: the report is
//! printed after every output file is finished, and a broken pipe then exits 0. Other write
//! errors are reported, never a panic.

use std::io::Write;

use clap::{CommandFactory, FromArgMatches};

mod cli;
mod commands;

fn main() {
    private_runtime_dir();
    let matches = cli::Cli::command().get_matches();
    let cli = cli::Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    let mut out = String::new();
    let result = commands::run(cli, Some(&matches), &mut out);
    let printed = {
        let mut stdout = std::io::stdout().lock();
        stdout
            .write_all(out.as_bytes())
            .and_then(|()| stdout.flush())
    };
    let code = match &result {
        Ok(()) => 0,
        Err(err) => {
            rotorsweep::say(format_args!("error: {}", once(err)));
            rotorsweep::exit_code(err)
        }
    };
    if let Err(e) = printed {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            rotorsweep::say(format_args!("error: writing to stdout: {e}"));
            std::process::exit(if code == 0 { 1 } else { code });
        }
    }
    std::process::exit(code);
}

/// An error and its causes as one line, each said once: a cause whose text the message so
/// far already contains (an error that prints its source) is not repeated.
fn once(err: &anyhow::Error) -> String {
    let mut msg = String::new();
    for cause in err.chain() {
        let c = cause.to_string();
        if !msg.contains(&c) {
            if !msg.is_empty() {
                msg.push_str(": ");
            }
            msg.push_str(&c);
        }
    }
    msg
}

/// Mesa's Vulkan drivers complain on stderr when `XDG_RUNTIME_DIR` is unset; give them a
/// private one (mode 0700, per user) instead, before any thread starts.
fn private_runtime_dir() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    if std::env::var_os("XDG_RUNTIME_DIR").is_some() {
        return;
    }
    let uid = std::fs::metadata("/proc/self")
        .map(|m| m.uid())
        .unwrap_or(0);
    let dir = std::env::temp_dir().join(format!("rotorsweep-runtime-{uid}"));
    let fresh = std::fs::create_dir(&dir).is_ok();
    let ok = std::fs::symlink_metadata(&dir)
        .is_ok_and(|m| m.is_dir() && m.uid() == uid && (fresh || m.mode() & 0o077 == 0));
    if ok && std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).is_ok() {
        // SAFETY: called first thing in main, before any other thread exists.
        unsafe { std::env::set_var("XDG_RUNTIME_DIR", &dir) };
    }
}
