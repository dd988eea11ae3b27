//! Pictures of a grasp (`grasp draw`): its contacts, cones and certificate as SVG, and as
//! PNG rendered in-process ([`png`]).
//!
//! [`svg`](fn@svg) turns a validated [`Grasp`] and its [`Analysis`] into one SVG document:
//! a title line, one view (planar grasps, or `--view iso|front|top|side`) or a 2×2 sheet
//! of views ([`view`]), and a footer with a scale bar in file units and a legend. What a
//! view shows is built in [`scene`] (in file units) and written in [`svg`](mod@svg) (in
//! pixels, numbers with two decimals, so the bytes depend on the input alone).
//!
//! The contract scripts and tests read (README, "`grasp draw`"): every contact's elements
//! sit in a `<g data-contact="INDEX">` in each view (`<g class="view" data-view="…">`);
//! cones carry `class="cone"`; the certificate's elements `class="internal-force"` or
//! `class="unresisted"`; arrows are paths whose first segment `M base L tip` is the shaft;
//! the root `<svg>` has a `viewBox`.

pub mod png;
pub mod scene;
pub mod svg;
pub mod view;

use std::ffi::OsString;
use std::io;
use std::path::{Path, PathBuf};

use crate::batch::{self, ExitStatus, Job, Source};
use crate::closure::{Reason, Verdict};
use crate::error::Error;
use crate::model::Grasp;
use crate::report::ErrorRecord;
use crate::{Analysis, Options, QualityRequest};
use scene::{Node, Scene};
pub use view::{View, ViewChoice};

/// What to draw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DrawOptions {
    pub view: ViewChoice,
    /// Compute ε_L1 and show it in the title.
    pub quality: bool,
}

impl DrawOptions {
    /// The analysis a picture needs: ε_L1 only when it is shown (ε_L∞ never is).
    pub fn analysis_options(&self) -> Options {
        Options {
            quality: self.quality.then_some(QualityRequest {
                linf: false,
                friction_cone_edges: None,
            }),
            ..Options::default()
        }
    }
}

/// Picture formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Svg,
    Png,
}

impl Format {
    pub fn extension(self) -> &'static str {
        match self {
            Format::Svg => "svg",
            Format::Png => "png",
        }
    }

    fn of(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "svg" => Some(Format::Svg),
            "png" => Some(Format::Png),
            _ => None,
        }
    }
}

/// Where pictures go.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// SVG on standard output (one input only).
    Stdout,
    /// One file (one input only); its format from its extension.
    File(PathBuf, Format),
    /// A directory (created if missing): one picture per input, named after it.
    Dir(PathBuf, Format),
}

impl Target {
    /// The target of `-o OUT` (`None`: stdout) and `--format` for `inputs` inputs, or a
    /// usage error. OUT is a directory if it is one, ends in `/`, or has no extension; it
    /// is a file if it ends in `.svg` or `.png`; anything else is refused.
    pub fn new(
        out: Option<&Path>,
        format: Option<Format>,
        inputs: usize,
    ) -> Result<Target, String> {
        let Some(out) = out else {
            if format == Some(Format::Png) {
                return Err("PNG is written to a file: give -o FILE.png or -o DIR".into());
            }
            if inputs > 1 {
                return Err(format!(
                    "{inputs} files would make {inputs} SVG documents on one stdout: give -o DIR"
                ));
            }
            return Ok(Target::Stdout);
        };
        let shown = out.to_string_lossy();
        let is_dir =
            out.is_dir() || shown.ends_with('/') || (out.extension().is_none() && !out.is_file());
        if is_dir {
            return Ok(Target::Dir(
                out.to_path_buf(),
                format.unwrap_or(Format::Svg),
            ));
        }
        let Some(by_name) = Format::of(out) else {
            return Err(format!(
                "-o takes a .svg or .png file or a directory, got {}",
                crate::text::escape(&shown)
            ));
        };
        if format.is_some_and(|f| f != by_name) {
            return Err(format!(
                "--format contradicts -o {}",
                crate::text::escape(&shown)
            ));
        }
        if inputs > 1 {
            return Err(format!(
                "-o {} names one file, but {inputs} inputs were given: give -o DIR",
                crate::text::escape(&shown)
            ));
        }
        Ok(Target::File(out.to_path_buf(), by_name))
    }
}

/// The file a picture of `source` gets in a directory: the input's file name with its
/// extension replaced (`grasps/tray.toml` → `tray.svg`), `stdin.svg` for standard input.
pub fn picture_name(source: &Source, format: Format) -> OsString {
    let stem = match source {
        Source::Stdin => OsString::from("stdin"),
        Source::Path(p) => p
            .file_stem()
            .map(OsString::from)
            .unwrap_or_else(|| OsString::from("grasp")),
    };
    let mut name = stem;
    name.push(".");
    name.push(format.extension());
    name
}

