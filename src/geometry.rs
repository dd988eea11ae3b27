//! Object shapes (box, sphere, cylinder, triangle mesh) and the contacts they give: where a
//! parallel jaw closing along an axis first meets the surface, and the surface's inward
//! normal at a point. Ray casts, closest points and the mesh's bounding-volume hierarchy
//! are parry's; the rules at edges are the tool's own (README, "Contacts from geometry").

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use nalgebra::Vector3;
use parry3d_f64::math::Vector as PVector;
use parry3d_f64::query::{PointQuery, Ray, RayCast};
use parry3d_f64::shape::{Ball, Cuboid, TriMesh, TriMeshFlags};

/// Hits within this fraction of the shape's size of two or more faces are at an edge or a
/// vertex, where the edge rule picks the face.
pub const EDGE_TOLERANCE: f64 = 1e-9;
/// A position given with `normal = "surface"` must lie within this fraction of the shape's
/// size of its surface.
pub const SURFACE_TOLERANCE: f64 = 1e-6;
/// Largest mesh accepted, in triangles.
pub const MAX_TRIANGLES: usize = 10_000_000;
/// Largest vertex coordinate accepted: beyond it, areas and volumes overflow.
pub const MAX_COORDINATE: f64 = 1e100;
/// Largest mesh file accepted, in bytes.
pub const MAX_MESH_BYTES: u64 = 1 << 30;

/// An object's shape, in the object frame.
#[derive(Debug, Clone)]
pub enum Shape {
    /// Full edge lengths along the object axes, centred on the origin.
    Box {
        size: [f64; 3],
    },
    Sphere {
        radius: f64,
    },
    /// Axis = object z, centred on the origin.
    Cylinder {
        radius: f64,
        length: f64,
    },
    Mesh(Arc<Mesh>),
}

/// A closed, consistently oriented triangle mesh (counter-clockwise seen from outside).
#[derive(Debug)]
pub struct Mesh {
    /// The file as the grasp file names it.
    pub path: String,
    pub triangles: usize,
    pub bounds: ([f64; 3], [f64; 3]),
    trimesh: TriMesh,
}

/// Why a mesh file cannot be used; the input layer adds the key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("cannot be read ({0})")]
    Read(String),
    #[error("must end in .obj or .stl")]
    Format,
    #[error("has no triangles")]
    Empty,
    #[error("has {0} triangles; at most {MAX_TRIANGLES} are supported")]
    TooLarge(usize),
    #[error("has a vertex that is not a finite number (vertex {0})")]
    NotFinite(usize),
    #[error(
        "has a vertex too large to work with (vertex {0}: a coordinate beyond ±{MAX_COORDINATE:e})"
    )]
    TooLargeVertex(usize),
    #[error("is not a closed surface: the edge between vertices {0} and {1} belongs to {2} triangle(s), where a closed surface has 2")]
    Open(usize, usize, usize),
    #[error("is not consistently oriented: the edge between vertices {0} and {1} runs the same way in both its triangles")]
    Inconsistent(usize, usize),
    #[error("is turned inside out: its signed volume is {0:e} (triangles must be counter-clockwise seen from outside; reverse each triangle's vertex order)")]
    InsideOut(f64),
    #[error("could not be indexed ({0})")]
    Index(String),
}

/// A point where a ray meets the surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub point: Vector3<f64>,
    /// Unit, into the object.
    pub inward_normal: Vector3<f64>,
    /// Whether the hit was at an edge or vertex, where the edge rule chose the face.
    pub at_edge: bool,
}

fn pv(v: &Vector3<f64>) -> PVector {
    PVector::new(v.x, v.y, v.z)
}

