//! A thin layer over clarabel: conic programs written as rows "expression ∈ cone", solved
//! with the banner off. Closure (theory §4) and loads (theory §6) both build on it.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use crate::contact::{Block, Cone};
use crate::settings::Settings;

/// minimise qᵀx subject to rows of the form `Σ terms + constant ∈ K`.
#[derive(Debug, Clone, Default)]
pub struct Program {
    n: usize,
    q: Vec<f64>,
    /// Per column: (row, coefficient) of A in clarabel's `A x + z = b`.
    cols: Vec<Vec<(usize, f64)>>,
    b: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
}

/// How a program ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    Solved,
    Infeasible,
    /// The solver stopped without an answer (iteration limit, numerical trouble).
    Failed,
}

#[derive(Debug, Clone)]
pub struct Solution {
    pub outcome: Outcome,
    pub x: Vec<f64>,
    /// Dual variables, one per row in the order the rows were added. For an equality row
    /// `Σ a_j x_j = r` its sign is that of the Lagrangian term z·(r − a·x).
    pub z: Vec<f64>,
    pub iterations: u32,
}

impl Program {
    pub fn new(n: usize) -> Self {
        Program {
            n,
            q: vec![0.0; n],
            cols: vec![Vec::new(); n],
            ..Program::default()
        }
    }

    pub fn set_cost(&mut self, j: usize, c: f64) {
        self.q[j] = c;
    }

    pub fn rows(&self) -> usize {
        self.b.len()
    }

    fn push_row(&mut self, a: impl IntoIterator<Item = (usize, f64)>, b: f64) {
        let r = self.b.len();
        for (j, v) in a {
            self.cols[j].push((r, v));
        }
        self.b.push(b);
    }

    fn push_cone(&mut self, cone: SupportedConeT<f64>) {
        use SupportedConeT::*;
        match (self.cones.last_mut(), &cone) {
            (Some(ZeroConeT(k)), ZeroConeT(d))
            | (Some(NonnegativeConeT(k)), NonnegativeConeT(d)) => *k += d,
            _ => self.cones.push(cone),
        }
    }

    /// `Σ terms = rhs`. Explicit zeros are kept, so that equal shapes give equal patterns.
    pub fn equal(&mut self, terms: impl IntoIterator<Item = (usize, f64)>, rhs: f64) {
        self.push_row(terms, rhs);
        self.push_cone(SupportedConeT::ZeroConeT(1));
    }

    /// `Σ terms + constant ≥ 0`.
    pub fn nonneg(&mut self, terms: &[(usize, f64)], constant: f64) {
        self.push_row(terms.iter().map(|&(j, v)| (j, -v)), constant);
        self.push_cone(SupportedConeT::NonnegativeConeT(1));
    }

    /// `(e_0, e_1, …)` in the second-order cone: ‖(e_1, …)‖ ≤ e_0.
    pub fn soc(&mut self, exprs: &[(Vec<(usize, f64)>, f64)]) {
        for (terms, constant) in exprs {
            self.push_row(terms.iter().map(|&(j, v)| (j, -v)), *constant);
        }
        self.push_cone(SupportedConeT::SecondOrderConeT(exprs.len()));
    }

    /// f_i ∈ FC_i for every contact, with the margin variable `s` entering as theory §4
    /// says when given (in torsion rows with the factor `torsion_margin`). `offsets[i]` is
    /// contact i's first variable.
    pub fn friction_cones(
        &mut self,
        cones: &[Cone],
        offsets: &[usize],
        s: Option<usize>,
        torsion_margin: f64,
    ) {
        for (cone, &off) in cones.iter().zip(offsets) {
            for block in cone.blocks() {
                let lower = |e: &crate::contact::Expr| {
                    let mut t: Vec<(usize, f64)> =
                        e.terms.iter().map(|&(k, v)| (off + k, v)).collect();
                    if let (Some(s), true) = (s, e.margin != 0.0) {
                        let factor = if e.torsion { torsion_margin } else { 1.0 };
                        t.push((s, e.margin * factor));
                    }
                    t
                };
                match block {
                    Block::Nonneg(exprs) => {
                        for e in &exprs {
                            self.nonneg(&lower(e), 0.0);
                        }
                    }
                    Block::Soc(exprs) => {
                        let rows: Vec<_> = exprs.iter().map(|e| (lower(e), 0.0)).collect();
                        self.soc(&rows);
                    }
                }
            }
        }
    }

    /// Build clarabel's solver for this program (its setup: KKT assembly, ordering,
    /// symbolic factorisation). `None` when clarabel refuses the data.
    pub fn setup(&self, settings: &Settings) -> Option<DefaultSolver<f64>> {
        self.setup_with(solver_settings(settings))
    }

    /// [`Program::setup`] with clarabel's own settings.
    pub fn setup_with(&self, settings: DefaultSettings<f64>) -> Option<DefaultSolver<f64>> {
        let m = self.b.len();
        let mut colptr = Vec::with_capacity(self.n + 1);
        let nnz = self.cols.iter().map(Vec::len).sum();
        let mut rowval = Vec::with_capacity(nnz);
        let mut nzval = Vec::with_capacity(nnz);
        colptr.push(0);
        for col in &self.cols {
            // Rows are pushed in increasing order, so each column is already sorted.
            for &(r, v) in col {
                rowval.push(r);
                nzval.push(v);
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(m, self.n, colptr, rowval, nzval);
        let p = CscMatrix::zeros((self.n, self.n));
        DefaultSolver::new(&p, &self.q, &a, &self.b, &self.cones, settings).ok()
    }

    pub fn solve(&self, settings: &Settings) -> Solution {
        let Some(mut solver) = self.setup(settings) else {
            return Solution {
                outcome: Outcome::Failed,
                x: vec![f64::NAN; self.n],
                z: vec![f64::NAN; self.b.len()],
                iterations: 0,
            };
        };
        solver.solve();
        let sol = &solver.solution;
        let outcome = match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Outcome::Solved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                Outcome::Infeasible
            }
            _ => Outcome::Failed,
        };
        Solution {
            outcome,
            x: sol.x.clone(),
            z: sol.z.clone(),
            iterations: sol.iterations,
        }
    }
}

fn solver_settings(s: &Settings) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(s.solver_max_iter)
        .tol_gap_abs(s.solver_tolerance)
        .tol_gap_rel(s.solver_tolerance)
        .tol_feas(s.solver_tolerance)
        .tol_infeas_abs(s.solver_tolerance)
        .tol_infeas_rel(s.solver_tolerance)
        .build()
        .expect("the solver settings are valid")
}
