//! `grasp check`: compare each file's analysis with the `[expect]` table written in it.
//!
//! [`run`] is the whole batch: it analyses the entries in parallel, compares each with its
//! expectations ([`compare`]), hands the results in sorted order to the chosen format's
//! reporter ([`format`]), and counts them into a [`Summary`], which decides the exit status.

pub mod format;

use std::io::{self, Write};

use serde::Serialize;

use crate::batch::{self, Entry, InputFormat, Job};
use crate::error::Error;
use crate::model::Grasp;
use crate::report::ErrorRecord;
use crate::settings::{QualityRequest, Settings};
use crate::text::{num, vector};
use crate::{Analysis, Options};

pub use crate::batch::ExitStatus;
pub use format::{Format, Style};

/// How `grasp check` analyses.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CheckOptions {
    pub settings: Settings,
    /// The quality computed for files that expect `min_epsilon`.
    pub quality: QualityRequest,
    /// Overrides of `[uncertainty]`'s `samples` and `seed`.
    pub samples: Option<usize>,
    pub seed: Option<u64>,
}

/// What became of one file (or JSON Lines record).
#[derive(Debug)]
pub struct FileResult {
    pub source: String,
    /// The input file and a JSON Lines record's line ([`crate::batch::Loaded`]).
    pub file: String,
    pub line: Option<usize>,
    /// A JSON Lines record's `id`, where it could be read.
    pub id: Option<crate::model::Id>,
    pub outcome: Outcome,
}

#[derive(Debug)]
pub enum Outcome {
    /// Analysed; `failures` lists every expectation not met (empty: passed).
    Checked {
        grasp: Box<Grasp>,
        analysis: Box<Analysis>,
        failures: Vec<String>,
        checked: Checked,
    },
    /// The file could not be read or analysed.
    Error(Error),
}

/// The expectations that were checked (after defaults), for the JSON format.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Checked {
    pub force_closure: Option<bool>,
    pub rank: Option<usize>,
    pub min_margin: Option<f64>,
    pub min_epsilon: Option<f64>,
    pub holds: Option<bool>,
    pub max_friction_scale: Option<f64>,
    pub min_force_closure_probability: Option<f64>,
}

impl FileResult {
    /// Read, load, analyse and compare one job.
    pub fn check(job: Job, options: &CheckOptions) -> FileResult {
        let loaded = job.load(&options.settings);
        let analysed = loaded.result.and_then(|grasp| {
            let analysis_options = Options {
                settings: options.settings.clone(),
                quality: grasp.expect.min_epsilon.map(|_| options.quality),
                friction: grasp.expect.max_friction_scale.is_some(),
                samples: options.samples,
                seed: options.seed,
            };
            crate::analyze(&grasp, &analysis_options).map(|a| (grasp, a))
        });
        let outcome = match analysed {
            Ok((grasp, analysis)) => {
                let (failures, checked) = compare(&grasp, &analysis);
                Outcome::Checked {
                    grasp: Box::new(grasp),
                    analysis: Box::new(analysis),
                    failures,
                    checked,
                }
            }
            Err(e) => Outcome::Error(e),
        };
        FileResult {
            source: loaded.source,
            file: loaded.file,
            line: loaded.line,
            id: loaded.id,
            outcome,
        }
    }

    pub fn passed(&self) -> bool {
        matches!(&self.outcome, Outcome::Checked { failures, .. } if failures.is_empty())
    }

    /// The error record, for a file that could not be analysed.
    pub fn error_record(&self) -> Option<ErrorRecord<'_>> {
        match &self.outcome {
            Outcome::Error(e) => Some(ErrorRecord::new(&self.source, self.id.as_ref(), e)),
            Outcome::Checked { .. } => None,
        }
    }

    /// The 1-based line of the file's `[expect]` table, when it has one.
    pub fn expect_line(&self) -> Option<usize> {
        match &self.outcome {
            Outcome::Checked { grasp, .. } => grasp.expect.line,
            Outcome::Error(_) => None,
        }
    }
}

