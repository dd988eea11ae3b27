//! Friction headroom: the least factor λ* on every μ_i and γ_i at which the grasp is still
//! force-closure, bracketed with a certificate at each end.
//!
//! Force closure is monotone in λ, since the cones nest, so λ* is found by bracketing and
//! bisection on the sign of the intrinsic margin ([`crate::closure::probe`]). The ends:
//! λ = 0 means frictionless contacts (a normal force each), and λ → ∞ turns every friction
//! cone into the half-space f_n ≥ 0, where closure is a linear program.

use crate::certificate;
use crate::closure;
use crate::error::{Program as Which, SolverError};
use crate::grasp_map::{GraspMap, Rank};
use crate::settings::Settings;
use crate::socp::{Program, Status};

/// Why λ* is at an end of its range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrictionReason {
    /// λ* = 0: the grasp closes without friction.
    FrictionlessClosure,
    /// No friction suffices.
    NeverForceClosure,
}

/// The report's `friction` object.
#[derive(Debug, Clone, PartialEq)]
pub struct Friction {
    /// (lower, upper) with lower ≤ λ* ≤ upper and upper − lower ≤ 1e-6 · upper; None when
    /// no friction suffices.
    pub min_scale: Option<(f64, f64)>,
    /// upper · μ, where every friction contact has the same μ.
    pub min_mu: Option<f64>,
    /// A checked internal force at λ = upper (file units); for frictionless closure one
    /// with no tangential force or torsion at all.
    pub internal_force: Option<Vec<f64>>,
    /// A checked unresisted wrench at λ = lower (when lower > 0), or at unbounded friction
    /// (when no friction suffices).
    pub unresisted_wrench: Option<Vec<f64>>,
    pub reason: Option<FrictionReason>,
}

/// The relative width the bisection aims at; the ends may then move out a little to find
/// certificates, staying within 1e-6.
const BISECTION_GAP: f64 = 2e-7;
/// How far (relative) an end moves out, step by step, to find its certificate.
const NUDGES: [f64; 4] = [5e-8, 1e-7, 2e-7, 3.5e-7];
/// Below this factor the search stops and reports a lower bound of 0.
const SMALLEST: f64 = 1e-12;
/// Above this factor it stops looking for closure.
const LARGEST: f64 = 1e18;

