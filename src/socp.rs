//! A thin layer over clarabel: conic programs written as rows "expression ∈ cone", solved
//! with the banner off. It knows rows and cones only; closure (theory §4) and loads
//! (theory §6) build their programs on it.
//!
//! A solve is tried fast first (a solver reused per thread and shape, no equilibration, no
//! iterative refinement), then carefully (a fresh solver with both, more iterations). Only
//! `Solved` and `PrimalInfeasible` count: a reduced-accuracy answer is not an answer.

use std::cell::RefCell;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use crate::settings::SolverSettings;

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

/// A program's data: variables, cost, A's columns, b, and the cones in row order.
pub(crate) struct Parts<'a> {
    pub n: usize,
    pub q: &'a [f64],
    pub cols: &'a [Vec<(usize, f64)>],
    pub b: &'a [f64],
    pub cones: &'a [SupportedConeT<f64>],
}

/// How a solved program ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Solved,
    /// The dual variables are a certificate of infeasibility.
    Infeasible,
}

#[derive(Debug, Clone)]
pub struct Solution {
    pub status: Status,
    pub x: Vec<f64>,
    /// Dual variables, one per row in the order the rows were added. For an equality row
    /// `Σ a_j x_j = r` its sign is that of the Lagrangian term z·(r − a·x).
    pub z: Vec<f64>,
    pub iterations: u32,
}

/// Neither attempt gave an answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    /// clarabel's last status (`MaxIterations`, `NumericalError`, `AlmostSolved`, …).
    pub status: String,
    pub iterations: u32,
}

/// How hard to try. [`Program::solve`] goes down the ladder until one gives an answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Attempt {
    /// The dedicated solver ([`crate::ipm`]), for the margin and load programs only.
    Dedicated,
    /// A cached solver, no equilibration or refinement.
    Fast,
    /// A fresh solver with equilibration, iterative refinement and more iterations.
    Careful,
    /// Refinement without equilibration (some badly scaled programs converge only so).
    Refined,
    /// As careful, with tolerances ten times looser (still ten times inside the band).
    Relaxed,
}

impl Attempt {
    /// Every attempt, in the order they are tried.
    pub const LADDER: [Attempt; 4] = [
        Attempt::Fast,
        Attempt::Careful,
        Attempt::Refined,
        Attempt::Relaxed,
    ];

    pub fn is_last(self) -> bool {
        self == Attempt::Relaxed
    }
}

impl Program {
    pub fn new(n: usize) -> Self {
        Program {
            n,
            q: vec![0.0; n],
            // A force entry's column holds its balance rows (at most 7) and its cone's rows
            // (at most 5): room for them from the start, not three reallocations each.
            cols: (0..n).map(|_| Vec::with_capacity(12)).collect(),
            ..Program::default()
        }
    }

