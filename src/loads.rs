//! Holding a load (theory §6): the least peak normal force that balances an external
//! wrench inside the friction cones and the contacts' force limits.

use serde::Serialize;

use crate::grasp_map::GraspMap;
use crate::model::{Grasp, Load};
use crate::settings::Settings;
use crate::socp::{Outcome, Program};

/// Why a load is not held.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LoadReason {
    /// No contact forces inside the friction cones balance it, however hard the grip.
    NotBalanceableInsideCones,
    /// Balancing it needs a normal force above some contact's `max_normal_force`.
    ExceedsForceLimits,
}

/// One entry of the report's `loads`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoadResult {
    pub name: Option<String>,
    /// The resolved external wrench on the object (object frame, at its origin).
    pub wrench: Vec<f64>,
    pub holds: bool,
    /// The least possible largest normal force (null when not held).
    pub peak_normal_force: Option<f64>,
    /// A balancing force vector attaining it, laid out like the columns of G (file units).
    pub contact_forces: Option<Vec<f64>>,
    pub reason: Option<LoadReason>,
    /// When the limits alone are what fails: the peak normal force needed without them.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_without_limits: Option<f64>,
}

/// Solve every load of the grasp.
pub fn loads(
    grasp: &Grasp,
    map: &GraspMap,
    settings: &Settings,
) -> Result<Vec<LoadResult>, String> {
    grasp
        .loads
        .iter()
        .map(|l| hold(grasp, map, l, settings))
        .collect()
}

fn hold(
    grasp: &Grasp,
    map: &GraspMap,
    load: &Load,
    settings: &Settings,
) -> Result<LoadResult, String> {
    let limits: Vec<Option<f64>> = grasp.contacts.iter().map(|c| c.max_normal_force).collect();
    let limited = limits.iter().any(Option::is_some);
    let mut result = LoadResult {
        name: load.name.clone(),
        wrench: load.wrench.clone(),
        holds: false,
        peak_normal_force: None,
        contact_forces: None,
        reason: None,
        peak_without_limits: None,
    };
    match least_grip(map, &load.wrench, &limits, settings)? {
        Some((t, f)) => {
            result.holds = true;
            result.peak_normal_force = Some(t);
            result.contact_forces = Some(f);
        }
        None if limited => {
            match least_grip(map, &load.wrench, &vec![None; limits.len()], settings)? {
                Some((t, _)) => {
                    result.reason = Some(LoadReason::ExceedsForceLimits);
                    result.peak_without_limits = Some(t);
                }
                None => result.reason = Some(LoadReason::NotBalanceableInsideCones),
            }
        }
        None => result.reason = Some(LoadReason::NotBalanceableInsideCones),
    }
    Ok(result)
}

/// minimise t subject to G f = −w_e, f ∈ FC, f_i,normal ≤ t and ≤ the contact's limit.
/// Solved on the unit-free G_u; the answer is in file units.
pub fn least_grip(
    map: &GraspMap,
    w_ext: &[f64],
    limits: &[Option<f64>],
    settings: &Settings,
) -> Result<Option<(f64, Vec<f64>)>, String> {
    let p = map.wrench_dim();
    let m = map.columns();
    let t = m;
    let w_n = map.normalise_wrench(w_ext);
    let mut prog = Program::new(m + 1);
    prog.set_cost(t, 1.0);
    for r in 0..p {
        prog.equal((0..m).map(|j| (j, map.g_u[(r, j)])), -w_n[r]);
    }
    prog.friction_cones(&map.cones, &map.offsets, None, 1.0);
    for (i, cone) in map.cones.iter().enumerate() {
        let n = map.offsets[i] + cone.normal_index();
        prog.nonneg(&[(t, 1.0), (n, -1.0)], 0.0);
        if let Some(limit) = limits[i] {
            prog.nonneg(&[(n, -1.0)], limit);
        }
    }
    let sol = prog.solve(settings);
    match sol.outcome {
        Outcome::Solved => {
            let f = map.to_file_units(&sol.x[..m]);
            Ok(Some((sol.x[t], f)))
        }
        Outcome::Infeasible => Ok(None),
        Outcome::Failed => Err(format!(
            "the conic solver did not converge on a load ({} iterations)",
            sol.iterations
        )),
    }
}
