//! Force closure (theory §4): rank, the margin program, and a certificate for every verdict.

use serde::Serialize;

use crate::grasp_map::{unit, GraspMap, Rank};
use crate::settings::Settings;
use crate::socp::{Outcome, Program};

/// Why a grasp is not force-closure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reason {
    RankDeficient,
    NoInternalForceInsideCones,
}

/// The verdict with its certificate.
#[derive(Debug, Clone, PartialEq)]
pub struct Closure {
    pub force_closure: bool,
    /// s* of theory §4 (None where no internal force exists at all).
    pub margin: Option<f64>,
    /// Certificate of closure: G f = 0 with f strictly inside every cone (file units).
    pub internal_force: Option<Vec<f64>>,
    /// Certificate of non-closure: a unit wrench (file units) no contact forces balance.
    pub unresisted_wrench: Option<Vec<f64>>,
    pub reason: Option<Reason>,
}

/// The margin program's result on its own.
#[derive(Debug, Clone, PartialEq)]
pub struct Margin {
    pub margin: Option<f64>,
    /// The maximising internal force (unit-free variables).
    pub force: Option<Vec<f64>>,
    /// The wrench from the program's dual, normalised coordinates (see [`margin`]).
    pub dual_wrench: Option<Vec<f64>>,
}

/// Decide force closure from the rank and the margin program.
///
/// The verdict and certificates come from the margin program on the unit-free map G_u; the
/// reported margin is theory §4's s* on G_n. The two programs differ only in how s enters
/// a soft finger's torsion row (|τ| ≤ γ f_n − s, in the file's units, versus
/// |τ/L| ≤ (γ/L) f_n − s), so they agree in sign, and in value when there is no soft finger
/// or L = 1; otherwise the reported margin takes a second solve.
pub fn closure(map: &GraspMap, rank: &Rank, settings: &Settings) -> Result<Closure, String> {
    let p = map.wrench_dim();
    let m = match &rank.no_internal_force {
        // Settled by linear algebra: the margin program would be infeasible.
        Some(w) => Margin {
            margin: None,
            force: None,
            dual_wrench: Some(w.clone()),
        },
        None => margin(map, settings, MarginForm::UnitFree)?,
    };
    let reported = if m.margin.is_some() && map.has_scaled_torsion() {
        margin(map, settings, MarginForm::Theory)?.margin
    } else {
        m.margin
    };
    let full_rank = rank.rank == p;
    let inside = m.margin.is_some_and(|s| s > settings.margin_tolerance);
    if full_rank && inside {
        return Ok(Closure {
            force_closure: true,
            margin: reported,
            internal_force: m.force.map(|f| map.to_file_units(&f)),
            unresisted_wrench: None,
            reason: None,
        });
    }
    let (reason, wrench) = if !full_rank {
        (Reason::RankDeficient, rank.left_null.clone())
    } else {
        // u = D w: w · G_u f = u · G f (f in file units), so the dual's wrench is D w.
        let w = m.dual_wrench.expect("dual wrench when not closed");
        let raw = map.normalise_wrench(&w);
        (
            Reason::NoInternalForceInsideCones,
            Some(unit(raw.as_slice())),
        )
    };
    Ok(Closure {
        force_closure: false,
        margin: reported,
        internal_force: None,
        unresisted_wrench: wrench,
        reason: Some(reason),
    })
}

/// Which margin program: theory §4 as written, or its unit-free form (see [`closure`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarginForm {
    Theory,
    UnitFree,
}

/// The margin program of theory §4, in the unit-free variables of G_u:
/// maximise s subject to G_u f = 0, Σ f_normal = 1, and each cone constraint less s.
/// In `Theory` form a torsion row reads |f_4| ≤ (γ/L) f_n − s/L, which is theory's
/// |τ| ≤ γ f_n − s with τ = L f_4.
///
/// Its dual gives the certificate of non-closure. With w the dual of the equality rows
/// G_u f = 0 and λ = s* that of the normalisation, stationarity reads
/// G_uᵀ w = Cᵀ y − s* N with y in the dual cones, so for s* ≤ 0, w · G_u f ≥ 0 on every cone.
pub fn margin(map: &GraspMap, settings: &Settings, form: MarginForm) -> Result<Margin, String> {
    let (p, m, s) = (map.wrench_dim(), map.columns(), map.columns());
    let sol = margin_program(map, form).solve(settings);
    match sol.outcome {
        Outcome::Solved => Ok(Margin {
            margin: Some(sol.x[s]),
            force: Some(sol.x[..m].to_vec()),
            dual_wrench: Some(sol.z[..p].to_vec()),
        }),
        Outcome::Infeasible => Ok(Margin {
            margin: None,
            force: None,
            dual_wrench: Some(sol.z[..p].to_vec()),
        }),
        Outcome::Failed => Err(format!(
            "the conic solver did not converge on the margin program ({} iterations)",
            sol.iterations
        )),
    }
}

/// The margin program itself: variables (f, s), the first `wrench_dim` rows G_u f = 0.
pub fn margin_program(map: &GraspMap, form: MarginForm) -> Program {
    let p = map.wrench_dim();
    let m = map.columns();
    let s = m;
    let mut prog = Program::new(m + 1);
    prog.set_cost(s, -1.0);
    for r in 0..p {
        prog.equal((0..m).map(|j| (j, map.g_u[(r, j)])), 0.0);
    }
    prog.equal(
        map.cones
            .iter()
            .enumerate()
            .map(|(i, c)| (map.offsets[i] + c.normal_index(), 1.0)),
        1.0,
    );
    let torsion_margin = match form {
        MarginForm::Theory => 1.0 / map.length,
        MarginForm::UnitFree => 1.0,
    };
    prog.friction_cones(&map.cones, &map.offsets, Some(s), torsion_margin);
    prog
}
