//! `rotorsweep scan --config scan.toml`: the scan flags as a TOML file.
//!
//! Keys are the long flag names with `_` for `-` (`max_step`, `max_period`); `axis` is a list
//! of `NAME=START:STOP:COUNT` strings and `set` a table of parameter values. Unknown keys and
//! wrong types are rejected with the line and column (serde + toml). Flags given on the command
//! line override the file; `--print-config` prints the resolved configuration in this format.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::engine::EngineKind;
use crate::sink::mcap::Compression;
use crate::InputError;

/// Everything `scan` takes, all optional in a file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScanConfig {
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub axis: Vec<String>,
    #[serde(skip_serializing_if = "BTreeMap::is_empty", default)]
    pub set: BTreeMap<String, f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial: Option<Vec<f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub continuation: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub transient: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub record: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_step: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tol: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_period: Option<u32>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rtol: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub atol: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub engine: Option<EngineKind>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adapter: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub out: Option<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub compression: Option<Compression>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub no_hits: Option<bool>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tile: Option<u64>,
}

impl ScanConfig {
    /// Read and parse a config file; errors name the file, line and column.
    pub fn load(path: &Path) -> Result<ScanConfig, InputError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| InputError::new(format!("--config {}: {e}", path.display())))?;
        toml::from_str(&text)
            .map_err(|e| InputError::new(format!("--config {}: {e}", path.display())))
    }

    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_and_wrong_type_name_the_place() {
        let e = toml::from_str::<ScanConfig>("transient = 10\nrecrod = 5\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("recrod"), "{e}");
        let e = toml::from_str::<ScanConfig>("transient = \"long\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 1") && e.contains("transient"), "{e}");
    }

    #[test]
    fn round_trips() {
        let mut c = ScanConfig {
            axis: vec!["k=0:5:501".into()],
            transient: Some(300),
            ..Default::default()
        };
        c.set.insert("mu".into(), 0.2);
        c.engine = Some(EngineKind::Gpu);
        c.compression = Some(Compression::Lz4);
        let back: ScanConfig = toml::from_str(&c.to_toml()).unwrap();
        assert_eq!(back, c);
    }
}
