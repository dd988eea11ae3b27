//! The rows the margin program (theory §4) and the load program (theory §6) share: the
//! balance through G_c, the normalisation, and each contact's cone, in well-conditioned
//! variables.
//!
//! Two formulations of the same programs, tried in turn ([`STAGES`]): the plain one, with the
//! force entries as variables, and a conditioned one for tiny friction coefficients. There a
//! contact's tangential entries are solved for as x = f_t / κ with κ = min(μ, 1), its
//! torsion (τ/ℓ) over κ = min(γ/ℓ, 1), and each cone block is divided by its κ: the feasible
//! set is the same, but a friction coefficient of 1e-4 gives rows of size 1, not 1e-4. Normal
//! forces are never scaled, so Σ f_n and the limits read as written.

use crate::contact::{ConeBlock, ConeRow, RowRole};
use crate::grasp_map::GraspMap;
use crate::socp::{Attempt, Program};

/// How the programs' variables are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Formulation {
    /// Force entries as they are.
    Plain,
    /// Tangential and torsion entries over min(coefficient, 1), cone blocks alike.
    Conditioned,
}

/// Every (formulation, attempt) a program is tried with, in order: the plain formulation
/// down the solver's ladder, then the conditioned one.
pub const STAGES: [(Formulation, Attempt); 8] = [
    (Formulation::Plain, Attempt::Fast),
    (Formulation::Plain, Attempt::Careful),
    (Formulation::Plain, Attempt::Refined),
    (Formulation::Plain, Attempt::Relaxed),
    (Formulation::Conditioned, Attempt::Fast),
    (Formulation::Conditioned, Attempt::Careful),
    (Formulation::Conditioned, Attempt::Refined),
    (Formulation::Conditioned, Attempt::Relaxed),
];

/// Whether this is the last of [`STAGES`].
pub fn is_last(stage: (Formulation, Attempt)) -> bool {
    stage == STAGES[STAGES.len() - 1]
}

/// The variables of a program over a grasp's contact forces: the first `m` are the scaled
/// force entries, then whatever the program adds.
#[derive(Debug, Clone)]
pub struct Variables {
    /// κ per column: force entry f_j = κ_j · x_j (torsion entries in units of τ/ℓ).
    scale: Vec<f64>,
}

/// How a program's margin variable s enters the cone rows (theory §4): slack rows ask to
/// exceed `slack · s`, torsion rows `torsion · s`.
#[derive(Debug, Clone, Copy)]
pub struct Margin {
    pub var: usize,
    pub slack: f64,
    pub torsion: f64,
}

impl Variables {
    pub fn new(map: &GraspMap, formulation: Formulation) -> Self {
        let mut scale = vec![1.0; map.columns()];
        if formulation == Formulation::Plain {
            return Variables { scale };
        }
        for (i, model) in map.models_c().iter().enumerate() {
            let off = map.offsets[i];
            let friction = model.mu().map_or(1.0, |mu| mu.min(1.0));
            for &k in model.tangent_indices() {
                scale[off + k] = friction;
            }
            if let (Some(k), Some(gamma)) = (model.torsion_index(), model.gamma()) {
                scale[off + k] = gamma.min(1.0);
            }
        }
        Variables { scale }
    }

    /// The force entries (programs' units: torsion as τ/ℓ) of a solution's first m entries.
    pub fn forces(&self, x: &[f64]) -> Vec<f64> {
        x.iter().zip(&self.scale).map(|(v, k)| v * k).collect()
    }

    /// G_c f = `rhs`.
    pub fn balance(&self, prog: &mut Program, map: &GraspMap, rhs: &[f64]) {
        for (r, &b) in rhs.iter().enumerate() {
            prog.equal(
                (0..map.columns()).map(|j| (j, map.g_c[(r, j)] * self.scale[j])),
                b,
            );
        }
    }

    /// Σ f_normal = 1.
    pub fn normalisation(&self, prog: &mut Program, map: &GraspMap) {
        prog.equal(
            (0..map.models.len()).map(|i| (map.normal_column(i), 1.0)),
            1.0,
        );
    }

    /// f_i ∈ FC_i for every contact (torsion over ℓ), with the margin where given.
    pub fn cones(&self, prog: &mut Program, map: &GraspMap, margin: Option<Margin>) {
        for (i, model) in map.models_c().iter().enumerate() {
            let off = map.offsets[i];
            let normal = model.normal_index();
            for block in model.cone() {
                let rows = match &block {
                    ConeBlock::Nonneg(rows) | ConeBlock::SecondOrder(rows) => rows,
                };
                // The block's κ: that of its tangential or torsion entry.
                let kappa = rows
                    .iter()
                    .flat_map(ConeRow::terms)
                    .find(|(k, _)| *k != normal)
                    .map_or(1.0, |(k, _)| self.scale[off + k]);
                let row = |r: &ConeRow| {
                    let weight = match (r.role, margin) {
                        (RowRole::Slack, Some(m)) => Some((m.var, -m.slack / kappa)),
                        (RowRole::TorsionSlack, Some(m)) => Some((m.var, -m.torsion / kappa)),
                        _ => None,
                    };
                    r.terms()
                        .iter()
                        .map(|&(k, v)| (off + k, v * self.scale[off + k] / kappa))
                        .chain(weight)
                        .collect::<Vec<_>>()
                };
                match &block {
                    ConeBlock::Nonneg(rows) => {
                        for r in rows {
                            prog.nonneg(row(r), 0.0);
                        }
                    }
                    ConeBlock::SecondOrder(rows) => prog.soc(rows.iter().map(row)),
                }
            }
        }
    }
}
