//! Labels a person gives: a session's `name` and `device`, an API key's name. They are shown
//! back in lists, the web page, exports and logs, so they must be text to show: a NUL or
//! another control character (a terminal escape, a line break in a log line) or a
//! bidirectional override (which makes `gpj.exe` read as `exe.jpg`) is refused, the same way
//! over HTTP, in a live `start` and on the command line.

/// Longest label accepted [characters].
pub const MAX_CHARS: usize = 200;

/// Unicode's explicit bidirectional embeddings, overrides and isolates (UAX #9 §2.1–2.2,
/// U+202A–U+202E and U+2066–U+2069): they reorder the text around them when shown.
fn is_bidi_control(c: char) -> bool {
    matches!(c, '\u{202A}'..='\u{202E}' | '\u{2066}'..='\u{2069}')
}

/// What is wrong with `text` as a label, if anything: said without the caller's name for it,
/// which the caller puts in front.
pub fn problem(text: &str) -> Option<String> {
    let n = text.chars().count();
    if n > MAX_CHARS {
        return Some(format!("longer than {MAX_CHARS} characters ({n})"));
    }
    let (at, c) = text
        .chars()
        .enumerate()
        .find(|&(_, c)| c.is_control() || is_bidi_control(c))?;
    let kind = if c.is_control() {
        "a control character"
    } else {
        "a bidirectional override or isolate"
    };
    Some(format!(
        "character {} is U+{:04X}, {kind}; a label is text to show, without control \
         characters or bidirectional controls (U+202A–U+202E, U+2066–U+2069)",
        at + 1,
        c as u32
    ))
}

#[cfg(test)]
mod tests {
    use super::problem;

    #[test]
    fn plain_text_passes_and_controls_are_named() {
        for ok in ["office loop", "Fuß 2", "北京", "a\u{200D}b", ""] {
            assert_eq!(problem(ok), None, "{ok:?}");
        }
        for (bad, code) in [
            ("a\0b", "U+0000"),
            ("a\nb", "U+000A"),
            ("\u{1b}[31m", "U+001B"),
            ("x\u{7f}", "U+007F"),
            ("x\u{85}", "U+0085"),
            ("gpj.\u{202E}exe", "U+202E"),
            ("\u{2066}x", "U+2066"),
            ("\u{2069}", "U+2069"),
        ] {
            let p = problem(bad).unwrap_or_default();
            assert!(p.contains(code), "{bad:?}: {p}");
        }
        assert!(problem(&"x".repeat(201)).unwrap().contains("200"));
        assert_eq!(problem(&"é".repeat(200)), None);
    }
}
