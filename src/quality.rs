//! Grasp quality (theory §5): the Ferrari–Canny ε on exact friction cones, bracketed by a
//! proven lower and upper bound, plus the singular-value measures.
//!
//! ε = min over unit u of h_W(u). Support points of W are closed-form (each contact's
//! maximiser, [`crate::contact::ContactModel::support`]), and every queried h_W(u) bounds ε
//! from above. Lower bounds come from an inner polytope of support points
//! ([`crate::hull::Hull`]), whose nearest facet lies inside W, and for ε_L∞ also from a branch
//! and bound over the sphere of directions ([`crate::sphere`]), whose cells carry linear lower
//! bounds of h_W; [`epsilon`] says which runs when. All of it runs on G_L (theory §3), with
//! torsion measured as τ/L.

use crate::contact::ContactModel;
use crate::grasp_map::GraspMap;
use crate::hull::Hull;
use crate::settings::{EpsilonSettings, QualityRequest};
use crate::sphere::{SphereSearch, MAX_DIM};

/// How each contact's cone section is represented.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sections {
    /// The exact second-order cones.
    Exact,
    /// Inscribed pyramids with this many edges (the linearised comparison).
    Pyramid(usize),
}

/// Which grasp wrench set: total normal force ≤ 1 (L1) or each normal force ≤ 1 (L∞).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Norm {
    L1,
    LInf,
}

/// One ε with its bracket.
#[derive(Debug, Clone, PartialEq)]
pub struct Epsilon {
    /// The best estimate: `upper`, attained in the direction `weakest_wrench`.
    pub value: f64,
    /// Proven lower bound.
    pub lower: f64,
    /// Proven upper bound (a support value of W).
    pub upper: f64,
    /// Unit wrench direction, in normalised coordinates (torque rows / L), where W is
    /// thinnest: h_W(weakest_wrench) = upper.
    pub weakest_wrench: Vec<f64>,
}

/// ε on N-edge pyramids, for comparison with tools that linearise cones.
#[derive(Debug, Clone, PartialEq)]
pub struct Linearized {
    pub friction_cone_edges: usize,
    pub epsilon_l1: Epsilon,
    pub epsilon_linf: Epsilon,
}

/// Every quality measure (the report's `quality` object).
#[derive(Debug, Clone, PartialEq)]
pub struct Quality {
    pub characteristic_length: f64,
    pub epsilon_l1: Epsilon,
    /// None only when the request left it out ([`QualityRequest::linf`]).
    pub epsilon_linf: Option<Epsilon>,
    pub min_singular_value: f64,
    pub isotropy: f64,
    pub ellipsoid_volume: f64,
    pub linearized: Option<Linearized>,
}

/// All quality measures. `singular_values` are G_L's. When the grasp is not force-closure,
/// ε's lower bound is 0 and its upper bound h_W(−u) for the direction `weak` (normalised
/// coordinates; the unresisted wrench, or the margin program's dual when that failed its
/// check): 0 to rounding for a checked certificate, and a true bound in any case.
pub fn quality(
    map: &GraspMap,
    singular_values: &[f64],
    closed: bool,
    weak: Option<&[f64]>,
    request: &QualityRequest,
    settings: &EpsilonSettings,
) -> Quality {
    let p = map.wrench_dim();
    let eps = |sections, norm| {
        if closed {
            return epsilon(map, sections, norm, settings);
        }
        let weakest_wrench = weak.map_or_else(|| vec![0.0; p], <[f64]>::to_vec);
        let opposite: Vec<f64> = weakest_wrench.iter().map(|x| -x).collect();
        let upper = if weak.is_some() {
            SupportFn::new(map, sections, norm).eval(&opposite).0
        } else {
            0.0
        };
        Epsilon {
            value: upper,
            lower: 0.0,
            upper,
            weakest_wrench,
        }
    };
    let smax = singular_values.first().copied().unwrap_or(0.0);
    let smin = if singular_values.len() < p {
        0.0
    } else {
        singular_values[p - 1]
    };
    let volume = if singular_values.len() < p {
        0.0
    } else {
        singular_values[..p].iter().product()
    };
    // The two measures are independent: compute them side by side.
    let (mut epsilon_l1, mut epsilon_linf) = rayon::join(
        || eps(Sections::Exact, Norm::L1),
        || request.linf.then(|| eps(Sections::Exact, Norm::LInf)),
    );
    if let (true, Some(linf)) = (closed, &mut epsilon_linf) {
        cross_bound(map, Sections::Exact, &mut epsilon_l1, linf);
    }
    Quality {
        characteristic_length: map.length,
        epsilon_l1,
        epsilon_linf,
        min_singular_value: smin,
        isotropy: if smax > 0.0 { smin / smax } else { 0.0 },
        ellipsoid_volume: volume,
        linearized: request.friction_cone_edges.map(|n| {
            let (mut l1, mut linf) = (
                eps(Sections::Pyramid(n), Norm::L1),
                eps(Sections::Pyramid(n), Norm::LInf),
            );
            if closed {
                cross_bound(map, Sections::Pyramid(n), &mut l1, &mut linf);
            }
            Linearized {
                friction_cone_edges: n,
                epsilon_l1: l1,
                epsilon_linf: linf,
            }
        }),
    }
}

