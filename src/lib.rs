//! `grasp`: grasp maps, exact-cone force closure, grasp quality and load holding.
//!
//! One pipeline, used by `grasp analyze`, `grasp check` and the benchmarks alike:
//!
//! 1. [`load`]: bytes → a validated [`Grasp`] ([`input`] parses and checks every key,
//!    including the `[expect]` rules; [`model`] is the typed result).
//! 2. [`analyze`]: [`Grasp`] → [`Analysis`]: the grasp map G, G_L and G_c ([`grasp_map`]),
//!    force closure with a checked certificate ([`closure`], [`certificate`]), loads
//!    ([`loads`]) and, when asked, quality ([`quality`]).
//! 3. [`report`]: the JSON records, borrowed from the grasp and its analysis.
//!
//! [`batch`] runs the pipeline over many inputs in parallel, in input order, and
//! [`check`] compares analyses with the files' expectations. Errors are typed by kind
//! ([`Error`]). The mathematics is `docs/theory.md`, whose section numbers the modules cite.

pub mod batch;
pub mod certificate;
pub mod check;
pub mod closure;
pub mod contact;
pub mod draw;
pub mod error;
pub mod frames;
pub mod friction;
pub mod geometry;
pub mod grasp_map;
pub mod hull;
pub mod input;
pub mod ipm;
pub mod loads;
pub mod model;
pub mod program;
pub mod quality;
pub mod report;
pub mod robust;
pub mod schema;
pub mod settings;
pub mod socp;
pub mod sphere;
pub mod text;
pub mod vector;

pub use error::{Error, InputError};
pub use model::Grasp;
pub use settings::{Options, QualityRequest, Settings};

/// Everything computed about one grasp.
#[derive(Debug, Clone)]
pub struct Analysis {
    pub map: grasp_map::GraspMap,
    pub rank: grasp_map::Rank,
    pub closure: closure::Closure,
    /// One per `[[load]]`, in order.
    pub loads: Vec<loads::Hold>,
    pub quality: Option<quality::Quality>,
    /// With `Options::friction`.
    pub friction: Option<friction::Friction>,
    /// When the grasp has an `[uncertainty]` table.
    pub robust: Option<robust::Robust>,
}

/// Decode and validate one grasp file. Never panics on bad input. A mesh path is taken
/// relative to the current directory ([`load_at`] for a file's own directory).
pub fn load(bytes: &[u8], settings: &Settings) -> Result<Grasp, Error> {
    load_at(bytes, settings, None)
}

/// [`load`] for a file in the directory `base`: a mesh path is relative to it.
pub fn load_at(
    bytes: &[u8],
    settings: &Settings,
    base: Option<&std::path::Path>,
) -> Result<Grasp, Error> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        let at = e.valid_up_to();
        let mut err = InputError::new(format!(
            "is not UTF-8 text (a binary file?): invalid byte at offset {at}"
        ));
        err.span = Some(at..at);
        let valid = std::str::from_utf8(&bytes[..at]).unwrap_or("");
        err.locate(valid)
    })?;
    Ok(input::parse_grasp_at(text, settings, base)?)
}

/// Analyse a validated grasp.
pub fn analyze(grasp: &Grasp, options: &Options) -> Result<Analysis, Error> {
    let (map, rank) = grasp_map_of(grasp, options)?;
    let findings = analyze_map(grasp, &map, &rank, options)?;
    Ok(findings.with(map, rank))
}

/// The first stage of [`analyze`]: the grasp map and its rank (all that a report's head,
/// [`report::Head`], needs).
pub fn grasp_map_of(
    grasp: &Grasp,
    options: &Options,
) -> Result<(grasp_map::GraspMap, grasp_map::Rank), Error> {
    let map = grasp_map::GraspMap::new(grasp)?;
    let rank = grasp_map::rank(&map, &options.settings);
    Ok((map, rank))
}

/// What [`analyze`] finds after the map, before it is put with it.
#[derive(Debug)]
pub struct Findings {
    closure: closure::Closure,
    loads: Vec<loads::Hold>,
    quality: Option<quality::Quality>,
    friction: Option<friction::Friction>,
    robust: Option<robust::Robust>,
}

impl Findings {
    /// The whole analysis, with the map and rank they were found on.
    pub fn with(self, map: grasp_map::GraspMap, rank: grasp_map::Rank) -> Analysis {
        Analysis {
            map,
            rank,
            closure: self.closure,
            loads: self.loads,
            quality: self.quality,
            friction: self.friction,
            robust: self.robust,
        }
    }
}

/// The second stage of [`analyze`], on the map and rank of [`grasp_map_of`].
pub fn analyze_map(
    grasp: &Grasp,
    map: &grasp_map::GraspMap,
    rank: &grasp_map::Rank,
    options: &Options,
) -> Result<Findings, Error> {
    let settings = &options.settings;
    let closure = closure::closure(map, rank, settings)?;
    let loads = loads::loads(grasp, map, rank, closure.force_closure(), settings)?;
    let quality = options.quality.as_ref().map(|request| {
        // Where W is thinnest when the grasp is open: the unresisted wrench, else the
        // margin program's (unchecked) dual direction, in normalised coordinates.
        let weak = match &closure.verdict {
            closure::Verdict::Open {
                unresisted_wrench, ..
            } => unresisted_wrench
                .as_ref()
                .or(closure.dual_wrench.as_ref())
                .map(|w| map.file_dual_to_normalised(w)),
            closure::Verdict::Closed { .. } => None,
        };
        quality::quality(
            map,
            &grasp_map::singular_values_l(map),
            closure.force_closure(),
            weak.as_deref(),
            request,
            &settings.epsilon,
        )
    });
    let friction = options
        .friction
        .then(|| friction::min_friction(map, rank, settings))
        .transpose()?;
    let robust = grasp
        .uncertainty
        .as_ref()
        .map(|u| {
            robust::robust(
                grasp,
                u,
                options.samples.unwrap_or(u.samples),
                options.seed.unwrap_or(u.seed),
                options.quality.is_some(),
                settings,
            )
        })
        .transpose()?;
    Ok(Findings {
        closure,
        loads,
        quality,
        friction,
        robust,
    })
}