    /// Its data, for the dedicated solver.
    pub(crate) fn parts(&self) -> Parts<'_> {
        Parts {
            n: self.n,
            q: &self.q,
            cols: &self.cols,
            b: &self.b,
            cones: &self.cones,
        }
    }

    pub fn set_cost(&mut self, j: usize, c: f64) {
        self.q[j] = c;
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
    pub fn nonneg(&mut self, terms: impl IntoIterator<Item = (usize, f64)>, constant: f64) {
        self.push_row(terms.into_iter().map(|(j, v)| (j, -v)), constant);
        self.push_cone(SupportedConeT::NonnegativeConeT(1));
    }

    /// `(e_0, e_1, …)` in the second-order cone: ‖(e_1, …)‖ ≤ e_0, each row `Σ terms`.
    pub fn soc<T: IntoIterator<Item = (usize, f64)>>(&mut self, rows: impl IntoIterator<Item = T>) {
        let mut d = 0;
        for terms in rows {
            self.push_row(terms.into_iter().map(|(j, v)| (j, -v)), 0.0);
            d += 1;
        }
        self.push_cone(SupportedConeT::SecondOrderConeT(d));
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

    /// A fresh clarabel solver for this program with the given attempt's settings.
    pub fn setup(&self, settings: &SolverSettings, attempt: Attempt) -> Option<DefaultSolver<f64>> {
        let a = self.matrix();
        let p = CscMatrix::zeros((self.n, self.n));
        DefaultSolver::new(
            &p,
            &self.q,
            &a,
            &self.b,
            &self.cones,
            solver_settings(settings, attempt),
        )
        .ok()
    }

    /// A fresh clarabel solver with clarabel's own settings (for experiments and tests).
    pub fn setup_raw(&self, settings: DefaultSettings<f64>) -> Option<DefaultSolver<f64>> {
        let a = self.matrix();
        let p = CscMatrix::zeros((self.n, self.n));
        DefaultSolver::new(&p, &self.q, &a, &self.b, &self.cones, settings).ok()
    }

    /// What must match for a solver to be reused: the sparsity pattern, the cones and the
    /// settings.
    fn shape(&self, a: &CscMatrix<f64>, settings: &SolverSettings) -> Shape {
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
            settings: [settings.tolerance.to_bits(), u64::from(settings.max_iter)],
        }
    }

    /// Solve, going down [`Attempt::LADDER`] until an attempt gives a clear answer.
    pub fn solve(&self, settings: &SolverSettings) -> Result<Solution, Failure> {
        let mut last = None;
        for attempt in Attempt::LADDER {
            match self.solve_with(settings, attempt) {
                Ok(sol) => return Ok(sol),
                Err(f) => last = Some(f),
            }
        }
        Err(last.unwrap_or(Failure {
            status: "no attempt".into(),
            iterations: 0,
        }))
    }

    /// One attempt. Without equilibration a clarabel solver depends only on the data it is
    /// given, so the fast attempt keeps one per thread and shape and reuses it with new data
    /// (skipping its setup); the result is the same as a fresh solver's.
    pub fn solve_with(
        &self,
        settings: &SolverSettings,
        attempt: Attempt,
    ) -> Result<Solution, Failure> {
        let refused = || Failure {
            status: "refused the program's data".into(),
            iterations: 0,
        };
        if attempt == Attempt::Dedicated {
            if !settings.dedicated {
                return Err(Failure {
                    status: "the dedicated solver is off".into(),
                    iterations: 0,
                });
            }
            return crate::ipm::solve(self, settings);
        }
        if attempt != Attempt::Fast {
            let mut solver = self.setup(settings, attempt).ok_or_else(refused)?;
            return run(&mut solver);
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
            let mut solver = DefaultSolver::new(
                &p,
                &self.q,
                &a,
                &self.b,
                &self.cones,
                solver_settings(settings, attempt),
            )
            .map_err(|_| refused())?;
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
    /// The settings that reach clarabel's fast attempt.
    settings: [u64; 2],
}

fn run(solver: &mut DefaultSolver<f64>) -> Result<Solution, Failure> {
    solver.solve();
    let sol = &solver.solution;
    let status = match sol.status {
        SolverStatus::Solved => Status::Solved,
        SolverStatus::PrimalInfeasible => Status::Infeasible,
        other => {
            return Err(Failure {
                status: format!("{other:?}"),
                iterations: sol.iterations,
            })
        }
    };
    Ok(Solution {
        status,
        x: sol.x.clone(),
        z: sol.z.clone(),
        iterations: sol.iterations,
    })
}

fn solver_settings(s: &SolverSettings, attempt: Attempt) -> DefaultSettings<f64> {
    let (equilibrate, refine, iterations, tolerance) = match attempt {
        Attempt::Fast | Attempt::Dedicated => (false, false, s.max_iter, s.tolerance),
        Attempt::Careful => (true, true, s.fallback_max_iter, s.tolerance),
        Attempt::Refined => (false, true, s.fallback_max_iter, s.tolerance),
        Attempt::Relaxed => (true, true, s.fallback_max_iter, 10.0 * s.tolerance),
    };
    DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(iterations)
        .tol_gap_abs(tolerance)
        .tol_gap_rel(tolerance)
        .tol_feas(tolerance)
        .tol_infeas_abs(tolerance)
        .tol_infeas_rel(tolerance)
        .equilibrate_enable(equilibrate)
        .iterative_refinement_enable(refine)
        .build()
        .expect("the solver settings are valid")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// minimise −s subject to x + y = 1, x ≥ s, y ≥ s, |x − y| ≤ x + y (a toy margin).
    fn toy(shift: f64) -> Program {
        let mut p = Program::new(3);
        p.set_cost(2, -1.0);
        p.equal([(0, 1.0), (1, 1.0)], 1.0 + shift);
        p.nonneg([(0, 1.0), (2, -1.0)], 0.0);
        p.nonneg([(1, 1.0), (2, -1.0)], 0.0);
        p.soc([vec![(0, 1.0), (1, 1.0)], vec![(0, 1.0), (1, -1.0)]]);
        p
    }

    #[test]
    fn a_reused_solver_gives_exactly_what_a_fresh_one_gives() {
        let settings = SolverSettings::default();
        let (a, b) = (toy(0.0), toy(0.5));
        let mut fresh = b.setup(&settings, Attempt::Fast).unwrap();
        let want = run(&mut fresh).unwrap();
        let _ = a.solve(&settings); // sets up and caches a solver of this shape
        let got = b.solve(&settings).unwrap(); // reuses it with b's data
        assert_eq!(got.status, Status::Solved);
        assert_eq!(got.iterations, want.iterations);
        assert_eq!(got.x, want.x, "bit for bit");
        assert_eq!(got.z, want.z);
        // s* = (1 + shift)/2
        assert!((got.x[2] - 0.75).abs() < 1e-8);
        assert!(SOLVERS.with(|c| c.borrow().len()) >= 1);
    }

    #[test]
    fn infeasible_is_a_result_and_careful_agrees_with_fast() {
        let settings = SolverSettings::default();
        let mut p = Program::new(1);
        p.nonneg([(0, 1.0)], -2.0); // x ≥ 2
        p.nonneg([(0, -1.0)], 1.0); // x ≤ 1
        assert_eq!(p.solve(&settings).unwrap().status, Status::Infeasible);
        let fast = toy(0.0).solve_with(&settings, Attempt::Fast).unwrap();
        let careful = toy(0.0).solve_with(&settings, Attempt::Careful).unwrap();
        assert!((fast.x[2] - careful.x[2]).abs() < 1e-8);
    }
}
