//! Input errors: what was wrong, at which key, and where in the file.

use std::ops::Range;

/// A grasp file that cannot be analysed. The message names the key path
/// (`contact[2].mu`), what was wrong and what is allowed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct InputError {
    /// Human-readable message, starting with the key path where one is known.
    pub message: String,
    /// Key path such as `contact[1].mu`, when the error belongs to a key.
    pub key: Option<String>,
    /// Byte range in the source text, when known.
    pub span: Option<Range<usize>>,
    /// 1-based line and column of the span start, filled by [`InputError::locate`].
    pub line: Option<usize>,
    pub column: Option<usize>,
}

impl InputError {
    pub fn new(message: impl Into<String>) -> Self {
        InputError {
            message: message.into(),
            key: None,
            span: None,
            line: None,
            column: None,
        }
    }

    /// An error about `key`: the message is prefixed with the key path.
    pub fn at_key(key: &str, span: Option<Range<usize>>, what: impl std::fmt::Display) -> Self {
        InputError {
            message: format!("{key} {what}"),
            key: Some(key.to_string()),
            span,
            line: None,
            column: None,
        }
    }

    /// Fill `line`/`column` from the span and the source text.
    pub fn locate(mut self, text: &str) -> Self {
        if let Some(span) = &self.span {
            let (line, column) = line_column(text, span.start);
            self.line = Some(line);
            self.column = Some(column);
        }
        self
    }
}

/// 1-based (line, column) of byte offset `at` in `text`; column counts characters.
pub fn line_column(text: &str, at: usize) -> (usize, usize) {
    let mut at = at.min(text.len());
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    let before = &text[..at];
    let line = before.bytes().filter(|&b| b == b'\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    (line, column)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_column_counts_from_one() {
        let text = "a = 1\nbé = 2\n";
        assert_eq!(line_column(text, 0), (1, 1));
        assert_eq!(line_column(text, 6), (2, 1));
        // 'é' is two bytes: the '=' after "bé " is the 4th character of line 2.
        assert_eq!(line_column(text, 10), (2, 4));
    }
}
