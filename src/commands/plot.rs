//! `rotorsweep plot DIR`: a scan directory's figures again, from its files.

use std::fmt::Write;

use rotorsweep::jobs::plot::PlotOptions;
use rotorsweep::jobs::scandir::ScanDir;
use rotorsweep::lock::DirLock;
use rotorsweep::plan::parse_pair;
use rotorsweep::InputError;

use crate::cli::PlotArgs;

pub fn run(a: PlotArgs, out: &mut String) -> anyhow::Result<()> {
    let mut opts = PlotOptions {
        ranges: a
            .zoom
            .iter()
            .map(|r| parse_named_range(r))
            .collect::<Result<_, _>>()?,
        look: a.figure.look()?,
        metrics: a.metric.clone(),
        ..a.draw.options()?
    };
    let scan = ScanDir::open(&a.dir, "plot", a.scope.scope())?;
    if opts.stability_class.is_some() && !scan.plan.multi_start() {
        return Err(InputError::new(format!(
            "--stability-class: only for a multi-start scan (--starts or initial-state \
             axes); {} has one start a point",
            a.dir.display()
        ))
        .into());
    }
    rotorsweep::jobs::plot::check_metrics(&a.dir, &scan.plan, &opts.metrics)?;
    let _lock = DirLock::acquire(&a.dir, "plot")?;
    // Validated above; the other directory is made ready only now.
    let (to, _out_lock) = match &a.out {
        Some(o) => {
            let inputs = [a.dir.as_path()];
            let lock = rotorsweep::jobs::scandir::prepare_out_dir(o, a.force, "plot", &inputs)?;
            (o.as_path(), Some(lock))
        }
        None => (a.dir.as_path(), None),
    };
    if let Some(label) = scan.coverage.label() {
        writeln!(out, "{label}: the other points are left blank")?;
        opts.look.coverage = Some(scan.coverage);
    }
    let written = rotorsweep::jobs::plot::plot_into(&a.dir, to, &opts)?;
    if let Some(why) = rotorsweep::jobs::plot::nothing_to_draw(&scan.plan) {
        writeln!(out, "no figure: {why}")?;
    }
    for f in written {
        writeln!(out, "wrote {}", f.display())?;
    }
    Ok(())
}

/// `[NAME=]START:STOP` for `--zoom` (no name: the first axis).
fn parse_named_range(text: &str) -> Result<(String, f64, f64), InputError> {
    let (name, range) = match text.split_once('=') {
        Some((n, r)) => (n.trim().to_string(), r),
        None => (String::new(), text),
    };
    let (a, b) = parse_range(range).map_err(|_| {
        InputError::new(format!(
            "--zoom '{text}': expected START:STOP or NAME=START:STOP with START < STOP"
        ))
    })?;
    Ok((name, a, b))
}

/// `START:STOP` for `--zoom`.
fn parse_range(text: &str) -> Result<(f64, f64), InputError> {
    let bad = || {
        InputError::new(format!(
            "--zoom '{text}': expected START:STOP with START < STOP"
        ))
    };
    let (a, b) = parse_pair::<f64>(text, ':').ok_or_else(bad)?;
    if a.partial_cmp(&b) != Some(std::cmp::Ordering::Less) {
        return Err(bad());
    }
    Ok((a, b))
}

#[cfg(test)]
mod tests {
    #[test]
    fn range_parses_and_rejects() {
        assert_eq!(super::parse_range("0:2.5").unwrap(), (0.0, 2.5));
        for bad in ["2:1", "1:1", "a:2", "1", "nan:2"] {
            assert!(super::parse_range(bad).is_err(), "{bad}");
            assert!(
                super::parse_named_range(&format!("k={bad}")).is_err(),
                "{bad}"
            );
        }
        assert_eq!(
            super::parse_named_range("k=1:2").unwrap(),
            ("k".to_string(), 1.0, 2.0)
        );
    }
}
