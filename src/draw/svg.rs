//! Writing shapes as SVG: screen coordinates to pixels (y down), arrowheads and end-on
//! symbols in pixels, projected circles as exact elliptical arcs, and every number with two
//! decimals at most, so that the same input always gives the same bytes.

use std::fmt::Write;

use super::scene::{Geom, Node, Shape};
use super::view::P2;
use crate::text::{xml_attr, xml_text};

/// A number in SVG user units: rounded to 2 decimals, trailing zeros dropped, no `-0`.
/// Non-finite values (which valid grasps never produce) are written as 0 so the document
/// stays well formed.
pub fn num(x: f64) -> String {
    let r = (x.clamp(-1e9, 1e9) * 100.0).round() / 100.0;
    if r == 0.0 || !r.is_finite() {
        return "0".into();
    }
    let s = format!("{r:.2}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Screen coordinates (file units, y up) to pixels (y down): `centre` goes to `origin`.
#[derive(Debug, Clone, Copy)]
pub struct Pixels {
    /// Pixels per file unit.
    pub k: f64,
    pub centre: P2,
    pub origin: P2,
}

impl Pixels {
    pub fn map(&self, p: &P2) -> P2 {
        P2::new(
            self.origin.x + self.k * (p.x - self.centre.x),
            self.origin.y - self.k * (p.y - self.centre.y),
        )
    }

    /// A direction (no translation).
    fn dir(&self, d: &P2) -> P2 {
        P2::new(self.k * d.x, -self.k * d.y)
    }
}

/// The smallest box holding every shape (labels by their anchor point).
pub fn bounds(nodes: &[Node]) -> Option<(P2, P2)> {
    let mut b: Option<(P2, P2)> = None;
    let mut add = |p: P2| {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return;
        }
        b = Some(match b {
            None => (p, p),
            Some((lo, hi)) => (lo.inf(&p), hi.sup(&p)),
        });
    };
    fn walk(nodes: &[Node], add: &mut dyn FnMut(P2)) {
        for node in nodes {
            match node {
                Node::Group { children, .. } => walk(children, add),
                Node::Shape(Shape { geom, .. }) => match geom {
                    Geom::Arrow { base, tip, .. } => {
                        add(*base);
                        add(*tip);
                    }
                    Geom::Line { points, .. } | Geom::Curve { points } => {
                        points.iter().for_each(|p| add(*p))
                    }
                    Geom::Ellipse { c, a, b } => {
                        let e = P2::new(a.x.hypot(b.x), a.y.hypot(b.y));
                        add(c - e);
                        add(c + e);
                    }
                    Geom::Dot { c } => add(*c),
                    Geom::Label { at, .. } => add(*at),
                },
            }
        }
    }
    walk(nodes, &mut add);
    b
}

fn pt(out: &mut String, p: &P2) {
    let _ = write!(out, "{} {}", num(p.x), num(p.y));
}

/// `M a L b L c …` (and `Z`).
fn polyline(points: &[P2], closed: bool) -> String {
    let mut d = String::new();
    for (i, p) in points.iter().enumerate() {
        d.push_str(if i == 0 { "M " } else { " L " });
        pt(&mut d, p);
    }
    if closed {
        d.push_str(" Z");
    }
    d
}

/// An open arrowhead at `tip` for a shaft along `dir` (pixels): ` M left L tip L right`.
fn head(tip: &P2, dir: &P2, size: f64) -> String {
    let Some(u) = dir.try_normalize(0.0) else {
        return String::new();
    };
    let (c, s) = (0.93969, 0.34202); // cos, sin of 20°
    let back = -u * size;
    let left = tip + P2::new(c * back.x - s * back.y, s * back.x + c * back.y);
    let right = tip + P2::new(c * back.x + s * back.y, -s * back.x + c * back.y);
    let mut d = String::from(" M ");
    pt(&mut d, &left);
    d.push_str(" L ");
    pt(&mut d, tip);
    d.push_str(" L ");
    pt(&mut d, &right);
    d
}

/// The path of an arrow: its shaft first (`M base L tip`), then its head. Seen end-on
/// (shorter than 2 px) it is a small circle with a dot (toward the viewer) or a cross
/// (away), after a zero-length shaft.
fn arrow(base: &P2, tip: &P2, depth: f64) -> String {
    let dir = tip - base;
    let mut d = polyline(&[*base, *tip], false);
    let len = dir.norm();
    if len >= 2.0 {
        d.push_str(&head(tip, &dir, (0.35 * len).min(8.0)));
        return d;
    }
    let r = 4.0;
    let (x, y) = (base.x, base.y);
    let _ = write!(
        d,
        " M {} {} A {r} {r} 0 1 0 {} {} A {r} {r} 0 1 0 {} {}",
        num(x - r),
        num(y),
        num(x + r),
        num(y),
        num(x - r),
        num(y)
    );
    if depth >= 0.0 {
        let _ = write!(
            d,
            " M {} {} L {} {}",
            num(x - 0.8),
            num(y),
            num(x + 0.8),
            num(y)
        );
    } else {
        let q = r * std::f64::consts::FRAC_1_SQRT_2;
        let _ = write!(
            d,
            " M {} {} L {} {} M {} {} L {} {}",
            num(x - q),
            num(y - q),
            num(x + q),
            num(y + q),
            num(x - q),
            num(y + q),
            num(x + q),
            num(y - q)
        );
    }
    d
}

/// The ellipse c + a cos t + b sin t (pixels) as two elliptical arcs along its axes: the
/// semi-axes are the singular values of [a b], from the eigenvalues of [a b][a b]ᵀ.
fn ellipse(c: &P2, a: &P2, b: &P2) -> String {
    let p = a.x * a.x + b.x * b.x;
    let q = a.x * a.y + b.x * b.y;
    let r = a.y * a.y + b.y * b.y;
    let mean = 0.5 * (p + r);
    let dev = (0.5 * (p - r)).hypot(q);
    let major = (mean + dev).max(0.0).sqrt();
    let minor = (mean - dev).max(0.0).sqrt();
    let angle = 0.5 * (2.0 * q).atan2(p - r);
    let u = P2::new(angle.cos(), angle.sin()) * major;
    let (s, e) = (c + u, c - u);
    if minor < 0.01 {
        // Edge-on: a segment.
        return format!("M {} {} L {} {} Z", num(s.x), num(s.y), num(e.x), num(e.y));
    }
    let (rx, ry, deg) = (num(major), num(minor), num(angle.to_degrees()));
    format!(
        "M {sx} {sy} A {rx} {ry} {deg} 1 0 {ex} {ey} A {rx} {ry} {deg} 1 0 {sx} {sy} Z",
        sx = num(s.x),
        sy = num(s.y),
        ex = num(e.x),
        ey = num(e.y),
    )
}

/// Write `nodes` as SVG elements, one per line.
pub fn write_nodes(out: &mut String, nodes: &[Node], px: &Pixels, indent: usize) {
    for node in nodes {
        let pad = "  ".repeat(indent);
        match node {
            Node::Group { attrs, children } => {
                let _ = writeln!(out, "{pad}<g {attrs}>");
                write_nodes(out, children, px, indent + 1);
                let _ = writeln!(out, "{pad}</g>");
            }
            Node::Shape(Shape { class, style, geom }) => {
                let element = match geom {
                    Geom::Arrow { base, tip, depth } => {
                        let d = arrow(&px.map(base), &px.map(tip), *depth);
                        format!(r#"<path class="{class}" d="{d}" {style}/>"#)
                    }
                    Geom::Line { points, closed } => {
                        let pts: Vec<P2> = points.iter().map(|p| px.map(p)).collect();
                        let d = polyline(&pts, *closed);
                        format!(r#"<path class="{class}" d="{d}" {style}/>"#)
                    }
                    Geom::Curve { points } => {
                        let pts: Vec<P2> = points.iter().map(|p| px.map(p)).collect();
                        let mut d = polyline(&pts, false);
                        if let [.., before, last] = pts.as_slice() {
                            d.push_str(&head(last, &(last - before), 6.0));
                        }
                        format!(r#"<path class="{class}" d="{d}" {style}/>"#)
                    }
                    Geom::Ellipse { c, a, b } => {
                        let d = ellipse(&px.map(c), &px.dir(a), &px.dir(b));
                        format!(r#"<path class="{class}" d="{d}" {style}/>"#)
                    }
                    Geom::Dot { c } => {
                        let c = px.map(c);
                        format!(
                            r#"<circle class="{class}" cx="{}" cy="{}" r="3" {style}/>"#,
                            num(c.x),
                            num(c.y)
                        )
                    }
                    Geom::Label { at, text, dx, dy } => {
                        let p = px.map(at);
                        format!(
                            r#"<text class="{class}" x="{}" y="{}" {style}>{}</text>"#,
                            num(p.x + dx),
                            num(p.y + dy),
                            xml_text(text)
                        )
                    }
                };
                let _ = writeln!(out, "{pad}{element}");
            }
        }
    }
}

/// A `<text>` element at pixel coordinates.
pub fn text(out: &mut String, x: f64, y: f64, attrs: &str, content: &str) {
    let _ = writeln!(
        out,
        r#"  <text x="{}" y="{}" {attrs}>{}</text>"#,
        num(x),
        num(y),
        xml_text(content)
    );
}

/// An attribute value from the file (a name), escaped.
pub fn attr(s: &str) -> String {
    xml_attr(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_have_two_decimals_at_most() {
        assert_eq!(num(1.0), "1");
        assert_eq!(num(-0.001), "0");
        assert_eq!(num(12.345), "12.35");
        assert_eq!(num(-3.5), "-3.5");
        assert_eq!(num(f64::NAN), "0");
    }

    #[test]
    fn a_circle_is_written_with_equal_radii() {
        let d = ellipse(&P2::new(10.0, 10.0), &P2::new(0.0, 5.0), &P2::new(5.0, 0.0));
        assert!(d.contains("A 5 5 "), "{d}");
    }
}
