//! The `grasp` command: a thin clap layer over the library.

use std::io::{Read, Write};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use grasp::{Options, Record};

const EXAMPLE: &str = "\
Example:
  $ cat pinch.toml
  [defaults]
  type = \"soft-finger\"
  mu = 0.5
  gamma = 0.2
  [[contact]]
  position = [0.0, -1.0, 0.0]
  normal = [0.0, 1.0, 0.0]
  [[contact]]
  position = [0.0, 1.0, 0.0]
  normal = [0.0, -1.0, 0.0]

  $ grasp analyze pinch.toml | jq -c '{rank, force_closure, margin: .closure.margin}'
  {\"rank\":6,\"force_closure\":true,\"margin\":0.10000000008111731}

  The margin is γ/2 (theory §4): squeezing with normal force 1/2 per finger leaves
  torsional friction γ·1/2 to spare.";

#[derive(Parser)]
#[command(name = "grasp", version, about = "Grasp evaluator: grasp map, exact-cone force closure, quality and loads", after_help = EXAMPLE)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Analyse grasp files: grasp map, rank, force closure (JSON Lines on stdout)
    #[command(after_help = EXAMPLE)]
    Analyze(AnalyzeArgs),
    /// Check grasp files against the [expect] tables written in them (for CI)
    #[command(after_help = CHECK_EXAMPLE)]
    Check(CheckArgs),
}

const CHECK_EXAMPLE: &str = "\
Example:
  $ grasp check grasps/
  ok grasps/box-point-contacts.toml
  ok grasps/box-soft-fingers.toml
  ...
  7 passed, 0 failed

Exit status: 0 every file passed, 1 some expectation failed, 2 some file was bad.
A file without [expect] is expected to be force-closure.";

#[derive(clap::Args)]
struct CheckArgs {
    /// Grasp files and directories (searched recursively for *.toml)
    #[arg(required = true, value_name = "PATH")]
    paths: Vec<String>,
    /// Report format
    #[arg(long, value_enum, default_value_t = FormatName::Brief)]
    format: FormatName,
    /// Files analysed at once (default: one per core)
    #[arg(long, short = 'j', value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1024))]
    jobs: Option<u32>,
    /// Relative gap at which ε stops, for files that expect min_epsilon
    #[arg(long, value_name = "TOL", default_value_t = 1e-3, value_parser = positive_f64)]
    epsilon_tolerance: f64,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum FormatName {
    /// A line per file, then `N passed, M failed`
    Brief,
    /// JUnit XML (one testcase per file)
    Junit,
    /// GitHub Actions `::error` annotations
    Github,
    /// The analyze records with an `expect` object added (JSON Lines). The only format
    /// that shows ε_L∞, so the only one that computes it for `min_epsilon` files
    Json,
}

#[derive(clap::Args)]
struct AnalyzeArgs {
    /// Grasp files (TOML); `-` reads one file from standard input
    #[arg(required = true, value_name = "FILE")]
    files: Vec<String>,
    /// Indent the JSON (one object per file, still in input order)
    #[arg(long)]
    pretty: bool,
    #[command(flatten)]
    quality: QualityArgs,
}

#[derive(clap::Args)]
struct QualityArgs {
    /// Add the `quality` object: Ferrari–Canny ε (L1 and L∞) on exact cones with proven
    /// bounds, σ_min, isotropy and ellipsoid volume
    #[arg(long)]
    quality: bool,
    /// Relative gap (upper − lower) / upper at which ε stops
    #[arg(long, value_name = "TOL", default_value_t = 1e-3, value_parser = positive_f64)]
    epsilon_tolerance: f64,
    /// Also compute ε on N-edge inscribed pyramids (`quality.linearized`), as GraspIt! and
    /// Dex-Net do; implies --quality
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(3..=1024))]
    friction_cone_edges: Option<u32>,
}

impl QualityArgs {
    fn options(&self) -> Options {
        let mut options = Options {
            quality: self.quality || self.friction_cone_edges.is_some(),
            friction_cone_edges: self.friction_cone_edges.map(|n| n as usize),
            ..Options::default()
        };
        options.settings.epsilon_tolerance = self.epsilon_tolerance;
        options
    }
}

fn positive_f64(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(x) if x > 0.0 && x.is_finite() => Ok(x),
        _ => Err(format!("must be a number > 0, got {s}")),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Analyze(args) => analyze(args),
        Command::Check(args) => check(args),
    }
}

