//! Holding a load (theory §6): the least peak normal force that balances an external
//! wrench inside the friction cones and the contacts' force limits.
//!
//! The program is homogeneous in the load, so it is solved for the unit load (limits
//! scaled alike) and the answer scaled back: a load of 1e-12 N and one of 1e12 N get the
//! same relative accuracy. Balancing forces are checked ([`crate::certificate`]) before
//! they are given.

use crate::certificate;
use crate::error::{Program as Which, SolverError};
use crate::grasp_map::{GraspMap, Rank};
use crate::model::{Grasp, Load};
use crate::program::{Formulation, Variables, DEDICATED};
use crate::settings::Settings;
use crate::socp::{Attempt, Failure, Program, Status};
use crate::vector;

/// Why a load is not held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoadReason {
    /// No contact forces inside the friction cones balance it, however hard the grip.
    NotBalanceableInsideCones,
    /// Balancing it needs a normal force above some contact's `max_normal_force`.
    ExceedsForceLimits,
}

/// What became of one load.
#[derive(Debug, Clone, PartialEq)]
pub enum Hold {
    /// Held: the least possible peak normal force, and contact forces attaining it
    /// (laid out like the columns of G, file units).
    Held {
        peak: f64,
        contact_forces: Vec<f64>,
    },
    NotBalanceable,
    /// Held only above some limit: the peak it needs without limits.
    ExceedsLimits {
        peak_without_limits: f64,
    },
}

impl Hold {
    pub fn holds(&self) -> bool {
        matches!(self, Hold::Held { .. })
    }

    pub fn reason(&self) -> Option<LoadReason> {
        match self {
            Hold::Held { .. } => None,
            Hold::NotBalanceable => Some(LoadReason::NotBalanceableInsideCones),
            Hold::ExceedsLimits { .. } => Some(LoadReason::ExceedsForceLimits),
        }
    }
}

/// Solve every load of the grasp, in order. `closed`: the grasp is force closure, so that
/// every load is balanced inside the cones when there are no limits (only a hint of which
/// solver to try first: it decides nothing).
pub fn loads(
    grasp: &Grasp,
    map: &GraspMap,
    rank: &Rank,
    closed: bool,
    settings: &Settings,
) -> Result<Vec<Hold>, SolverError> {
    let limits: Vec<Option<f64>> = grasp.contacts.iter().map(|c| c.max_normal_force).collect();
    grasp
        .loads
        .iter()
        .enumerate()
        .map(|(index, load)| {
            hold(map, rank, load, &limits, closed, settings).map_err(|f| SolverError {
                program: Which::Load { index },
                status: f.status,
                iterations: f.iterations,
            })
        })
        .collect()
}

fn hold(
    map: &GraspMap,
    rank: &Rank,
    load: &Load,
    limits: &[Option<f64>],
    closed: bool,
    settings: &Settings,
) -> Result<Hold, Failure> {
    let unlimited = vec![None; limits.len()];
    let Some((t0, f0)) = least_grip(map, rank, load, &unlimited, closed, settings)? else {
        return Ok(Hold::NotBalanceable);
    };
    // The unlimited optimum is optimal with the limits too when it respects them.
    let within =
        (0..map.models.len()).all(|i| limits[i].is_none_or(|l| f0[map.normal_column(i)] <= l));
    if within {
        return Ok(Hold::Held {
            peak: t0,
            contact_forces: f0,
        });
    }
    Ok(
        match least_grip(map, rank, load, limits, false, settings)? {
            Some((peak, contact_forces)) => Hold::Held {
                peak,
                contact_forces,
            },
            None => Hold::ExceedsLimits {
                peak_without_limits: t0,
            },
        },
    )
}

/// The load program of theory §6 for the unit load `unit` (intrinsic, |unit| = 1; the
/// load's size `size` scales the limits alike): minimise t subject to G_c f = −unit, f in
/// the cones, every normal force ≤ t and ≤ its limit. `None` when the orthonormal balance
/// rows show `unit` off G_c's range (no contact forces balance it: a verdict).
pub fn load_program<'a>(
    map: &GraspMap,
    rank: &'a Rank,
    unit: &[f64],
    limits: &[Option<f64>],
    size: f64,
    formulation: Formulation,
) -> Option<(Variables<'a>, Program)> {
    let m = map.columns();
    let t = m;
    let vars = Variables::new(map, rank, formulation);
    let mut prog = Program::new(m + 1);
    prog.set_cost(t, 1.0);
    let rhs: Vec<f64> = unit.iter().map(|x| -x).collect();
    vars.balance(&mut prog, map, &rhs)?;
    vars.cones(&mut prog, map, None);
    for (i, limit) in limits.iter().enumerate() {
        let n = map.normal_column(i);
        prog.nonneg([(t, 1.0), (n, -1.0)], 0.0);
        if let Some(limit) = limit {
            prog.nonneg([(n, -1.0)], limit / size);
        }
    }
    Some((vars, prog))
}

