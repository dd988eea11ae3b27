//! What one view shows, as shapes in screen coordinates of the file's length units (y up):
//! the object frame's axes, the object's outline, every contact (point, inward normal,
//! friction cone, torsion mark, its share of the internal force), the unresisted wrench and
//! the loads. [`super::svg`] maps them to pixels and writes them.
//!
//! One scale for forces: `h`, the length of a unit normal force. The normal arrow is `h`
//! long, and a cone is drawn from its apex at the contact to its section at normal force
//! min(1, 1/μ) (radius μ·h, or h when μ > 1).

use super::view::{View, P2, V3};
use crate::closure::Verdict;
use crate::contact::{Column, ContactModel, Space};
use crate::model::{Contact, Grasp};
use crate::Analysis;

/// Below this share of a unit vector, a part of a wrench is not drawn.
pub const NEGLIGIBLE: f64 = 1e-9;

/// A shape, in screen coordinates (file units, y up).
#[derive(Debug, Clone, PartialEq)]
pub enum Geom {
    /// A shaft from `base` to `tip` with a head at `tip`; `depth` is how much of the
    /// direction points at the viewer (seen end-on, the arrow becomes ⊙ or ⊗).
    Arrow { base: P2, tip: P2, depth: f64 },
    /// A polyline, closed or not.
    Line { points: Vec<P2>, closed: bool },
    /// A polyline with a head at its last point (a torque or torsion arc).
    Curve { points: Vec<P2> },
    /// The ellipse c + a cos t + b sin t (a projected circle).
    Ellipse { c: P2, a: P2, b: P2 },
    /// A dot of a fixed size in pixels.
    Dot { c: P2 },
    /// Text next to a point, offset in pixels.
    Label {
        at: P2,
        text: String,
        dx: f64,
        dy: f64,
    },
}

/// A shape with its class (the picture's contract) and its look.
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    pub class: &'static str,
    pub style: &'static str,
    pub geom: Geom,
}

/// A group or a shape. `attrs` is written as is (`class="…"`, `data-contact="…"`).
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    Shape(Shape),
    Group { attrs: String, children: Vec<Node> },
}

pub mod style {
    //! Presentation attributes, so that the SVG renders the same without CSS.
    pub const OUTLINE: &str =
        r##"fill="#eeeeee" stroke="#bbbbbb" stroke-width="1" stroke-dasharray="4 3""##;
    pub const AXIS: &str = r##"fill="none" stroke="#777777" stroke-width="1""##;
    pub const AXIS_LABEL: &str = r##"fill="#777777" font-size="10""##;
    pub const CONE_FILL: &str = r##"fill="#9ec5ee" stroke="none""##;
    pub const CONE_SECTION: &str = r##"fill="#9ec5ee" stroke="#2b6cb0" stroke-width="1""##;
    pub const CONE_EDGES: &str = r##"fill="none" stroke="#2b6cb0" stroke-width="1""##;
    pub const NORMAL: &str =
        r##"fill="none" stroke="#222222" stroke-width="1.5" stroke-linecap="round""##;
    pub const TORSION: &str = r##"fill="none" stroke="#7b3fa0" stroke-width="1.2""##;
    pub const INTERNAL: &str =
        r##"fill="none" stroke="#1f8a3a" stroke-width="4" stroke-linecap="round""##;
    pub const UNRESISTED: &str =
        r##"fill="none" stroke="#c2185b" stroke-width="2.5" stroke-linecap="round""##;
    pub const LOAD: &str =
        r##"fill="none" stroke="#d9730d" stroke-width="2" stroke-linecap="round""##;
    pub const CONTACT: &str = r##"fill="#000000" stroke="#ffffff" stroke-width="1""##;
    pub const CONTACT_LABEL: &str = r##"fill="#000000" font-size="11""##;
}

fn shape(class: &'static str, style: &'static str, geom: Geom) -> Node {
    Node::Shape(Shape { class, style, geom })
}

fn group(attrs: impl Into<String>, children: Vec<Node>) -> Node {
    Node::Group {
        attrs: attrs.into(),
        children,
    }
}

