//! Force closure (theory §4): rank, the margin program, and a certificate for every verdict,
//! each checked ([`crate::certificate`]) before it is given.

use crate::certificate;
use crate::error::{Program as Which, SolverError};
use crate::grasp_map::{GraspMap, Rank};
use crate::program::{self, Formulation, Margin, Variables};
use crate::settings::Settings;
use crate::socp::{Attempt, Failure, Program, Solution, Status};

/// Why a grasp is not force-closure.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// G is not onto (rank < p).
    RankDeficient,
    /// No internal force lies strictly inside the cones (s* < 0, or none exists at all).
    NoInternalForceInsideCones,
    /// |s*| is within the tolerance band: on the boundary to working precision.
    WithinTolerance,
}

/// The verdict with its certificate (file units).
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Force-closure: G f = 0 with f strictly inside every cone, Σ normal forces = 1.
    Closed { internal_force: Vec<f64> },
    /// Not force-closure; `unresisted_wrench` is a unit wrench no contact forces balance,
    /// given only when it passes its check.
    Open {
        reason: Reason,
        unresisted_wrench: Option<Vec<f64>>,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Closure {
    /// s* of theory §4 (None where no internal force exists at all).
    pub margin: Option<f64>,
    pub verdict: Verdict,
    /// The direction the margin program's dual points to (file units, unit), checked or
    /// not: quality's upper bound of ε when the verdict is open.
    pub dual_wrench: Option<Vec<f64>>,
}

impl Closure {
    pub fn force_closure(&self) -> bool {
        matches!(self.verdict, Verdict::Closed { .. })
    }
}

/// What the margin program gave, in the programs' variables.
struct Optimum {
    /// s* and the maximising internal force (torsion as τ/ℓ); None when infeasible.
    optimum: Option<(f64, Vec<f64>)>,
    /// The dual of the balance rows: a vector of G_c's rows.
    dual: Vec<f64>,
}

/// Decide force closure from the rank and the margin program (theory §4).
pub fn closure(map: &GraspMap, rank: &Rank, settings: &Settings) -> Result<Closure, SolverError> {
    let p = map.wrench_dim();
    let full_rank = rank.rank == p;
    let snap = settings.certificate_snap;
    let tol = settings.certificate_tolerance;
    let to_file = |u: &[f64]| map.intrinsic_dual_to_file(u, snap);
    let unresisted = |u: &[f64], deficient: bool| {
        let w = to_file(u);
        certificate::check_unresisted(map, &w, deficient, tol)
            .is_ok()
            .then_some(w)
    };
    let rank_deficient = || {
        let w = unresisted(&rank.svd.left_null(), true);
        Verdict::Open {
            reason: Reason::RankDeficient,
            unresisted_wrench: w,
        }
    };

    // No internal force at all: N (1 on every normal column) is in G_c's row space, so
    // G_c f = 0 forces Σ f_normal = 0; then G_cᵀ w = N, and w · G_c f = Σ f_normal ≥ 0.
    let normals: Vec<f64> = {
        let mut n = vec![0.0; map.columns()];
        for i in 0..map.models.len() {
            n[map.normal_column(i)] = 1.0;
        }
        n
    };
    let (residual, w) = rank.svd.row_space(&normals, rank.rank);
    if residual <= settings.internal_force_tolerance {
        let verdict = if full_rank {
            Verdict::Open {
                reason: Reason::NoInternalForceInsideCones,
                unresisted_wrench: unresisted(&w, false),
            }
        } else {
            rank_deficient()
        };
        return Ok(Closure {
            margin: None,
            verdict,
            dual_wrench: Some(to_file(&w)),
        });
    }

    // Theory's margin weighs a soft finger's torsion over L; the verdict and its band use the
    // intrinsic margin (torsion over ℓ), which does not depend on where the object origin
    // is. Both have the same sign, and the intrinsic one lies between s and ρ·s (ρ = L/ℓ)
    // for theory's s, so one solve decides unless that range straddles the band.
    let rho = map.length / map.spread;
    let weighted = rho != 1.0 && map.models.iter().any(|c| c.gamma().is_some());
    let reported_rho = if weighted { rho } else { 1.0 };
    let factor = 1.0 / reported_rho.max(1.0);
    let band = settings.margin_tolerance;
    let mut margin: Option<Option<f64>> = None;
    let mut problem = Failure {
        status: "no attempt".into(),
        iterations: 0,
    };
    let mut skip_reported = false;
    let mut uncertified: Option<Closure> = None;
    let mut programs: Vec<((bool, Formulation), Program)> = Vec::new();
    let stages = [false, true]
        .into_iter()
        .flat_map(|exact| margin_stages(settings).map(move |stage| (exact, stage)));
    for (exact, (stage, fixed)) in stages {
        let (formulation, _) = stage;
        if (!exact && skip_reported) || (exact && !weighted) {
            continue;
        }
        let key = (exact, formulation);
        let rho_stage = if exact { 1.0 } else { reported_rho };
        let solved = solve_stage(
            map,
            rank,
            rho_stage,
            (stage, fixed),
            settings,
            (&mut programs, key),
        );
        let m = match solved {
            Ok(m) => m,
            Err(f) => {
                problem = f;
                continue;
            }
        };
        let s = m
            .optimum
            .as_ref()
            .map(|(s, _)| if exact { *s } else { *s * factor });
        // The reported margin is that of the latest reported stage: an earlier one may have
        // been solved but wrong (its certificate failed).
        if !exact {
            margin = Some(s);
        }
        // The range of the intrinsic margin.
        let range = s.map(|s| {
            if exact || !weighted {
                (s, s)
            } else {
                (s.min(rho * s), s.max(rho * s))
            }
        });
        let verdict = match (range, &m.optimum) {
            _ if !full_rank => Some(rank_deficient()),
            (None, _) => Some(Verdict::Open {
                reason: Reason::NoInternalForceInsideCones,
                unresisted_wrench: unresisted(&m.dual, false),
            }),
            (Some((lo, _)), Some((_, f))) if lo > band => {
                match checked_internal_force(map, rank, f, snap, tol) {
                    Ok(f) => Some(Verdict::Closed { internal_force: f }),
                    Err(defect) => {
                        problem = Failure {
                            status: format!("its internal force failed its check: {defect}"),
                            iterations: 0,
                        };
                        None
                    }
                }
            }
            (Some((_, hi)), _) if hi < -band => {
                let w = unresisted(&m.dual, false);
                match w {
                    Some(w) => Some(Verdict::Open {
                        reason: Reason::NoInternalForceInsideCones,
                        unresisted_wrench: Some(w),
                    }),
                    // A clear negative margin deserves a certificate: try harder first, but
                    // keep this answer should every later stage fail.
                    None if !program::is_last(stage) => {
                        if let (None, Some(margin)) = (&uncertified, margin) {
                            uncertified = Some(Closure {
                                margin,
                                verdict: Verdict::Open {
                                    reason: Reason::NoInternalForceInsideCones,
                                    unresisted_wrench: None,
                                },
                                dual_wrench: Some(to_file(&m.dual)),
                            });
                        }
                        None
                    }
                    None => Some(Verdict::Open {
                        reason: Reason::NoInternalForceInsideCones,
                        unresisted_wrench: None,
                    }),
                }
            }
            _ if exact || !weighted => Some(Verdict::Open {
                reason: Reason::WithinTolerance,
                unresisted_wrench: unresisted(&m.dual, false),
            }),
            // Theory's margin leaves the band undecided: the intrinsic program decides.
            _ => {
                skip_reported = true;
                None
            }
        };
        // A verdict from the intrinsic program: theory's margin must have its sign. If the
        // latest reported solve disagrees, solve that program again as this stage did.
        // Inside the band both numbers are rounding noise around zero and either sign is
        // honest; the verdict says so.
        let same_sign = |a: Option<f64>| match (a, s) {
            (_, Some(b)) if b.abs() <= band => true,
            (Some(a), Some(b)) => (a > 0.0) == (b > 0.0),
            (a, b) => a.is_none() == b.is_none(),
        };
        if let (true, Some(_), Some(reported)) = (exact, &verdict, margin) {
            if !same_sign(reported) {
                let again = solve_stage(
                    map,
                    rank,
                    reported_rho,
                    (stage, fixed),
                    settings,
                    (&mut vec![], ()),
                )
                .map(|again| again.optimum.map(|(x, _)| x * factor));
                match again {
                    Ok(x) if same_sign(x) => margin = Some(x),
                    // Two programs that must agree in sign do not: neither number can be
                    // printed as theory's margin (seen only for contacts that nearly
                    // coincide, far beyond the supported range).
                    _ => {
                        return Err(SolverError {
                            program: Which::Margin,
                            status: "theory's margin disagrees in sign with the intrinsic one"
                                .into(),
                            iterations: 0,
                        })
                    }
                }
            }
        }
        if let (Some(verdict), Some(margin)) = (verdict, margin) {
            return Ok(Closure {
                margin,
                verdict,
                dual_wrench: Some(to_file(&m.dual)),
            });
        }
    }
    if let Some(closure) = uncertified {
        return Ok(closure);
    }
    Err(SolverError {
        program: Which::Margin,
        status: problem.status,
        iterations: problem.iterations,
    })
}

/// The intrinsic margin program at this map's coefficients, with each certificate tried
/// whatever the margin (no tolerance band): what a search over coefficients needs, where
/// margins near zero are the point. A certificate is given only if it passes its check.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    /// The intrinsic margin (None: no internal force exists at all).
    pub margin: Option<f64>,
    /// A checked internal force (file units): the grasp is force-closure.
    pub internal_force: Option<Vec<f64>>,
    /// A checked unresisted wrench (file units): it is not.
    pub unresisted_wrench: Option<Vec<f64>>,
}

