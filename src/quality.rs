//! Grasp quality (theory §5): the Ferrari–Canny ε on exact friction cones, bracketed by a
//! proven lower and upper bound, plus the singular-value measures.
//!
//! ε = min over unit u of h_W(u). Support points of W are closed-form (each contact's
//! maximiser, [`crate::contact::Cone::support`]), so an inner polytope of support points
//! ([`crate::hull::Hull`]) lies inside W: its nearest facet bounds ε from below. Every
//! queried h_W(u) bounds ε from above. Querying the nearest facet's normal and adding the
//! support point closes the gap. All of it runs on the unit-free map G_u.

use serde::Serialize;

use crate::contact::{Cone, ContactType, Space};
use crate::grasp_map::GraspMap;
use crate::hull::Hull;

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
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Epsilon {
    /// The best estimate: `upper`, attained in the direction `weakest_wrench`.
    pub value: f64,
    /// Proven lower bound (radius of a ball inside the inner polytope).
    pub lower: f64,
    /// Proven upper bound (a support value of W).
    pub upper: f64,
    /// Unit wrench direction, in normalised coordinates (torque rows / L), where W is
    /// thinnest: h_W(weakest_wrench) = upper.
    pub weakest_wrench: Vec<f64>,
}

/// ε on N-edge pyramids, for comparison with tools that linearise cones.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Linearized {
    pub friction_cone_edges: usize,
    pub epsilon_l1: Epsilon,
    pub epsilon_linf: Epsilon,
}

/// The report's `quality` object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Quality {
    pub characteristic_length: f64,
    pub epsilon_l1: Epsilon,
    pub epsilon_linf: Epsilon,
    pub min_singular_value: f64,
    pub isotropy: f64,
    pub ellipsoid_volume: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub linearized: Option<Linearized>,
}

/// What quality needs beyond the map.
#[derive(Debug, Clone, Copy)]
pub struct QualityOptions {
    /// Stop when upper − lower ≤ this · upper.
    pub tolerance: f64,
    pub max_iter: usize,
    pub friction_cone_edges: Option<usize>,
}

