//! `grasp check`: compare each file's analysis with the `[expect]` table written in it.
//!
//! The library decides pass / fail / error per file ([`check_file`]); the formats
//! ([`format`]) print results, and [`Summary`] counts them and picks the exit status.

pub mod format;

use std::path::{Path, PathBuf};

use serde::Serialize;

use crate::model::Expect;
use crate::report::{ErrorRecord, Record, Report};
use crate::{analyze, input, InputError, Options};

/// What became of one file.
#[derive(Debug, Clone)]
pub struct FileResult {
    pub path: String,
    pub outcome: Outcome,
}

#[derive(Debug, Clone)]
pub enum Outcome {
    /// Analysed; `failures` lists every expectation not met (empty: passed).
    Checked {
        report: Box<Report>,
        failures: Vec<String>,
        checked: Checked,
        /// 1-based line of the `[expect]` table, when the file has one.
        expect_line: Option<usize>,
    },
    /// The file could not be read or analysed.
    Error(ErrorRecord),
}

/// The expectations that were checked (after defaults), for the JSON format.
#[derive(Debug, Clone, Default, Serialize)]
pub struct Checked {
    pub force_closure: Option<bool>,
    pub rank: Option<usize>,
    pub min_margin: Option<f64>,
    pub min_epsilon: Option<f64>,
    pub holds: Option<bool>,
}

impl FileResult {
    pub fn passed(&self) -> bool {
        matches!(&self.outcome, Outcome::Checked { failures, .. } if failures.is_empty())
    }
}

/// Every `*.toml` below the given paths (files are taken as given), sorted and deduplicated.
/// Paths that do not exist come back as errors.
pub fn collect(paths: &[String]) -> (Vec<String>, Vec<FileResult>) {
    let mut files = Vec::new();
    let mut missing = Vec::new();
    for p in paths {
        let path = Path::new(p);
        match std::fs::metadata(path) {
            Ok(m) if m.is_dir() => walk(path, &mut files),
            Ok(_) => files.push(path.to_path_buf()),
            Err(e) => missing.push(FileResult {
                path: p.clone(),
                outcome: Outcome::Error(ErrorRecord::new(
                    p,
                    &InputError::new(format!("cannot read: {e}")),
                )),
            }),
        }
    }
    let mut files: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
    files.sort();
    files.dedup();
    (files, missing)
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        // Symbolic links to directories are not followed (no cycles).
        let Ok(kind) = entry.file_type() else {
            continue;
        };
        if kind.is_dir() {
            walk(&path, out);
        } else if path.extension().is_some_and(|e| e == "toml") {
            out.push(path);
        }
    }
}

/// Analyse one file and compare it with its expectations.
pub fn check_file(path: &str, bytes: &[u8], options: &Options) -> FileResult {
    let error = |e: InputError| FileResult {
        path: path.to_string(),
        outcome: Outcome::Error(ErrorRecord::new(path, &e)),
    };
    let text = match std::str::from_utf8(bytes) {
        Ok(t) => t,
        Err(_) => {
            return match crate::analyze_bytes(path, bytes, options).record {
                Record::Error(e) => FileResult {
                    path: path.to_string(),
                    outcome: Outcome::Error(e),
                },
                Record::Report(_) => unreachable!("non-UTF-8 input is an error"),
            }
        }
    };
    let grasp = match input::parse_grasp(text, &options.settings) {
        Ok(g) => g,
        Err(e) => return error(e),
    };
    let expect = &grasp.expect;
    if expect.holds.is_some() && grasp.loads.is_empty() {
        let mut e = InputError::at_key("expect.holds", None, "needs at least one [[load]] to hold");
        e.line = expect.line;
        return error(e);
    }
    let mut options = options.clone();
    options.quality |= expect.min_epsilon.is_some();
    match analyze(path, &grasp, &options) {
        Ok(report) => {
            let (failures, checked) = compare(expect, &report);
            FileResult {
                path: path.to_string(),
                outcome: Outcome::Checked {
                    report: Box::new(report),
                    failures,
                    checked,
                    expect_line: expect.line,
                },
            }
        }
        Err(message) => error(InputError::new(format!("analysis failed: {message}"))),
    }
}