/// See [`Probe`]. The grasp must have full rank (a rank-deficient one needs no search).
pub fn probe(map: &GraspMap, rank: &Rank, settings: &Settings) -> Result<Probe, SolverError> {
    let snap = settings.certificate_snap;
    let tol = settings.certificate_tolerance;
    let unresisted = |u: &[f64]| {
        let w = map.intrinsic_dual_to_file(u, snap);
        certificate::check_unresisted(map, &w, false, tol)
            .is_ok()
            .then_some(w)
    };
    let normals: Vec<f64> = {
        let mut n = vec![0.0; map.columns()];
        for i in 0..map.models.len() {
            n[map.normal_column(i)] = 1.0;
        }
        n
    };
    let (residual, w) = rank.svd.row_space(&normals, rank.rank);
    if residual <= settings.internal_force_tolerance {
        return Ok(Probe {
            margin: None,
            internal_force: None,
            unresisted_wrench: unresisted(&w),
        });
    }
    let mut last = None;
    let mut programs: Vec<(Formulation, Program)> = Vec::new();
    for (stage, fixed) in margin_stages(settings) {
        let formulation = stage.0;
        let solved = solve_stage(
            map,
            rank,
            1.0,
            (stage, fixed),
            settings,
            (&mut programs, formulation),
        );
        let m = match solved {
            Ok(m) => m,
            Err(f) => {
                last = Some(f);
                continue;
            }
        };
        let s = m.optimum.as_ref().map(|(s, _)| *s);
        let internal_force = match &m.optimum {
            Some((s, f)) if *s > 0.0 => checked_internal_force(map, rank, f, snap, tol).ok(),
            _ => None,
        };
        let unresisted_wrench = match s {
            Some(s) if s > 0.0 => None,
            _ => unresisted(&m.dual),
        };
        let found = internal_force.is_some() || unresisted_wrench.is_some();
        if found || program::is_last(stage) {
            return Ok(Probe {
                margin: s,
                internal_force,
                unresisted_wrench,
            });
        }
    }
    let f = last.unwrap_or(Failure {
        status: "no attempt".into(),
        iterations: 0,
    });
    Err(SolverError {
        program: Which::Margin,
        status: f.status,
        iterations: f.iterations,
    })
}