/// Each ε bounds the other (force-closure grasps; for the others both are 0 and their
/// uppers come from the unresisted wrench). W_L1 ⊆ W_L∞, so ε_L1 ≤ ε_L∞; and each one's
/// weakest direction is a support query for the other, a proven upper bound. Where one
/// method stalls (the L1 polytope on μ in the tens of thousands, say) the other's direction
/// still bounds it from above: ε_L1's best estimate is never above ε_L∞'s. (W_L∞ ⊆ k W_L1
/// would also give ε_L1 ≥ ε_L∞ / k, but it is not taken: `check`'s `min_epsilon` reads
/// ε_L1's lower bound, and only `--format json` computes ε_L∞, so the verdict would depend
/// on the format. An upper bound decides no expectation.)
fn cross_bound(map: &GraspMap, sections: Sections, l1: &mut Epsilon, linf: &mut Epsilon) {
    let tighten = |e: &mut Epsilon, norm, direction: &[f64]| {
        if direction.iter().all(|x| *x == 0.0) {
            return;
        }
        let h = SupportFn::new(map, sections, norm).eval(direction).0;
        if h < e.upper {
            e.upper = h;
            e.value = h;
            e.weakest_wrench = direction.to_vec();
        }
    };
    let (from_l1, from_linf) = (l1.weakest_wrench.clone(), linf.weakest_wrench.clone());
    tighten(l1, Norm::L1, &from_linf);
    tighten(linf, Norm::LInf, &from_l1);
    l1.lower = l1.lower.min(l1.upper);
    linf.lower = linf.lower.max(l1.lower).min(linf.upper);
}

/// h_W(u) and a support point of W in direction u (normalised wrench space).
struct SupportFn<'a> {
    map: &'a GraspMap,
    /// Each contact's model with torsion as τ/L.
    models: Vec<ContactModel>,
    sections: Sections,
    norm: Norm,
    /// The columns of G_L, zero-padded to MAX_DIM so the products have a fixed length.
    columns: Vec<[f64; MAX_DIM]>,
    /// G_Lᵀu at the last query, one entry per force column.
    a: Vec<f64>,
    f: Vec<f64>,
}

impl<'a> SupportFn<'a> {
    fn new(map: &'a GraspMap, sections: Sections, norm: Norm) -> Self {
        let widest = map.models.iter().map(|c| c.columns()).max().unwrap_or(1);
        let p = map.wrench_dim();
        let columns = (0..map.columns())
            .map(|c| {
                let mut g = [0.0; MAX_DIM];
                for (r, x) in g.iter_mut().enumerate().take(p) {
                    *x = map.g_l[(r, c)];
                }
                g
            })
            .collect();
        SupportFn {
            map,
            models: map.models_l(),
            sections,
            norm,
            columns,
            a: vec![0.0; map.columns()],
            f: vec![0.0; widest],
        }
    }