/// minimise t subject to G f = −w_e, f ∈ FC, f_i,normal ≤ t and ≤ the contact's limit, for
/// the unit load; the answer (peak, forces in file units) is scaled back and checked.
/// `None`: infeasible. `feasible`: the program is known to be feasible (see [`loads`]).
pub fn least_grip(
    map: &GraspMap,
    rank: &Rank,
    load: &Load,
    limits: &[Option<f64>],
    feasible: bool,
    settings: &Settings,
) -> Result<Option<(f64, Vec<f64>)>, Failure> {
    let p = map.wrench_dim();
    let m = map.columns();
    let w_c = map.intrinsic_wrench(&load.wrench, load.point.as_ref());
    let size = vector::norm(w_c.as_slice());
    if size == 0.0 {
        return Ok(Some((0.0, vec![0.0; m])));
    }
    let unit: Vec<f64> = (w_c / size).iter().copied().collect();
    let build = |formulation| load_program(map, rank, &unit, limits, size, formulation);
    let mut problem = Failure {
        status: "no attempt".into(),
        iterations: 0,
    };
    let mut built: Vec<(Formulation, (Variables, Program))> = Vec::new();
    // The dedicated solver has no infeasibility detection: on a load that cannot be held it
    // runs until its iterates diverge (6–24 iterations in tests/it/solver.rs, clarabel then
    // decides in about 8). So it goes first only where the program is known to be feasible
    // (a force-closure grasp, no limits); there it takes ~12 iterations to clarabel's ~10,
    // and the fixed-size solvers are 2.8–5.8× faster than clarabel (README, "Choices").
    // Elsewhere clarabel alone.
    let stages = crate::program::stages_for(&settings.solver)
        .filter(|(_, a)| feasible || *a != Attempt::Dedicated);
    // Grasps of point contacts or of soft fingers without limits go to their own solver in
    // the dedicated stage (`ipm::point`, `ipm::soft`: the same program, no program built).
    let unlimited = limits.iter().all(Option::is_none);
    for (formulation, attempt) in stages {
        let fixed = (attempt == Attempt::Dedicated && formulation == DEDICATED && unlimited)
            .then(|| {
                crate::ipm::point::load(map, rank, &unit, &settings.solver)
                    .or_else(|| crate::ipm::soft::load(map, rank, &unit, &settings.solver))
            })
            .flatten();
        let solved = match fixed {
            Some(solved) => solved.map(|sol| {
                let raw = Variables::new(map, rank, formulation).forces(&sol.x[..m]);
                (sol, raw)
            }),
            None => {
                if !built.iter().any(|(f, _)| *f == formulation) {
                    let Some(b) = build(formulation) else {
                        return Ok(None);
                    };
                    built.push((formulation, b));
                }
                let (vars, prog) = &built
                    .iter()
                    .find(|(f, _)| *f == formulation)
                    .expect("built above")
                    .1;
                prog.solve_with(&settings.solver, attempt).map(|sol| {
                    let raw = vars.forces(&sol.x[..m]);
                    (sol, raw)
                })
            }
        };
        let (sol, raw) = match solved {
            Ok(solved) => solved,
            Err(f) => {
                problem = f;
                continue;
            }
        };
        if sol.status == Status::Infeasible {
            return Ok(None);
        }
        // The balance residual removed (least-norm), or the solution as it is: the
        // correction can push a near-degenerate grasp's forces off a cone it touched.
        let raw = &raw[..];
        let r: Vec<f64> = (0..p)
            .map(|row| (0..m).map(|j| map.g_c[(row, j)] * raw[j]).sum::<f64>() + unit[row])
            .collect();
        let delta = rank.svd.least_norm(&r, rank.rank);
        let corrected: Vec<f64> = raw.iter().zip(&delta).map(|(x, d)| x - d).collect();
        for candidate in [&corrected[..], raw] {
            let f: Vec<f64> = candidate.iter().map(|x| x * size).collect();
            let f = map.intrinsic_force_to_file(&f);
            let peak = (0..map.models.len())
                .map(|i| f[map.normal_column(i)])
                .fold(0.0_f64, f64::max);
            let checked = certificate::check_balance(
                map,
                &f,
                &load.wrench,
                limits,
                peak,
                settings.certificate_tolerance,
                settings.load_tolerance,
            );
            match checked {
                Ok(()) => return Ok(Some((peak, f))),
                Err(defect) => {
                    problem = Failure {
                        status: format!("its contact forces failed their check: {defect}"),
                        iterations: sol.iterations,
                    };
                }
            }
        }
    }
    Err(problem)
}