/// The maximising internal force in file units, checked: with its balance residual removed
/// (the least-norm correction onto G_c f = 0) or, where that correction pushes it off a
/// cone (it is amplified by small singular values), as the solver gave it.
fn checked_internal_force(
    map: &GraspMap,
    rank: &Rank,
    f: &[f64],
    snap: f64,
    tol: f64,
) -> Result<Vec<f64>, certificate::Defect> {
    let p = map.wrench_dim();
    let r: Vec<f64> = (0..p)
        .map(|row| (0..f.len()).map(|j| map.g_c[(row, j)] * f[j]).sum())
        .collect();
    let delta = rank.svd.least_norm(&r, rank.rank);
    let corrected: Vec<f64> = f.iter().zip(&delta).map(|(x, d)| x - d).collect();
    let check = |candidate: &[f64]| {
        proves_closure(map, rank, candidate)?;
        let f = internal_force(map, candidate, snap);
        certificate::check_internal_force(map, &f, tol).map(|()| f)
    };
    check(&corrected).or_else(|defect| check(f).map_err(|_| defect))
}

/// Whether an internal force (programs' variables) proves closure in exact arithmetic, not
/// only to the check's 1e-9: the exact internal force nearest it differs by at most
/// δ = |G_c f| / σ_min (on the kept singular values), which moves a cone row's slack by at
/// most (1 + its coefficient) · δ; every slack must exceed that, eight times over.
fn proves_closure(map: &GraspMap, rank: &Rank, f: &[f64]) -> Result<(), certificate::Defect> {
    let p = map.wrench_dim();
    let total: f64 = (0..map.models.len()).map(|i| f[map.normal_column(i)]).sum();
    let r: Vec<f64> = (0..p)
        .map(|row| (0..f.len()).map(|j| map.g_c[(row, j)] * f[j] / total).sum())
        .collect();
    let smallest = rank
        .singular_values
        .get(rank.rank.wrapping_sub(1))
        .copied()
        .unwrap_or(0.0);
    let delta = crate::vector::norm(&r) / smallest;
    for (i, model) in map.models_c().iter().enumerate() {
        let fi: Vec<f64> = f[map.range(i)].iter().map(|x| x / total).collect();
        let (rows, count) = model.primal_rows(&fi);
        for &(slack, coefficient, _) in &rows[..count] {
            if slack.is_nan() || slack <= 8.0 * (1.0 + coefficient) * delta {
                return Err(certificate::Defect::OutsideCone { contact: i, slack });
            }
        }
    }
    Ok(())
}