/// λ* of theory §4's closure for the grasp (its map and rank already built).
pub fn min_friction(
    map: &GraspMap,
    rank: &Rank,
    settings: &Settings,
) -> Result<Friction, SolverError> {
    let never = |w: Option<Vec<f64>>| Friction {
        min_scale: None,
        min_mu: None,
        internal_force: None,
        unresisted_wrench: w,
        reason: Some(FrictionReason::NeverForceClosure),
    };
    let tol = settings.certificate_tolerance;
    if rank.rank < map.wrench_dim() {
        // Rank does not depend on friction.
        let w = map.intrinsic_dual_to_file(&rank.svd.left_null(), settings.certificate_snap);
        let checked = certificate::check_unresisted(map, &w, true, tol).is_ok();
        return Ok(never(checked.then_some(w)));
    }
    if let Some(f) = frictionless_closure(map, settings)? {
        return Ok(Friction {
            min_scale: Some((0.0, 0.0)),
            min_mu: common_mu(map).map(|_| 0.0),
            internal_force: Some(f),
            unresisted_wrench: None,
            reason: Some(FrictionReason::FrictionlessClosure),
        });
    }
    if let Some(w) = unbounded_friction_open(map, settings)? {
        return Ok(never(w));
    }

    let mut search = Search {
        map,
        rank,
        settings,
        closed_at: None,
        open_at: None,
    };
    let (mut lo, mut hi);
    if search.probe(1.0)? {
        hi = 1.0;
        loop {
            lo = hi / 2.0;
            if lo < SMALLEST {
                lo = 0.0;
                break;
            }
            if !search.probe(lo)? {
                break;
            }
            hi = lo;
        }
    } else {
        lo = 1.0;
        loop {
            hi = lo * 2.0;
            if hi > LARGEST {
                return Ok(never(None));
            }
            if search.probe(hi)? {
                break;
            }
            lo = hi;
        }
    }
    while hi - lo > BISECTION_GAP * hi {
        let x = 0.5 * (lo + hi);
        if search.probe(x)? {
            hi = x;
        } else {
            lo = x;
        }
    }
    // Where an end has no certificate of its own, look a little further out.
    for nudge in NUDGES {
        if search
            .closed_at
            .as_ref()
            .is_some_and(|(x, _)| *x <= hi * (1.0 + nudge))
        {
            break;
        }
        search.probe(hi * (1.0 + nudge))?;
    }
    for nudge in NUDGES {
        if lo == 0.0
            || search
                .open_at
                .as_ref()
                .is_some_and(|(x, _)| *x >= lo * (1.0 - nudge))
        {
            break;
        }
        search.probe(lo * (1.0 - nudge))?;
    }
    // Where the margin is 0 over a range of scales (a plateau: on the boundary, neither
    // closed nor certifiably open), the certified ends can lie far from the bracket found
    // by sign: bisect again between each certified end and the bracket, on the certificate.
    // (Below a plateau reached from above, halve further for a certified open end.)
    let mut x = lo;
    while search.open_at.is_none() && x > SMALLEST {
        x /= 2.0;
        search.probe(x)?;
    }
    if let Some((a, _)) = search.open_at.clone() {
        let (mut a, mut b) = (a, lo.max(a));
        while b - a > BISECTION_GAP * b {
            let x = 0.5 * (a + b);
            search.probe(x)?;
            if search.open_at.as_ref().is_some_and(|(y, _)| *y >= x) {
                a = x;
            } else {
                b = x;
            }
        }
    }
    if let Some((b, _)) = search.closed_at.clone() {
        let (mut a, mut b) = (hi.min(b), b);
        while b - a > BISECTION_GAP * b {
            let x = 0.5 * (a + b);
            search.probe(x)?;
            if search.closed_at.as_ref().is_some_and(|(y, _)| *y <= x) {
                b = x;
            } else {
                a = x;
            }
        }
    }
    let Some((upper, internal_force)) = search.closed_at else {
        return Ok(never(None));
    };
    let (lower, unresisted_wrench) = match search.open_at {
        Some((x, w)) if x <= upper => (x, Some(w)),
        _ => (0.0, None),
    };
    Ok(Friction {
        min_scale: Some((lower, upper)),
        min_mu: common_mu(map).map(|mu| upper * mu),
        internal_force: Some(internal_force),
        unresisted_wrench,
        reason: None,
    })
}

/// The bisection's state: the tightest scales known closed and open, each with its checked
/// certificate (those ends are what is reported).
struct Search<'a> {
    map: &'a GraspMap,
    rank: &'a Rank,
    settings: &'a Settings,
    closed_at: Option<(f64, Vec<f64>)>,
    open_at: Option<(f64, Vec<f64>)>,
}

impl Search<'_> {
    /// Whether the grasp is closed at `scale`: by its certificate; where neither checks (too
    /// close to the boundary to tell), only if the margin is clearly positive (above the
    /// band); a margin of 0 over a range of scales (a plateau, not force-closure there but
    /// with no certificate either way) counts as open. A solver that fails at some scale
    /// counts as open there too: the reported ends carry certificates whatever the search
    /// believed, so it can only widen the bracket, not falsify it.
    fn probe(&mut self, scale: f64) -> Result<bool, SolverError> {
        let map = self.map.with_friction_scale(scale);
        let Ok(p) = closure::probe(&map, self.rank, self.settings) else {
            return Ok(false);
        };
        if let Some(f) = p.internal_force {
            if self.closed_at.as_ref().is_none_or(|(x, _)| scale < *x) {
                self.closed_at = Some((scale, f));
            }
            return Ok(true);
        }
        if let Some(w) = p.unresisted_wrench {
            if self.open_at.as_ref().is_none_or(|(x, _)| scale > *x) {
                self.open_at = Some((scale, w));
            }
            return Ok(false);
        }
        Ok(p.margin.is_some_and(|s| s > self.settings.margin_tolerance))
    }
}

/// The μ every friction contact shares, if they share one (and there is one).
fn common_mu(map: &GraspMap) -> Option<f64> {
    let mut mus = map.models.iter().filter_map(|m| m.mu());
    let first = mus.next()?;
    mus.all(|mu| mu == first).then_some(first)
}

