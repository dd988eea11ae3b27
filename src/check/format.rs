//! The report formats of `grasp check`, one type each behind [`Format`]. Streaming formats
//! write per file; JUnit collects and writes at the end.

use std::io::{self, Write};

use super::{FileResult, Outcome, Summary};

/// A report format: told of every file in order, then of the totals.
pub trait Format {
    fn file(&mut self, r: &FileResult, out: &mut dyn Write) -> io::Result<()>;
    fn finish(&mut self, summary: &Summary, out: &mut dyn Write) -> io::Result<()>;
}

/// The format named on the command line.
pub fn by_name(name: &str) -> Option<Box<dyn Format>> {
    match name {
        "brief" => Some(Box::new(Brief)),
        "junit" => Some(Box::new(Junit::default())),
        "github" => Some(Box::new(Github)),
        "json" => Some(Box::new(JsonLines)),
        _ => None,
    }
}

fn error_place(r: &FileResult) -> String {
    match &r.outcome {
        Outcome::Error(e) => match (e.error.line, e.error.column) {
            (Some(l), Some(c)) => format!("{}:{l}:{c}", r.path),
            (Some(l), None) => format!("{}:{l}", r.path),
            _ => r.path.clone(),
        },
        _ => r.path.clone(),
    }
}

/// `ok PATH`, `FAIL PATH: …`, `ERROR PATH:L:C: …`, then `N passed, M failed[, K errors]`.
pub struct Brief;

impl Format for Brief {
    fn file(&mut self, r: &FileResult, out: &mut dyn Write) -> io::Result<()> {
        match &r.outcome {
            Outcome::Checked { failures, .. } if failures.is_empty() => {
                writeln!(out, "ok {}", r.path)
            }
            Outcome::Checked { failures, .. } => {
                writeln!(out, "FAIL {}: {}", r.path, failures.join("; "))
            }
            Outcome::Error(e) => writeln!(out, "ERROR {}: {}", error_place(r), e.error.message),
        }
    }

    fn finish(&mut self, summary: &Summary, out: &mut dyn Write) -> io::Result<()> {
        writeln!(out, "{}", summary.line())
    }
}

/// GitHub Actions workflow commands: `::error file=PATH,line=L::message` per failing or bad
/// file (the line of `[expect]` for failures, of the error for bad files).
pub struct Github;

fn gh_data(s: &str) -> String {
    s.replace('%', "%25")
        .replace('\r', "%0D")
        .replace('\n', "%0A")
}

fn gh_property(s: &str) -> String {
    gh_data(s).replace(':', "%3A").replace(',', "%2C")
}

impl Format for Github {
    fn file(&mut self, r: &FileResult, out: &mut dyn Write) -> io::Result<()> {
        let (line, message) = match &r.outcome {
            Outcome::Checked { failures, .. } if failures.is_empty() => return Ok(()),
            Outcome::Checked {
                failures,
                expect_line,
                ..
            } => (expect_line.unwrap_or(1), failures.join("; ")),
            Outcome::Error(e) => (e.error.line.unwrap_or(1), e.error.message.clone()),
        };
        writeln!(
            out,
            "::error file={},line={line}::{}",
            gh_property(&r.path),
            gh_data(&message)
        )
    }

    fn finish(&mut self, _: &Summary, _: &mut dyn Write) -> io::Result<()> {
        Ok(())
    }
}

/// The analyze records, each with an `expect` object added, as JSON Lines. Bad files give
/// analyze's error record.
pub struct JsonLines;

impl Format for JsonLines {
    fn file(&mut self, r: &FileResult, out: &mut dyn Write) -> io::Result<()> {
        let value = match &r.outcome {
            Outcome::Checked {
                report,
                failures,
                checked,
                ..
            } => {
                let mut v = serde_json::to_value(report).map_err(io::Error::other)?;
                v["expect"] = serde_json::json!({
                    "passed": failures.is_empty(),
                    "failures": failures,
                    "checked": checked,
                });
                v
            }
            Outcome::Error(e) => serde_json::to_value(e).map_err(io::Error::other)?,
        };
        writeln!(out, "{value}")
    }

    fn finish(&mut self, _: &Summary, _: &mut dyn Write) -> io::Result<()> {
        Ok(())
    }
}

/// JUnit XML: one testcase per file, failures and errors as JUnit has them.
#[derive(Default)]
pub struct Junit {
    cases: Vec<String>,
}

fn xml(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&apos;"),
            // characters XML 1.0 cannot carry
            c if (c as u32) < 0x20 && !matches!(c, '\t' | '\n' | '\r') => o.push('\u{FFFD}'),
            c => o.push(c),
        }
    }
    o
}

impl Format for Junit {
    fn file(&mut self, r: &FileResult, _: &mut dyn Write) -> io::Result<()> {
        let name = xml(&r.path);
        let body = match &r.outcome {
            Outcome::Checked { failures, .. } if failures.is_empty() => String::new(),
            Outcome::Checked { failures, .. } => {
                let m = xml(&failures.join("; "));
                format!(
                    "\n      <failure message=\"{m}\" type=\"expectation\">{}</failure>\n    ",
                    xml(&failures.join("\n"))
                )
            }
            Outcome::Error(e) => {
                let m = xml(&e.error.message);
                format!(
                    "\n      <error message=\"{m}\" type=\"input\">{}</error>\n    ",
                    xml(&error_place(r))
                )
            }
        };
        self.cases.push(format!(
            "    <testcase classname=\"grasp check\" name=\"{name}\" file=\"{name}\">{body}</testcase>\n"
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
    fn escaping() {
        assert_eq!(
            xml("a<b & \"c\"\u{1}"),
            "a&lt;b &amp; &quot;c&quot;\u{FFFD}"
        );
        assert_eq!(gh_property("a,b:c%"), "a%2Cb%3Ac%25");
        assert_eq!(gh_data("x\ny"), "x%0Ay");
    }
}
