//! The `--config` TOML file: one flat table of [`RunSettings`]' and [`OutputSettings`]' keys
//! (a flag group's keys are its flags', at the same level). Merging a file and the command
//! line is generic: both are turned into TOML tables, the file's keys fill in every flag not
//! typed on the command line (`set` is the one list that concatenates: file first, so a later
//! `--set` wins), and the table is turned back into the structs. `--print-config` serialises
//! the resolved structs, so a printed config reproduces the scan (tested for every flag).

use std::path::{Path, PathBuf};

use clap::parser::ValueSource;
use clap::ArgMatches;
use serde::Serialize;

use super::settings::{ids, OutputSettings, RunSettings};
use rotorsweep::InputError;

/// Was flag `id` typed on the command line (not defaulted)?
pub fn explicit(m: Option<&ArgMatches>, id: &str) -> bool {
    m.is_some_and(|m| {
        m.try_get_raw(id).is_ok() && m.value_source(id) == Some(ValueSource::CommandLine)
    })
}

/// The 1-based line of `text` that sets `key`, for error messages.
fn line_of(text: &str, key: &str) -> Option<usize> {
    text.lines()
        .position(|l| {
            let l = l.trim_start();
            l.strip_prefix(key)
                .is_some_and(|rest| rest.trim_start().starts_with('=') || rest.starts_with(']'))
                || l.starts_with('[') && l[1..].trim_start().starts_with(key)
        })
        .map(|i| i + 1)
}

/// A config file read and checked: its keys split between the two settings structs.
pub struct ConfigFile {
    path: PathBuf,
    text: String,
    run: toml::Table,
    output: toml::Table,
}

/// Most bytes of a config file: a real one is a few hundred.
const CONFIG_LIMIT: u64 = 1 << 20;

impl ConfigFile {
    /// Read and parse `path`; a syntax error, an unknown key or a value of the wrong type is
    /// an input error naming the file and the line.
    pub fn load(path: &Path) -> Result<ConfigFile, InputError> {
        let text = rotorsweep::outputs::read_bounded_text(path, CONFIG_LIMIT, "--config")?;
        Self::from_text(path, text)
    }

    /// [`ConfigFile::load`] of `text`, as read from `path`.
    pub fn from_text(path: &Path, text: String) -> Result<ConfigFile, InputError> {
        let bad = |e: String| InputError::new(format!("--config {}: {e}", path.display()));
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| bad(e.to_string()))?;
        let (run_ids, out_ids) = (ids::<RunSettings>(), ids::<OutputSettings>());
        let mut c = ConfigFile {
            path: path.to_path_buf(),
            text,
            run: toml::Table::new(),
            output: toml::Table::new(),
        };
        for (k, v) in table {
            if run_ids.contains(&k) {
                c.run.insert(k, v);
            } else if out_ids.contains(&k) {
                c.output.insert(k, v);
            } else {
                let mut known = [run_ids.clone(), out_ids.clone()].concat();
                known.sort();
                return Err(c.error(
                    &k,
                    format!("unknown key '{k}' (known: {})", known.join(", ")),
                ));
            }
        }
        // Type errors now, key by key so the error names the key and its line.
        for (k, v) in c.run.iter().chain(&c.output) {
            let one = toml::Table::from_iter([(k.clone(), v.clone())]);
            let typed = if c.run.contains_key(k) {
                c.merge(RunSettings::default(), None, &one).map(drop)
            } else {
                c.merge(OutputSettings::default(), None, &one).map(drop)
            };
            typed.map_err(|e| c.error(k, format!("{k}: {e}")))?;
        }
        Ok(c)
    }

    fn error(&self, key: &str, what: String) -> InputError {
        let at = line_of(&self.text, key)
            .map(|l| format!("line {l}: "))
            .unwrap_or_default();
        InputError::new(format!("--config {}: {at}{what}", self.path.display()))
    }

    /// `base` (the command line's values) with every key of `file` not typed on the command
    /// line (per `m`) taken from the file.
    fn merge<T: Serialize + serde::de::DeserializeOwned>(
        &self,
        base: T,
        m: Option<&ArgMatches>,
        file: &toml::Table,
    ) -> Result<T, InputError> {
        let mut t = toml::Table::try_from(&base).expect("settings serialise");
        for (k, v) in file {
            if k == "set" {
                // File sets first, command-line sets after them (a later --set wins).
                let mut merged = v
                    .as_table()
                    .cloned()
                    .ok_or_else(|| InputError::new("expected a table of NAME = value (`[set]`)"))?;
                if let (true, Some(cli)) = (explicit(m, "set"), t.get("set")) {
                    merged.extend(cli.as_table().cloned().unwrap_or_default());
                }
                t.insert(k.clone(), toml::Value::Table(merged));
            } else if !explicit(m, k) {
                t.insert(k.clone(), v.clone());
            }
        }
        T::deserialize(toml::Value::Table(t)).map_err(|e| InputError::new(e.to_string()))
    }

    /// The command line's settings with this file filled in.
    pub fn apply(
        &self,
        run: RunSettings,
        output: OutputSettings,
        m: Option<&ArgMatches>,
    ) -> Result<(RunSettings, OutputSettings), InputError> {
        Ok((
            self.merge(run, m, &self.run)?,
            self.merge(output, m, &self.output)?,
        ))
    }
}

