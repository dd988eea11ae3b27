//! Certificates checked the way the README tells users to check them: from G in the file's
//! units, the contacts' coefficients and positions, and the printed vector alone. The tool
//! runs these checks on every certificate before printing it (theory §4), so a certificate
//! that fails is never shown.
//!
//! Balance residuals are measured against the size of the terms, per kind of row: force
//! rows against Σ_i ‖f_i,force‖, torque rows against Σ_i (|p_i| ‖f_i,force‖ + |τ_i|). That
//! is what rounding in G f can reach, whatever the unit or the origin.

// A NaN must fail every check, so each condition is written as what must hold, negated.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::grasp_map::GraspMap;
use crate::vector;

/// Why a certificate failed its check.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Defect {
    #[error("row {row} of the balance is off by {residual:e} (allowed {allowed:e})")]
    Unbalanced {
        row: usize,
        residual: f64,
        allowed: f64,
    },
    #[error("contact {contact} is not inside its cone (slack {slack:e})")]
    OutsideCone { contact: usize, slack: f64 },
    #[error("contact {contact} exceeds its force limit by {excess:e}")]
    OverLimit { contact: usize, excess: f64 },
    #[error("contact {contact} can push against the wrench (dual slack {slack:e})")]
    Resisted { contact: usize, slack: f64 },
    #[error("column {column} of Gᵀw is {value:e}, not zero (allowed {allowed:e})")]
    NotInLeftNullSpace {
        column: usize,
        value: f64,
        allowed: f64,
    },
    #[error("the wrench is not a unit vector (norm {norm})")]
    NotUnit { norm: f64 },
    #[error("a number is not finite")]
    NotFinite,
}

/// The size of the terms of G f, per row kind: (Σ ‖f_i,force‖, Σ |p_i| ‖f_i,force‖ + |τ_i|).
fn term_scales(map: &GraspMap, f: &[f64]) -> (f64, f64) {
    let mut force = 0.0;
    let mut torque = 0.0;
    for (i, model) in map.models.iter().enumerate() {
        let fi = &f[map.range(i)];
        let forces: Vec<f64> = (0..fi.len())
            .filter(|&j| Some(j) != model.torsion_index())
            .map(|j| fi[j])
            .collect();
        let size = vector::norm(&forces);
        force += size;
        torque += map.levers[i] * size + model.torsion_index().map_or(0.0, |k| fi[k].abs());
    }
    (force, torque)
}

/// |(G f + w)_r| ≤ tol · (terms of row r), for every row.
fn check_rows(map: &GraspMap, f: &[f64], w: Option<&[f64]>, tol: f64) -> Result<(), Defect> {
    let p = map.wrench_dim();
    let (force, torque) = term_scales(map, f);
    let (wf, wt) = match w {
        Some(w) => {
            let d = map.space.dim();
            (vector::norm(&w[..d]), vector::norm(&w[d..]))
        }
        None => (0.0, 0.0),
    };
    for r in 0..p {
        let gf: f64 = (0..f.len()).map(|j| map.g[(r, j)] * f[j]).sum();
        let residual = (gf + w.map_or(0.0, |w| w[r])).abs();
        let allowed = tol
            * if map.space.is_torque_row(r) {
                torque + wt
            } else {
                force + wf
            };
        if !(residual <= allowed) {
            return Err(Defect::Unbalanced {
                row: r,
                residual,
                allowed,
            });
        }
    }
    Ok(())
}

/// An internal force certifies force closure: G f = 0 to `tol` relative and f strictly
/// inside every cone (file units, theory §4).
pub fn check_internal_force(map: &GraspMap, f: &[f64], tol: f64) -> Result<(), Defect> {
    if !f.iter().all(|x| x.is_finite()) {
        return Err(Defect::NotFinite);
    }
    check_rows(map, f, None, tol)?;
    for (i, model) in map.models.iter().enumerate() {
        let (rows, count) = model.primal_rows(&f[map.range(i)]);
        for &(slack, _, size) in &rows[..count] {
            // Strictly inside by more than its own rounding, so any summation order agrees.
            if !(slack > ROUNDING * size) {
                return Err(Defect::OutsideCone { contact: i, slack });
            }
        }
    }
    Ok(())
}

/// What rounding can do to a slack, relative to the size of its terms (a few units in the
/// last place): a certificate must hold by more than this, so that whoever checks it, in
/// whatever order they add, gets the same answer.
const ROUNDING: f64 = 8.0 * f64::EPSILON;

