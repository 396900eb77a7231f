//! The error for a name the caller gave (a format, a unit, a delimiter) that is not one of the
//! accepted ones, shared by [`super::options`] and [`super::mapping`] from below them.

/// A name that is not one of the accepted ones.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} {given:?} (expected one of: {})", accepted.join(", "))]
pub struct ParseNameError {
    pub what: &'static str,
    pub given: String,
    pub accepted: Vec<&'static str>,
}

/// The one of `all` whose `name` is `s` (trimmed, any letter case).
pub(crate) fn parse_name<T: Copy>(
    what: &'static str,
    s: &str,
    all: &[T],
    name: fn(T) -> &'static str,
) -> Result<T, ParseNameError> {
    let s = s.trim();
    all.iter()
        .copied()
        .find(|&v| name(v).eq_ignore_ascii_case(s))
        .ok_or_else(|| ParseNameError {
            what,
            given: s.to_string(),
            accepted: all.iter().map(|&v| name(v)).collect(),
        })
}
