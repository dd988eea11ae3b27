//! An incremental (beneath–beyond) convex hull in d dimensions (d = 3 or 6 here), for the
//! inner polytope of theory §5.
//!
//! Facets are (d−1)-simplices with outward unit normals; `neighbors[k]` is the facet across
//! the ridge opposite `verts[k]`. Adding a point removes the facets it sees and cones the
//! horizon to it, touching only those facets. Points within `eps` of a facet's plane count as
//! not beyond it, so coplanar and duplicate points (each contact's support points lie in a
//! 2-D plane; soft fingers repeat points exactly) leave the hull as it is.
//!
//! What [`crate::quality`] relies on: every facet's vertices are input points, and the
//! facets close a surface around `interior` that is star-shaped from it, so that a ball
//! about the origin inside every facet plane lies inside the convex hull of the points.

use std::collections::{BinaryHeap, HashMap};

use crate::settings::EpsilonSettings;

/// Largest dimension supported (spatial wrenches).
pub const MAX_DIM: usize = 6;

#[derive(Debug, Clone)]
struct Facet {
    verts: [usize; MAX_DIM],
    neighbors: [usize; MAX_DIM],
    normal: [f64; MAX_DIM],
    offset: f64,
    alive: bool,
}

#[derive(Debug, Clone)]
pub struct Hull {
    d: usize,
    points: Vec<Vec<f64>>,
    facets: Vec<Facet>,
    interior: Vec<f64>,
    eps: f64,
    /// Live facets by offset, nearest first (dead entries are skipped when met).
    by_offset: BinaryHeap<Nearest>,
    /// Per facet: the insertion during which it was last tested, and whether it was visible.
    seen: Vec<(usize, bool)>,
    round: usize,
}

/// Heap entry ordering facets by offset, smallest first.
#[derive(Debug, Clone, Copy)]
struct Nearest(f64, usize);

