//! Every numerical tolerance in one place, each with its default beside it, and what an
//! analysis is asked to compute. `docs/theory.md` says where each tolerance enters.

/// Contacts whose coordinates all equal the first contact's to this, relative (64 ulps),
/// coincide (theory §3's "all contacts coincide"): their lever arms about c̄ are zero and ℓ
/// is L ([`crate::grasp_map::centroid_and_spread`]). That much is rounding: a contact
/// written in the world frame comes out an ulp or two off the same point written in the
/// object frame. Divided by itself, such a spread would make lever arms of size 1 out of
/// noise, and a rank and a verdict out of nothing.
pub const COINCIDENCE: f64 = 64.0 * f64::EPSILON;

/// Tolerances and limits used by reading and analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// A `rotation` must satisfy ‖RᵀR − I‖_max ≤ this and |det R − 1| ≤ this. Default 1e-6.
    pub rotation_tolerance: f64,
    /// Singular values of G_c above this · σ_max count towards the rank (theory §3).
    /// Default 1e-9.
    pub rank_tolerance: f64,
    /// No internal force exists when the normal-force indicator N lies in G_c's row space:
    /// its residual off the row space is ≤ this · ‖N‖ (theory §4). Default 1e-9.
    pub internal_force_tolerance: f64,
    /// The tolerance band of theory §4: force closure needs a margin s* > this, and
    /// |s*| ≤ this is reported as `within-tolerance`. Default 1e-7.
    pub margin_tolerance: f64,
    /// Relative residual allowed in a certificate's balance (G f = 0, G f = −w, Gᵀw = 0),
    /// measured against the size of the terms (README, "Checking a certificate").
    /// Default 1e-9.
    pub certificate_tolerance: f64,
    /// Entries of a printed unit wrench below this are rounding noise of an exact zero and
    /// are set to 0 (the certificate is checked after). Default 1e-14.
    pub certificate_snap: f64,
    /// How far outside its cone or limit a load's balancing contact force may be, relative
    /// to the peak normal force (theory §6; the optimum lies on cone boundaries). Default 1e-8.
    pub load_tolerance: f64,
    /// Largest friction coefficient μ accepted (theory §7: larger values are refused with a
    /// keyed error rather than computed inaccurately). Default 1e6.
    pub max_mu: f64,
    /// The conic solver's settings.
    pub solver: SolverSettings,
    /// How far ε is refined (theory §5).
    pub epsilon: EpsilonSettings,
}

/// What clarabel is told. The programs are unit-free and well scaled, so the first attempt
/// runs without equilibration; the fallback turns it and iterative refinement on.
#[derive(Debug, Clone, PartialEq)]
pub struct SolverSettings {
    /// Absolute and relative gap / feasibility tolerance. Default 1e-9.
    pub tolerance: f64,
    /// Iteration cap of the first attempts (the dedicated solver's, itself capped at 80, and
    /// clarabel's fast one). Default 200.
    pub max_iter: u32,
    /// Iteration cap of the fallback attempt. Default 500.
    pub fallback_max_iter: u32,
    /// Try the dedicated solver ([`crate::ipm`]) before clarabel. Default true; off, every
    /// program goes to clarabel (for comparisons, and as a check on the dedicated solver).
    pub dedicated: bool,
}

/// When ε stops refining its bracket.
#[derive(Debug, Clone, PartialEq)]
pub struct EpsilonSettings {
    /// Relative gap `upper − lower ≤ this · upper` at which ε stops. Default 1e-3.
    pub tolerance: f64,
    /// Cap on the refinement steps of ε's inner polytope. Default 2000.
    pub max_steps: usize,
    /// Cap on the support queries of the sphere search (each unfinished cell holds ~150
    /// bytes, so this also bounds memory). Default 1,000,000.
    pub max_queries: usize,
    /// Points of the inner polytope within this · (largest point) of a facet's plane count
    /// as on it (coplanar and repeated support points are common). Default 1e-11.
    pub coplanarity: f64,
    /// The sphere search's lower bound keeps this · (largest ‖w‖₁) for rounding in its
    /// corner sums. Default 1e-13.
    pub rounding: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            rotation_tolerance: 1e-6,
            rank_tolerance: 1e-9,
            internal_force_tolerance: 1e-9,
            margin_tolerance: 1e-7,
            certificate_tolerance: 1e-9,
            certificate_snap: 1e-14,
            load_tolerance: 1e-8,
            max_mu: 1e6,
            solver: SolverSettings::default(),
            epsilon: EpsilonSettings::default(),
        }
    }
}

impl Default for SolverSettings {
    fn default() -> Self {
        SolverSettings {
            tolerance: 1e-9,
            max_iter: 200,
            fallback_max_iter: 500,
            dedicated: true,
        }
    }
}

impl Default for EpsilonSettings {
    fn default() -> Self {
        EpsilonSettings {
            tolerance: 1e-3,
            max_steps: 2000,
            max_queries: 1_000_000,
            coplanarity: 1e-11,
            rounding: 1e-13,
        }
    }
}

/// What an analysis computes beyond the grasp map, closure and loads.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Options {
    pub settings: Settings,
    /// The `quality` object (theory §5), when asked for.
    pub quality: Option<QualityRequest>,
    /// The `friction` object: the least friction that closes.
    pub friction: bool,
    /// Overrides of `[uncertainty]`'s `samples` and `seed` (a file with that table always
    /// gets its `robust` object).
    pub samples: Option<usize>,
    pub seed: Option<u64>,
}

/// Which quality measures to compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QualityRequest {
    /// ε_L∞ of the exact cones (several times costlier than ε_L1). `grasp check` leaves it
    /// out of reports that never show it.
    pub linf: bool,
    /// Also ε on N-edge inscribed pyramids, for comparison with tools that linearise.
    pub friction_cone_edges: Option<usize>,
}

impl Default for QualityRequest {
    fn default() -> Self {
        QualityRequest {
            linf: true,
            friction_cone_edges: None,
        }
    }
}
