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
    /// The maximising internal force (G f = 0, file units).
    pub force: Option<Vec<f64>>,
    /// The wrench from the program's dual, normalised coordinates (see [`margin`]).
    pub dual_wrench: Option<Vec<f64>>,
}

/// Decide force closure from the rank and the margin program.
pub fn closure(map: &GraspMap, rank: &Rank, settings: &Settings) -> Result<Closure, String> {
    let p = map.wrench_dim();
    let m = margin(map, settings)?;
    let full_rank = rank.rank == p;
    let inside = m.margin.is_some_and(|s| s > settings.margin_tolerance);
    if full_rank && inside {
        return Ok(Closure {
            force_closure: true,
            margin: m.margin,
            internal_force: m.force,
            unresisted_wrench: None,
            reason: None,
        });
    }
    let (reason, wrench) = if !full_rank {
        (Reason::RankDeficient, rank.left_null.clone())
    } else {
        // u = D w: w · G_n f = u · G (S f), so the dual's wrench in file units is D w.
        let w = m.dual_wrench.expect("dual wrench when not closed");
        let raw: Vec<f64> = w
            .iter()
            .enumerate()
            .map(|(r, &x)| {
                if map.space.is_torque_row(r) {
                    x / map.length
                } else {
                    x
                }
            })
            .collect();
        (Reason::NoInternalForceInsideCones, Some(unit(&raw)))
    };
    Ok(Closure {
        force_closure: false,
        margin: m.margin,
        internal_force: None,
        unresisted_wrench: wrench,
        reason: Some(reason),
    })
}

/// The margin program of theory §4 on G_n:
/// maximise s subject to G_n f = 0, Σ f_normal = 1, f_i − s ∈ FC_i (as the page writes it).
///
/// Its dual gives the certificate of non-closure. With z the dual of the equality rows
/// G_n f = 0 (call it w) and of the normalisation (λ = s* at the optimum), stationarity reads
/// G_nᵀ w = Cᵀ y − s* N with y in the dual cones, so for s* ≤ 0, w · G_n f ≥ 0 on every cone.
/// When the program is infeasible, clarabel's certificate has y = 0 and G_nᵀ w = |λ| N,
/// which serves the same way.
pub fn margin(map: &GraspMap, settings: &Settings) -> Result<Margin, String> {
    let p = map.wrench_dim();
    let m = map.columns();
    let s = m;
    let mut prog = Program::new(m + 1);
    prog.set_cost(s, -1.0);
    for r in 0..p {
        prog.equal((0..m).map(|j| (j, map.g_n[(r, j)])), 0.0);
    }
    prog.equal(
        map.cones
            .iter()
            .enumerate()
            .map(|(i, c)| (map.offsets[i] + c.normal_index(), 1.0)),
        1.0,
    );
    prog.friction_cones(&map.cones, &map.offsets, Some(s));
    let sol = prog.solve(settings);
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
