//! `grasp`: grasp maps, exact-cone force closure, grasp quality and load holding.
//!
//! Data flows one way: [`input`] parses and validates a TOML grasp file into a typed
//! [`model::Grasp`]; [`grasp_map`] builds G; [`closure`], [`quality`] and [`loads`] analyse
//! it; [`report`] turns the results into the JSON record. The mathematics is fixed in the
//! project's theory page (README, "Theory"), whose section numbers the modules cite.

pub mod check;
pub mod closure;
pub mod contact;
pub mod error;
pub mod frames;
pub mod grasp_map;
pub mod hull;
pub mod input;
pub mod loads;
pub mod model;
pub mod quality;
pub mod report;
pub mod settings;
pub mod socp;
pub mod sphere;

pub use error::InputError;
pub use model::Grasp;
pub use report::{Record, Report};
pub use settings::Settings;

/// What an analysis computes beyond the grasp map and closure.
#[derive(Debug, Clone, Default)]
pub struct Options {
    pub settings: Settings,
    /// Compute the `quality` object (theory §5).
    pub quality: bool,
    /// Also compute quality on N-edge inscribed pyramids, for comparison.
    pub friction_cone_edges: Option<usize>,
    /// Leave `quality.epsilon_linf` out: `grasp check` needs only ε_L1 for `min_epsilon`,
    /// and its non-JSON reports never show ε_L∞, which costs several times more.
    pub skip_epsilon_linf: bool,
}

/// A file's record together with its expectations (for `grasp check`).
#[derive(Debug, Clone)]
pub struct Analyzed {
    pub record: Record,
    pub expect: Option<model::Expect>,
}

/// Analyse one grasp file given as bytes; `source` is its path as given (`-` for stdin).
/// Never panics on bad input: every problem becomes an error record.
pub fn analyze_bytes(source: &str, bytes: &[u8], options: &Options) -> Analyzed {
    let error = |e: InputError| Analyzed {
        record: Record::Error(report::ErrorRecord::new(source, &e)),
        expect: None,
    };
    let text = match std::str::from_utf8(bytes) {
        Ok(t) => t,
        Err(e) => {
            let mut err = InputError::new(format!(
                "is not UTF-8 text (a binary file?): invalid byte at offset {}",
                e.valid_up_to()
            ));
            err.span = Some(e.valid_up_to()..e.valid_up_to());
            let valid = std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or("");
            return error(err.locate(valid));
        }
    };
    let grasp = match input::parse_grasp(text, &options.settings) {
        Ok(g) => g,
        Err(e) => return error(e),
    };
    match analyze(source, &grasp, options) {
        Ok(report) => Analyzed {
            record: Record::Report(Box::new(report)),
            expect: Some(grasp.expect),
        },
        Err(message) => error(InputError::new(format!("analysis failed: {message}"))),
    }
}

/// Analyse a validated grasp.
pub fn analyze(source: &str, grasp: &Grasp, options: &Options) -> Result<Report, String> {
    let settings = &options.settings;
    let map = grasp_map::GraspMap::new(grasp);
    let rank = grasp_map::rank(&map, settings);
    let closure = closure::closure(&map, &rank, settings)?;
    let loads = loads::loads(grasp, &map, settings)?;
    let quality = options.quality.then(|| {
        // The unresisted wrench, in normalised coordinates, is where W is thinnest.
        let weak = closure
            .unresisted_wrench
            .as_ref()
            .map(|u| map.direction_in_normalised(u));
        quality::quality(
            &map,
            &rank.singular_values,
            closure.force_closure,
            weak,
            &quality::QualityOptions {
                tolerance: settings.epsilon_tolerance,
                max_steps: settings.epsilon_max_steps,
                max_queries: settings.epsilon_max_queries,
                friction_cone_edges: options.friction_cone_edges,
                linf: !options.skip_epsilon_linf,
            },
        )
    });
    Ok(report::report(
        source, grasp, &map, &rank, &closure, loads, quality,
    ))
}
