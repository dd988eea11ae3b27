//! PNG, rendered in-process by resvg (usvg parses, tiny-skia rasterises): nothing outside
//! cargo is needed. The picture is rendered at twice the SVG's size.
//!
//! Text needs a font. The system's fonts are loaded once per process (fontdb, reading the
//! font directories and fontconfig's list, as files, never mapped); sans-serif text uses
//! the first of DejaVu Sans, Liberation Sans, Noto Sans, Arial, Helvetica and FreeSans that
//! is installed, else the first family found. With no fonts at all the PNG has no text;
//! its shapes are the same. So a PNG's text depends on the machine's fonts; the SVG does
//! not.

use std::sync::{Arc, OnceLock};

use resvg::tiny_skia;
use resvg::usvg::{self, fontdb};

/// Pixels per SVG user unit.
pub const SCALE: f32 = 2.0;

const SANS: [&str; 6] = [
    "DejaVu Sans",
    "Liberation Sans",
    "Noto Sans",
    "Arial",
    "Helvetica",
    "FreeSans",
];

fn fonts() -> Arc<fontdb::Database> {
    static FONTS: OnceLock<Arc<fontdb::Database>> = OnceLock::new();
    FONTS
        .get_or_init(|| {
            let mut db = fontdb::Database::new();
            db.load_system_fonts();
            let mut families: Vec<String> = db
                .faces()
                .filter_map(|f| f.families.first().map(|(name, _)| name.clone()))
                .collect();
            families.sort();
            families.dedup();
            let chosen = SANS
                .iter()
                .find(|s| families.iter().any(|f| f == *s))
                .map(|s| s.to_string())
                .or_else(|| families.first().cloned());
            if let Some(family) = chosen {
                // Every generic family (and usvg's fallback, serif) to the one chosen.
                db.set_sans_serif_family(family.clone());
                db.set_serif_family(family.clone());
                db.set_monospace_family(family);
            }
            Arc::new(db)
        })
        .clone()
}

/// Render an SVG document (one of [`super::svg`]'s) as PNG bytes.
pub fn render(svg: &str) -> Result<Vec<u8>, String> {
    let options = usvg::Options {
        fontdb: fonts(),
        font_family: "sans-serif".into(),
        ..usvg::Options::default()
    };
    let tree = usvg::Tree::from_str(svg, &options).map_err(|e| e.to_string())?;
    let size = tree.size();
    let width = (size.width() * SCALE).ceil() as u32;
    let height = (size.height() * SCALE).ceil() as u32;
    let mut pixmap = tiny_skia::Pixmap::new(width, height)
        .ok_or_else(|| format!("cannot make a {width}×{height} picture"))?;
    resvg::render(
        &tree,
        tiny_skia::Transform::from_scale(SCALE, SCALE),
        &mut pixmap.as_mut(),
    );
    pixmap.encode_png().map_err(|e| e.to_string())
}
