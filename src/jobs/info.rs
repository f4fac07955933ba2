//! `info`: a finished (or damaged) `hits.mcap` read back for its report, and salvage of its
//! complete chunks (`--recover`).
//!
//! The file is read once, in order, with every CRC checked ([`crate::jobs::hits::scan_file`]),
//! holding one batch of points in memory at a time; [`super::reclassify`] reads it the same
//! way.

use std::path::Path;

use crate::classify::{Class, ClassCounts};
use crate::jobs::hits::{read_batches, recover, FileScan};

/// The 8 bytes every MCAP file starts with.
const MCAP_MAGIC: &[u8] = b"\x89MCAP0\r\n";

/// Map a hits file into memory (the kernel pages it in and out as it is read, so a file
/// larger than memory is read in bounded memory); anything but a regular file that starts
/// as MCAP is an input error.
pub fn read_file(path: &Path) -> anyhow::Result<memmap2::Mmap> {
    let bad = |e: String| crate::InputError::new(format!("{}: {e}", path.display()));
    let file = std::fs::File::open(path).map_err(|e| bad(e.to_string()))?;
    if !file.metadata().map_err(|e| bad(e.to_string()))?.is_file() {
        return Err(bad("not a regular file".into()).into());
    }
    // SAFETY: the map is read-only and only read as bytes; a file truncated by another
    // process meanwhile is outside what rotorsweep guards (as for any reader).
    let bytes = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| bad(e.to_string()))?;
    if !bytes.starts_with(MCAP_MAGIC) {
        return Err(crate::InputError::new(format!(
            "{}: not an MCAP file (a scan's hits.mcap starts with the MCAP magic bytes)",
            path.display()
        ))
        .into());
    }
    Ok(bytes)
}

/// What `rotorsweep info` reports about a hits file; [`std::fmt::Display`] is the report.
#[derive(Debug, Clone)]
pub struct FileInfo {
    pub path: std::path::PathBuf,
    pub size: u64,
    pub scan: FileScan,
    /// Section hits in the complete chunks.
    pub hits: u64,
    /// Points with a class (`/points` messages).
    pub points: u64,
    pub counts: ClassCounts,
}

/// Read a hits file once, every CRC checked. Returns its report and its bytes (for
/// [`recover`]); a damaged file is a report with [`FileScan::error`] set, not an error.
pub fn file_info(path: &Path) -> anyhow::Result<(FileInfo, memmap2::Mmap)> {
    let bytes = read_file(path)?;
    let mut hits = 0u64;
    let mut points = 0u64;
    let mut counts = ClassCounts::default();
    let scan = read_batches(
        &bytes,
        |b| {
            hits += b.states.len() as u64;
            Ok(())
        },
        |_, codes| {
            points += codes.len() as u64;
            codes.iter().for_each(|&c| counts.add(Class::from_code(c)));
            Ok(())
        },
    );
    let info = FileInfo {
        path: path.to_path_buf(),
        size: bytes.len() as u64,
        scan,
        hits,
        points,
        counts,
    };
    Ok((info, bytes))
}

/// Salvage the complete chunks of `input`'s `bytes` into a new file `out`; returns the hit
/// messages kept. Refuses to write onto the input, and onto an existing file unless
/// `force`; the file appears only once complete (`.partial`, then renamed).
pub fn recover_into(input: &Path, bytes: &[u8], out: &Path, force: bool) -> anyhow::Result<u64> {
    let same = match (input.canonicalize(), out.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same {
        return Err(crate::InputError::new(format!(
            "--recover {}: is the input file; write the salvage to a new file",
            out.display()
        ))
        .into());
    }
    if std::fs::symlink_metadata(out).is_ok() {
        if !force {
            return Err(crate::InputError::new(format!(
                "--recover {}: exists (pass --force to replace it)",
                out.display()
            ))
            .into());
        }
        // --force replaces an MCAP file only, never another kind of output.
        if !crate::outputs::starts_with_magic(out, MCAP_MAGIC) {
            return Err(crate::InputError::new(format!(
                "--recover {}: exists and is not an MCAP file; --force replaces only a hits \
                 file",
                out.display()
            ))
            .into());
        }
    }
    let name = out
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("recovered.mcap");
    let partial = out.with_file_name(crate::outputs::partial(name));
    let kept = recover(bytes, &partial)?.1;
    std::fs::rename(&partial, out)?;
    Ok(kept)
}

impl FileInfo {
    /// Points the file should hold: its run's (a scan's or shard's), else its plan's.
    pub fn expected_points(&self) -> Option<u64> {
        self.scan.expected_points()
    }

    /// Undamaged and holding every point it should.
    pub fn complete(&self) -> bool {
        self.scan.error.is_none() && self.expected_points() == Some(self.points)
    }
}

impl std::fmt::Display for FileInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let fs = &self.scan;
        writeln!(
            f,
            "file:        {} ({} bytes)",
            self.path.display(),
            self.size
        )?;
        match &fs.plan {
            Some(p) => {
                let axes: Vec<String> = p
                    .axes
                    .iter()
                    .chain(&p.state_axes)
                    .map(|a| a.to_string())
                    .collect();
                let runs = match p.n_runs() == p.n_points() {
                    true => String::new(),
                    false => format!(
                        " ({}, {} a point)",
                        crate::counted(p.n_runs(), "run"),
                        crate::counted(p.n_starts(), "start")
                    ),
                };
                writeln!(
                    f,
                    "plan:        {}{runs}, axes {}, {} start, transient {}, record {}",
                    crate::counted(p.n_points(), "point"),
                    axes.join(" "),
                    p.start.label(),
                    p.numerics.transient,
                    p.numerics.record
                )?;
            }
            None => writeln!(f, "plan:        (missing)")?,
        }
        for (k, v) in &fs.run {
            writeln!(f, "run.{k:<8} {v}")?;
        }
        for (topic, (schema, enc, n)) in &fs.channels {
            writeln!(f, "channel:     {topic}  {schema} ({enc}), {n} messages")?;
        }
        writeln!(
            f,
            "hits:        {} in {} messages, {} bytes of state each",
            self.hits,
            fs.hit_messages,
            if fs.f64_states { 64 } else { 32 }
        )?;
        writeln!(
            f,
            "classified:  {} ({})",
            crate::counted(self.points, "point"),
            self.counts
        )?;
        if fs.compressed_bytes > 0 {
            writeln!(
                f,
                "chunks:      {} ({}), {} -> {} bytes, ratio {:.2}",
                fs.chunks,
                fs.compression,
                fs.uncompressed_bytes,
                fs.compressed_bytes,
                fs.uncompressed_bytes as f64 / fs.compressed_bytes as f64
            )?;
        }
        let expected = self.expected_points();
        let of = expected.map_or("?".to_string(), |n| n.to_string());
        match &fs.error {
            None if expected == Some(self.points) => writeln!(
                f,
                "integrity:   complete: all {} points; chunk, data and summary CRCs valid",
                self.points
            ),
            None => writeln!(
                f,
                "integrity:   INCOMPLETE: {} of {of} points; the CRCs of what is there are valid",
                self.points
            ),
            Some(e) => writeln!(
                f,
                "integrity:   DAMAGED: {} of {of} points readable; {e}",
                self.points
            ),
        }
    }
}
