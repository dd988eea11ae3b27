//! Errors by kind: a file that cannot be read, a file that is not a valid grasp, and a conic
//! solver that failed on a valid grasp. Only the second is the user's file's fault.

use std::ops::Range;

/// Anything that stops one grasp from being analysed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    Input(#[from] InputError),
    #[error(transparent)]
    Solver(#[from] SolverError),
}

/// The `error.kind` of an error record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorKind {
    Read,
    Input,
    Solver,
}

impl Error {
    pub fn kind(&self) -> ErrorKind {
        match self {
            Error::Read(_) => ErrorKind::Read,
            Error::Input(_) => ErrorKind::Input,
            Error::Solver(_) => ErrorKind::Solver,
        }
    }

    /// The input error, if that is what this is (its key path and location).
    pub fn as_input(&self) -> Option<&InputError> {
        match self {
            Error::Input(e) => Some(e),
            _ => None,
        }
    }
}

/// A path that could not be read (missing, unreadable, a directory that cannot be listed).
#[derive(Debug, thiserror::Error)]
#[error("cannot read: {source}")]
pub struct ReadError {
    #[from]
    pub source: std::io::Error,
}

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
    pub fn at_key(
        key: impl std::fmt::Display,
        span: Option<Range<usize>>,
        what: impl std::fmt::Display,
    ) -> Self {
        let key = key.to_string();
        InputError {
            message: format!("{key} {what}"),
            key: Some(key),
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

/// Which program a solver failed on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Program {
    /// The margin program of theory §4.
    Margin,
    /// The least-grip program of theory §6 for `load[index]`.
    Load { index: usize },
}

impl std::fmt::Display for Program {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Program::Margin => write!(f, "the margin program (theory §4)"),
            Program::Load { index } => write!(f, "the load program of load[{index}] (theory §6)"),
        }
    }
}

/// The conic solver gave no usable answer on a valid grasp, after every fallback.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the conic solver failed on {program}: {status} after {iterations} iterations (fallback settings tried too); this is not a fault of the file, please report it")]
pub struct SolverError {
    pub program: Program,
    /// clarabel's final status, or why its answer was rejected.
    pub status: String,
    pub iterations: u32,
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

    #[test]
    fn kinds() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        assert_eq!(Error::from(ReadError::from(io)).kind(), ErrorKind::Read);
        assert_eq!(Error::from(InputError::new("x")).kind(), ErrorKind::Input);
    }
}
