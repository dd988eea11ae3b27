//! Text for people: numbers in messages, and values echoed from a file made safe to print.
//!
//! A grasp file is untrusted input. Whatever it echoes into a human-readable line (a type
//! name, a key, a path) is escaped, so no message spans lines, forges an `ok` or summary
//! line, or carries terminal escape sequences.

use std::borrow::Cow;

/// `s` with every control character (C0, DEL, C1) and line or paragraph separator written
/// as an escape (`\n`, `\r`, `\t`, `\u001b`), so that it prints as one line.
pub fn escape(s: &str) -> Cow<'_, str> {
    if !s.chars().any(needs_escape) {
        return Cow::Borrowed(s);
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        match c {
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if needs_escape(c) => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    Cow::Owned(out)
}

fn needs_escape(c: char) -> bool {
    c.is_control()
        || matches!(c, '\u{2028}' | '\u{2029}' | '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
}

/// Whether XML 1.0 can carry `c` at all.
fn xml_char(c: char) -> bool {
    matches!(c, '\t' | '\n' | '\r' | '\u{20}'..='\u{d7ff}' | '\u{e000}'..='\u{fffd}' | '\u{10000}'..)
}

/// Text content for XML 1.0: markup escaped, characters XML cannot carry replaced by U+FFFD.
pub fn xml_text(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            c if !xml_char(c) => o.push('\u{FFFD}'),
            c => o.push(c),
        }
    }
    o
}

/// An XML 1.0 attribute value: like [`xml_text`], with quotes escaped and newlines, returns
/// and tabs as character references (a parser would otherwise normalise them to spaces).
pub fn xml_attr(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            '\n' => o.push_str("&#10;"),
            '\r' => o.push_str("&#13;"),
            '\t' => o.push_str("&#9;"),
            c => o.push_str(&xml_text(c.encode_utf8(&mut [0; 4]))),
        }
    }
    o
}

/// A number for messages: at most 6 significant digits, no trailing zeros, no "-0".
pub fn num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return if x.is_finite() {
            "0".into()
        } else {
            x.to_string()
        };
    }
    let magnitude = x.abs().log10().floor() as i32;
    if !(-6..=15).contains(&magnitude) {
        let s = format!("{x:.5e}");
        let (mantissa, exponent) = s.split_once('e').unwrap_or((&s, "0"));
        let mantissa = mantissa.trim_end_matches('0').trim_end_matches('.');
        return format!("{mantissa}e{exponent}");
    }
    let digits = (6 - 1 - magnitude).clamp(0, 12) as usize;
    let s = format!("{x:.digits$}");
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" {
        "0".into()
    } else {
        s
    }
}

/// A vector for messages: `[a, b, c]`, entries below 5e-7 in magnitude shown as 0.
pub fn vector(v: &[f64]) -> String {
    let rounded: Vec<String> = v
        .iter()
        .map(|&x| num(if x.abs() < 5e-7 { 0.0 } else { x }))
        .collect();
    format!("[{}]", rounded.join(", "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_for_messages() {
        assert_eq!(num(1.0), "1");
        assert_eq!(num(-0.0), "0");
        assert_eq!(num(0.123456789), "0.123457");
        assert_eq!(num(1234.5678), "1234.57");
        assert_eq!(num(-2.5e-6), "-0.0000025");
        assert_eq!(num(5e-9), "5e-9");
        assert_eq!(num(1.5e20), "1.5e20");
        assert_eq!(vector(&[0.0, -1e-12, 1.0]), "[0, 0, 1]");
    }

    #[test]
    fn escaping_keeps_one_line() {
        assert_eq!(escape("plain"), "plain");
        assert_eq!(
            escape("x\nok forged.toml\r\u{1b}[31m\u{85}"),
            "x\\nok forged.toml\\r\\u001b[31m\\u0085"
        );
        assert_eq!(escape("a\u{2028}b"), "a\\u2028b");
    }

    #[test]
    fn xml_escaping() {
        assert_eq!(
            xml_text("a<b & \"c\"\u{1}\u{fffe}"),
            "a&lt;b &amp; \"c\"\u{FFFD}\u{FFFD}"
        );
        assert_eq!(xml_attr("a\"b\nc'"), "a&quot;b&#10;c&apos;");
    }
}