/// `base` with flag `id` as `cli` has it (for `set`: `cli`'s values over `base`'s).
pub fn with_flag<T: Serialize + serde::de::DeserializeOwned>(base: &T, cli: &T, id: &str) -> T {
    let mut t = toml::Table::try_from(base).expect("settings serialise");
    let c = toml::Table::try_from(cli).expect("settings serialise");
    match (id, c.get(id)) {
        ("set", Some(toml::Value::Table(sets))) => {
            let mut merged = t
                .get("set")
                .and_then(|v| v.as_table())
                .cloned()
                .unwrap_or_default();
            merged.extend(sets.clone());
            t.insert(id.into(), toml::Value::Table(merged));
        }
        (_, Some(v)) => {
            t.insert(id.into(), v.clone());
        }
        (_, None) => {
            t.remove(id);
        }
    }
    T::deserialize(toml::Value::Table(t)).expect("a flag of the same settings deserialises")
}

/// The resolved configuration as a TOML document (`--print-config`).
pub fn to_toml(run: &RunSettings, output: &OutputSettings) -> String {
    let mut t = toml::Table::try_from(run).expect("settings serialise");
    t.extend(toml::Table::try_from(output).expect("settings serialise"));
    toml::to_string(&t).expect("a table serialises")
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    /// Settings parsed from `scan` flags.
    fn parse(flags: &[&str]) -> (RunSettings, OutputSettings, ArgMatches) {
        use clap::CommandFactory;
        let argv: Vec<&str> = ["rotorsweep", "scan"]
            .iter()
            .chain(flags)
            .copied()
            .collect();
        let m = crate::cli::Cli::command().get_matches_from(&argv);
        let crate::cli::Command::Scan(a) = crate::cli::Cli::parse_from(&argv).command else {
            panic!("not scan")
        };
        let sm = m.subcommand_matches("scan").unwrap().clone();
        (a.run, a.output, sm)
    }

    /// A non-default value for every setting; the test fails when a flag has none here.
    const EVERY_FLAG: &[(&str, &[&str])] = &[
        ("axis", &["--axis", "k=0:5:11", "--axis", "mu=0:0.4:3"]),
        ("set", &["--set", "omega=0.9", "--set", "u=0.1"]),
        ("initial", &["--initial", "0,0,0.02,-0.01,0,0,0.5,0"]),
        ("continuation", &["--continuation", "both"]),
        ("starts", &["--starts", "8"]),
        (
            "start_range",
            &["--start-range", "xj=-0.4:0.4", "--start-range", "vyj=-1:1"],
        ),
        ("start_seed", &["--start-seed", "5"]),
        ("points", &["--points", "chosen.csv"]),
        ("sample", &["--sample", "lhs:64"]),
        ("range", &["--range", "p=1.5:3", "--range", "d=0.1:1:log"]),
        ("seed", &["--seed", "9"]),
        ("transient", &["--transient", "123"]),
        ("record", &["--record", "77"]),
        ("max_step", &["--max-step", "0.015"]),
        ("tol", &["--tol", "3e-5"]),
        ("max_period", &["--max-period", "12"]),
        ("rtol", &["--rtol", "1e-9"]),
        ("atol", &["--atol", "1e-11"]),
        ("lyapunov", &["--lyapunov"]),
        ("chaos_threshold", &["--chaos-threshold", "0.01"]),
        ("floquet", &["--floquet"]),
        ("refine", &["--refine", "4"]),
        ("no_early_exit", &["--no-early-exit"]),
        ("early_exit", &["--early-exit"]),
        ("engine", &["--engine", "cpu-f32"]),
        ("adapter", &["--adapter", "llvmpipe"]),
        ("out", &["--out", "elsewhere/x"]),
        ("compression", &["--compression", "lz4"]),
        ("no_hits", &["--no-hits"]),
        ("no_plots", &["--no-plots"]),
        ("coord", &["--coord", "vyj"]),
        ("stability_class", &["--stability-class", "P2"]),
        ("tile", &["--tile", "9"]),
        ("tiles_in_flight", &["--tiles-in-flight", "2"]),
    ];

    #[test]
    fn every_flag_round_trips_through_a_printed_config() {
        let (run0, out0, _) = parse(&[]);
        let mut all_ids = ids::<RunSettings>();
        all_ids.extend(ids::<OutputSettings>());
        for id in &all_ids {
            let (_, flags) = EVERY_FLAG
                .iter()
                .find(|(i, _)| i == id)
                .unwrap_or_else(|| panic!("setting '{id}' has no entry in EVERY_FLAG"));
            let (run, out, _) = parse(flags);
            assert!(run != run0 || out != out0, "{id}: {flags:?} is the default");
            let text = to_toml(&run, &out);
            let file = ConfigFile::from_text(Path::new("printed.toml"), text.clone())
                .unwrap_or_else(|e| panic!("{id}: {e}\n{text}"));
            let (r2, o2) = file.apply(run0.clone(), out0.clone(), None).unwrap();
            assert_eq!(
                (&r2, &o2),
                (&run, &out),
                "{id} does not round-trip:\n{text}"
            );
        }
        // All at once, with the flags typed again on top of the file.
        let flags: Vec<&str> = EVERY_FLAG
            .iter()
            .flat_map(|(_, f)| f.iter().copied())
            .collect();
        let (run, out, m) = parse(&flags);
        let file = ConfigFile::from_text(Path::new("all.toml"), to_toml(&run, &out)).unwrap();
        assert_eq!(
            file.apply(run.clone(), out.clone(), Some(&m)).unwrap(),
            (run, out)
        );
    }

    #[test]
    fn typed_flags_win_and_sets_concatenate() {
        let file = ConfigFile::from_text(
            Path::new("f.toml"),
            "axis = [\"k=0:5:11\"]\nrecord = 40\ntransient = 120\n[set]\nomega = 0.9\nmu = 0.1\n"
                .into(),
        )
        .unwrap();
        let (run, out, m) = parse(&["--record", "48", "--set", "mu=0.3"]);
        let (run, _) = file.apply(run, out, Some(&m)).unwrap();
        assert_eq!((run.record, run.numerics.transient), (48, 120));
        let plan = run.to_plan().unwrap();
        assert_eq!((plan.params.omega, plan.params.mu), (0.9, 0.3));
    }

    #[test]
    fn bad_files_name_the_line_and_key() {
        let bad = |text: &str| {
            ConfigFile::from_text(Path::new("c.toml"), text.into())
                .err()
                .expect("rejected")
                .to_string()
        };
        let e = bad("transient = 10\nrecrod = 5\n");
        assert!(e.contains("line 2") && e.contains("recrod"), "{e}");
        let e = bad("transient = \"long\"\n");
        assert!(e.contains("line 1") && e.contains("transient"), "{e}");
        let e = bad("axis = [\"k=0:1:3\"]\nengine = \"warp\"\n");
        assert!(e.contains("line 2") && e.contains("warp"), "{e}");
        let e = bad("transient = 10\ntransient = 11\n");
        assert!(e.contains("line 2"), "{e}");
    }
}