fn nv(v: PVector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// One face of a shape at a point: its outward unit normal.
type Face = Vector3<f64>;

impl Shape {
    /// The shape's size: the diagonal of its bounding box (the scale of every tolerance).
    pub fn size(&self) -> f64 {
        match self {
            Shape::Box { size } => crate::vector::norm(size),
            Shape::Sphere { radius } => 2.0 * radius * 3f64.sqrt(),
            Shape::Cylinder { radius, length } => {
                crate::vector::norm(&[2.0 * radius, 2.0 * radius, *length])
            }
            Shape::Mesh(m) => {
                let (lo, hi) = m.bounds;
                crate::vector::norm(&[hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]])
            }
        }
    }

    /// The file format's name of the kind of shape.
    pub fn kind(&self) -> &'static str {
        match self {
            Shape::Box { .. } => "box",
            Shape::Sphere { .. } => "sphere",
            Shape::Cylinder { .. } => "cylinder",
            Shape::Mesh(_) => "mesh",
        }
    }

    /// Whether `p` is strictly inside the object (not on its surface).
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        let tol = EDGE_TOLERANCE * self.size();
        match self {
            Shape::Box { size } => (0..3).all(|i| p[i].abs() < size[i] / 2.0 - tol),
            Shape::Sphere { radius } => p.norm() < radius - tol,
            Shape::Cylinder { radius, length } => {
                p.xy().norm() < radius - tol && p.z.abs() < length / 2.0 - tol
            }
            Shape::Mesh(m) => {
                let proj = m.trimesh.project_local_point(pv(p), true);
                proj.is_inside && (nv(proj.point) - p).norm() > tol
            }
        }
    }

    /// The first point where a ray from `origin` along the unit `dir` meets the surface
    /// within `max`, and the inward normal there.
    pub fn first_hit(&self, origin: &Vector3<f64>, dir: &Vector3<f64>, max: f64) -> Option<Hit> {
        let hit_at = |toi: f64| origin + dir * toi;
        let point = match self {
            Shape::Box { size } => {
                let c = Cuboid::new(PVector::new(size[0] / 2.0, size[1] / 2.0, size[2] / 2.0));
                hit_at(c.cast_local_ray(&Ray::new(pv(origin), pv(dir)), max, false)?)
            }
            Shape::Sphere { radius } => {
                let b = Ball::new(*radius);
                hit_at(b.cast_local_ray(&Ray::new(pv(origin), pv(dir)), max, false)?)
            }
            // parry casts rays on cylinders by GJK, to about 1e-9 of their size; the closed
            // form is exact to rounding.
            Shape::Cylinder { radius, length } => {
                hit_at(cylinder_ray(*radius, length / 2.0, origin, dir, max)?)
            }
            Shape::Mesh(m) => {
                let ray = Ray::new(pv(origin), pv(dir));
                hit_at(m.trimesh.cast_local_ray(&ray, max, false)?)
            }
        };
        let faces = self.faces_at(&point, EDGE_TOLERANCE * self.size());
        // The edge rule: of the faces the hit touches, the one most facing the ray; on a
        // tie, the first in the shape's order.
        let mut best: Option<Face> = None;
        for n in &faces {
            if best.is_none_or(|b| -dir.dot(n) > -dir.dot(&b) + 1e-12) {
                best = Some(*n);
            }
        }
        let outward = best?;
        Some(Hit {
            point,
            inward_normal: -outward,
            at_edge: faces.len() > 1,
        })
    }

    /// Points on the surface whose convex hull is the shape (box, mesh: its vertices) or
    /// approximates it to 0.2% of its size (sphere, cylinder: 64-gon circles), for pictures.
    pub fn outline_points(&self) -> Vec<Vector3<f64>> {
        let circle = |r: f64, z: f64| {
            (0..64).map(move |k| {
                let a = k as f64 * std::f64::consts::TAU / 64.0;
                Vector3::new(r * a.cos(), r * a.sin(), z)
            })
        };
        match self {
            Shape::Box { size } => (0..8)
                .map(|k| {
                    Vector3::from_fn(|i, _| {
                        let sign = if k >> i & 1 == 1 { 1.0 } else { -1.0 };
                        sign * size[i] / 2.0
                    })
                })
                .collect(),
            // Three great circles and a 64 × 32 lattice between them: a sphere's outline in
            // any view lies within 0.2% of the hull of these.
            Shape::Sphere { radius } => (0..32)
                .flat_map(|j| {
                    let polar = (j as f64 + 0.5) * std::f64::consts::PI / 32.0;
                    circle(radius * polar.sin(), radius * polar.cos())
                })
                .collect(),
            Shape::Cylinder { radius, length } => circle(*radius, -length / 2.0)
                .chain(circle(*radius, length / 2.0))
                .collect(),
            Shape::Mesh(m) => m.trimesh.vertices().iter().map(|v| nv(*v)).collect(),
        }
    }

    /// The surface point nearest `p` and its distance; and the inward normal there, or
    /// `None` where faces with different normals meet (an edge or vertex).
    pub fn surface_at(&self, p: &Vector3<f64>) -> (Vector3<f64>, f64, Option<Vector3<f64>>) {
        let point = match self {
            Shape::Box { size } => {
                let c = Cuboid::new(PVector::new(size[0] / 2.0, size[1] / 2.0, size[2] / 2.0));
                nv(c.project_local_point(pv(p), false).point)
            }
            Shape::Sphere { radius } => {
                nv(Ball::new(*radius).project_local_point(pv(p), false).point)
            }
            Shape::Cylinder { radius, length } => cylinder_nearest(*radius, length / 2.0, p),
            Shape::Mesh(m) => nv(m.trimesh.project_local_point(pv(p), false).point),
        };
        let distance = (point - p).norm();
        let faces = self.faces_at(&point, EDGE_TOLERANCE * self.size());
        let normal = match faces.split_first() {
            Some((first, rest)) if rest.iter().all(|n| (n - first).norm() < 1e-9) => Some(-first),
            _ => None,
        };
        (point, distance, normal)
    }

    /// The faces (outward unit normals) within `tol` of the surface point `q`, in the shape's
    /// order: box −x, +x, −y, +y, −z, +z; cylinder side, bottom, top; mesh by triangle.
    fn faces_at(&self, q: &Vector3<f64>, tol: f64) -> Vec<Face> {
        match self {
            Shape::Box { size } => {
                let mut faces = Vec::new();
                for i in 0..3 {
                    for s in [-1.0, 1.0] {
                        if (q[i] - s * size[i] / 2.0).abs() <= tol {
                            faces.push(Vector3::ith(i, s));
                        }
                    }
                }
                faces
            }
            Shape::Sphere { .. } => crate::vector::try_unit(q.as_slice())
                .map(|u| vec![Vector3::from_vec(u)])
                .unwrap_or_default(),
            Shape::Cylinder { radius, length } => {
                let mut faces = Vec::new();
                let r = q.xy().norm();
                if (r - radius).abs() <= tol && r > 0.0 {
                    faces.push(Vector3::new(q.x / r, q.y / r, 0.0));
                }
                for s in [-1.0, 1.0] {
                    if (q.z - s * length / 2.0).abs() <= tol {
                        faces.push(Vector3::new(0.0, 0.0, s));
                    }
                }
                faces
            }
            Shape::Mesh(m) => m.faces_at(q, tol),
        }
    }
}