/// All quality measures. `closed` is the force-closure verdict and `weak` a unit direction
/// (normalised coordinates) that W does not contain beyond the origin, used as the weakest
/// wrench when the grasp is not force-closure.
pub fn quality(
    map: &GraspMap,
    singular_values: &[f64],
    closed: bool,
    weak: Option<Vec<f64>>,
    options: &QualityOptions,
) -> Quality {
    let p = map.wrench_dim();
    let eps = |sections, norm| {
        if closed {
            epsilon(map, sections, norm, options.tolerance, options.max_iter)
        } else {
            let weakest_wrench = weak.clone().unwrap_or_else(|| vec![0.0; p]);
            Epsilon {
                value: 0.0,
                lower: 0.0,
                upper: 0.0,
                weakest_wrench,
            }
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
    let (epsilon_l1, epsilon_linf) = rayon::join(
        || eps(Sections::Exact, Norm::L1),
        || eps(Sections::Exact, Norm::LInf),
    );
    Quality {
        characteristic_length: map.length,
        epsilon_l1,
        epsilon_linf,
        min_singular_value: smin,
        isotropy: if smax > 0.0 { smin / smax } else { 0.0 },
        ellipsoid_volume: volume,
        linearized: options.friction_cone_edges.map(|n| Linearized {
            friction_cone_edges: n,
            epsilon_l1: eps(Sections::Pyramid(n), Norm::L1),
            epsilon_linf: eps(Sections::Pyramid(n), Norm::LInf),
        }),
    }
}

/// Support function of one contact's section and its maximiser, exact or pyramidal.
fn section_support(cone: &Cone, sections: Sections, a: &[f64], f: &mut [f64]) -> f64 {
    match sections {
        Sections::Exact => cone.support(a, f),
        Sections::Pyramid(n) => {
            // Planar and frictionless cones are polyhedral already.
            if cone.space == Space::Planar || cone.kind == ContactType::Frictionless {
                return cone.support(a, f);
            }
            // Edges μ(cos θ_k, sin θ_k, 1), θ_k = 2πk/N; torsion ±γ stays separable.
            let mut best = (f64::NEG_INFINITY, 0.0, 0.0);
            for k in 0..n {
                let (s, c) = (std::f64::consts::TAU * k as f64 / n as f64).sin_cos();
                let v = cone.mu * (c * a[0] + s * a[1]);
                if v > best.0 {
                    best = (v, cone.mu * c, cone.mu * s);
                }
            }
            let torsion = cone.torsion_index();
            let mut value = a[2] + best.0;
            if let Some(k) = torsion {
                value += cone.gamma * a[k].abs();
            }
            f.iter_mut().for_each(|x| *x = 0.0);
            if value <= 0.0 {
                return 0.0;
            }
            f[0] = best.1;
            f[1] = best.2;
            f[2] = 1.0;
            if let Some(k) = torsion {
                f[k] = cone.gamma * a[k].signum();
            }
            value
        }
    }
}

/// h_W(u) and a support point of W in direction u (normalised wrench space).
struct SupportFn<'a> {
    map: &'a GraspMap,
    sections: Sections,
    norm: Norm,
    a: Vec<f64>,
    f: Vec<f64>,
}

impl SupportFn<'_> {
    fn eval(&mut self, u: &[f64]) -> (f64, Vec<f64>) {
        let map = self.map;
        let p = map.wrench_dim();
        let mut point = vec![0.0; p];
        let mut total = 0.0;
        let mut best = (f64::NEG_INFINITY, usize::MAX);
        for (i, cone) in map.cones.iter().enumerate() {
            let cols = map.range(i);
            let mi = cols.len();
            for (k, c) in cols.clone().enumerate() {
                self.a[k] = (0..p).map(|r| map.g_u[(r, c)] * u[r]).sum();
            }
            let h = section_support(cone, self.sections, &self.a[..mi], &mut self.f[..mi]);
            match self.norm {
                Norm::LInf => {
                    total += h;
                    for (k, c) in cols.enumerate() {
                        if self.f[k] != 0.0 {
                            for (r, x) in point.iter_mut().enumerate() {
                                *x += map.g_u[(r, c)] * self.f[k];
                            }
                        }
                    }
                }
                Norm::L1 => {
                    if h > best.0 {
                        best = (h, i);
                        for (r, x) in point.iter_mut().enumerate() {
                            *x = cols
                                .clone()
                                .enumerate()
                                .map(|(k, c)| map.g_u[(r, c)] * self.f[k])
                                .sum();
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

/// ε of theory §5 by the expanding inner polytope.
pub fn epsilon(
    map: &GraspMap,
    sections: Sections,
    norm: Norm,
    tol: f64,
    max_iter: usize,
) -> Epsilon {
    let p = map.wrench_dim();
    let widest = map.cones.iter().map(|c| c.columns()).max().unwrap_or(1);
    let mut support = SupportFn {
        map,
        sections,
        norm,
        a: vec![0.0; widest],
        f: vec![0.0; widest],
    };
    let mut upper = f64::INFINITY;
    let mut weakest = vec![0.0; p];
    let mut query = |u: Vec<f64>, upper: &mut f64, weakest: &mut Vec<f64>| -> Vec<f64> {
        let (h, x) = support.eval(&u);
        if h < *upper {
            *upper = h;
            *weakest = u;
        }
        x
    };
    // Start from the support points along ±e_j, then along ±e_i ± e_j if those are flat.
    let mut points = Vec::new();
    for j in 0..p {
        for s in [1.0, -1.0] {
            let mut u = vec![0.0; p];
            u[j] = s;
            points.push(query(u, &mut upper, &mut weakest));
        }
    }
    let mut hull = Hull::new(p, points.clone());
    if hull.is_none() {
        let r = std::f64::consts::FRAC_1_SQRT_2;
        for i in 0..p {
            for j in i + 1..p {
                for (si, sj) in [(r, r), (r, -r), (-r, r), (-r, -r)] {
                    let mut u = vec![0.0; p];
                    u[i] = si;
                    u[j] = sj;
                    points.push(query(u, &mut upper, &mut weakest));
                }
            }
        }
        hull = Hull::new(p, points);
    }
    let Some(mut hull) = hull else {
        // W is flat: no ball fits inside.
        return Epsilon {
            value: 0.0,
            lower: 0.0,
            upper: 0.0,
            weakest_wrench: weakest,
        };
    };
    let mut lower = 0.0;
    for _ in 0..max_iter {
        let Some((id, normal, offset)) = hull.nearest_facet() else {
            break;
        };
        lower = offset.max(0.0);
        if upper - lower <= tol * upper {
            break;
        }
        let u = normal.to_vec();
        let x = query(u, &mut upper, &mut weakest);
        if upper - lower <= tol * upper || !hull.add_beyond(x, Some(id)) {
            break;
        }
    }
    if let Some((_, _, offset)) = hull.nearest_facet() {
        lower = offset.max(0.0);
    }
    let lower = lower.min(upper);
    Epsilon {
        value: upper,
        lower,
        upper,
        weakest_wrench: weakest,
    }
}