/// The picture's force scale `h` (a length): a third of the contacts' radius (the half
/// diagonal of the box around them) or of a tenth of the whole picture's (the box around
/// the contacts, the object origin and the loads' points), whichever is larger; a third of
/// L when both are 0. So arrows fit the contacts' spacing, and stay visible when the origin
/// is far from them.
pub fn force_scale(grasp: &Grasp) -> f64 {
    let contacts: Vec<V3> = grasp.contacts.iter().map(Contact::position).collect();
    let mut all = contacts.clone();
    all.push(V3::zeros());
    all.extend(grasp.loads.iter().filter_map(|l| l.point));
    let radius = half_diagonal(&contacts).max(0.1 * half_diagonal(&all));
    let radius = if radius > 0.0 && radius.is_finite() {
        radius
    } else {
        grasp.characteristic_length()
    };
    radius / 3.0
}

/// Half the diagonal of the box around `points` (hypot, so that far-flung but valid
/// positions do not overflow).
fn half_diagonal(points: &[V3]) -> f64 {
    let Some(first) = points.first() else {
        return 0.0;
    };
    let (lo, hi) = points
        .iter()
        .fold((*first, *first), |(lo, hi), p| (lo.inf(p), hi.sup(p)));
    let d = hi - lo;
    0.5 * d.x.hypot(d.y).hypot(d.z)
}

/// |v| without overflow (loads may be as large as 1e250).
fn len(v: &V3) -> f64 {
    crate::vector::norm(v.as_slice())
}

/// A wrench of this space as (force, torque) 3-vectors.
fn split(space: Space, w: &[f64]) -> (V3, V3) {
    match space {
        Space::Spatial => (V3::new(w[0], w[1], w[2]), V3::new(w[3], w[4], w[5])),
        Space::Planar => (V3::new(w[0], w[1], 0.0), V3::new(0.0, 0.0, w[2])),
    }
}

/// A contact's force entries (file units) as a force vector in the object frame; a soft
/// finger's torsion is left out.
fn contact_force(contact: &Contact, space: Space, f: &[f64]) -> V3 {
    let r = contact.pose.rotation.matrix();
    let mut force = V3::zeros();
    for (j, column) in contact.model.basis().iter().enumerate() {
        let axis = match *column {
            Column::Tangent(a) => a,
            Column::Normal => space.normal_axis(),
            Column::Torsion => continue,
        };
        force += r.column(axis) * f[j];
    }
    force
}

/// Everything one view shows.
pub struct Scene<'a> {
    pub grasp: &'a Grasp,
    pub analysis: &'a Analysis,
    /// Length of a unit normal force.
    pub h: f64,
}