/// The first t in [0, max] where o + t·d meets the cylinder |xy| ≤ r, |z| ≤ h: the side's
/// entering root (the quadratic in its cancellation-free form) or a cap.
fn cylinder_ray(r: f64, h: f64, o: &Vector3<f64>, d: &Vector3<f64>, max: f64) -> Option<f64> {
    let mut best: Option<f64> = None;
    let mut take = |t: f64| {
        if (0.0..=max).contains(&t) && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    let (a, b, c) = (
        d.x * d.x + d.y * d.y,
        o.x * d.x + o.y * d.y,
        o.x * o.x + o.y * o.y - r * r,
    );
    let disc = b * b - a * c;
    if a > 0.0 && disc >= 0.0 {
        let q = -(b + b.signum() * disc.sqrt());
        let (t1, t2) = (q / a, c / q);
        let t = if t1.is_nan() { t2 } else { t1.min(t2) };
        if (o.z + t * d.z).abs() <= h {
            take(t);
        }
    }
    if d.z != 0.0 {
        for z in [-h, h] {
            let t = (z - o.z) / d.z;
            let (x, y) = (o.x + t * d.x, o.y + t * d.y);
            if x * x + y * y <= r * r {
                take(t);
            }
        }
    }
    best
}

/// The point of the surface of the cylinder |xy| ≤ r, |z| ≤ h nearest p (inside or out):
/// the nearer of the side's and the caps' nearest points.
fn cylinder_nearest(r: f64, h: f64, p: &Vector3<f64>) -> Vector3<f64> {
    let rho = p.xy().norm();
    let (ux, uy) = if rho > 0.0 {
        (p.x / rho, p.y / rho)
    } else {
        (1.0, 0.0)
    };
    let side = Vector3::new(r * ux, r * uy, p.z.clamp(-h, h));
    let on_cap = rho.min(r);
    let cap = Vector3::new(on_cap * ux, on_cap * uy, h.copysign(p.z));
    if (side - p).norm() <= (cap - p).norm() {
        side
    } else {
        cap
    }
}

impl Mesh {
    /// Read an OBJ or STL file (by extension), check it is a closed, consistently and
    /// outward-oriented surface, and index it. `path` is as the grasp file names it;
    /// `file` is where it is.
    pub fn read(path: &str, file: &Path) -> Result<Mesh, MeshError> {
        let len = std::fs::metadata(file)
            .map_err(|e| MeshError::Read(e.to_string()))?
            .len();
        if len > MAX_MESH_BYTES {
            return Err(MeshError::Read(format!(
                "{len} bytes; mesh files are limited to {MAX_MESH_BYTES}"
            )));
        }
        let ext = file
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let (vertices, triangles) = match ext.as_deref() {
            Some("obj") => read_obj(file)?,
            Some("stl") => read_stl(file)?,
            _ => return Err(MeshError::Format),
        };
        Self::from_triangles(path, vertices, triangles)
    }

    /// A mesh from vertices and triangles (counter-clockwise seen from outside). Exactly
    /// repeated vertices are merged and triangles of zero area dropped; the rest must close.
    pub fn from_triangles(
        path: &str,
        vertices: Vec<[f64; 3]>,
        triangles: Vec<[usize; 3]>,
    ) -> Result<Mesh, MeshError> {
        if triangles.len() > MAX_TRIANGLES {
            return Err(MeshError::TooLarge(triangles.len()));
        }
        if let Some(i) = vertices
            .iter()
            .position(|v| !v.iter().all(|x| x.is_finite()))
        {
            return Err(MeshError::NotFinite(i));
        }
        if let Some(i) = vertices
            .iter()
            .position(|v| v.iter().any(|x| x.abs() > MAX_COORDINATE))
        {
            return Err(MeshError::TooLargeVertex(i));
        }
        // Merge vertices with the very same coordinates (files repeat them per face).
        let mut index: HashMap<[u64; 3], u32> = HashMap::new();
        let mut merged: Vec<[f64; 3]> = Vec::new();
        let remap: Vec<u32> = vertices
            .iter()
            .map(|v| {
                let key = v.map(|x| (x + 0.0).to_bits());
                *index.entry(key).or_insert_with(|| {
                    merged.push(*v);
                    (merged.len() - 1) as u32
                })
            })
            .collect();
        let at = |i: u32| Vector3::from(merged[i as usize]);
        let mut tris: Vec<[u32; 3]> = Vec::with_capacity(triangles.len());
        for t in &triangles {
            if t.iter().any(|&i| i >= vertices.len()) {
                return Err(MeshError::Index(
                    "a triangle names a vertex that does not exist".into(),
                ));
            }
            let t = t.map(|i| remap[i]);
            let (a, b, c) = (at(t[0]), at(t[1]), at(t[2]));
            if (b - a).cross(&(c - a)).norm() > 0.0 {
                tris.push(t);
            }
        }
        if tris.is_empty() {
            return Err(MeshError::Empty);
        }
        // Closed and consistently oriented: every edge in exactly two triangles, once each way.
        let mut edges: HashMap<(u32, u32), (usize, usize)> = HashMap::new();
        for t in &tris {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                let e = edges.entry((a.min(b), a.max(b))).or_default();
                if a < b {
                    e.0 += 1;
                } else {
                    e.1 += 1;
                }
            }
        }
        let mut sorted: Vec<_> = edges.into_iter().collect();
        sorted.sort();
        for ((a, b), (up, down)) in sorted {
            if up + down != 2 {
                return Err(MeshError::Open(a as usize, b as usize, up + down));
            }
            if up != 1 {
                return Err(MeshError::Inconsistent(a as usize, b as usize));
            }
        }
        let volume: f64 = tris
            .iter()
            .map(|t| at(t[0]).dot(&at(t[1]).cross(&at(t[2]))) / 6.0)
            .sum();
        if volume.is_nan() || volume <= 0.0 {
            return Err(MeshError::InsideOut(volume));
        }
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for v in &merged {
            for i in 0..3 {
                lo[i] = lo[i].min(v[i]);
                hi[i] = hi[i].max(v[i]);
            }
        }
        let count = tris.len();
        let trimesh = TriMesh::with_flags(
            merged
                .iter()
                .map(|v| PVector::new(v[0], v[1], v[2]))
                .collect(),
            tris,
            TriMeshFlags::ORIENTED,
        )
        .map_err(|e| MeshError::Index(e.to_string()))?;
        Ok(Mesh {
            path: path.to_string(),
            triangles: count,
            bounds: (lo, hi),
            trimesh,
        })
    }

    /// Outward unit normals of the triangles within `tol` of `q`, by triangle index.
    fn faces_at(&self, q: &Vector3<f64>, tol: f64) -> Vec<Face> {
        let aabb = parry3d_f64::bounding_volume::Aabb::from_half_extents(
            pv(q),
            PVector::new(tol, tol, tol) * 2.0,
        );
        let mut near: Vec<u32> = self.trimesh.bvh().intersect_aabb(&aabb).collect();
        near.sort_unstable();
        near.into_iter()
            .filter_map(|i| {
                let t = self.trimesh.triangle(i);
                let d = (nv(t.project_local_point(pv(q), false).point) - q).norm();
                (d <= tol).then(|| t.normal().map(nv)).flatten()
            })
            .collect()
    }
}

