//! Running the pipeline over many inputs: what to read (files, directories walked, standard
//! input), reading it, and analysing in parallel while results come back in input order, a
//! bounded chunk at a time. `grasp analyze`, `grasp check` and the benchmarks share it.

use std::ffi::OsStr;
use std::io::{self, Read};
use std::path::{Path, PathBuf};

use crate::error::{Error, InputError, ReadError};
use crate::input::MAX_INPUT_BYTES;
use crate::model::Grasp;
use crate::report::{ErrorRecord, Record, Report};
use crate::{Analysis, Options};

/// Where one grasp comes from. Paths stay OS strings; only their display is lossy.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord)]
pub enum Source {
    Stdin,
    Path(PathBuf),
}

impl Source {
    /// `-` is standard input; anything else a path.
    pub fn from_arg(arg: &OsStr) -> Source {
        if arg == "-" {
            Source::Stdin
        } else {
            Source::Path(PathBuf::from(arg))
        }
    }

    /// The `source` of its records: the path as given (lossily, if not UTF-8), `-` for stdin.
    pub fn display(&self) -> String {
        match self {
            Source::Stdin => "-".into(),
            Source::Path(p) => p.to_string_lossy().into_owned(),
        }
    }

    /// The bytes, up to the size limit (a larger input is an input error).
    pub fn read(&self) -> Result<Vec<u8>, Error> {
        let limit = MAX_INPUT_BYTES as u64;
        let bytes = match self {
            Source::Stdin => {
                let mut bytes = Vec::new();
                io::stdin()
                    .take(limit + 1)
                    .read_to_end(&mut bytes)
                    .map_err(ReadError::from)?;
                bytes
            }
            Source::Path(p) => {
                let meta = std::fs::metadata(p).map_err(ReadError::from)?;
                if meta.is_dir() {
                    return Err(ReadError::from(io::Error::other("is a directory")).into());
                }
                if meta.is_file() && meta.len() > limit {
                    return Err(too_large(meta.len()).into());
                }
                if meta.is_file() {
                    std::fs::read(p).map_err(ReadError::from)?
                } else {
                    // A pipe or device named on the command line (`<(…)`): read as a stream.
                    let mut bytes = Vec::new();
                    std::fs::File::open(p)
                        .and_then(|f| f.take(limit + 1).read_to_end(&mut bytes))
                        .map_err(ReadError::from)?;
                    bytes
                }
            }
        };
        if bytes.len() as u64 > limit {
            return Err(too_large(bytes.len() as u64).into());
        }
        Ok(bytes)
    }
}

fn too_large(len: u64) -> InputError {
    InputError::new(format!(
        "file is {len} bytes; grasp files are limited to {MAX_INPUT_BYTES} bytes"
    ))
}

/// One thing a run reports on: an input to analyse, or a path that yielded none.
#[derive(Debug)]
pub enum Entry {
    Input(Source),
    /// A path that could not be read or walked, or a directory with no grasp files.
    Unreadable(Source, Error),
}

impl Entry {
    pub fn source(&self) -> &Source {
        match self {
            Entry::Input(s) | Entry::Unreadable(s, _) => s,
        }
    }
}

/// Whether the walk takes a file of this name (`*.toml`).
fn is_grasp_file(path: &Path) -> bool {
    path.extension().is_some_and(|e| e == "toml")
}

/// Expand the arguments, in order: a directory becomes its grasp files (recursively, sorted;
/// regular files and symlinks to them only, symbolic links to directories not followed), any
/// other path is taken as given, `-` is standard input. Walk errors and directories without
/// grasp files are entries too, so that they are reported, not skipped.
pub fn collect(args: &[impl AsRef<OsStr>]) -> Vec<Entry> {
    let mut entries = Vec::new();
    for arg in args {
        let source = Source::from_arg(arg.as_ref());
        let Source::Path(path) = &source else {
            entries.push(Entry::Input(source));
            continue;
        };
        match std::fs::metadata(path) {
            Ok(m) if m.is_dir() => {
                let before = entries.len();
                let mut found = Vec::new();
                walk(path, &mut found, &mut entries);
                found.sort();
                let none = found.is_empty() && entries.len() == before;
                entries.extend(found.into_iter().map(|p| Entry::Input(Source::Path(p))));
                if none {
                    let why = io::Error::other(format!(
                        "no grasp files (*.toml) found in {}",
                        path.to_string_lossy()
                    ));
                    entries.push(Entry::Unreadable(source, ReadError::from(why).into()));
                }
            }
            Ok(_) => entries.push(Entry::Input(source)),
            Err(e) => entries.push(Entry::Unreadable(source, ReadError::from(e).into())),
        }
    }
    entries
}

