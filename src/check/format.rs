//! The report formats of `grasp check`, one reporter each behind [`Reporter`], chosen by
//! [`Format`]. Streaming formats write per file; JUnit collects and writes at the end.
//! Human-readable formats escape every echoed value ([`crate::text`]).

use std::io::{self, Write};

use serde::Serialize;

use super::{Checked, FileResult, Outcome, Summary};
use crate::report::{ErrorRecord, Report};
use crate::text::{escape, xml_attr, xml_text};

/// The formats `--format` names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// A line per file, then `N passed, M failed`.
    Brief,
    /// JUnit XML, one testcase per file.
    Junit,
    /// GitHub Actions workflow commands.
    Github,
    /// The analyze records with an `expect` object added (JSON Lines).
    Json,
}

/// How a reporter writes, decided once by the caller (is stdout a terminal? the flags?).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Style {
    /// Colour `brief` output with ANSI escapes.
    pub color: bool,
    /// Failures, errors and the summary only (`brief`, `json`).
    pub quiet: bool,
    /// GitHub's job summary file (`GITHUB_STEP_SUMMARY`): the `github` format appends a
    /// Markdown table of failures to it.
    pub step_summary: Option<std::path::PathBuf>,
}

impl Format {
    pub fn reporter(self, style: &Style) -> Box<dyn Reporter> {
        match self {
            Format::Brief => Box::new(Brief {
                color: style.color,
                quiet: style.quiet,
            }),
            Format::Junit => Box::<Junit>::default(),
            Format::Github => Box::new(Github {
                step_summary: style.step_summary.clone(),
                rows: Vec::new(),
            }),
            Format::Json => Box::new(JsonLines { quiet: style.quiet }),
        }
    }

    /// Whether the report itself shows bad files in human words (otherwise they also go to
    /// stderr as `error: …` lines).
    pub fn shows_errors(self) -> bool {
        self == Format::Brief
    }

    /// Whether the report prints the whole `quality` object (so ε_L∞ is worth computing).
    pub fn prints_quality(self) -> bool {
        self == Format::Json
    }
}

/// A report format: told of every file in order, then of the totals.
pub trait Reporter {
    fn file(&mut self, r: &FileResult, out: &mut dyn Write) -> io::Result<()>;

    fn finish(&mut self, _summary: &Summary, _out: &mut dyn Write) -> io::Result<()> {
        Ok(())
    }
}

/// `PATH:LINE:COL` of a bad file, or the path.
fn place(r: &FileResult) -> String {
    r.error_record()
        .map_or_else(|| r.source.clone(), |e| e.place())
}

/// `ok PATH`, `FAIL PATH: …`, `ERROR PATH:L:C: …`, then `N passed, M failed[, K errors]`.
pub struct Brief {
    color: bool,
    quiet: bool,
}

impl Brief {
    fn paint(&self, style: anstyle::Style, word: &str) -> String {
        if self.color {
            format!("{}{word}{}", style.render(), style.render_reset())
        } else {
            word.to_string()
        }
    }
}

fn green() -> anstyle::Style {
    anstyle::Style::new().fg_color(Some(anstyle::AnsiColor::Green.into()))
}

fn red() -> anstyle::Style {
    anstyle::Style::new()
        .bold()
        .fg_color(Some(anstyle::AnsiColor::Red.into()))
}

impl Reporter for Brief {
    fn file(&mut self, r: &FileResult, out: &mut dyn Write) -> io::Result<()> {
        match &r.outcome {
            Outcome::Checked { failures, .. } if failures.is_empty() => {
                if self.quiet {
                    return Ok(());
                }
                writeln!(out, "{} {}", self.paint(green(), "ok"), escape(&r.source))
            }
            Outcome::Checked { failures, .. } => writeln!(
                out,
                "{} {}: {}",
                self.paint(red(), "FAIL"),
                escape(&r.source),
                escape(&failures.join("; "))
            ),
            Outcome::Error(e) => writeln!(
                out,
                "{} {}: {}",
                self.paint(red(), "ERROR"),
                escape(&place(r)),
                escape(&e.to_string())
            ),
        }
    }

    fn finish(&mut self, summary: &Summary, out: &mut dyn Write) -> io::Result<()> {
        let style = if summary.failed + summary.errors == 0 {
            green()
        } else {
            red()
        };
        writeln!(out, "{}", self.paint(style, &summary.line()))
    }
}

/// GitHub Actions workflow commands: `::error file=PATH,line=L,col=C,title=…::message` per
/// failing or bad file (the line of `[expect]` for failures, of the error for bad files),
/// then the summary as a `::notice`; and, when asked, a Markdown table of the failures
/// appended to the job summary.
pub struct Github {
    step_summary: Option<std::path::PathBuf>,
    /// (file, line, problem) of every failure, for the job summary.
    rows: Vec<(String, usize, String)>,
}

/// A workflow command's message: `%`, CR and LF encoded as GitHub documents, and other
/// control characters escaped so that nothing starts a new command.
fn gh_data(s: &str) -> String {
    escape(
        &s.replace('%', "%25")
            .replace('\r', "%0D")
            .replace('\n', "%0A"),
    )
    .into_owned()
}

fn gh_property(s: &str) -> String {
    gh_data(s).replace(':', "%3A").replace(',', "%2C")
}