/// Read, validate, analyse and draw one input.
pub fn draw_source(source: &Source, options: &DrawOptions) -> Result<String, Error> {
    let analysis_options = options.analysis_options();
    let loaded = Job::Toml(source.clone()).load(&analysis_options.settings);
    let grasp = loaded.result?;
    let analysis = crate::analyze(&grasp, &analysis_options)?;
    Ok(svg(&source.display(), &grasp, &analysis, options.view))
}

/// `grasp draw`: every input drawn to `target`, in input order (analysed in parallel). A
/// bad input gets analyze's human error line on `err` and no picture; the run goes on and
/// its status is 2. Write errors on stdout end the run (the caller maps a closed pipe).
pub fn run(
    sources: &[Source],
    options: &DrawOptions,
    target: &Target,
    pool: &rayon::ThreadPool,
    out: &mut dyn io::Write,
    err: &mut dyn io::Write,
) -> io::Result<ExitStatus> {
    // Where each picture goes, decided before anything is drawn.
    let mut plan: Vec<(Source, Option<PathBuf>, Format)> = Vec::new();
    for source in sources {
        let (path, format) = match target {
            Target::Stdout => (None, Format::Svg),
            Target::File(p, f) => (Some(p.clone()), *f),
            Target::Dir(d, f) => (Some(d.join(picture_name(source, *f))), *f),
        };
        plan.push((source.clone(), path, format));
    }
    if let Target::Dir(dir, _) = target {
        for (i, (a, pa, _)) in plan.iter().enumerate() {
            if let Some((b, _, _)) = plan[..i].iter().find(|(_, pb, _)| pb == pa) {
                let _ = writeln!(
                    err,
                    "error: {} and {} would both be drawn to {}",
                    crate::text::escape(&b.display()),
                    crate::text::escape(&a.display()),
                    crate::text::escape(&pa.as_deref().unwrap_or(dir).to_string_lossy())
                );
                return Ok(ExitStatus::Error);
            }
        }
        if let Err(e) = std::fs::create_dir_all(dir) {
            let _ = writeln!(
                err,
                "error: cannot create {}: {e}",
                crate::text::escape(&dir.to_string_lossy())
            );
            return Ok(ExitStatus::Error);
        }
    }
    let mut bad = false;
    batch::for_each_ordered(
        pool,
        plan,
        64,
        |(source, path, format)| {
            let name = source.display();
            let bytes = match draw_source(&source, options) {
                Ok(svg) => match format {
                    Format::Svg => Ok(svg.into_bytes()),
                    Format::Png => png::render(&svg).map_err(|e| {
                        format!(
                            "error: {}: cannot render PNG: {}",
                            crate::text::escape(&name),
                            crate::text::escape(&e)
                        )
                    }),
                },
                Err(e) => Err(ErrorRecord::new(&name, None, &e).human()),
            };
            (path, bytes)
        },
        |(path, bytes)| -> io::Result<()> {
            match (bytes, path) {
                (Err(line), _) => {
                    bad = true;
                    let _ = writeln!(err, "{line}");
                }
                (Ok(bytes), None) => {
                    out.write_all(&bytes)?;
                }
                (Ok(bytes), Some(path)) => {
                    if let Err(e) = std::fs::write(&path, bytes) {
                        bad = true;
                        let _ = writeln!(
                            err,
                            "error: cannot write {}: {e}",
                            crate::text::escape(&path.to_string_lossy())
                        );
                    }
                }
            }
            Ok(())
        },
    )?;
    out.flush()?;
    Ok(if bad {
        ExitStatus::Error
    } else {
        ExitStatus::Success
    })
}

// The sheet, in pixels: a cell per view (a wider one for a single view, so that the title
// fits), its drawing inset by PAD.
const CELL: f64 = 380.0;
const SINGLE: (f64, f64) = (620.0, 440.0);
const PAD: f64 = 28.0;
const MARGIN: f64 = 10.0;
const TITLE: f64 = 40.0;
const FOOTER: f64 = 58.0;

