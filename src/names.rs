//! Choices made by name on the command line and in files (`--engine`, `--compression`): one
//! list of values with their names gives parsing, printing and the error that lists them.

/// An enum whose values have names.
pub trait Named: Sized + Copy + 'static {
    /// Every value, in the order errors and `--help` list them.
    const ALL: &'static [Self];

    fn name(self) -> &'static str;

    /// Every value's name.
    fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|v| v.name()).collect()
    }

    /// The value named `s`; the error lists the allowed names.
    fn parse_name(s: &str) -> Result<Self, String> {
        Self::ALL
            .iter()
            .copied()
            .find(|v| v.name() == s)
            .ok_or_else(|| format!("'{s}': allowed {}", Self::names().join(", ")))
    }
}

/// `Display` and `FromStr` of a [`Named`] enum, by its names.
macro_rules! display_and_parse {
    ($t:ty) => {
        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str($crate::names::Named::name(*self))
            }
        }

        impl std::str::FromStr for $t {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                <$t as $crate::names::Named>::parse_name(s)
            }
        }
    };
}
pub(crate) use display_and_parse;