/// Every expectation not met, as "expected X, got Y (why)". Without `[expect]` a grasp is
/// expected to be force-closure.
pub fn compare(expect: &Expect, r: &Report) -> (Vec<String>, Checked) {
    let mut checked = Checked {
        force_closure: expect.force_closure,
        rank: expect.rank,
        min_margin: expect.min_margin,
        min_epsilon: expect.min_epsilon,
        holds: expect.holds,
    };
    if !expect.present {
        checked.force_closure = Some(true);
    }
    let mut failures = Vec::new();
    if let Some(want) = checked.force_closure {
        if want != r.force_closure {
            let why = if r.force_closure {
                format!("margin {}", num(r.closure.margin.unwrap_or(0.0)))
            } else {
                let mut parts = Vec::new();
                if r.rank < r.wrench_dim {
                    parts.push(format!("rank {} < {}", r.rank, r.wrench_dim));
                } else {
                    match r.closure.margin {
                        Some(m) => parts.push(format!("margin {} ≤ 0", num(m))),
                        None => parts.push("no internal force".to_string()),
                    }
                }
                if let Some(w) = &r.closure.unresisted_wrench {
                    parts.push(format!("unresisted wrench {}", vector(w)));
                }
                parts.join("; ")
            };
            failures.push(format!(
                "expected force_closure = {want}, got {} ({why})",
                r.force_closure
            ));
        }
    }
    if let Some(want) = checked.rank {
        if want != r.rank {
            failures.push(format!("expected rank = {want}, got {}", r.rank));
        }
    }
    if let Some(want) = checked.min_margin {
        match r.closure.margin {
            Some(m) if m >= want => {}
            Some(m) => failures.push(format!("expected margin ≥ {}, got {}", num(want), num(m))),
            None => failures.push(format!(
                "expected margin ≥ {}, got none (no internal force exists)",
                num(want)
            )),
        }
    }
    if let (Some(want), Some(q)) = (checked.min_epsilon, &r.quality) {
        let lower = q.epsilon_l1.lower;
        if lower < want {
            failures.push(format!(
                "expected epsilon_l1 ≥ {}, got lower bound {} (upper {})",
                num(want),
                num(lower),
                num(q.epsilon_l1.upper)
            ));
        }
    }
    if let Some(want) = checked.holds {
        let dropped: Vec<String> = r
            .loads
            .iter()
            .enumerate()
            .filter(|(_, l)| !l.holds)
            .map(|(i, l)| match &l.name {
                Some(n) => format!("\"{n}\""),
                None => format!("load[{i}]"),
            })
            .collect();
        if want && !dropped.is_empty() {
            failures.push(format!(
                "expected holds = true, got false ({} not held)",
                dropped.join(", ")
            ));
        } else if !want && dropped.is_empty() {
            failures.push("expected holds = false, got true (every load is held)".to_string());
        }
    }
    (failures, checked)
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
    let digits = (6 - 1 - x.abs().log10().floor() as i32).clamp(0, 12) as usize;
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

fn vector(v: &[f64]) -> String {
    let rounded: Vec<String> = v
        .iter()
        .map(|&x| num(if x.abs() < 5e-7 { 0.0 } else { x }))
        .collect();
    format!("[{}]", rounded.join(", "))
}

/// Counts results and decides the exit status: 0 all passed, 1 some expectation failed,
/// 2 some file was bad.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Summary {
    pub passed: usize,
    pub failed: usize,
    pub errors: usize,
}

impl Summary {
    pub fn add(&mut self, r: &FileResult) {
        match &r.outcome {
            Outcome::Error(_) => self.errors += 1,
            _ if r.passed() => self.passed += 1,
            _ => self.failed += 1,
        }
    }

    pub fn exit_code(&self) -> u8 {
        if self.errors > 0 {
            2
        } else if self.failed > 0 {
            1
        } else {
            0
        }
    }

    /// `N passed, M failed` and `, K errors` when some file could not be read.
    pub fn line(&self) -> String {
        let mut s = format!("{} passed, {} failed", self.passed, self.failed);
        if self.errors > 0 {
            s.push_str(&format!(", {} errors", self.errors));
        }
        s
    }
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
        assert_eq!(num(-2.5e-9), "-0.0000000025");
        assert_eq!(vector(&[0.0, -1e-12, 1.0]), "[0, 0, 1]");
    }
}