    fn eval(&mut self, u: &[f64]) -> (f64, [f64; MAX_DIM]) {
        let map = self.map;
        let mut v = [0.0; MAX_DIM];
        v[..u.len()].copy_from_slice(u);
        for (a, g) in self.a.iter_mut().zip(&self.columns) {
            *a = (0..MAX_DIM).map(|r| g[r] * v[r]).sum();
        }
        let mut point = [0.0; MAX_DIM];
        let mut total = 0.0;
        let mut best = (f64::NEG_INFINITY, usize::MAX);
        for (i, model) in self.models.iter().enumerate() {
            let cols = map.range(i);
            let mi = cols.len();
            let a = &self.a[cols.clone()];
            let f = &mut self.f[..mi];
            let h = match self.sections {
                Sections::Exact => model.support(a, f),
                Sections::Pyramid(n) => model.pyramid_support(n, a, f),
            };
            match self.norm {
                Norm::LInf => {
                    total += h;
                    if h > 0.0 {
                        for (k, c) in cols.enumerate() {
                            let fk = self.f[k];
                            if fk != 0.0 {
                                let g = &self.columns[c];
                                for r in 0..MAX_DIM {
                                    point[r] += g[r] * fk;
                                }
                            }
                        }
                    }
                }
                Norm::L1 => {
                    if h > best.0 {
                        best = (h, i);
                        point = [0.0; MAX_DIM];
                        for (k, c) in cols.enumerate() {
                            let g = &self.columns[c];
                            for r in 0..MAX_DIM {
                                point[r] += g[r] * self.f[k];
                            }
                        }
                    }
                }
            }
        }
        match self.norm {
            Norm::LInf => (total, point),
            Norm::L1 => (best.0.max(0.0), point),
        }
    }
}

/// ε of theory §5 with its bracket. W_L1 is the hull of k pointed cones, which a small
/// polytope of support points bounds tightly, so it gets the inner polytope first, and the
/// turns below only if that stops short of the tolerance. W_L∞ is
/// a Minkowski sum: round when k is large (a polytope would need a huge number of facets in
/// 6-D, the sphere search does not), but thin or pointed for some grasps (where the sphere
/// search's cells would have to be tiny, and the polytope is quick). So the two run in
/// turns, the polytope with a quarter of the sphere search's work, both shares doubling
/// each turn, and trade what they find: the least upper bound, and the foot of the
/// polytope's nearest facet as a point for the cells' bounds. Both lower bounds are proven,
/// so the larger stands. Work is counted, not timed: the same input gives the same output.
pub fn epsilon(
    map: &GraspMap,
    sections: Sections,
    norm: Norm,
    options: &EpsilonSettings,
) -> Epsilon {
    let tol = options.tolerance;
    let mut poly = Polytope::new(map, sections, norm, tol, options.coplanarity);
    if norm == Norm::L1 {
        poly.run(options.max_steps, usize::MAX);
    }
    if poly.met() {
        return poly.epsilon();
    }
    // For L1 this is the fallback: the polytope stalled (an insertion it could not make
    // consistent on near-degenerate points) or ran out of steps.
    let p = map.wrench_dim();
    let mut support = SupportFn::new(map, sections, norm);
    let mut h = |u: &[f64]| support.eval(u);
    let mut cells = SphereSearch::new(p, tol, options.rounding, &mut h);
    let (per_query, per_facet) = work_units(map);
    let mut share = 256 * per_query;
    loop {
        let progress = (cells.queries(), poly.steps);
        let e = poly.bracket();
        cells.offer(e.upper, &e.weakest_wrench, poly.foot());
        let queries = (cells.queries() + share / per_query).min(options.max_queries);
        if cells.run(&mut h, queries) {
            break;
        }
        let b = cells.bracket();
        poly.offer_upper(b.upper, &b.argmin);
        poly.run(
            options.max_steps,
            poly.work(per_query, per_facet) + share / 4,
        );
        if poly.met() {
            break;
        }
        // Both out of budget (or unable to move): the bounds stand, wider than asked.
        if progress == (cells.queries(), poly.steps) {
            break;
        }
        share *= 2;
    }
    let e = poly.bracket();
    let b = cells.bracket();
    let (upper, weakest_wrench) = if e.upper < b.upper {
        (e.upper, e.weakest_wrench)
    } else {
        (b.upper, b.argmin)
    };
    Epsilon {
        value: upper,
        lower: e.lower.max(b.lower).clamp(0.0, upper),
        upper,
        weakest_wrench,
    }
}

