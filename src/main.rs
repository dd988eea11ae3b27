//! The `grasp` command: a thin clap layer over the library. It parses arguments, runs,
//! and maps the outcome to an exit status; a closed stdout ends the run quietly.

use std::ffi::OsString;
use std::io::{self, IsTerminal, Write};
use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};
use grasp::batch::{self, InputFormat};
use grasp::check::{self, CheckOptions, ExitStatus, Format};
use grasp::{Options, QualityRequest, Settings};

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
  {\"rank\":6,\"force_closure\":true,\"margin\":0.09999999999999938}

  The margin is γ/(2L) = 0.1 (theory §4, L = 1): squeezing with normal force 1/2 per
  finger leaves torsional friction γ·1/2 to spare.

Exit status: 0 every file analysed, 2 some file could not be read or analysed (its
error record is on stdout, a human line on stderr) or a usage error.
The grasp file format and every report field: README.md, \"The grasp file format\".";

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
    /// Write grasps out as plain grasp files: every contact explicit (those from grippers
    /// and surface normals too), no shape or gripper needed to read them
    #[command(after_help = CONTACTS_EXAMPLE)]
    Contacts(ContactsArgs),
    /// Draw grasp files: contacts, friction cones and the certificate (SVG on stdout, or
    /// SVG/PNG files with -o)
    #[command(after_help = DRAW_EXAMPLE)]
    Draw(DrawArgs),
    /// Print a JSON Schema (draft 2020-12): of a grasp file, or of a report line
    Schema {
        #[arg(value_enum)]
        which: SchemaName,
    },
    /// Print a shell completion script (e.g. `grasp completions bash > ~/.local/share/bash-completion/completions/grasp`)
    Completions {
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Print the man page (roff) on stdout (e.g. `grasp man > ~/.local/share/man/man1/grasp.1`)
    Man,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum SchemaName {
    /// A grasp file (TOML) or JSON Lines record, unknown keys refused
    Input,
    /// A report line or an error record
    Report,
}

const CHECK_EXAMPLE: &str = "\
Example:
  $ grasp check grasps/
  ok grasps/bottle.toml
  ok grasps/box-jaw.toml
  ...
  10 passed, 0 failed

Exit status: 0 every file passed, 1 some expectation failed, 2 some file was bad or
unreadable, a directory held no grasp files, or a usage error.
A file without [expect] is expected to be force-closure.";

const CONTACTS_EXAMPLE: &str = "\
Example:
  $ grasp contacts grasps/box-jaw.toml > box-jaw-contacts.toml
  $ grasp contacts grasps/ -o derived/     # one file per grasp: derived/NAME.toml

Analysing the written file gives the same verdicts and numbers as the original (the
report's shape summary and the contacts' gripper fields aside).
Exit status: 0 every grasp written, 2 some grasp could not be read or loaded or its
file written (a line on stderr each), or a usage error.";

#[derive(clap::Args)]
struct ContactsArgs {
    /// Grasp files and directories (searched recursively for *.toml, *.jsonl and *.ndjson);
    /// `-` reads one file from standard input
    #[arg(required = true, value_name = "PATH")]
    paths: Vec<OsString>,
    /// Write one file per grasp into DIR (created if missing; NAME.toml after the input,
    /// NAME-LINE.toml for a JSON Lines record) instead of one grasp on stdout
    #[arg(long, short = 'o', value_name = "DIR")]
    output_dir: Option<std::path::PathBuf>,
    /// How inputs are read
    #[arg(long, value_enum, value_name = "FORMAT", default_value_t = InputName::Auto)]
    input: InputName,
    #[command(flatten)]
    jobs: JobsArg,
}

const DRAW_EXAMPLE: &str = "\
Example:
  $ grasp draw grasps/three-finger.toml > three-finger.svg
  $ grasp draw --view iso -o tray.png grasps/tray.toml
  $ grasp draw -o pictures/ grasps/*.toml        # pictures/box-soft-fingers.svg, ...

Exit status: 0 every file drawn, 2 some file could not be read or analysed (its error
line is on stderr, and it gets no picture) or a usage error.
How to read a picture: README.md, \"grasp draw\".";

#[derive(clap::Args)]
struct DrawArgs {
    /// Grasp files (TOML); `-` reads one file from standard input
    #[arg(required = true, value_name = "FILE")]
    files: Vec<OsString>,
    /// Write to a file (.svg or .png, one input) or a directory (one picture per input,
    /// named after it: grasps/tray.toml → DIR/tray.svg) instead of SVG on stdout
    #[arg(short = 'o', long = "output", value_name = "OUT")]
    output: Option<std::path::PathBuf>,
    /// Pictures in a directory as svg or png (default: svg; a file's own extension decides)
    #[arg(long, value_enum, value_name = "FORMAT")]
    format: Option<PictureFormat>,
    /// Which view of a spatial grasp: all is a 2×2 sheet (top, iso / front, side); planar
    /// grasps always get their one view
    #[arg(long, value_enum, default_value_t = ViewName::All)]
    view: ViewName,
    /// Compute ε_L1 and show it in the title
    #[arg(long)]
    quality: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum PictureFormat {
    Svg,
    Png,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ViewName {
    /// Isometric, from (1, -1, 1)
    Iso,
    /// From -y: x right, z up
    Front,
    /// From +z: x right, y up
    Top,
    /// From +x: y right, z up
    Side,
    /// All four on one sheet
    All,
}

#[derive(clap::Args)]
struct CheckArgs {
    /// Grasp files and directories (searched recursively for *.toml, *.jsonl and *.ndjson);
    /// `-` reads one file from standard input
    #[arg(required = true, value_name = "PATH")]
    paths: Vec<OsString>,
    /// Report format
    #[arg(long, value_enum, default_value_t = FormatName::Brief)]
    format: FormatName,
    /// How inputs are read
    #[arg(long, value_enum, value_name = "FORMAT", default_value_t = InputName::Auto)]
    input: InputName,
    /// Print failures, errors and the summary only
    #[arg(long, short = 'q')]
    quiet: bool,
    /// Colour the brief format: auto (on a terminal, unless NO_COLOR is set), always, never
    #[arg(long, value_enum, value_name = "WHEN", default_value_t = ColorWhen::Auto)]
    color: ColorWhen,
    #[command(flatten)]
    jobs: JobsArg,
    #[command(flatten)]
    sampling: SamplingArgs,
    /// Relative gap at which ε stops, for files that expect min_epsilon
    #[arg(long, value_name = "TOL", default_value_t = Settings::default().epsilon.tolerance, value_parser = positive_f64)]
    epsilon_tolerance: f64,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ColorWhen {
    Auto,
    Always,
    Never,
}

impl ColorWhen {
    /// Decided once: a terminal on stdout, no `NO_COLOR`, not a dumb terminal.
    fn enabled(self) -> bool {
        match self {
            ColorWhen::Always => true,
            ColorWhen::Never => false,
            ColorWhen::Auto => {
                io::stdout().is_terminal()
                    && std::env::var_os("NO_COLOR").is_none_or(|v| v.is_empty())
                    && std::env::var_os("TERM").is_none_or(|t| t != "dumb")
            }
        }
    }
}

/// How inputs are read.
#[derive(Clone, Copy, clap::ValueEnum)]
enum InputName {
    /// By name: *.jsonl and *.ndjson are JSON Lines, the rest (and stdin) TOML
    Auto,
    /// Every input is a TOML grasp file
    Toml,
    /// Every input is JSON Lines: one grasp per line, the TOML format's keys as a JSON
    /// object, plus an optional "id"
    Jsonl,
}

impl From<InputName> for InputFormat {
    fn from(i: InputName) -> InputFormat {
        match i {
            InputName::Auto => InputFormat::Auto,
            InputName::Toml => InputFormat::Toml,
            InputName::Jsonl => InputFormat::JsonLines,
        }
    }
}

#[derive(clap::Args)]
struct JobsArg {
    /// Files analysed at once (default: one per core)
    #[arg(long, short = 'j', value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1024))]
    jobs: Option<u32>,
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

impl From<FormatName> for Format {
    fn from(f: FormatName) -> Format {
        match f {
            FormatName::Brief => Format::Brief,
            FormatName::Junit => Format::Junit,
            FormatName::Github => Format::Github,
            FormatName::Json => Format::Json,
        }
    }
}

#[derive(clap::Args)]
struct AnalyzeArgs {
    /// Grasp files and directories (searched recursively for *.toml, *.jsonl and *.ndjson);
    /// `-` reads one file from standard input
    #[arg(required = true, value_name = "PATH")]
    paths: Vec<OsString>,
    /// Indent the JSON (one object per file, still in input order)
    #[arg(long)]
    pretty: bool,
    /// How inputs are read
    #[arg(long, value_enum, value_name = "FORMAT", default_value_t = InputName::Auto)]
    input: InputName,
    #[command(flatten)]
    jobs: JobsArg,
    #[command(flatten)]
    quality: QualityArgs,
    /// Add the `friction` object: the least factor on every μ and γ that still closes, with
    /// a certificate at each end of its bracket
    #[arg(long)]
    friction: bool,
    #[command(flatten)]
    sampling: SamplingArgs,
}

#[derive(clap::Args)]
struct SamplingArgs {
    /// Samples for files with an [uncertainty] table (overrides its `samples`)
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..=grasp::input::MAX_SAMPLES))]
    samples: Option<u64>,
    /// Seed of the noise for files with an [uncertainty] table (overrides its `seed`)
    #[arg(long, value_name = "S", value_parser = clap::value_parser!(u64).range(0..=(1u64 << 53)))]
    seed: Option<u64>,
}

#[derive(clap::Args)]
struct QualityArgs {
    /// Add the `quality` object: Ferrari–Canny ε (L1 and L∞) on exact cones with proven
    /// bounds, σ_min, isotropy and ellipsoid volume
    #[arg(long)]
    quality: bool,
    /// Relative gap (upper − lower) / upper at which ε stops
    #[arg(long, value_name = "TOL", default_value_t = Settings::default().epsilon.tolerance, value_parser = positive_f64)]
    epsilon_tolerance: f64,
    /// Also compute ε on N-edge inscribed pyramids (`quality.linearized`), as GraspIt! and
    /// Dex-Net do; implies --quality
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(3..=1024))]
    friction_cone_edges: Option<u32>,
}

impl QualityArgs {
    fn options(&self) -> Options {
        let mut options = Options {
            quality: (self.quality || self.friction_cone_edges.is_some()).then_some(
                QualityRequest {
                    linf: true,
                    friction_cone_edges: self.friction_cone_edges.map(|n| n as usize),
                },
            ),
            ..Options::default()
        };
        options.settings.epsilon.tolerance = self.epsilon_tolerance;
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
    // Help and usage errors are written here, not by clap, so that a failed write is seen.
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            return match e.print() {
                Ok(()) => ExitCode::from(e.exit_code().clamp(0, 255) as u8),
                Err(w) if w.kind() == io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
                Err(w) => {
                    let _ = writeln!(io::stderr(), "error: cannot write output: {w}");
                    ExitCode::from(ExitStatus::Error.code())
                }
            }
        }
    };
    let status = match cli.command {
        Command::Analyze(args) => analyze(args),
        Command::Check(args) => check(args),
        Command::Contacts(args) => contacts(args),
        Command::Draw(args) => draw(args),
        Command::Schema { which } => print(match which {
            SchemaName::Input => grasp::schema::INPUT.as_bytes(),
            SchemaName::Report => grasp::schema::REPORT.as_bytes(),
        }),
        Command::Completions { shell } => {
            let mut out = Vec::new();
            clap_complete::generate(shell, &mut Cli::command(), "grasp", &mut out);
            print(&out)
        }
        Command::Man => {
            let mut out = Vec::new();
            clap_mangen::Man::new(Cli::command())
                .render(&mut out)
                .and_then(|()| print(&out))
        }
    };
    match status {
        Ok(status) => ExitCode::from(status.code()),
        // `grasp … | head` closes the pipe early: that is how a reader says it has enough.
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
        Err(e) => {
            let _ = writeln!(io::stderr(), "error: cannot write output: {e}");
            ExitCode::from(ExitStatus::Error.code())
        }
    }
}

fn print(bytes: &[u8]) -> io::Result<ExitStatus> {
    let mut out = io::stdout().lock();
    out.write_all(bytes)?;
    out.flush()?;
    Ok(ExitStatus::Success)
}

/// Usage errors found after clap: printed, exit 2.
fn usage(message: &str) -> io::Result<ExitStatus> {
    let _ = writeln!(io::stderr(), "error: {message}");
    Ok(ExitStatus::Error)
}

fn worker_pool(jobs: &JobsArg) -> io::Result<rayon::ThreadPool> {
    batch::pool(jobs.jobs.map(|n| n as usize)).map_err(io::Error::other)
}

fn stdin_once(paths: &[OsString]) -> bool {
    paths.iter().filter(|p| *p == "-").count() <= 1
}

fn check(args: CheckArgs) -> io::Result<ExitStatus> {
    if !stdin_once(&args.paths) {
        return usage("`-` (standard input) can be given only once");
    }
    let format = Format::from(args.format);
    let mut options = CheckOptions::default();
    options.settings.epsilon.tolerance = args.epsilon_tolerance;
    options.quality.linf = format.prints_quality();
    options.samples = args.sampling.samples.map(|n| n as usize);
    options.seed = args.sampling.seed;
    let entries = batch::collect(&args.paths);
    let pool = worker_pool(&args.jobs)?;
    let total = entries.len();
    let bar = (io::stderr().is_terminal() && total >= 200).then(|| {
        let bar = indicatif::ProgressBar::new(total as u64);
        if let Ok(style) =
            indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} files {eta}")
        {
            bar.set_style(style);
        }
        bar
    });
    let stdout = io::stdout();
    let mut out = io::BufWriter::new(stdout.lock());
    let mut err = io::stderr();
    let style = check::Style {
        color: args.color.enabled(),
        quiet: args.quiet,
        step_summary: std::env::var_os("GITHUB_STEP_SUMMARY")
            .filter(|p| !p.is_empty() && format == Format::Github)
            .map(Into::into),
    };
    let summary = check::run(
        entries,
        args.input.into(),
        &options,
        format,
        &style,
        &pool,
        &mut out,
        &mut err,
        &mut |done| {
            if let Some(bar) = &bar {
                bar.set_position(done as u64);
            }
        },
    )?;
    if let Some(bar) = bar {
        bar.finish_and_clear();
    }
    out.flush()?;
    Ok(summary.exit_status())
}

fn contacts(args: ContactsArgs) -> io::Result<ExitStatus> {
    if !stdin_once(&args.paths) {
        return usage("`-` (standard input) can be given only once");
    }
    let entries = batch::collect(&args.paths);
    let output = match &args.output_dir {
        Some(dir) => {
            if let Err(e) = std::fs::create_dir_all(dir) {
                return usage(&format!("cannot create {}: {e}", dir.display()));
            }
            batch::ContactsOutput::Directory(dir)
        }
        // Several grasps on stdout would not be one grasp file.
        None => match entries.as_slice() {
            [batch::Entry::Input(source)]
                if InputFormat::from(args.input).is_json_lines(source) =>
            {
                return usage(
                    "a JSON Lines input can hold several grasps: give --output-dir DIR to write one file each",
                )
            }
            [_] => batch::ContactsOutput::Stdout,
            _ => return usage("several grasps: give --output-dir DIR to write one file each"),
        },
    };
    let pool = worker_pool(&args.jobs)?;
    let stdout = io::stdout();
    let mut out = io::BufWriter::new(stdout.lock());
    let status = batch::contacts(
        entries,
        args.input.into(),
        &Settings::default(),
        output,
        &pool,
        &mut out,
        &mut io::stderr(),
    )?;
    out.flush()?;
    Ok(status)
}

fn analyze(args: AnalyzeArgs) -> io::Result<ExitStatus> {
    if !stdin_once(&args.paths) {
        return usage("`-` (standard input) can be given only once");
    }
    let mut options = args.quality.options();
    options.friction = args.friction;
    options.samples = args.sampling.samples.map(|n| n as usize);
    options.seed = args.sampling.seed;
    let pool = worker_pool(&args.jobs)?;
    let entries = batch::collect(&args.paths);
    let stdout = io::stdout();
    // A batch's records are a few kilobytes each: 64 KiB writes them about twenty to a
    // `write`, not two or three.
    let mut out = io::BufWriter::with_capacity(1 << 16, stdout.lock());
    let status = batch::analyze(
        entries,
        args.input.into(),
        &options,
        args.pretty,
        &pool,
        &mut out,
        &mut io::stderr(),
    )?;
    out.flush()?;
    Ok(status)
}

fn draw(args: DrawArgs) -> io::Result<ExitStatus> {
    use grasp::draw::{self, DrawOptions, Format, Target, ViewChoice};
    if !stdin_once(&args.files) {
        return usage("`-` (standard input) can be given only once");
    }
    let format = args.format.map(|f| match f {
        PictureFormat::Svg => Format::Svg,
        PictureFormat::Png => Format::Png,
    });
    let target = match Target::new(args.output.as_deref(), format, args.files.len()) {
        Ok(t) => t,
        Err(message) => return usage(&message),
    };
    let options = DrawOptions {
        view: match args.view {
            ViewName::Iso => ViewChoice::Iso,
            ViewName::Front => ViewChoice::Front,
            ViewName::Top => ViewChoice::Top,
            ViewName::Side => ViewChoice::Side,
            ViewName::All => ViewChoice::All,
        },
        quality: args.quality,
    };
    let sources: Vec<batch::Source> = args
        .files
        .iter()
        .map(|f| batch::Source::from_arg(f))
        .collect();
    let pool = worker_pool(&JobsArg { jobs: None })?;
    let stdout = io::stdout();
    let mut out = io::BufWriter::new(stdout.lock());
    let status = draw::run(
        &sources,
        &options,
        &target,
        &pool,
        &mut out,
        &mut io::stderr(),
    )?;
    out.flush()?;
    Ok(status)
}

#[cfg(test)]
mod tests {
    #[test]
    fn cli_definition_is_consistent() {
        use clap::CommandFactory;
        super::Cli::command().debug_assert();
    }
}
