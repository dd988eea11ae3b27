//! Every numerical tolerance in one place, each with its default beside it.
//! The theory page (`theory.md`) says where each one enters.

/// Tolerances and limits used by parsing and analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// A `rotation` must satisfy ‖RᵀR − I‖_max ≤ this and |det R − 1| ≤ this. Default 1e-6.
    pub rotation_tolerance: f64,
    /// Singular values σ_j > this · σ_max count towards the rank (theory §3). Default 1e-9.
    pub rank_tolerance: f64,
    /// Force closure needs a margin s* > this (theory §4); the solver's own accuracy is ~1e-8.
    /// Default 1e-7.
    pub margin_tolerance: f64,
    /// Absolute and relative gap / feasibility tolerance handed to clarabel. Default 1e-9.
    pub solver_tolerance: f64,
    /// Iteration cap of the conic solver. Default 200.
    pub solver_max_iter: u32,
    /// Let clarabel rescale rows and columns. The unit-free programs are well scaled, and
    /// without rescaling a solver reused for another file of the same shape gives exactly
    /// what a fresh one would. Default false.
    pub solver_equilibrate: bool,
    /// clarabel's iterative refinement of each KKT solve. Default false: on these small,
    /// well-scaled programs it changes results by ~1e-14 and costs a quarter of the time.
    pub solver_refine: bool,
    /// Relative gap `upper − lower ≤ this · upper` at which ε stops (theory §5). Default 1e-3.
    pub epsilon_tolerance: f64,
    /// Cap on the refinement steps of ε's inner polytope. Default 2000.
    pub epsilon_max_steps: usize,
    /// Cap on the support queries of ε_L∞'s sphere search (each unfinished cell holds
    /// ~150 bytes, so this also bounds memory). Default 1,000,000.
    pub epsilon_max_queries: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            rotation_tolerance: 1e-6,
            rank_tolerance: 1e-9,
            margin_tolerance: 1e-7,
            solver_tolerance: 1e-9,
            solver_max_iter: 200,
            solver_equilibrate: false,
            solver_refine: false,
            epsilon_tolerance: 1e-3,
            epsilon_max_steps: 2000,
            epsilon_max_queries: 1_000_000,
        }
    }
}