fn check(args: CheckArgs) -> ExitCode {
    use grasp::check::{self, Summary};
    use rayon::prelude::*;
    use std::io::IsTerminal;

    let mut options = Options::default();
    options.settings.epsilon_tolerance = args.epsilon_tolerance;
    options.skip_epsilon_linf = !matches!(args.format, FormatName::Json);
    let name = match args.format {
        FormatName::Brief => "brief",
        FormatName::Junit => "junit",
        FormatName::Github => "github",
        FormatName::Json => "json",
    };
    let mut format = check::format::by_name(name).expect("every format name has a format");
    let (files, missing) = check::collect(&args.paths);
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(n) = args.jobs {
        pool = pool.num_threads(n as usize);
    }
    let Ok(pool) = pool.build() else {
        eprintln!("error: cannot start worker threads");
        return ExitCode::from(2);
    };
    let progress = (std::io::stderr().is_terminal() && files.len() >= 200).then(|| {
        let bar = indicatif::ProgressBar::new(files.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} files {eta}")
                .expect("the template is valid"),
        );
        bar
    });
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut summary = Summary::default();
    let mut emit = |r: &check::FileResult, out: &mut dyn Write, summary: &mut Summary| {
        summary.add(r);
        if let check::Outcome::Error(e) = &r.outcome {
            if !matches!(args.format, FormatName::Brief) {
                eprintln!("{}", e.human());
            }
        }
        format.file(r, out)
    };
    for r in &missing {
        if emit(r, &mut out, &mut summary).is_err() {
            return ExitCode::from(2);
        }
    }
    // Analysed in parallel in chunks, reported in sorted path order.
    for chunk in files.chunks(256) {
        let results: Vec<check::FileResult> = pool.install(|| {
            chunk
                .par_iter()
                .map(|path| match read_input(path) {
                    Ok(bytes) => check::check_file(path, &bytes, &options),
                    Err(message) => check::FileResult {
                        path: path.clone(),
                        outcome: check::Outcome::Error(grasp::report::ErrorRecord::new(
                            path,
                            &grasp::InputError::new(message),
                        )),
                    },
                })
                .collect()
        });
        for r in &results {
            if emit(r, &mut out, &mut summary).is_err() {
                return ExitCode::from(2);
            }
        }
        if let Some(bar) = &progress {
            bar.inc(chunk.len() as u64);
        }
    }
    if let Some(bar) = progress {
        bar.finish_and_clear();
    }
    if format.finish(&summary, &mut out).is_err() || out.flush().is_err() {
        return ExitCode::from(2);
    }
    ExitCode::from(summary.exit_code())
}

fn read_input(path: &str) -> Result<Vec<u8>, String> {
    let mut bytes = Vec::new();
    let res = if path == "-" {
        std::io::stdin().read_to_end(&mut bytes).map(|_| ())
    } else {
        std::fs::File::open(path).and_then(|f| {
            f.take(grasp::input::MAX_INPUT_BYTES as u64 + 1)
                .read_to_end(&mut bytes)
                .map(|_| ())
        })
    };
    res.map(|_| bytes).map_err(|e| format!("cannot read: {e}"))
}

fn analyze(args: AnalyzeArgs) -> ExitCode {
    use rayon::prelude::*;
    let options = args.quality.options();
    if args.files.iter().filter(|f| *f == "-").count() > 1 {
        eprintln!("error: `-` (standard input) can be given only once");
        return ExitCode::from(2);
    }
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut bad = false;
    // Files are analysed in parallel in chunks and printed in input order.
    // Files are analysed and serialised in parallel, in chunks, and printed in input order.
    for chunk in args.files.chunks(512) {
        let lines: Vec<(String, Option<String>)> = chunk
            .par_iter()
            .map(|path| {
                let record = match read_input(path) {
                    Ok(bytes) => grasp::analyze_bytes(path, &bytes, &options).record,
                    Err(message) => Record::Error(grasp::report::ErrorRecord::new(
                        path,
                        &grasp::InputError::new(message),
                    )),
                };
                let line = if args.pretty {
                    serde_json::to_string_pretty(&record)
                } else {
                    serde_json::to_string(&record)
                };
                let human = match &record {
                    Record::Error(e) => Some(e.human()),
                    Record::Report(_) => None,
                };
                (line.expect("records serialise"), human)
            })
            .collect();
        for (line, human) in &lines {
            if let Some(h) = human {
                bad = true;
                eprintln!("{h}");
            }
            if writeln!(out, "{line}").is_err() {
                return ExitCode::from(2);
            }
        }
    }
    if out.flush().is_err() {
        return ExitCode::from(2);
    }
    if bad {
        ExitCode::from(2)
    } else {
        ExitCode::SUCCESS
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn cli_definition_is_consistent() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
