//! `rotorsweep validate`: an engine against the rk45 reference; fails below the thresholds.

use std::fmt::Write;

use rotorsweep::engine::kind::make_engine;
use rotorsweep::jobs::validate::{validate, Thresholds};
use rotorsweep::plan::StartMode;
use rotorsweep::InputError;

use crate::cli::ValidateArgs;

pub fn run(a: ValidateArgs, out: &mut String) -> anyhow::Result<()> {
    let plan = a.run.to_plan()?;
    a.run.check_engine()?;
    let thresholds = Thresholds {
        sample: a.compare,
        min_agreement: a.min_agreement,
        max_distance: a.max_distance,
        allowed_outliers: a.allowed_outliers,
    };
    thresholds.check()?;
    if plan.axes.is_empty() {
        return Err(InputError::new(
            "validate needs a parameter --axis (it compares engines over parameter points)",
        )
        .into());
    }
    // An engine is compared from the same fresh start at each point; a flag that would
    // change that is refused rather than silently dropped.
    if plan.start != StartMode::Fresh {
        return Err(InputError::new(
            "--continuation: validate compares fresh starts at each point; omit it",
        )
        .into());
    }
    if plan.multi_start() {
        return Err(InputError::new(
            "--starts / initial-state axes: validate compares the runs from --initial at \
             each point; omit them",
        )
        .into());
    }
    let mut eng = make_engine(a.run.engine, a.run.adapter.as_deref())?;
    let info = eng.info();
    rotorsweep::say(format_args!(
        "validating {} ({}) against rk45 on {}",
        info.name,
        info.precision,
        rotorsweep::counted(
            rotorsweep::jobs::validate::thin_plan(&plan, a.compare.max(1)).n_points(),
            "point"
        )
    ));
    let report = validate(&plan, eng.as_mut(), thresholds)?;
    write!(out, "{report}")?;
    if !report.passed() {
        anyhow::bail!("validation failed: below the thresholds above");
    }
    writeln!(out, "validation passed")?;
    Ok(())
}
