//! The rows the margin program (theory §4) and the load program (theory §6) share: the
//! balance through G_c, the normalisation, and each contact's cone, in well-conditioned
//! variables.
//!
//! Four formulations of the same programs, tried in turn ([`STAGES`]): the plain one, with
//! the force entries as variables and G_c's rows as the balance; one whose balance rows are
//! orthonormal (G_c f = r written as V_rᵀ f = S_r⁻¹ U_rᵀ r from its SVD, on the singular
//! values the rank keeps), for near-degenerate grasps; one conditioned for tiny friction
//! coefficients; and both. Conditioned, a contact's tangential entries are solved for as
//! x = f_t / κ with κ = min(μ, 1), its torsion (τ/ℓ) over κ = min(γ/ℓ, 1), and each cone
//! block divided by its κ: the feasible set is the same, but a friction coefficient of 1e-4
//! gives rows of size 1, not 1e-4. Normal forces are never scaled, so Σ f_n and the limits
//! read as written.

use crate::contact::{ConeBlock, ConeRow, RowRole};
use crate::grasp_map::{GraspMap, Rank};
use crate::socp::{Attempt, Program};

/// How the programs' variables and balance rows are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Formulation {
    /// Balance rows from G_c's SVD (orthonormal) instead of G_c's own rows.
    pub orthonormal: bool,
    /// Tangential and torsion entries over min(coefficient, 1), cone blocks alike.
    pub conditioned: bool,
}

impl Formulation {
    pub const PLAIN: Formulation = Formulation {
        orthonormal: false,
        conditioned: false,
    };
}

/// The dedicated solver's formulation: independent balance rows (its Schur complement needs
/// them) and entries of size 1 however small μ is.
pub const DEDICATED: Formulation = Formulation {
    orthonormal: true,
    conditioned: true,
};

const fn stages() -> [(Formulation, Attempt); 17] {
    let forms = [
        Formulation::PLAIN,
        Formulation {
            orthonormal: true,
            conditioned: false,
        },
        Formulation {
            orthonormal: false,
            conditioned: true,
        },
        Formulation {
            orthonormal: true,
            conditioned: true,
        },
    ];
    let mut out = [(DEDICATED, Attempt::Dedicated); 17];
    let mut i = 0;
    while i < 16 {
        out[i + 1] = (forms[i / 4], Attempt::LADDER[i % 4]);
        i += 1;
    }
    out
}

/// Every (formulation, attempt) a program is tried with, in order: the dedicated solver,
/// then each formulation down clarabel's ladder, the plain one first.
pub const STAGES: [(Formulation, Attempt); 17] = stages();

/// The stages to try with these settings: [`STAGES`], less the dedicated solver when it is
/// off (so that no program is built for it).
pub fn stages_for(
    solver: &crate::settings::SolverSettings,
) -> impl Iterator<Item = (Formulation, Attempt)> {
    let dedicated = solver.dedicated;
    STAGES
        .into_iter()
        .filter(move |(_, a)| dedicated || *a != Attempt::Dedicated)
}

/// Whether this is the last of [`STAGES`].
pub fn is_last(stage: (Formulation, Attempt)) -> bool {
    stage == STAGES[STAGES.len() - 1]
}

/// The variables of a program over a grasp's contact forces: the first `m` are the scaled
/// force entries, then whatever the program adds.
#[derive(Debug, Clone)]
pub struct Variables<'a> {
    /// κ per column: force entry f_j = κ_j · x_j (torsion entries in units of τ/ℓ).
    scale: Vec<f64>,
    /// The SVD and rank, when the balance rows are orthonormal.
    rows: Option<&'a Rank>,
}

/// How a program's margin variable s enters the cone rows (theory §4): slack rows ask to
/// exceed `slack · s`, torsion rows `torsion · s`.
#[derive(Debug, Clone, Copy)]
pub struct Margin {
    pub var: usize,
    pub slack: f64,
    pub torsion: f64,
}

impl<'a> Variables<'a> {
    pub fn new(map: &GraspMap, rank: &'a Rank, formulation: Formulation) -> Self {
        let mut scale = vec![1.0; map.columns()];
        let rows = formulation.orthonormal.then_some(rank);
        if !formulation.conditioned {
            return Variables { scale, rows };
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
        Variables { scale, rows }
    }

    /// The force entries (programs' units: torsion as τ/ℓ) of a solution's first m entries.
    pub fn forces(&self, x: &[f64]) -> Vec<f64> {
        x.iter().zip(&self.scale).map(|(v, k)| v * k).collect()
    }

    /// How many balance rows [`Variables::balance`] adds.
    pub fn balance_rows(&self, map: &GraspMap) -> usize {
        self.rows.map_or(map.wrench_dim(), |r| r.rank)
    }

    /// G_c f = `rhs`. `None` when the rows are orthonormal and `rhs` is off G_c's range (then
    /// no f balances it).
    pub fn balance(&self, prog: &mut Program, map: &GraspMap, rhs: &[f64]) -> Option<()> {
        match self.rows {
            None => {
                for (r, &b) in rhs.iter().enumerate() {
                    prog.equal(
                        (0..map.columns()).map(|j| (j, map.g_c[(r, j)] * self.scale[j])),
                        b,
                    );
                }
            }
            Some(rank) => {
                let (rows, b) = rank.svd.row_form(rhs, rank.rank)?;
                for (row, b) in rows.iter().zip(b) {
                    prog.equal((0..map.columns()).map(|j| (j, row[j] * self.scale[j])), b);
                }
            }
        }
        Some(())
    }

    /// The dual of the balance rows as a vector of G_c's rows (w with w · G_c f = y · rows).
    pub fn balance_dual(&self, y: &[f64]) -> Vec<f64> {
        match self.rows {
            None => y.to_vec(),
            Some(rank) => rank.svd.from_row_dual(y, rank.rank),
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