/// A Markdown table cell: one line, pipes escaped.
fn md_cell(s: &str) -> String {
    escape(s).replace('|', "\\|")
}

impl Reporter for Github {
    fn file(&mut self, r: &FileResult, out: &mut dyn Write) -> io::Result<()> {
        let (line, column, title, message) = match &r.outcome {
            Outcome::Checked { failures, .. } if failures.is_empty() => return Ok(()),
            Outcome::Checked { failures, .. } => (
                r.expect_line().or(r.line).unwrap_or(1),
                None,
                "grasp check: expectation not met".to_string(),
                failures.join("; "),
            ),
            Outcome::Error(e) => (
                e.as_input().and_then(|i| i.line).or(r.line).unwrap_or(1),
                e.as_input().and_then(|i| i.column),
                format!(
                    "grasp check: {} error",
                    crate::report::error_kind_name(e.kind())
                ),
                e.to_string(),
            ),
        };
        let col = column.map_or(String::new(), |c| format!(",col={c}"));
        writeln!(
            out,
            "::error file={},line={line}{col},title={}::{}",
            gh_property(&r.file),
            gh_property(&title),
            gh_data(&message)
        )?;
        self.rows.push((r.file.clone(), line, message));
        Ok(())
    }

    fn finish(&mut self, summary: &Summary, out: &mut dyn Write) -> io::Result<()> {
        writeln!(
            out,
            "::notice title=grasp check::{}",
            gh_data(&summary.line())
        )?;
        let Some(path) = &self.step_summary else {
            return Ok(());
        };
        let mut md = format!("### grasp check: {}\n\n", summary.line());
        if !self.rows.is_empty() {
            md.push_str("| file | line | problem |\n|---|---|---|\n");
            for (file, line, problem) in &self.rows {
                md.push_str(&format!(
                    "| {} | {line} | {} |\n",
                    md_cell(file),
                    md_cell(problem)
                ));
            }
        }
        md.push('\n');
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)?
            .write_all(md.as_bytes())
    }
}

/// The analyze records, each with an `expect` object added, as JSON Lines; bad files give
/// analyze's error record.
pub struct JsonLines {
    quiet: bool,
}

#[derive(Serialize)]
struct CheckRecord<'a> {
    #[serde(flatten)]
    report: Report<'a>,
    expect: ExpectRecord<'a>,
}

#[derive(Serialize)]
struct ExpectRecord<'a> {
    passed: bool,
    failures: &'a [String],
    checked: &'a Checked,
}

impl Reporter for JsonLines {
    fn file(&mut self, r: &FileResult, out: &mut dyn Write) -> io::Result<()> {
        if self.quiet && r.passed() {
            return Ok(());
        }
        match &r.outcome {
            Outcome::Checked {
                grasp,
                analysis,
                failures,
                checked,
            } => {
                let record = CheckRecord {
                    report: Report::new(&r.source, grasp, analysis),
                    expect: ExpectRecord {
                        passed: failures.is_empty(),
                        failures,
                        checked,
                    },
                };
                serde_json::to_writer(&mut *out, &record)?;
            }
            Outcome::Error(e) => {
                serde_json::to_writer(&mut *out, &ErrorRecord::new(&r.source, r.id.as_ref(), e))?
            }
        }
        writeln!(out)
    }
}

/// JUnit XML: one testcase per file, failures and errors as JUnit has them.
#[derive(Default)]
pub struct Junit {
    cases: Vec<String>,
}

impl Reporter for Junit {
    fn file(&mut self, r: &FileResult, _: &mut dyn Write) -> io::Result<()> {
        let (name, file) = (xml_attr(&r.source), xml_attr(&r.file));
        let body = match &r.outcome {
            Outcome::Checked { failures, .. } if failures.is_empty() => String::new(),
            Outcome::Checked { failures, .. } => format!(
                "\n      <failure message=\"{}\" type=\"expectation\">{}</failure>\n    ",
                xml_attr(&failures.join("; ")),
                xml_text(&failures.join("\n"))
            ),
            Outcome::Error(e) => format!(
                "\n      <error message=\"{}\" type=\"{}\">{}</error>\n    ",
                xml_attr(&e.to_string()),
                crate::report::error_kind_name(e.kind()),
                xml_text(&place(r))
            ),
        };
        self.cases.push(format!(
            "    <testcase classname=\"grasp check\" name=\"{name}\" file=\"{file}\">{body}</testcase>\n"
        ));
        Ok(())
    }

    fn finish(&mut self, s: &Summary, out: &mut dyn Write) -> io::Result<()> {
        let tests = s.passed + s.failed + s.errors;
        let counts = format!(
            "tests=\"{tests}\" failures=\"{}\" errors=\"{}\"",
            s.failed, s.errors
        );
        writeln!(out, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>")?;
        writeln!(out, "<testsuites name=\"grasp check\" {counts}>")?;
        writeln!(out, "  <testsuite name=\"grasp check\" {counts}>")?;
        for c in &self.cases {
            out.write_all(c.as_bytes())?;
        }
        writeln!(out, "  </testsuite>")?;
        writeln!(out, "</testsuites>")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn github_escaping() {
        assert_eq!(gh_property("a,b:c%"), "a%2Cb%3Ac%25");
        assert_eq!(gh_data("x\ny\u{1b}"), "x%0Ay\\u001b");
        assert_eq!(md_cell("a|b\nc"), "a\\|b\\nc");
    }
}
