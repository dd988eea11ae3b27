//! A thin layer over clarabel: conic programs written as rows "expression ∈ cone", solved
//! with the banner off. Closure (theory §4) and loads (theory §6) both build on it.

use std::cell::RefCell;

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

    /// A, in clarabel's compressed-column form.
    fn matrix(&self) -> CscMatrix<f64> {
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
        CscMatrix::new(m, self.n, colptr, rowval, nzval)
    }

    /// Build clarabel's solver for this program (its setup: KKT assembly, ordering,
    /// symbolic factorisation). `None` when clarabel refuses the data.
    pub fn setup(&self, settings: &Settings) -> Option<DefaultSolver<f64>> {
        self.setup_with(solver_settings(settings))
    }

    /// [`Program::setup`] with clarabel's own settings.
    pub fn setup_with(&self, settings: DefaultSettings<f64>) -> Option<DefaultSolver<f64>> {
        let a = self.matrix();
        let p = CscMatrix::zeros((self.n, self.n));
        DefaultSolver::new(&p, &self.q, &a, &self.b, &self.cones, settings).ok()
    }

    /// What must match for a solver to be reused: the sparsity pattern, the cones and the
    /// settings.
    fn shape(&self, a: &CscMatrix<f64>, settings: &Settings) -> Shape {
        use SupportedConeT::*;
        let cones = self
            .cones
            .iter()
            .map(|c| match c {
                ZeroConeT(d) => (0, *d),
                NonnegativeConeT(d) => (1, *d),
                SecondOrderConeT(d) => (2, *d),
                _ => (9, 0),
            })
            .collect();
        Shape {
            n: self.n,
            colptr: a.colptr.clone(),
            rowval: a.rowval.clone(),
            cones,
            settings: [
                settings.solver_tolerance.to_bits(),
                u64::from(settings.solver_max_iter),
                u64::from(settings.solver_refine),
            ],
        }
    }

    /// Solve. Without equilibration a clarabel solver depends only on the data it is given,
    /// so one is kept per thread and shape and reused with new data (skipping its setup);
    /// the result is the same as a fresh solver's.
    pub fn solve(&self, settings: &Settings) -> Solution {
        let failed = || Solution {
            outcome: Outcome::Failed,
            x: vec![f64::NAN; self.n],
            z: vec![f64::NAN; self.b.len()],
            iterations: 0,
        };
        if settings.solver_equilibrate {
            return match self.setup(settings) {
                Some(mut solver) => run(&mut solver),
                None => failed(),
            };
        }
        let a = self.matrix();
        let shape = self.shape(&a, settings);
        SOLVERS.with(|cache| {
            let mut cache = cache.borrow_mut();
            if let Some(k) = cache.iter().position(|(s, _)| *s == shape) {
                let solver = &mut cache[k].1;
                let updated = solver.update_q(&self.q).is_ok()
                    && solver.update_A(&a.nzval).is_ok()
                    && solver.update_b(&self.b).is_ok();
                if updated {
                    return run(solver);
                }
                cache.remove(k);
            }
            let p = CscMatrix::zeros((self.n, self.n));
            let Ok(mut solver) = DefaultSolver::new(
                &p,
                &self.q,
                &a,
                &self.b,
                &self.cones,
                solver_settings(settings),
            ) else {
                return failed();
            };
            let sol = run(&mut solver);
            if cache.len() >= SOLVER_CACHE {
                cache.remove(0);
            }
            cache.push((shape, solver));
            sol
        })
    }
}

/// Solvers kept per thread (most recently set up last).
const SOLVER_CACHE: usize = 8;

thread_local! {
    static SOLVERS: RefCell<Vec<(Shape, DefaultSolver<f64>)>> = const { RefCell::new(Vec::new()) };
}

#[derive(Debug, Clone, PartialEq)]
struct Shape {
    n: usize,
    colptr: Vec<usize>,
    rowval: Vec<usize>,
    cones: Vec<(u8, usize)>,
    /// The settings that reach clarabel (equilibration is off whenever a solver is reused).
    settings: [u64; 3],
}

fn run(solver: &mut DefaultSolver<f64>) -> Solution {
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

fn solver_settings(s: &Settings) -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(s.solver_max_iter)
        .tol_gap_abs(s.solver_tolerance)
        .tol_gap_rel(s.solver_tolerance)
        .tol_feas(s.solver_tolerance)
        .tol_infeas_abs(s.solver_tolerance)
        .tol_infeas_rel(s.solver_tolerance)
        .equilibrate_enable(s.solver_equilibrate)
        .iterative_refinement_enable(s.solver_refine)
        .build()
        .expect("the solver settings are valid")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closure::{margin_program, MarginForm};
    use crate::grasp_map::GraspMap;

    fn program(mu: f64, shift: f64) -> Program {
        let text = format!(
            "[defaults]\ntype = \"soft-finger\"\nmu = {mu}\ngamma = 0.1\n\
             [[contact]]\nposition = [0.1, -1.0, {shift}]\nnormal = [0.0, 1.0, 0.1]\n\
             [[contact]]\nposition = [0.0, 1.0, 0.2]\nnormal = [0.1, -1.0, 0.0]\n\
             [[contact]]\nposition = [1.0, 0.0, 0.0]\nnormal = [-1.0, 0.2, 0.0]\n"
        );
        let g = crate::input::parse_grasp(&text, &Settings::default()).unwrap();
        margin_program(&GraspMap::new(&g), MarginForm::UnitFree)
    }

    #[test]
    fn a_reused_solver_gives_exactly_what_a_fresh_one_gives() {
        let settings = Settings::default();
        let (a, b) = (program(0.5, 0.0), program(0.3, 0.4));
        let mut fresh = b.setup(&settings).unwrap();
        let want = run(&mut fresh);
        let _ = a.solve(&settings); // sets up and caches a solver of this shape
        let got = b.solve(&settings); // reuses it with b's data
        assert_eq!(got.outcome, Outcome::Solved);
        assert_eq!(got.iterations, want.iterations);
        assert_eq!(got.x, want.x, "bit for bit");
        assert_eq!(got.z, want.z);
        assert!(SOLVERS.with(|c| c.borrow().len()) >= 1);
    }
}