/// Whether the grasp closes on normal forces alone: an internal force with no tangential
/// force or torsion and every normal force positive is strictly inside every cone for every
/// λ > 0, so with full rank λ* = 0. Returns that internal force, checked.
fn frictionless_closure(
    map: &GraspMap,
    settings: &Settings,
) -> Result<Option<Vec<f64>>, SolverError> {
    let sol = normal_force_program(map, false, settings)?;
    let m = map.columns();
    match sol.status {
        Status::Solved if sol.x[m] > settings.margin_tolerance => {
            let mut f = sol.x[..m].to_vec();
            let total: f64 = (0..map.models.len()).map(|i| f[map.normal_column(i)]).sum();
            f.iter_mut().for_each(|x| *x /= total);
            // The zero entries were fixed at 0; only rounding can have moved them.
            for i in 0..map.models.len() {
                let n = map.normal_column(i);
                map.range(i).filter(|&j| j != n).for_each(|j| f[j] = 0.0);
            }
            let f = map.intrinsic_force_to_file(&f);
            let checked =
                certificate::check_internal_force(map, &f, settings.certificate_tolerance);
            Ok(checked.is_ok().then_some(f))
        }
        _ => Ok(None),
    }
}

/// At unbounded friction every cone is f_n ≥ 0 with tangential force and torsion free. If
/// the grasp is open there (s* ≤ 0), no friction suffices: returns `Some` with the dual
/// wrench when that passes its check (Gᵀw zero on tangential and torsion columns, ≥ 0 on
/// normals).
fn unbounded_friction_open(
    map: &GraspMap,
    settings: &Settings,
) -> Result<Option<Option<Vec<f64>>>, SolverError> {
    let sol = normal_force_program(map, true, settings)?;
    let open = match sol.status {
        Status::Infeasible => true,
        Status::Solved => sol.x[map.columns()] <= 0.0,
    };
    if !open {
        return Ok(None);
    }
    // The certificate must be orthogonal to every tangential and torsion column (those
    // forces are free): remove what the solver left along them, then check.
    let p = map.wrench_dim();
    let free: Vec<usize> = (0..map.models.len())
        .flat_map(|i| {
            let n = map.normal_column(i);
            map.range(i).filter(move |&j| j != n)
        })
        .collect();
    let u = if free.is_empty() {
        sol.z[..p].to_vec()
    } else {
        let t = nalgebra::DMatrix::from_fn(p, free.len(), |r, c| map.g_c[(r, free[c])]);
        match crate::grasp_map::Svd::of(&t) {
            Some(svd) => svd.off_range(&sol.z[..p], settings.rank_tolerance),
            None => sol.z[..p].to_vec(),
        }
    };
    let w = map.intrinsic_dual_to_file(&u, settings.certificate_snap);
    let checked = certificate::check_unresisted_unbounded(map, &w, settings.certificate_tolerance);
    Ok(Some(checked.is_ok().then_some(w)))
}

/// maximise s subject to G_c f = 0, Σ f_n = 1, every f_n ≥ s, and the tangential and
/// torsion entries either free (`free`: unbounded friction) or 0 (no friction): the two
/// ends of the friction scale, both linear programs.
fn normal_force_program(
    map: &GraspMap,
    free: bool,
    settings: &Settings,
) -> Result<crate::socp::Solution, SolverError> {
    let p = map.wrench_dim();
    let m = map.columns();
    let s = m;
    let mut prog = Program::new(m + 1);
    prog.set_cost(s, -1.0);
    for r in 0..p {
        prog.equal((0..m).map(|j| (j, map.g_c[(r, j)])), 0.0);
    }
    prog.equal(
        (0..map.models.len()).map(|i| (map.normal_column(i), 1.0)),
        1.0,
    );
    for i in 0..map.models.len() {
        let n = map.normal_column(i);
        prog.nonneg([(n, 1.0), (s, -1.0)], 0.0);
        if !free {
            for j in map.range(i).filter(|&j| j != n) {
                prog.equal([(j, 1.0)], 0.0);
            }
        }
    }
    prog.solve(&settings.solver).map_err(|f| SolverError {
        program: Which::Margin,
        status: f.status,
        iterations: f.iterations,
    })
}