/// The title line: the grasp's name (else its source), the verdict, the margin and ε_L1
/// when it was computed.
pub fn title(source: &str, grasp: &Grasp, analysis: &Analysis) -> String {
    let name = grasp.name.as_deref().unwrap_or(source);
    let verdict = match &analysis.closure.verdict {
        Verdict::Closed { .. } => "force-closure".to_string(),
        Verdict::Open { reason, .. } => format!(
            "not force-closure ({})",
            match reason {
                Reason::RankDeficient => "rank-deficient",
                Reason::NoInternalForceInsideCones => "no internal force inside the cones",
                Reason::WithinTolerance => "within tolerance",
            }
        ),
    };
    let margin = analysis
        .closure
        .margin
        .map_or("none".to_string(), crate::text::num);
    let mut t = format!(
        "{} · {verdict} · rank {} · margin {margin}",
        crate::text::escape(name),
        analysis.rank.rank
    );
    if let Some(q) = &analysis.quality {
        t.push_str(&format!(" · ε_L1 {}", crate::text::num(q.epsilon_l1.value)));
    }
    t
}

/// The largest 1, 2 or 5 × 10ⁿ not above `x` (x > 0).
fn nice_length(x: f64) -> f64 {
    let p = 10f64.powf(x.log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|m| m * p)
        .find(|&l| l <= x * (1.0 + 1e-12))
        .unwrap_or(p)
}

/// The picture of one analysed grasp, as an SVG document. `source` names it in the title
/// when the grasp has no name.
pub fn svg(source: &str, grasp: &Grasp, analysis: &Analysis, choice: ViewChoice) -> String {
    let views = match grasp.space {
        crate::contact::Space::Planar => vec![View::plane()],
        crate::contact::Space::Spatial => View::spatial(choice),
    };
    let scene = Scene {
        grasp,
        analysis,
        h: scene::force_scale(grasp),
    };
    let drawn: Vec<(View, Vec<Node>)> = views
        .into_iter()
        .map(|v| {
            let nodes = scene.view(&v);
            (v, nodes)
        })
        .collect();
    let cols = if drawn.len() > 1 { 2 } else { 1 };
    let rows = drawn.len().div_ceil(cols);
    let (cell_w, cell_h) = if drawn.len() > 1 {
        (CELL, CELL)
    } else {
        SINGLE
    };
    // One scale for every view, the largest at which each fits its cell.
    let boxes: Vec<(view::P2, view::P2)> = drawn
        .iter()
        .map(|(_, nodes)| svg::bounds(nodes).unwrap_or((view::P2::zeros(), view::P2::zeros())))
        .collect();
    let k = boxes
        .iter()
        .map(|(lo, hi)| {
            let w = (hi.x - lo.x).max(scene.h);
            let h = (hi.y - lo.y).max(scene.h);
            ((cell_w - 2.0 * PAD) / w).min((cell_h - 2.0 * PAD) / h)
        })
        .fold(f64::INFINITY, f64::min);
    let width = 2.0 * MARGIN + cols as f64 * cell_w;
    let height = TITLE + rows as f64 * cell_h + FOOTER;

    let mut out = String::new();
    let title = title(source, grasp, analysis);
    out.push_str(&format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" viewBox=\"0 0 {w} {h}\" width=\"{w}\" height=\"{h}\" font-family=\"DejaVu Sans, Verdana, Arial, sans-serif\" font-size=\"12\">\n",
        w = svg::num(width),
        h = svg::num(height)
    ));
    out.push_str(&format!(
        "  <title>{}</title>\n",
        crate::text::xml_text(&title)
    ));
    out.push_str(&format!(
        "  <rect class=\"background\" x=\"0\" y=\"0\" width=\"{}\" height=\"{}\" fill=\"#ffffff\"/>\n",
        svg::num(width),
        svg::num(height)
    ));
    svg::text(
        &mut out,
        MARGIN + 4.0,
        26.0,
        r##"class="title" font-size="15" font-weight="bold" fill="#111111""##,
        &title,
    );
    for (i, ((v, nodes), (lo, hi))) in drawn.iter().zip(&boxes).enumerate() {
        let x0 = MARGIN + (i % cols) as f64 * cell_w;
        let y0 = TITLE + (i / cols) as f64 * cell_h;
        let px = svg::Pixels {
            k,
            centre: (lo + hi) / 2.0,
            origin: view::P2::new(x0 + cell_w / 2.0, y0 + cell_h / 2.0 + 6.0),
        };
        out.push_str(&format!(
            "  <g class=\"view\" data-view=\"{}\">\n",
            svg::attr(v.name)
        ));
        out.push_str(&format!(
            "    <rect class=\"frame\" x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"#dddddd\"/>\n",
            svg::num(x0 + 2.0),
            svg::num(y0 + 2.0),
            svg::num(cell_w - 4.0),
            svg::num(cell_h - 4.0)
        ));
        out.push_str(&format!(
            "    <text class=\"caption\" x=\"{}\" y=\"{}\" fill=\"#666666\" font-size=\"11\">{}</text>\n",
            svg::num(x0 + 8.0),
            svg::num(y0 + 17.0),
            crate::text::xml_text(v.caption)
        ));
        svg::write_nodes(&mut out, nodes, &px, 2);
        out.push_str("  </g>\n");
    }
    footer(&mut out, grasp, analysis, k, TITLE + rows as f64 * cell_h);
    out.push_str("</svg>\n");
    out
}