/// Every expectation not met, as "expected X, got Y (why)". Without `[expect]` a grasp is
/// expected to be force-closure.
pub fn compare(grasp: &Grasp, a: &Analysis) -> (Vec<String>, Checked) {
    use crate::closure::{Reason, Verdict};
    let expect = &grasp.expect;
    let mut checked = Checked {
        force_closure: expect.force_closure,
        rank: expect.rank,
        min_margin: expect.min_margin,
        min_epsilon: expect.min_epsilon,
        holds: expect.holds,
        max_friction_scale: expect.max_friction_scale,
        min_force_closure_probability: expect.min_force_closure_probability,
    };
    if !expect.present {
        checked.force_closure = Some(true);
    }
    let p = a.map.wrench_dim();
    let closed = a.closure.force_closure();
    let mut failures = Vec::new();
    if let Some(want) = checked.force_closure {
        if want != closed {
            let why = match &a.closure.verdict {
                Verdict::Closed { .. } => {
                    format!("margin {}", num(a.closure.margin.unwrap_or(0.0)))
                }
                Verdict::Open {
                    reason,
                    unresisted_wrench,
                } => {
                    let mut parts = vec![match (reason, a.closure.margin) {
                        (Reason::RankDeficient, _) => format!("rank {} < {p}", a.rank.rank),
                        (Reason::WithinTolerance, Some(m)) => {
                            format!("margin {} is within the tolerance band", num(m))
                        }
                        (_, Some(m)) => format!("margin {} < 0", num(m)),
                        (_, None) => "no internal force".to_string(),
                    }];
                    if let Some(w) = unresisted_wrench {
                        parts.push(format!("unresisted wrench {}", vector(w)));
                    }
                    parts.join("; ")
                }
            };
            failures.push(format!(
                "expected force_closure = {want}, got {closed} ({why})"
            ));
        }
    }
    if let Some(want) = checked.rank {
        if want != a.rank.rank {
            failures.push(format!("expected rank = {want}, got {}", a.rank.rank));
        }
    }
    if let Some(want) = checked.min_margin {
        match a.closure.margin {
            Some(m) if m >= want => {}
            Some(m) => failures.push(format!("expected margin ≥ {}, got {}", num(want), num(m))),
            None => failures.push(format!(
                "expected margin ≥ {}, got none (no internal force exists)",
                num(want)
            )),
        }
    }
    if let (Some(want), Some(q)) = (checked.min_epsilon, &a.quality) {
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
        let dropped: Vec<String> = a
            .loads
            .iter()
            .enumerate()
            .filter(|(_, l)| !l.holds())
            .map(|(i, _)| match &grasp.loads[i].name {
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
    if let (Some(want), Some(f)) = (checked.max_friction_scale, &a.friction) {
        match f.min_scale {
            Some((_, upper)) if upper <= want => {}
            Some((lower, upper)) => failures.push(format!(
                "expected friction scale ≤ {}, got {} (closes from λ in [{}, {}])",
                num(want),
                num(upper),
                num(lower),
                num(upper)
            )),
            None => failures.push(format!(
                "expected friction scale ≤ {}, got none (no friction suffices)",
                num(want)
            )),
        }
    }
    if let (Some(want), Some(r)) = (checked.min_force_closure_probability, &a.robust) {
        if r.interval.0 < want {
            failures.push(format!(
                "expected force-closure probability ≥ {}, got {} (95 % interval [{}, {}], {} samples)",
                num(want),
                num(r.force_closure_probability),
                num(r.interval.0),
                num(r.interval.1),
                r.samples
            ));
        }
    }
    (failures, checked)
}

/// Counts results and decides the exit status.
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

    pub fn exit_status(&self) -> ExitStatus {
        if self.errors > 0 {
            ExitStatus::Error
        } else if self.failed > 0 {
            ExitStatus::Failed
        } else {
            ExitStatus::Success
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

/// Check every entry (sorted by path, each once; a JSON Lines input line by line), report
/// each to `format`'s reporter on `out` (errors also on `err` for the formats that do not
/// show them), and return the counts. `progress` is told how many are done now and then.
#[allow(clippy::too_many_arguments)]
pub fn run(
    entries: Vec<Entry>,
    input: InputFormat,
    options: &CheckOptions,
    format: Format,
    style: &Style,
    pool: &rayon::ThreadPool,
    out: &mut dyn Write,
    err: &mut dyn Write,
    progress: &mut dyn FnMut(usize),
) -> io::Result<Summary> {
    let mut entries = entries;
    entries.sort_by(|a, b| a.source().cmp(b.source()));
    entries.dedup_by(|a, b| matches!((&*a, &*b), (Entry::Input(x), Entry::Input(y)) if x == y));
    let mut reporter = format.reporter(style);
    let mut summary = Summary::default();
    let mut done = 0;
    batch::for_each_ordered(
        pool,
        batch::jobs(entries, input),
        256,
        |job: Job| FileResult::check(job, options),
        |r| -> io::Result<()> {
            summary.add(&r);
            if let (Some(e), false) = (r.error_record(), format.shows_errors()) {
                writeln!(err, "{}", e.human())?;
            }
            reporter.file(&r, out)?;
            done += 1;
            if done % 256 == 0 {
                progress(done);
            }
            Ok(())
        },
    )?;
    reporter.finish(&summary, out)?;
    Ok(summary)
}