fn walk(dir: &Path, found: &mut Vec<PathBuf>, errors: &mut Vec<Entry>) {
    let unreadable = |path: &Path, e: io::Error| {
        Entry::Unreadable(Source::Path(path.to_path_buf()), ReadError::from(e).into())
    };
    let list = match std::fs::read_dir(dir) {
        Ok(list) => list,
        Err(e) => return errors.push(unreadable(dir, e)),
    };
    for entry in list {
        let entry = match entry {
            Ok(entry) => entry,
            Err(e) => {
                errors.push(unreadable(dir, e));
                continue;
            }
        };
        let path = entry.path();
        let kind = match entry.file_type() {
            Ok(kind) => kind,
            Err(e) => {
                errors.push(unreadable(&path, e));
                continue;
            }
        };
        if kind.is_dir() {
            walk(&path, found, errors);
        } else if is_grasp_file(&path) {
            // Regular files, and symbolic links to them; pipes, sockets and devices would
            // block or mislead a walk.
            let regular = kind.is_file()
                || (kind.is_symlink() && std::fs::metadata(&path).is_ok_and(|m| m.is_file()));
            if regular {
                found.push(path);
            }
        }
    }
}

/// The exit status of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExitStatus {
    /// Every file analysed (and, for `check`, passed).
    Success,
    /// Some expectation failed.
    Failed,
    /// Some file was bad or unreadable, or a usage error.
    Error,
}

impl ExitStatus {
    pub fn code(self) -> u8 {
        match self {
            ExitStatus::Success => 0,
            ExitStatus::Failed => 1,
            ExitStatus::Error => 2,
        }
    }
}

/// A worker pool of `jobs` threads (default: one per core).
pub fn pool(jobs: Option<usize>) -> Result<rayon::ThreadPool, rayon::ThreadPoolBuildError> {
    let mut builder = rayon::ThreadPoolBuilder::new();
    if let Some(n) = jobs {
        builder = builder.num_threads(n);
    }
    builder.build()
}

/// Apply `work` to every item on `pool`, `chunk` items at a time, and give the results to
/// `sink` in input order. Memory holds one chunk of results; `sink`'s first error stops
/// the run.
pub fn for_each_ordered<T: Send, R: Send, E>(
    pool: &rayon::ThreadPool,
    items: Vec<T>,
    chunk: usize,
    work: impl Fn(T) -> R + Sync,
    mut sink: impl FnMut(R) -> Result<(), E>,
) -> Result<(), E> {
    use rayon::prelude::*;
    let mut items = items.into_iter();
    loop {
        let part: Vec<T> = items.by_ref().take(chunk.max(1)).collect();
        if part.is_empty() {
            return Ok(());
        }
        let results: Vec<R> = pool.install(|| part.into_par_iter().map(&work).collect());
        for r in results {
            sink(r)?;
        }
    }
}

/// One analysed input: the grasp and its analysis, or why there is none.
#[derive(Debug)]
pub struct Analysed {
    pub source: String,
    pub result: Result<(Grasp, Analysis), Error>,
}

impl Analysed {
    /// Read, load and analyse one input.
    pub fn run(source: &Source, options: &Options) -> Analysed {
        let result = source
            .read()
            .and_then(|bytes| crate::load(&bytes, &options.settings))
            .and_then(|grasp| crate::analyze(&grasp, options).map(|a| (grasp, a)));
        Analysed {
            source: source.display(),
            result,
        }
    }

    /// An entry that yielded no input.
    pub fn unreadable(source: &Source, error: Error) -> Analysed {
        Analysed {
            source: source.display(),
            result: Err(error),
        }
    }

    /// Its JSON record.
    pub fn record(&self) -> Record<'_> {
        match &self.result {
            Ok((grasp, analysis)) => {
                Record::Report(Box::new(Report::new(&self.source, grasp, analysis)))
            }
            Err(e) => Record::Error(ErrorRecord::new(&self.source, e)),
        }
    }
}