/// A unit wrench w certifies that the grasp is not force-closure: w · G_i f ≥ 0 for every
/// f ∈ FC_i, checked per contact on a = G_iᵀ w (theory §4). For a rank-deficient grasp,
/// Gᵀ w = 0 to `tol` relative instead (then neither w nor −w can be balanced).
pub fn check_unresisted(
    map: &GraspMap,
    w: &[f64],
    rank_deficient: bool,
    tol: f64,
) -> Result<(), Defect> {
    if !w.iter().all(|x| x.is_finite()) {
        return Err(Defect::NotFinite);
    }
    let norm = vector::norm(w);
    if !((norm - 1.0).abs() <= tol) {
        return Err(Defect::NotUnit { norm });
    }
    let d = map.space.dim();
    let (wf, wt) = (vector::norm(&w[..d]), vector::norm(&w[d..]));
    for (i, model) in map.models.iter().enumerate() {
        let a: Vec<f64> = map
            .range(i)
            .map(|j| (0..w.len()).map(|r| map.g[(r, j)] * w[r]).sum())
            .collect();
        // The size of each a_j's terms: its rounding scale.
        let b: Vec<f64> = map
            .range(i)
            .map(|j| (0..w.len()).map(|r| (map.g[(r, j)] * w[r]).abs()).sum())
            .collect();
        if rank_deficient {
            for (j, &value) in a.iter().enumerate() {
                let allowed = tol
                    * if Some(j) == model.torsion_index() {
                        wt
                    } else {
                        wf + map.levers[i] * wt
                    };
                if !(value.abs() <= allowed) {
                    return Err(Defect::NotInLeftNullSpace {
                        column: map.offsets[i] + j,
                        value,
                        allowed,
                    });
                }
            }
        } else {
            let slack = model.dual_slack(&a);
            if !(slack >= ROUNDING * model.dual_scale(&b)) {
                return Err(Defect::Resisted { contact: i, slack });
            }
        }
    }
    Ok(())
}

/// A unit wrench w certifies that no friction suffices: at unbounded friction each cone is
/// the half-space f_n ≥ 0, so w · G_i f ≥ 0 for all of them needs a = G_iᵀ w zero on the
/// tangential and torsion columns (to `tol` relative, as for a rank-deficient grasp) and
/// a_n ≥ 0.
pub fn check_unresisted_unbounded(map: &GraspMap, w: &[f64], tol: f64) -> Result<(), Defect> {
    if !w.iter().all(|x| x.is_finite()) {
        return Err(Defect::NotFinite);
    }
    let norm = vector::norm(w);
    if !((norm - 1.0).abs() <= tol) {
        return Err(Defect::NotUnit { norm });
    }
    let d = map.space.dim();
    let (wf, wt) = (vector::norm(&w[..d]), vector::norm(&w[d..]));
    for (i, model) in map.models.iter().enumerate() {
        for (j, col) in map.range(i).enumerate() {
            let value: f64 = (0..w.len()).map(|r| map.g[(r, col)] * w[r]).sum();
            let size: f64 = (0..w.len()).map(|r| (map.g[(r, col)] * w[r]).abs()).sum();
            if j == model.normal_index() {
                if !(value >= ROUNDING * size) {
                    return Err(Defect::Resisted {
                        contact: i,
                        slack: value,
                    });
                }
                continue;
            }
            let allowed = tol
                * if Some(j) == model.torsion_index() {
                    wt
                } else {
                    wf + map.levers[i] * wt
                };
            if !(value.abs() <= allowed) {
                return Err(Defect::NotInLeftNullSpace {
                    column: col,
                    value,
                    allowed,
                });
            }
        }
    }
    Ok(())
}

/// Contact forces f balance the load w (G f + w = 0 to `tol` relative), lie in every cone
/// and under every limit to `cone_tol` · `peak` (theory §6), and attain `peak`.
pub fn check_balance(
    map: &GraspMap,
    f: &[f64],
    w: &[f64],
    limits: &[Option<f64>],
    peak: f64,
    tol: f64,
    cone_tol: f64,
) -> Result<(), Defect> {
    if !f.iter().all(|x| x.is_finite()) || !peak.is_finite() {
        return Err(Defect::NotFinite);
    }
    check_rows(map, f, Some(w), tol)?;
    let slack_allowed = cone_tol * peak;
    for (i, model) in map.models.iter().enumerate() {
        let fi = &f[map.range(i)];
        let normal = fi[model.normal_index()];
        if !(normal >= -slack_allowed) {
            return Err(Defect::OutsideCone {
                contact: i,
                slack: normal,
            });
        }
        // Each cone inequality to cone_tol of its own value at the peak (μ · peak, γ · peak).
        let (rows, count) = model.primal_rows(fi);
        for &(slack, coefficient, _) in &rows[..count] {
            if !(slack >= -slack_allowed * coefficient) {
                return Err(Defect::OutsideCone { contact: i, slack });
            }
        }
        let cap = limits[i].map_or(peak, |l| l.min(peak));
        if !(normal <= cap + slack_allowed) {
            return Err(Defect::OverLimit {
                contact: i,
                excess: normal - cap,
            });
        }
    }
    Ok(())
}
