//! Facts about the running program that every output records: the crate version, the git
//! revision it was built from, and the wall-clock time. The one place that knows them, so
//! `scan.json`, `manifest.json`, `hits.mcap` and merged directories all say the same.

/// The crate version (`Cargo.toml`).
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The git revision baked in at build time (`build.rs`), or `unknown` outside a checkout.
pub fn git_revision() -> &'static str {
    option_env!("ROTORSWEEP_GIT_REV").unwrap_or("unknown")
}

/// Wall-clock time now as RFC 3339 UTC (`2026-12-12T05:05:00.123Z`).
pub fn now_rfc3339() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap_or_default();
    rfc3339(t.as_secs() as i64, t.subsec_millis())
}

/// RFC 3339 UTC of `secs` since the epoch plus `millis`.
fn rfc3339(secs: i64, millis: u32) -> String {
    // Civil date from days since the epoch (H. Hinnant's algorithm).
    let z = secs.div_euclid(86_400) + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    let sod = secs.rem_euclid(86_400);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{millis:03}Z",
        sod / 3600,
        sod / 60 % 60,
        sod % 60,
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn rfc3339_known_dates() {
        assert_eq!(super::rfc3339(0, 0), "1970-01-01T00:00:00.000Z");
        // 2000-02-29 (a leap day of a century leap year) 12:34:56.
        assert_eq!(super::rfc3339(951_827_696, 7), "2000-02-29T12:34:56.007Z");
        assert_eq!(
            super::rfc3339(1_796_962_500, 123),
            "2026-12-11T04:15:00.123Z"
        );
    }
}