/// An internal force (programs' variables) normalised to Σ f_normal = 1, rounding noise of
/// exact zeros removed, in file units.
fn internal_force(map: &GraspMap, f: &[f64], snap: f64) -> Vec<f64> {
    let mut f = f.to_vec();
    let total: f64 = (0..map.models.len()).map(|i| f[map.normal_column(i)]).sum();
    if total > 0.0 {
        f.iter_mut().for_each(|x| *x /= total);
    }
    // Entries at rounding level of the largest are exact zeros (the check runs after).
    let big = f.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    f.iter_mut()
        .filter(|x| x.abs() < snap * big)
        .for_each(|x| *x = 0.0);
    map.intrinsic_force_to_file(&f)
}

/// The margin program's stages: [`program::stages_for`], the dedicated one tried first on a
/// fixed-size solver (`true`: [`fixed_margin`]) where one applies. Where its answer's
/// certificate fails (margins near 0, which `--friction` searches for), the general
/// dedicated solver comes next, as before there were fixed-size solvers, and clarabel after.
fn margin_stages(settings: &Settings) -> impl Iterator<Item = ((Formulation, Attempt), bool)> {
    program::stages_for(&settings.solver).flat_map(|stage| {
        let fixed = stage == (program::DEDICATED, Attempt::Dedicated);
        [(stage, true), (stage, false)]
            .into_iter()
            .take(if fixed { 2 } else { 1 })
            .map(move |(s, f)| (s, f && fixed))
    })
}

/// One stage's margin program (weight ρ): on a fixed-size solver (`fixed`:
/// [`fixed_margin`]; a [`Failure`] where none applies or it does not converge), else the
/// stage's [`Program`], built once per key of `programs`.
fn solve_stage<K: PartialEq>(
    map: &GraspMap,
    rank: &Rank,
    rho: f64,
    (stage, fixed): ((Formulation, Attempt), bool),
    settings: &Settings,
    (programs, key): (&mut Vec<(K, Program)>, K),
) -> Result<Optimum, Failure> {
    if fixed {
        return fixed_margin(map, rank, rho, stage, settings).ok_or_else(|| Failure {
            status: "no fixed-size solver for this grasp, or it did not converge".into(),
            iterations: 0,
        });
    }
    let (formulation, attempt) = stage;
    let i = match programs.iter().position(|(k, _)| *k == key) {
        Some(i) => i,
        None => {
            programs.push((key, margin_program(map, rank, rho, formulation).0));
            programs.len() - 1
        }
    };
    solve_margin(map, rank, &programs[i].1, formulation, settings, attempt)
}