impl Scene<'_> {
    pub fn view(&self, view: &View) -> Vec<Node> {
        let mut nodes = Vec::new();
        nodes.extend(object_outline(self.grasp, view));
        nodes.push(self.axes(view));
        let internal = match &self.analysis.closure.verdict {
            Verdict::Closed { internal_force } => Some(internal_force.as_slice()),
            Verdict::Open { .. } => None,
        };
        // The internal force drawn so that its largest normal force is one unit (h): a
        // cone is homogeneous, so an arrow inside the drawn cone is a force inside it.
        let largest_normal = internal.map(|f| {
            (0..self.grasp.contacts.len())
                .map(|i| f[self.analysis.map.normal_column(i)])
                .fold(0.0_f64, f64::max)
        });
        // Farther contacts first, so nearer ones are drawn over them.
        let mut order: Vec<usize> = (0..self.grasp.contacts.len()).collect();
        order.sort_by(|&a, &b| {
            let depth = |i: usize| view.depth(&self.grasp.contacts[i].position());
            depth(a).total_cmp(&depth(b)).then(a.cmp(&b))
        });
        for i in order {
            let contact = &self.grasp.contacts[i];
            let share = internal.zip(largest_normal).map(|(f, top)| {
                let own = &f[self.analysis.map.range(i)];
                contact_force(contact, self.grasp.space, own) / top
            });
            nodes.push(self.contact(view, i, contact, share));
        }
        if let Verdict::Open {
            unresisted_wrench: Some(w),
            ..
        } = &self.analysis.closure.verdict
        {
            nodes.push(group(
                r#"class="certificate""#,
                self.wrench_glyphs(view, w, self.h, "unresisted", style::UNRESISTED),
            ));
        }
        if !self.grasp.loads.is_empty() {
            nodes.push(self.loads(view));
        }
        nodes
    }

    fn axes(&self, view: &View) -> Node {
        let o = view.project(&V3::zeros());
        let len = 0.6 * self.h;
        let names: &[(&str, V3)] = match self.grasp.space {
            Space::Spatial => &[
                ("x", V3::new(1.0, 0.0, 0.0)),
                ("y", V3::new(0.0, 1.0, 0.0)),
                ("z", V3::new(0.0, 0.0, 1.0)),
            ],
            Space::Planar => &[("x", V3::new(1.0, 0.0, 0.0)), ("y", V3::new(0.0, 1.0, 0.0))],
        };
        let mut children = Vec::new();
        for (name, e) in names {
            let tip = view.project(&(e * len));
            children.push(shape(
                "axis",
                style::AXIS,
                Geom::Arrow {
                    base: o,
                    tip,
                    depth: view.depth(e),
                },
            ));
            children.push(shape(
                "axis-label",
                style::AXIS_LABEL,
                Geom::Label {
                    at: tip,
                    text: (*name).into(),
                    dx: 3.0,
                    dy: -3.0,
                },
            ));
        }
        group(r#"class="axes""#, children)
    }

    fn contact(&self, view: &View, i: usize, contact: &Contact, force: Option<V3>) -> Node {
        let space = self.grasp.space;
        let h = self.h;
        let p = contact.position();
        let r = contact.pose.rotation.matrix();
        let n: V3 = r.column(space.normal_axis()).into();
        let at = view.project(&p);
        let mut children = Vec::new();
        if let Some(mu) = contact.model.mu() {
            children.push(cone(view, space, &p, r, mu, h));
        }
        if let ContactModel::SoftFinger { .. } = contact.model {
            // A circular arrow about the normal, in the tangent plane a little inside.
            let t1: V3 = r.column(0).into();
            let t2: V3 = r.column(1).into();
            let centre = p + n * (0.3 * h);
            children.push(shape(
                "torsion",
                style::TORSION,
                Geom::Curve {
                    points: arc(view, &centre, &t1, &t2, 0.3 * h, 300.0),
                },
            ));
        }
        if let Some(f) = force {
            children.push(shape(
                "internal-force",
                style::INTERNAL,
                Geom::Arrow {
                    base: at,
                    tip: view.project(&(p + f * h)),
                    depth: view.depth(&f),
                },
            ));
        }
        children.push(shape(
            "normal",
            style::NORMAL,
            Geom::Arrow {
                base: at,
                tip: view.project(&(p + n * h)),
                depth: view.depth(&n),
            },
        ));
        children.push(shape("contact", style::CONTACT, Geom::Dot { c: at }));
        children.push(shape(
            "contact-label",
            style::CONTACT_LABEL,
            Geom::Label {
                at,
                text: i.to_string(),
                dx: 5.0,
                dy: 12.0,
            },
        ));
        group(format!(r#"data-contact="{i}""#), children)
    }

    /// A wrench at the object origin: an arrow `length` long along its force and an arc for
    /// its torque (its axis and sense), each when it is more than [`NEGLIGIBLE`] of the
    /// wrench with torques times L.
    fn wrench_glyphs(
        &self,
        view: &View,
        w: &[f64],
        length: f64,
        class: &'static str,
        look: &'static str,
    ) -> Vec<Node> {
        let at = V3::zeros();
        // Only directions matter here: scale first, so that no norm overflows.
        let top = w.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        if top == 0.0 || !top.is_finite() {
            return Vec::new();
        }
        let w: Vec<f64> = w.iter().map(|x| x / top).collect();
        let (force, torque) = split(self.grasp.space, &w);
        let torque_l = torque * self.analysis.map.length;
        let size = len(&force).hypot(len(&torque_l));
        let mut nodes = Vec::new();
        if size == 0.0 || !size.is_finite() {
            return nodes;
        }
        if len(&force) > NEGLIGIBLE * size {
            let d = force / len(&force);
            nodes.push(shape(
                class,
                look,
                Geom::Arrow {
                    base: view.project(&at),
                    tip: view.project(&(at + d * length)),
                    depth: view.depth(&d),
                },
            ));
        }
        if len(&torque_l) > NEGLIGIBLE * size {
            nodes.push(shape(
                class,
                look,
                Geom::Curve {
                    points: torque_arc(view, &at, &(torque / len(&torque)), 0.4 * self.h),
                },
            ));
        }
        nodes
    }

    fn loads(&self, view: &View) -> Node {
        let space = self.grasp.space;
        let largest = self
            .grasp
            .loads
            .iter()
            .map(|l| len(&split(space, &l.wrench).0))
            .fold(0.0_f64, f64::max);
        let mut children = Vec::new();
        for (j, load) in self.grasp.loads.iter().enumerate() {
            let (force, _) = split(space, &load.wrench);
            let mut glyphs = Vec::new();
            match load.point {
                // A weight: its force at the centre of mass (its torque is where it acts).
                Some(x) => {
                    if len(&force) > 0.0 && largest > 0.0 {
                        glyphs.push(shape(
                            "load",
                            style::LOAD,
                            Geom::Arrow {
                                base: view.project(&x),
                                tip: view.project(&(x + (force / largest) * self.h)),
                                depth: view.depth(&force),
                            },
                        ));
                    }
                }
                // A wrench at the origin: its force to scale, its torque as an arc.
                None => {
                    let length = if largest > 0.0 {
                        self.h * (len(&force) / largest)
                    } else {
                        0.0
                    };
                    glyphs.extend(self.wrench_glyphs(
                        view,
                        &load.wrench,
                        length,
                        "load",
                        style::LOAD,
                    ));
                }
            }
            children.push(group(format!(r#"data-load="{j}""#), glyphs));
        }
        group(r#"class="loads""#, children)
    }
}

/// The object in this view, drawn lightly: the outline of `object.shape` (the convex hull
/// of its projection: a non-convex mesh's hollows are not drawn), else the contacts' convex
/// hull.
pub fn object_outline(grasp: &Grasp, view: &View) -> Option<Node> {
    let points: Vec<P2> = match &grasp.shape {
        Some(shape) => shape
            .outline_points()
            .iter()
            .map(|p| view.project(p))
            .collect(),
        None => grasp
            .contacts
            .iter()
            .map(|c| view.project(&c.position()))
            .collect(),
    };
    let hull = hull_2d(points);
    (hull.len() >= 2).then(|| {
        shape(
            "outline",
            style::OUTLINE,
            Geom::Line {
                closed: hull.len() >= 3,
                points: hull,
            },
        )
    })
}

/// The convex hull of points in the plane (Andrew's monotone chain), counter-clockwise,
/// without repeated or collinear points.
pub fn hull_2d(mut points: Vec<P2>) -> Vec<P2> {
    points.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: &P2, a: &P2, b: &P2| (a - o).perp(&(b - o));
    let mut hull: Vec<P2> = Vec::with_capacity(2 * points.len());
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &P2>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for p in iter {
            while hull.len() >= start + 2
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(*p);
        }
        hull.pop();
    }
    hull
}

/// A friction cone: spatial, its section at normal force min(1, 1/μ) (the circle of
/// radius μ·h there, an ellipse on the screen) and the two edges from the apex that touch
/// it; planar, its two edge rays.
fn cone(view: &View, space: Space, p: &V3, r: &nalgebra::Matrix3<f64>, mu: f64, h: f64) -> Node {
    let height = h * (1.0 / mu).min(1.0);
    let n: V3 = r.column(space.normal_axis()).into();
    let t1: V3 = r.column(0).into();
    let apex = view.project(p);
    let mut children = Vec::new();
    match space {
        Space::Planar => {
            let a = view.project(&(p + (n + t1 * mu) * height));
            let b = view.project(&(p + (n - t1 * mu) * height));
            children.push(shape(
                "cone-fill",
                style::CONE_FILL,
                Geom::Line {
                    points: vec![apex, a, b],
                    closed: true,
                },
            ));
            children.push(shape(
                "cone-edges",
                style::CONE_EDGES,
                Geom::Line {
                    points: vec![a, apex, b],
                    closed: false,
                },
            ));
        }
        Space::Spatial => {
            let t2: V3 = r.column(1).into();
            let radius = mu * height;
            let c = view.project(&(p + n * height));
            let a = view.project(&(t1 * radius));
            let b = view.project(&(t2 * radius));
            if let Some((u, v)) = tangent_points(&apex, &c, &a, &b) {
                children.push(shape(
                    "cone-fill",
                    style::CONE_FILL,
                    Geom::Line {
                        points: vec![apex, u, v],
                        closed: true,
                    },
                ));
                children.push(shape(
                    "cone-edges",
                    style::CONE_EDGES,
                    Geom::Line {
                        points: vec![u, apex, v],
                        closed: false,
                    },
                ));
            }
            children.push(shape(
                "cone-section",
                style::CONE_SECTION,
                Geom::Ellipse { c, a, b },
            ));
        }
    }
    group(r#"class="cone" opacity="0.75""#, children)
}

/// The points where the lines from `apex` touch the ellipse c + a cos t + b sin t (the
/// cone's silhouette), or None when the apex is inside it (the cone seen along its axis).
///
/// E(t) − apex ∥ E'(t) ⇔ (d × b) cos t − (d × a) sin t = −(a × b), with d = c − apex.
pub fn tangent_points(apex: &P2, c: &P2, a: &P2, b: &P2) -> Option<(P2, P2)> {
    let d = c - apex;
    let (ca, cb) = (d.perp(a), d.perp(b));
    let k = a.perp(b);
    let (x, y) = (cb, -ca);
    let r = x.hypot(y);
    let scale = (d.norm() * a.norm().max(b.norm())).max(f64::MIN_POSITIVE);
    if r <= 1e-12 * scale || (-k).abs() >= r {
        return None;
    }
    let phase = y.atan2(x);
    let spread = (-k / r).acos();
    let at = |t: f64| c + a * t.cos() + b * t.sin();
    Some((at(phase - spread), at(phase + spread)))
}

/// Points of a circle of `radius` about `centre` in the plane of the unit vectors e1, e2,
/// from e1 turning toward e2 through `degrees`.
fn arc(view: &View, centre: &V3, e1: &V3, e2: &V3, radius: f64, degrees: f64) -> Vec<P2> {
    const STEPS: usize = 36;
    (0..=STEPS)
        .map(|s| {
            let t = (degrees.to_radians()) * s as f64 / STEPS as f64;
            view.project(&(centre + (e1 * t.cos() + e2 * t.sin()) * radius))
        })
        .collect()
}

/// A torque about the unit `axis` through `at`: three quarters of a circle turning the
/// right-handed way about the axis.
fn torque_arc(view: &View, at: &V3, axis: &V3, radius: f64) -> Vec<P2> {
    // Any unit vector across the axis, chosen by the axis alone (deterministic).
    let helper = if axis.x.abs() < 0.9 { V3::x() } else { V3::y() };
    let e1 = axis.cross(&helper).normalize();
    let e2 = axis.cross(&e1);
    arc(view, at, &e1, &e2, radius, 270.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_a_square_with_a_point_inside() {
        let pts = vec![
            P2::new(0.0, 0.0),
            P2::new(1.0, 0.0),
            P2::new(0.5, 0.5),
            P2::new(1.0, 1.0),
            P2::new(0.0, 1.0),
            P2::new(0.5, 0.0),
        ];
        assert_eq!(
            hull_2d(pts),
            vec![
                P2::new(0.0, 0.0),
                P2::new(1.0, 0.0),
                P2::new(1.0, 1.0),
                P2::new(0.0, 1.0)
            ]
        );
    }

    #[test]
    fn tangents_of_a_circle_from_a_point() {
        // Unit circle at (2, 0) seen from the origin: tangent points at angle ±60° from the
        // centre, i.e. (1.5, ±√3/2).
        let (u, v) = tangent_points(
            &P2::zeros(),
            &P2::new(2.0, 0.0),
            &P2::new(1.0, 0.0),
            &P2::new(0.0, 1.0),
        )
        .unwrap();
        let s = 3f64.sqrt() / 2.0;
        let mut ys = [u.y, v.y];
        ys.sort_by(f64::total_cmp);
        assert!((u.x - 1.5).abs() < 1e-12 && (v.x - 1.5).abs() < 1e-12);
        assert!((ys[0] + s).abs() < 1e-12 && (ys[1] - s).abs() < 1e-12);
        // From inside: none.
        assert!(tangent_points(
            &P2::new(2.1, 0.0),
            &P2::new(2.0, 0.0),
            &P2::new(1.0, 0.0),
            &P2::new(0.0, 1.0)
        )
        .is_none());
    }
}