/// What one cell of the sphere search and one facet of the polytope cost, in common units
/// (about 2 ns each on the development machine): a cell is a support query (columns × p)
/// plus a pass over its 2^(p−1) corners; a facet, measured at 1.5 µs in 6-D, ~3p³.
fn work_units(map: &GraspMap) -> (usize, usize) {
    let p = map.wrench_dim();
    (map.columns() * p + (1 << (p - 1)) * p, 3 * p * p * p)
}

/// ε by the inner polytope alone ([`crate::hull`]), at most `max_steps` steps.
pub fn epsilon_by_polytope(
    map: &GraspMap,
    sections: Sections,
    norm: Norm,
    tol: f64,
    max_steps: usize,
) -> Epsilon {
    let coplanarity = EpsilonSettings::default().coplanarity;
    let mut poly = Polytope::new(map, sections, norm, tol, coplanarity);
    poly.run(max_steps, usize::MAX);
    poly.epsilon()
}

/// ε by the sphere search alone ([`crate::sphere`]), at most `max_queries` queries.
pub fn epsilon_by_cells(
    map: &GraspMap,
    sections: Sections,
    norm: Norm,
    tol: f64,
    max_queries: usize,
) -> Epsilon {
    let mut support = SupportFn::new(map, sections, norm);
    let b = crate::sphere::min_on_sphere(map.wrench_dim(), |u| support.eval(u), tol, max_queries);
    Epsilon {
        value: b.upper,
        lower: b.lower.max(0.0),
        upper: b.upper,
        weakest_wrench: b.argmin,
    }
}

/// The expanding inner polytope as a resumable search: its nearest facet bounds ε from
/// below, and querying that facet's normal bounds it from above and adds a point.
struct Polytope<'a> {
    support: SupportFn<'a>,
    /// None when the support points found do not span the space (then the polytope bounds
    /// nothing, [`Polytope::new`]).
    hull: Option<Hull>,
    upper: f64,
    weakest: Vec<f64>,
    tol: f64,
    /// Refinement steps taken.
    steps: usize,
    /// The last support point was not beyond the hull: no further progress is possible.
    stalled: bool,
}