fn solve_margin(
    map: &GraspMap,
    rank: &Rank,
    program: &Program,
    formulation: Formulation,
    settings: &Settings,
    attempt: Attempt,
) -> Result<Optimum, Failure> {
    let sol: Solution = program.solve_with(&settings.solver, attempt)?;
    Ok(optimum(map, rank, formulation, sol))
}

/// The dedicated stage's margin program (`margin_program(map, rank, ρ, DEDICATED)`) on the
/// solver for grasps of point contacts ([`crate::ipm::point`]) or of soft fingers
/// ([`crate::ipm::soft`]), which needs no [`Program`] built: `None` for any other stage or
/// grasp, or if it does not converge (the stage's program then goes to the general
/// dedicated solver).
fn fixed_margin(
    map: &GraspMap,
    rank: &Rank,
    rho: f64,
    (formulation, attempt): (Formulation, Attempt),
    settings: &Settings,
) -> Option<Optimum> {
    if attempt != Attempt::Dedicated || formulation != program::DEDICATED {
        return None;
    }
    let sol = crate::ipm::point::margin(map, rank, 1.0 / rho.max(1.0), &settings.solver)
        .or_else(|| crate::ipm::soft::margin(map, rank, rho, &settings.solver))?
        .ok()?;
    Some(optimum(map, rank, formulation, sol))
}

/// A margin program's solution in the grasp's terms.
fn optimum(map: &GraspMap, rank: &Rank, formulation: Formulation, sol: Solution) -> Optimum {
    let m = map.columns();
    let vars = Variables::new(map, rank, formulation);
    Optimum {
        optimum: (sol.status == Status::Solved).then(|| (sol.x[m], vars.forces(&sol.x[..m]))),
        dual: vars.balance_dual(&sol.z[..vars.balance_rows(map)]),
    }
}

/// The margin program of theory §4 in the programs' variables (forces, torsion as τ/ℓ):
/// maximise s subject to G_c f = 0, Σ f_normal = 1, and each cone row less s. A torsion
/// row reads (γ/ℓ) f_n ∓ τ/ℓ ≥ ρ s: with ρ = L/ℓ that is theory's |τ/L| ≤ (γ/L) f_n − s;
/// with ρ = 1, the intrinsic margin (torsion over ℓ), which decides the verdict.
///
/// So that neither weight is huge (ρ reaches 1e200 for contacts 1e200 from the origin),
/// the program maximises σ = s · max(1, ρ), with friction rows ≥ σ / max(1, ρ) and torsion
/// rows ≥ σ · ρ / max(1, ρ); the returned factor 1 / max(1, ρ) turns its optimum into s*.
///
/// Its dual gives the certificate of non-closure. With w the dual of the rows G_c f = 0
/// and λ = s* that of the normalisation, stationarity reads G_cᵀ w = Cᵀ y − s* N with y
/// in the dual cones, so for s* ≤ 0, w · G_c f ≥ 0 on every cone.
pub fn margin_program(
    map: &GraspMap,
    rank: &Rank,
    rho: f64,
    formulation: Formulation,
) -> (Program, f64) {
    let p = map.wrench_dim();
    let m = map.columns();
    let (slack, torsion) = (1.0 / rho.max(1.0), rho / rho.max(1.0));
    let vars = Variables::new(map, rank, formulation);
    let mut prog = Program::new(m + 1);
    prog.set_cost(m, -1.0);
    // (a zero right-hand side is always in the range)
    let _ = vars.balance(&mut prog, map, &vec![0.0; p]);
    vars.normalisation(&mut prog, map);
    let margin = Margin {
        var: m,
        slack,
        torsion,
    };
    vars.cones(&mut prog, map, Some(margin));
    (prog, slack)
}
