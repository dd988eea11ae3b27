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

  $ grasp analyze pinch.toml | jq '{rank, force_closure, margin: .closure.margin}'
  {\"rank\": 6, \"force_closure\": true, \"margin\": 0.1}";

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
}

#[derive(clap::Args)]
struct AnalyzeArgs {
    /// Grasp files (TOML); `-` reads one file from standard input
    #[arg(required = true, value_name = "FILE")]
    files: Vec<String>,
    /// Indent the JSON (one object per file, still in input order)
    #[arg(long)]
    pretty: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Analyze(args) => analyze(args),
    }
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
    let options = Options::default();
    if args.files.iter().filter(|f| *f == "-").count() > 1 {
        eprintln!("error: `-` (standard input) can be given only once");
        return ExitCode::from(2);
    }
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut bad = false;
    // Files are analysed in parallel in chunks and printed in input order.
    for chunk in args.files.chunks(512) {
        let records: Vec<Record> = chunk
            .par_iter()
            .map(|path| match read_input(path) {
                Ok(bytes) => grasp::analyze_bytes(path, &bytes, &options).record,
                Err(message) => Record::Error(grasp::report::ErrorRecord::new(
                    path,
                    &grasp::InputError::new(message),
                )),
            })
            .collect();
        for record in &records {
            if let Record::Error(e) = record {
                bad = true;
                eprintln!("{}", e.human());
            }
            let line = if args.pretty {
                serde_json::to_string_pretty(record)
            } else {
                serde_json::to_string(record)
            };
            let line = line.expect("records serialise");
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