impl PartialEq for Nearest {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == std::cmp::Ordering::Equal
    }
}
impl Eq for Nearest {}
impl PartialOrd for Nearest {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Nearest {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other.0.total_cmp(&self.0).then(other.1.cmp(&self.1))
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Remove from `r` its components along the orthonormal `basis` (modified Gram–Schmidt,
/// applied twice for accuracy). Only the first `r.len()` entries of each basis vector count.
fn orthogonalise(r: &mut [f64], basis: &[[f64; MAX_DIM]]) {
    let d = r.len();
    for _ in 0..2 {
        for b in basis {
            let c = dot(r, &b[..d]);
            r.iter_mut().zip(&b[..d]).for_each(|(x, y)| *x -= c * y);
        }
    }
}

fn norm(v: &[f64]) -> f64 {
    dot(v, v).sqrt()
}

impl Hull {
    /// A hull of `points` (each of length d), or `None` when they do not span d dimensions,
    /// with the default coplanarity tolerance ([`crate::settings::EpsilonSettings`]).
    pub fn new(d: usize, points: Vec<Vec<f64>>) -> Option<Hull> {
        Self::with_tolerance(d, points, EpsilonSettings::default().coplanarity)
    }

    /// [`Hull::new`] with points within `coplanarity` · (largest |point|) of a facet's plane
    /// counting as on it.
    pub fn with_tolerance(d: usize, points: Vec<Vec<f64>>, coplanarity: f64) -> Option<Hull> {
        if !(2..=MAX_DIM).contains(&d) {
            return None;
        }
        let scale = points.iter().map(|p| norm(p)).fold(0.0_f64, f64::max);
        if !(scale > 0.0 && scale.is_finite()) {
            return None;
        }
        let eps = coplanarity * scale;
        let simplex = Self::simplex(d, &points, eps)?;
        let interior: Vec<f64> = (0..d)
            .map(|j| simplex.iter().map(|&i| points[i][j]).sum::<f64>() / (d + 1) as f64)
            .collect();
        let mut hull = Hull {
            d,
            points,
            facets: Vec::new(),
            interior,
            eps,
            by_offset: BinaryHeap::new(),
            seen: Vec::new(),
            round: 0,
        };
        // Facet k of the simplex leaves out vertex k; across its ridge opposite vertex j
        // lies facet j.
        for k in 0..=d {
            let mut verts = [usize::MAX; MAX_DIM];
            let mut neighbors = [usize::MAX; MAX_DIM];
            for (t, i) in (0..=d).filter(|&i| i != k).enumerate() {
                verts[t] = simplex[i];
                neighbors[t] = i;
            }
            let f = hull.facet(verts, neighbors);
            hull.push_facet(f);
        }
        for i in 0..hull.points.len() {
            if !simplex.contains(&i) {
                hull.insert(i, None);
            }
        }
        Some(hull)
    }

    /// d + 1 affinely independent points, chosen greedily far apart.
    fn simplex(d: usize, points: &[Vec<f64>], eps: f64) -> Option<Vec<usize>> {
        let first =
            (0..points.len()).max_by(|&a, &b| norm(&points[a]).total_cmp(&norm(&points[b])))?;
        let mut chosen = vec![first];
        let mut basis: Vec<[f64; MAX_DIM]> = Vec::new();
        while chosen.len() < d + 1 {
            let origin = &points[first];
            let mut best = None;
            let mut best_r = eps * 10.0;
            for (i, p) in points.iter().enumerate() {
                let mut r = [0.0; MAX_DIM];
                for (j, x) in r[..d].iter_mut().enumerate() {
                    *x = p[j] - origin[j];
                }
                orthogonalise(&mut r[..d], &basis);
                let n = norm(&r[..d]);
                if n > best_r {
                    best_r = n;
                    best = Some((i, r));
                }
            }
            let (i, mut r) = best?;
            r[..d].iter_mut().for_each(|x| *x /= best_r);
            basis.push(r);
            chosen.push(i);
        }
        Some(chosen)
    }

    /// A facet through `verts`, its normal pointing away from the interior point.
    fn facet(&self, verts: [usize; MAX_DIM], neighbors: [usize; MAX_DIM]) -> Facet {
        let d = self.d;
        let p0 = &self.points[verts[0]];
        // Orthonormal basis of the facet's directions (modified Gram–Schmidt, twice).
        let mut basis = [[0.0; MAX_DIM]; MAX_DIM];
        let mut nb = 0;
        for &v in &verts[1..d] {
            let mut r = [0.0; MAX_DIM];
            for (j, x) in r[..d].iter_mut().enumerate() {
                *x = self.points[v][j] - p0[j];
            }
            orthogonalise(&mut r[..d], &basis[..nb]);
            let n = norm(&r[..d]);
            if n > 0.0 {
                r[..d].iter_mut().for_each(|x| *x /= n);
                basis[nb] = r;
                nb += 1;
            }
        }
        // The normal: the coordinate axis least in the facet's span (|residual|² of e_j is
        // 1 − Σ_b b_j²), made orthogonal to it.
        let j = (0..d)
            .min_by(|&a, &b| {
                let wa: f64 = basis[..nb].iter().map(|v| v[a] * v[a]).sum();
                let wb: f64 = basis[..nb].iter().map(|v| v[b] * v[b]).sum();
                wa.total_cmp(&wb)
            })
            .unwrap_or(0);
        let mut normal = [0.0; MAX_DIM];
        normal[j] = 1.0;
        orthogonalise(&mut normal[..d], &basis[..nb]);
        let n = norm(&normal[..d]);
        if n > 0.0 && n.is_finite() {
            normal[..d].iter_mut().for_each(|x| *x /= n);
        }
        let mut offset = dot(&normal[..d], p0);
        if dot(&normal[..d], &self.interior) > offset {
            normal[..d].iter_mut().for_each(|x| *x = -*x);
            offset = -offset;
        }
        Facet {
            verts,
            neighbors,
            normal,
            offset,
            alive: true,
        }
    }

    fn push_facet(&mut self, f: Facet) -> usize {
        let id = self.facets.len();
        self.by_offset.push(Nearest(f.offset, id));
        self.facets.push(f);
        self.seen.push((usize::MAX, false));
        id
    }

    /// Add a point; returns false when it lies inside the hull (within `eps`).
    pub fn add(&mut self, p: Vec<f64>) -> bool {
        self.add_beyond(p, None)
    }

    /// Add a point known to lie beyond live facet `start` (e.g. the support point in that
    /// facet's normal): the visible facets are then found by a walk from it.
    pub fn add_beyond(&mut self, p: Vec<f64>, start: Option<usize>) -> bool {
        self.points.push(p);
        let i = self.points.len() - 1;
        if self.insert(i, start) {
            true
        } else {
            self.points.pop();
            false
        }
    }

    /// Whether facet `fi` sees point `p`, memoised for this insertion.
    fn sees(&mut self, fi: usize, p: &[f64]) -> bool {
        if self.seen[fi].0 != self.round {
            let f = &self.facets[fi];
            let v = f.alive && dot(&f.normal[..self.d], p) - f.offset > self.eps;
            self.seen[fi] = (self.round, v);
        }
        self.seen[fi].1
    }

    fn insert(&mut self, pi: usize, start: Option<usize>) -> bool {
        self.round += 1;
        let p = self.points[pi].clone();
        // The facets that see p form a connected set: walk it from one of them.
        let first = match start {
            Some(f) if self.sees(f, &p) => Some(f),
            _ => (0..self.facets.len()).find(|&f| self.facets[f].alive && self.sees(f, &p)),
        };
        let Some(first) = first else {
            return false;
        };
        let mut visible = vec![first];
        let mut next = 0;
        while next < visible.len() {
            let f = visible[next];
            next += 1;
            for k in 0..self.d {
                let g = self.facets[f].neighbors[k];
                let fresh = self.seen[g].0 != self.round;
                if fresh && self.sees(g, &p) {
                    visible.push(g);
                }
            }
        }
        let d = self.d;
        // Build the new facets aside and commit only a consistent result: with points
        // within rounding of several facet planes the visible set could be ill-shaped, and
        // then the point is declined rather than the hull damaged.
        let base = self.facets.len();
        let mut fresh: Vec<Facet> = Vec::new();
        let mut relink: Vec<(usize, usize, usize)> = Vec::new();
        for &fi in &visible {
            for k in 0..d {
                let g = self.facets[fi].neighbors[k];
                if self.sees(g, &p) {
                    continue;
                }
                // Horizon ridge: this facet's vertices but the k-th; cone it to p.
                let Some(slot) = self.facets[g].neighbors[..d].iter().position(|&x| x == fi) else {
                    return false;
                };
                let mut verts = self.facets[fi].verts;
                verts[k] = pi;
                let mut neighbors = [usize::MAX; MAX_DIM];
                neighbors[k] = g;
                relink.push((g, slot, base + fresh.len()));
                fresh.push(self.facet(verts, neighbors));
            }
        }
        // New facets meet each other across ridges through p: match them by vertex set.
        // (SipHash, the default, was 5 % of an ε_L∞ search.)
        let mut open: HashMap<[usize; MAX_DIM], (usize, usize), foldhash::fast::FixedState> =
            HashMap::default();
        for nf in 0..fresh.len() {
            for j in 0..d {
                if fresh[nf].verts[j] == pi {
                    continue;
                }
                let mut key = fresh[nf].verts;
                key[j] = usize::MAX;
                key[..d].sort_unstable();
                match open.remove(&key) {
                    Some((of, oj)) => {
                        fresh[nf].neighbors[j] = base + of;
                        fresh[of].neighbors[oj] = base + nf;
                    }
                    None => {
                        open.insert(key, (nf, j));
                    }
                }
            }
        }
        if !open.is_empty() || fresh.iter().any(|f| f.neighbors[..d].contains(&usize::MAX)) {
            return false;
        }
        for (g, slot, new) in relink {
            self.facets[g].neighbors[slot] = new;
        }
        for &fi in &visible {
            self.facets[fi].alive = false;
        }
        for f in fresh {
            self.push_facet(f);
        }
        true
    }

    /// The live facet whose plane is nearest the origin (smallest offset; negative when the
    /// origin is outside), as (id, unit outward normal, offset).
    pub fn nearest_facet(&mut self) -> Option<(usize, &[f64], f64)> {
        while let Some(&Nearest(_, id)) = self.by_offset.peek() {
            if self.facets[id].alive {
                let f = &self.facets[id];
                return Some((id, &f.normal[..self.d], f.offset));
            }
            self.by_offset.pop();
        }
        None
    }

    /// Number of facets ever made (live or not): the work the hull has done.
    pub fn facets_created(&self) -> usize {
        self.facets.len()
    }

    /// Number of live facets.
    pub fn facet_count(&self) -> usize {
        self.facets.iter().filter(|f| f.alive).count()
    }

    /// Whether every live facet has every input point on its inner side (within `tol`):
    /// the hull is convex and contains all points.
    pub fn contains_all(&self, tol: f64) -> bool {
        self.facets.iter().filter(|f| f.alive).all(|f| {
            self.points
                .iter()
                .all(|p| dot(&f.normal[..self.d], p) - f.offset <= tol)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(d: usize) -> Vec<Vec<f64>> {
        (0..1usize << d)
            .map(|m| {
                (0..d)
                    .map(|j| if m >> j & 1 == 1 { 1.0 } else { -1.0 })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn cube_inradius_is_one() {
        for d in [2, 3, 4, 6] {
            let mut h = Hull::new(d, cube(d)).unwrap();
            let (_, _, c) = h.nearest_facet().unwrap();
            assert!((c - 1.0).abs() < 1e-12, "d = {d}: {c}");
            assert!(h.contains_all(1e-12));
        }
    }

    #[test]
    fn cross_polytope_inradius() {
        // conv(±e_j) in d dimensions has inradius 1/√d.
        for d in [3, 6] {
            let mut pts = Vec::new();
            for j in 0..d {
                for s in [1.0, -1.0] {
                    let mut p = vec![0.0; d];
                    p[j] = s;
                    pts.push(p);
                }
            }
            let mut h = Hull::new(d, pts).unwrap();
            assert_eq!(h.facet_count(), 1 << d);
            let (_, _, c) = h.nearest_facet().unwrap();
            assert!((c - 1.0 / (d as f64).sqrt()).abs() < 1e-12);
        }
    }

    #[test]
    fn duplicates_coplanar_and_interior_points_change_nothing() {
        let mut pts = cube(3);
        pts.extend(cube(3)); // exact duplicates
        pts.push(vec![1.0, 0.3, -0.2]); // on a face
        pts.push(vec![1.0, 1.0, 0.0]); // on an edge
        pts.push(vec![0.1, 0.2, 0.3]); // inside
        let mut h = Hull::new(3, pts).unwrap();
        assert!(h.contains_all(1e-12));
        assert!(!h.add(vec![0.0, 0.0, 0.999]));
        assert!(h.add(vec![0.0, 0.0, 2.0]));
        assert!(h.contains_all(1e-12));
        let (_, _, c) = h.nearest_facet().unwrap();
        assert!((c - 1.0).abs() < 1e-12);
    }

    #[test]
    fn random_points_stay_convex() {
        // A deterministic cloud in 6-D, added one by one: every facet keeps every point inside.
        let mut x: u64 = 0x9E3779B97F4A7C15;
        let mut rnd = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let pts: Vec<Vec<f64>> = (0..60).map(|_| (0..6).map(|_| rnd()).collect()).collect();
        let h = Hull::new(6, pts).unwrap();
        assert!(h.contains_all(1e-9));
        assert!(h.facet_count() > 0);
    }

    #[test]
    fn flat_sets_have_no_hull() {
        let pts = vec![
            vec![0.0, 0.0, 0.0],
            vec![1.0, 0.0, 0.0],
            vec![0.0, 1.0, 0.0],
            vec![1.0, 1.0, 0.0],
        ];
        assert!(Hull::new(3, pts).is_none());
    }
}
