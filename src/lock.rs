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
use std::path::{Path, PathBuf};

use crate::InputError;

/// The lock file's name in a directory.
pub const LOCK: &str = ".rotorsweep.lock";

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
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(bad)?;
        let mut holder = String::new();
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                file.read_to_string(&mut holder).ok();
                let holder = holder.trim();
                return Err(InputError::new(format!(
                    "{}: in use by {}; a directory has one owner at a time (wait for it, or \
                     use another directory)",
                    dir.display(),
                    if holder.is_empty() {
                        "another process"
                    } else {
                        holder
                    }
                )));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(bad(e)),
        }
        file.read_to_string(&mut holder).map_err(bad)?;
        if !holder.trim().is_empty() {
            crate::notice(format_args!(
                "{}: taking over from {} (it stopped without releasing the directory)",
                dir.display(),
                holder.trim()
            ));
        }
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
