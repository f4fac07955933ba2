//! A multi-start scan's attractors at a glance, for its report: attractors and families per
//! point (min, median, max), the points with the most, and for a one-point scan each
//! attractor with its class, family and basin share. Read from the finished `summary.csv`
//! and `attractors.csv`, so a resumed or merged scan reports all of its points.

use std::path::Path;

use anyhow::Context;
use serde::Serialize;

use crate::classify::Class;
use crate::outputs::{ATTRACTORS, SUMMARY};
use crate::sink::figure::tick;

/// Rows listed as having the most attractors.
pub const MOST_LISTED: usize = 3;

/// Least, median and largest of a count over the rows.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    pub min: u32,
    pub median: f64,
    pub max: u32,
}

impl Spread {
    fn of(v: &[u32]) -> Option<Spread> {
        let mut s = v.to_vec();
        s.sort_unstable();
        let n = s.len();
        let median = match n {
            0 => return None,
            _ if n % 2 == 1 => s[n / 2] as f64,
            _ => (s[n / 2 - 1] + s[n / 2]) as f64 / 2.0,
        };
        Some(Spread {
            min: s[0],
            median,
            max: s[n - 1],
        })
    }
}

/// A `summary.csv` row with many attractors: its point (and direction), its parameters as
/// `name=value` texts (4 significant digits), and its counts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Crowded {
    pub point: u64,
    pub direction: Option<String>,
    pub params: Vec<String>,
    pub attractors: u32,
    pub families: u32,
}

/// One attractor of a one-point scan (an `attractors.csv` row).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Listed {
    /// Its id, -1 for the diverged outcome.
    pub attractor: i64,
    pub family: Option<u32>,
    /// Its class as outputs name it (`P1`, `non-synchronous`, with `--lyapunov` `chaotic`
    /// or `quasiperiodic` instead).
    pub class: String,
    pub starts: u64,
    pub fraction: f64,
    pub fraction_stderr: f64,
}

/// What [`of`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Census {
    pub rows: u64,
    pub attractors: Spread,
    pub families: Spread,
    /// Up to [`MOST_LISTED`] rows with the most attractors (more than the median), most first.
    pub most: Vec<Crowded>,
    /// A one-point scan's attractors (empty for more points).
    pub listed: Vec<Listed>,
}

/// The census of the multi-start scan in `dir` whose plan varies the parameters `axes`
/// (their column names); `None` when `summary.csv` has no `attractors` column (one start).
pub fn of(dir: &Path, axes: &[String]) -> anyhow::Result<Option<Census>> {
    let path = dir.join(SUMMARY);
    let mut r = csv::Reader::from_path(&path).with_context(|| format!("{}", path.display()))?;
    let h = r.headers()?.clone();
    let col = |n: &str| h.iter().position(|x| x == n);
    let (Some(ia), Some(ifam), Some(ip)) = (col("attractors"), col("families"), col("point"))
    else {
        return Ok(None);
    };
    let idir = col("direction");
    let iaxes: Vec<(usize, &String)> = axes.iter().filter_map(|a| Some((col(a)?, a))).collect();
    let (mut att, mut fam, mut all) = (Vec::new(), Vec::new(), Vec::new());
    for rec in r.records() {
        let rec = rec?;
        let (a, f): (u32, u32) = (rec[ia].parse()?, rec[ifam].parse()?);
        att.push(a);
        fam.push(f);
        all.push(Crowded {
            point: rec[ip].parse()?,
            direction: idir.map(|d| rec[d].to_string()),
            params: iaxes
                .iter()
                .map(|(i, a)| Ok(format!("{a}={}", tick(rec[*i].parse()?))))
                .collect::<anyhow::Result<_>>()?,
            attractors: a,
            families: f,
        });
    }
    let (Some(attractors), Some(families)) = (Spread::of(&att), Spread::of(&fam)) else {
        return Ok(None);
    };
    let mut most: Vec<Crowded> = all
        .into_iter()
        .filter(|c| c.attractors as f64 > attractors.median)
        .collect();
    // Most attractors first; ties by point, then direction (the file's order).
    most.sort_by_key(|c| std::cmp::Reverse(c.attractors));
    most.truncate(MOST_LISTED);
    let one_point = att.len() == 1 || (idir.is_some() && att.len() == 2);
    let listed = match one_point {
        true => list(&dir.join(ATTRACTORS))?,
        false => Vec::new(),
    };
    Ok(Some(Census {
        rows: att.len() as u64,
        attractors,
        families,
        most,
        listed,
    }))
}

/// Every row of an `attractors.csv` (forward rows for a both-way plan).
fn list(path: &Path) -> anyhow::Result<Vec<Listed>> {
    let mut r = csv::Reader::from_path(path).with_context(|| format!("{}", path.display()))?;
    let h = r.headers()?.clone();
    let col = |n: &str| {
        h.iter()
            .position(|x| x == n)
            .with_context(|| format!("{}: no '{n}' column", path.display()))
    };
    let [ia, ifam, iper, ist, ifr, ise] = [
        "attractor",
        "family",
        "period",
        "starts",
        "fraction",
        "fraction_stderr",
    ]
    .map(col);
    let (ia, ifam, iper, ist, ifr, ise) = (ia?, ifam?, iper?, ist?, ifr?, ise?);
    let iclass = h.iter().position(|x| x == "class");
    let idir = h.iter().position(|x| x == "direction");
    let mut out = Vec::new();
    for rec in r.records() {
        let rec = rec?;
        if idir.is_some_and(|d| &rec[d] != "forward") {
            continue;
        }
        let class = Class::from_code(rec[iper].parse()?);
        let refined = iclass
            .map(|c| rec[c].to_string())
            .filter(|c| class == Class::NonSync && !c.is_empty());
        out.push(Listed {
            attractor: rec[ia].parse()?,
            family: rec[ifam].parse().ok(),
            class: refined.unwrap_or_else(|| class.label()),
            starts: rec[ist].parse()?,
            fraction: rec[ifr].parse()?,
            fraction_stderr: rec[ise].parse()?,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        let s = Spread::of(&[4, 1, 2, 2]).unwrap();
        assert_eq!((s.min, s.median, s.max), (1, 2.0, 4));
        assert_eq!(Spread::of(&[3, 1, 2]).unwrap().median, 2.0);
        assert!(Spread::of(&[]).is_none());
    }
}