/// Vertices and triangles as read, before merging and checks.
type Triangles = (Vec<[f64; 3]>, Vec<[usize; 3]>);

fn read_obj(file: &Path) -> Result<Triangles, MeshError> {
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj(file, &options).map_err(|e| MeshError::Read(e.to_string()))?;
    let mut vertices = Vec::new();
    let mut triangles = Vec::new();
    for model in models {
        let m = &model.mesh;
        let base = vertices.len();
        vertices.extend(m.positions.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        triangles.extend(m.indices.chunks_exact(3).map(|t| {
            [
                base + t[0] as usize,
                base + t[1] as usize,
                base + t[2] as usize,
            ]
        }));
    }
    Ok((vertices, triangles))
}

fn read_stl(file: &Path) -> Result<Triangles, MeshError> {
    let mut f = std::fs::File::open(file).map_err(|e| MeshError::Read(e.to_string()))?;
    let mesh = stl_io::read_stl(&mut f).map_err(|e| MeshError::Read(e.to_string()))?;
    let vertices = mesh
        .vertices
        .iter()
        .map(|v| [f64::from(v[0]), f64::from(v[1]), f64::from(v[2])])
        .collect();
    let triangles = mesh.faces.iter().map(|t| t.vertices).collect();
    Ok((vertices, triangles))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_jaw_meets_a_box_face_and_an_edge_by_the_rule() {
        let b = Shape::Box {
            size: [0.1, 0.06, 0.04],
        };
        let hit = b
            .first_hit(
                &Vector3::new(0.2, 0.01, 0.0),
                &Vector3::new(-1.0, 0.0, 0.0),
                1.0,
            )
            .unwrap();
        assert!((hit.point - Vector3::new(0.05, 0.01, 0.0)).norm() < 1e-12);
        assert_eq!(hit.inward_normal, Vector3::new(-1.0, 0.0, 0.0));
        assert!(!hit.at_edge);
        // Along the edge x = 0.05, y = 0.03, coming in at 45°: both faces face it alike, so
        // the first in order (+x before +y) wins.
        let d = Vector3::new(-1.0, -1.0, 0.0).normalize();
        let hit = b
            .first_hit(&Vector3::new(0.15, 0.13, 0.0), &d, 1.0)
            .unwrap();
        assert!(hit.at_edge);
        assert_eq!(hit.inward_normal, Vector3::new(-1.0, 0.0, 0.0));
    }

    #[test]
    fn cylinder_and_sphere_normals() {
        let c = Shape::Cylinder {
            radius: 0.03,
            length: 0.1,
        };
        let hit = c
            .first_hit(
                &Vector3::new(0.0, 0.2, 0.01),
                &Vector3::new(0.0, -1.0, 0.0),
                1.0,
            )
            .unwrap();
        assert!((hit.point - Vector3::new(0.0, 0.03, 0.01)).norm() < 1e-12);
        assert!((hit.inward_normal - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        let top = c
            .first_hit(
                &Vector3::new(0.01, 0.0, 0.3),
                &Vector3::new(0.0, 0.0, -1.0),
                1.0,
            )
            .unwrap();
        assert!((top.point.z - 0.05).abs() < 1e-12);
        assert_eq!(top.inward_normal, Vector3::new(0.0, 0.0, -1.0));
        let s = Shape::Sphere { radius: 0.05 };
        let (point, distance, normal) = s.surface_at(&Vector3::new(0.0, 0.0, 0.05));
        assert!(distance < 1e-12 && (point.z - 0.05).abs() < 1e-12);
        assert!((normal.unwrap() - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-12);
    }

    #[test]
    fn meshes_must_close_and_face_out() {
        // A tetrahedron, counter-clockwise seen from outside.
        let v = vec![
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        let t = vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]];
        let m = Mesh::from_triangles("t.obj", v.clone(), t.clone()).unwrap();
        assert_eq!(m.triangles, 4);
        let flipped: Vec<[usize; 3]> = t.iter().map(|t| [t[0], t[2], t[1]]).collect();
        assert!(matches!(
            Mesh::from_triangles("t.obj", v.clone(), flipped),
            Err(MeshError::InsideOut(_))
        ));
        assert!(matches!(
            Mesh::from_triangles("t.obj", v.clone(), t[..3].to_vec()),
            Err(MeshError::Open(..))
        ));
        let mut bad = v.clone();
        bad[1][0] = f64::NAN;
        assert_eq!(
            Mesh::from_triangles("t.obj", bad, t.clone()).unwrap_err(),
            MeshError::NotFinite(1)
        );
        assert_eq!(
            Mesh::from_triangles("t.obj", v, vec![]).unwrap_err(),
            MeshError::Empty
        );
    }
}