impl<'a> Polytope<'a> {
    /// Starts from the support points along ±e_j, then along ±e_i ± e_j if those do not
    /// span, then along both ways of every direction normal to their affine hull until they
    /// do. ε is asked only of force-closure grasps, whose W holds a ball about the origin,
    /// so such a direction always has a support point off that hull (the coarse directions
    /// miss a vertex whose normal cone is thin: a frictionless set, a very wide cone). If
    /// the points still do not span (to the coplanarity tolerance), there is no polytope,
    /// and the sphere search alone bounds ε.
    fn new(
        map: &'a GraspMap,
        sections: Sections,
        norm: Norm,
        tol: f64,
        coplanarity: f64,
    ) -> Polytope<'a> {
        let p = map.wrench_dim();
        let mut poly = Polytope {
            support: SupportFn::new(map, sections, norm),
            hull: None,
            upper: f64::INFINITY,
            weakest: vec![0.0; p],
            tol,
            steps: 0,
            stalled: false,
        };
        let mut points = Vec::new();
        for j in 0..p {
            for s in [1.0, -1.0] {
                let mut u = vec![0.0; p];
                u[j] = s;
                points.push(poly.query(u));
            }
        }
        poly.hull = Hull::with_tolerance(p, points.clone(), coplanarity);
        if poly.hull.is_none() {
            let r = std::f64::consts::FRAC_1_SQRT_2;
            for i in 0..p {
                for j in i + 1..p {
                    for (si, sj) in [(r, r), (r, -r), (-r, r), (-r, -r)] {
                        let mut u = vec![0.0; p];
                        u[i] = si;
                        u[j] = sj;
                        points.push(poly.query(u));
                    }
                }
            }
            poly.hull = Hull::with_tolerance(p, points.clone(), coplanarity);
        }
        for _ in 0..p {
            if poly.hull.is_some() {
                break;
            }
            let base = points[0].clone();
            let spread =
                nalgebra::DMatrix::from_fn(p, points.len() - 1, |r, c| points[c + 1][r] - base[r]);
            let normals = match crate::grasp_map::Svd::of(&spread) {
                Some(svd) => svd.left_null_basis(coplanarity),
                None => Vec::new(),
            };
            if normals.is_empty() {
                break;
            }
            for n in normals {
                let minus: Vec<f64> = n.iter().map(|x| -x).collect();
                points.push(poly.query(n));
                points.push(poly.query(minus));
            }
            poly.hull = Hull::with_tolerance(p, points.clone(), coplanarity);
        }
        poly
    }

    /// h_W(u), keeping the least; returns the support point.
    fn query(&mut self, u: Vec<f64>) -> Vec<f64> {
        let p = u.len();
        let (h, x) = self.support.eval(&u);
        if h < self.upper {
            self.upper = h;
            self.weakest = u;
        }
        x[..p].to_vec()
    }

    fn offer_upper(&mut self, upper: f64, direction: &[f64]) {
        if upper < self.upper {
            self.upper = upper;
            self.weakest = direction.to_vec();
        }
    }

    /// Work done so far, in the units of [`epsilon`].
    fn work(&self, per_query: usize, per_facet: usize) -> usize {
        let facets = self.hull.as_ref().map_or(0, |h| h.facets_created());
        self.steps * per_query + facets * per_facet
    }

    /// Whether the bracket meets the tolerance.
    fn met(&mut self) -> bool {
        let e = self.bracket();
        e.upper - e.lower <= self.tol * e.upper
    }

    /// Refines until finished, `max_steps` steps in all, or `max_work` work units.
    fn run(&mut self, max_steps: usize, max_work: usize) {
        let (per_query, per_facet) = work_units(self.support.map);
        while !self.stalled && self.steps < max_steps && self.work(per_query, per_facet) < max_work
        {
            let Some(hull) = self.hull.as_mut() else {
                return;
            };
            let Some((id, normal, offset)) = hull.nearest_facet() else {
                return;
            };
            if self.upper - offset <= self.tol * self.upper {
                return;
            }
            let u = normal.to_vec();
            let x = self.query(u);
            self.steps += 1;
            let lower = offset;
            let hull = self.hull.as_mut().expect("checked above");
            if self.upper - lower <= self.tol * self.upper {
                return;
            }
            if !hull.add_beyond(x, Some(id)) {
                self.stalled = true;
                return;
            }
        }
    }

    /// The foot of the nearest facet (offset · normal): inside the polytope, since every
    /// other facet is at least as far, hence a point of W.
    fn foot(&mut self) -> Option<[f64; MAX_DIM]> {
        let (_, normal, offset) = self.hull.as_mut()?.nearest_facet()?;
        let mut q = [0.0; MAX_DIM];
        for (x, n) in q.iter_mut().zip(normal) {
            *x = offset.max(0.0) * n;
        }
        Some(q)
    }

    /// The bracket so far: without a hull, no lower bound but 0 (W is never assumed flat:
    /// its points may just not have been found), and the least support value queried.
    fn bracket(&mut self) -> Epsilon {
        let lower = self
            .hull
            .as_mut()
            .and_then(|h| h.nearest_facet())
            .map_or(0.0, |(_, _, o)| o.max(0.0));
        Epsilon {
            value: self.upper,
            lower: lower.min(self.upper),
            upper: self.upper,
            weakest_wrench: self.weakest.clone(),
        }
    }

    fn epsilon(&mut self) -> Epsilon {
        self.bracket()
    }
}