/// The scale bar (in file units), the legend, and the unresisted wrench's numbers.
fn footer(out: &mut String, grasp: &Grasp, analysis: &Analysis, k: f64, top: f64) {
    let length = nice_length(120.0 / k);
    let bar = length * k;
    let (x, y) = (MARGIN + 6.0, top + 20.0);
    out.push_str("  <g class=\"scale-bar\">\n");
    out.push_str(&format!(
        "    <path d=\"M {x0} {ya} L {x0} {yb} L {x1} {yb} L {x1} {ya}\" fill=\"none\" stroke=\"#111111\" stroke-width=\"1.5\"/>\n",
        x0 = svg::num(x),
        x1 = svg::num(x + bar),
        ya = svg::num(y - 5.0),
        yb = svg::num(y),
    ));
    out.push_str(&format!(
        "    <text x=\"{}\" y=\"{}\" fill=\"#111111\">{} (file units)</text>\n",
        svg::num(x + bar + 8.0),
        svg::num(y),
        crate::text::num(length)
    ));
    out.push_str("  </g>\n");
    let mut legend = String::from("<tspan fill=\"#222222\">normal (inward, unit force)</tspan>");
    if grasp.contacts.iter().any(|c| c.model.mu().is_some()) {
        legend.push_str(" · <tspan fill=\"#2b6cb0\">friction cone</tspan>");
    }
    if grasp.contacts.iter().any(|c| c.model.gamma().is_some()) {
        legend.push_str(" · <tspan fill=\"#7b3fa0\">torsion</tspan>");
    }
    match &analysis.closure.verdict {
        Verdict::Closed { .. } => {
            legend.push_str(" · <tspan fill=\"#1f8a3a\">internal force</tspan>")
        }
        Verdict::Open {
            unresisted_wrench: Some(_),
            ..
        } => legend.push_str(" · <tspan fill=\"#c2185b\">unresisted wrench</tspan>"),
        Verdict::Open { .. } => {}
    }
    if !grasp.loads.is_empty() {
        legend.push_str(" · <tspan fill=\"#d9730d\">loads</tspan>");
    }
    out.push_str(&format!(
        "  <text class=\"legend\" x=\"{}\" y=\"{}\" font-size=\"11\">{legend}</text>\n",
        svg::num(x),
        svg::num(y + 20.0)
    ));
    let note = match &analysis.closure.verdict {
        Verdict::Open {
            unresisted_wrench: Some(w),
            ..
        } => format!(
            "unresisted wrench {} at the origin (direction and sense drawn)",
            crate::text::vector(w)
        ),
        Verdict::Open {
            unresisted_wrench: None,
            ..
        } => "no certificate passed its check".to_string(),
        Verdict::Closed { .. } => {
            "internal force drawn with its largest normal force as one unit".to_string()
        }
    };
    svg::text(
        out,
        x,
        y + 34.0,
        r##"class="note" font-size="10" fill="#555555""##,
        &note,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nice_lengths() {
        assert_eq!(nice_length(0.013), 0.01);
        assert_eq!(nice_length(0.027), 0.02);
        assert_eq!(nice_length(7.0), 5.0);
        assert_eq!(nice_length(1.0), 1.0);
    }

    #[test]
    fn targets() {
        let p = |s: &str| Some(PathBuf::from(s));
        assert_eq!(
            Target::new(p("x.svg").as_deref(), None, 1),
            Ok(Target::File("x.svg".into(), Format::Svg))
        );
        assert_eq!(
            Target::new(p("x.PNG").as_deref(), None, 1),
            Ok(Target::File("x.PNG".into(), Format::Png))
        );
        assert!(Target::new(p("x.svg").as_deref(), None, 2).is_err());
        assert!(Target::new(p("x.pdf").as_deref(), None, 1).is_err());
        assert!(Target::new(None, None, 2).is_err());
        assert!(Target::new(None, Some(Format::Png), 1).is_err());
        assert_eq!(
            Target::new(p("no-such-dir-xyz").as_deref(), Some(Format::Png), 3),
            Ok(Target::Dir("no-such-dir-xyz".into(), Format::Png))
        );
    }
}
