//! One owner per output directory: an advisory lock (`flock` through `File::try_lock`) on
//! `DIR/.rotorsweep.lock`, held for the whole run by every command that writes into a
//! directory (scan, resume, merge, plot, reclassify, inspect).
//!
//! A second process gets an input error (exit 2) naming the holder's pid, start time and
//! command, before it has created or deleted anything. The kernel drops the lock when its
//! process dies, however it dies, so a lock is never stale; the file's text is: a clean exit
//! empties it, and a non-empty text found by the next owner names a run that was killed,
//! which the new owner says in a notice before taking over.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use crate::InputError;

pub use crate::outputs::LOCK;

/// Most bytes of a lock file's text read: one line of ours is under 100.
const HOLDER_LIMIT: u64 = 512;

/// The holder a lock file's text names, parsed (never echoed raw): `pid N (started T,
/// rotorsweep CMD)` as this module writes it, "a process whose record is unreadable" for
/// any other text, `None` for none (released cleanly).
fn read_holder(file: &mut File) -> Option<String> {
    let mut text = String::new();
    let _ = file.rewind();
    let _ = file.take(HOLDER_LIMIT).read_to_string(&mut text);
    let text = text.trim();
    if text.is_empty() {
        return None;
    }
    Some(parse_holder(text).unwrap_or_else(|| "a process whose record is unreadable".into()))
}

fn parse_holder(text: &str) -> Option<String> {
    let rest = text.strip_prefix("pid ")?;
    let (pid, rest) = rest.split_once(" (started ")?;
    let (started, rest) = rest.split_once(", rotorsweep ")?;
    let command = rest.strip_suffix(')')?;
    let pid: u32 = pid.parse().ok()?;
    let time_ok = started.len() <= 40
        && started
            .bytes()
            .all(|b| b.is_ascii_digit() || b"-:TZ.+".contains(&b));
    let cmd_ok = command.len() <= 20 && command.bytes().all(|b| b.is_ascii_lowercase());
    (time_ok && cmd_ok && !started.is_empty())
        .then(|| format!("pid {pid} (started {started}, rotorsweep {command})"))
}

/// A held directory lock; dropping it releases the lock and empties the file.
#[derive(Debug)]
pub struct DirLock {
    file: File,
    path: PathBuf,
}

impl DirLock {
    /// Take the lock of the existing directory `dir` for `command` (e.g. `scan`).
    pub fn acquire(dir: &Path, command: &str) -> Result<DirLock, InputError> {
        let path = dir.join(LOCK);
        let bad = |e: std::io::Error| InputError::new(format!("{}: {e}", path.display()));
        // Never through a link: a planted `.rotorsweep.lock` link is refused, not truncated.
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
            .open(&path)
            .map_err(|e| match e.raw_os_error() {
                Some(libc::ELOOP) => crate::outputs::link_refused(path.display()),
                _ => bad(e),
            })?;
        if !file.metadata().map_err(bad)?.is_file() {
            return Err(InputError::new(format!(
                "{}: is not a regular file (remove it)",
                path.display()
            )));
        }
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(InputError::new(format!(
                    "{}: in use by {}; a directory has one owner at a time (wait for it, or \
                     use another directory)",
                    dir.display(),
                    read_holder(&mut file).unwrap_or_else(|| "another process".into())
                )));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(bad(e)),
        }
        if let Some(holder) = read_holder(&mut file) {
            crate::notice(format_args!(
                "{}: taking over from {holder} (it stopped without releasing the directory)",
                dir.display(),
            ));
        }
        // The owner's first check, before it writes anything: no planted link where it will.
        crate::outputs::refuse_links(dir)?;
        let me = format!(
            "pid {} (started {}, rotorsweep {command})\n",
            std::process::id(),
            crate::meta::now_rfc3339()
        );
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| file.write_all(me.as_bytes()))
            .and_then(|()| file.sync_all())
            .map_err(bad)?;
        Ok(DirLock { file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        // Empty text = released cleanly (the kernel drops the lock itself).
        let _ = self.file.set_len(0);
    }
}

#[cfg(test)]
mod tests {
    use super::parse_holder;

    #[test]
    fn only_a_holder_record_of_ours_is_repeated() {
        let ours = "pid 42 (started 2026-12-20T19:46:42Z, rotorsweep scan)";
        assert_eq!(parse_holder(ours).as_deref(), Some(ours));
        for bad in [
            "root:x:0:0:root:/root:/bin/bash",
            "pid 42 (started <script>, rotorsweep scan)",
            "pid x (started 2026-12-20T19:46:42Z, rotorsweep scan)",
            "pid 42 (started 2026-12-20T19:46:42Z, rotorsweep rm -rf)",
        ] {
            assert_eq!(parse_holder(bad), None, "{bad}");
        }
    }
}
