//! The margin program (theory §4) of a full-rank spatial grasp whose contacts are all point
//! contacts with friction: the parent module's method, with the program's shape known in
//! advance instead of read from a [`crate::socp::Program`].
//!
//! That shape is the commonest grasp, and the one whose solve is most of a batch's time.
//! Each contact is one three-row second-order cone over its own three force entries, and
//! the margin σ is the only variable the cones share; the seven equality rows are G_c's
//! row space (orthonormal, from the SVD) and the normalisation. So every block has a size
//! known at compile time, the equality rows need not be read from a sparse program, and
//! the reduced Newton system is a 7 × 7 Gram matrix bordered by a constant vector, which a
//! reflection of the equality rows makes a unit vector: a 6 × 6 block is left to factor
//! (see [`Work::factor`] and [`Work::newton`]). The program solved is exactly
//! `closure::margin_program(map, rank, ρ, program::DEDICATED)`, in its variables and with
//! its duals, so the caller reads and checks the answer as it does the parent's; a unit
//! test compares the two programs row by row.

use super::{soc_det, soc_scaling, step_fraction, step_stands, MAX_ITER, NEIGHBOURHOOD};
use crate::contact::ContactModel;
use crate::grasp_map::{GraspMap, Rank};
use crate::settings::SolverSettings;
use crate::socp::{Failure, Solution, Status};
use nalgebra::{SMatrix, SVector};

/// Equality rows: p = 6 balance rows at full rank, and the normalisation.
const E: usize = 7;
type Rows = SVector<f64, E>;
/// The reduced system less its last row and column (see [`Work::factor`]).
type Inner = SMatrix<f64, { E - 1 }, { E - 1 }>;
type InnerRows = SVector<f64, { E - 1 }>;
/// One contact's entries of a vector: its three force entries, or its cone's three rows.
type V3 = [f64; 3];
type M3 = [[f64; 3]; 3];

/// One contact's constant data. With D the cone rows' map from the contact's three
/// variables x = (x_t1, x_t2, x_n) to its cone vector (a x_n, x_t1, x_t2), and A its
/// columns of the equality rows, P = D⁻ᵀ Aᵀ: `p[j]` is row j of P (E entries).
#[derive(Debug, Clone, Copy)]
struct Contact {
    p: [[f64; E]; 3],
    /// μ/κ: the cone head's coefficient on the normal entry, and its inverse.
    a: f64,
    a_inv: f64,
    /// slack/κ: the cone head's coefficient on σ (with a minus sign).
    c: f64,
}

impl Contact {
    /// D⁻ᵀ v: the u with Dᵀ u = v (Dᵀ u = (u₁, u₂, a u₀)).
    #[inline(always)]
    fn d_inv_t(&self, v: &V3) -> V3 {
        [v[2] * self.a_inv, v[0], v[1]]
    }

    /// Dᵀ v.
    #[inline(always)]
    fn d_t(&self, v: &V3) -> V3 {
        [v[1], v[2], self.a * v[0]]
    }

    /// D v.
    #[inline(always)]
    fn d(&self, v: &V3) -> V3 {
        [self.a * v[2], v[0], v[1]]
    }

    /// D⁻¹ v.
    #[inline(always)]
    fn d_inv(&self, v: &V3) -> V3 {
        [v[1], v[2], v[0] * self.a_inv]
    }

    /// P y.
    #[inline(always)]
    fn p_times(&self, y: &Rows) -> V3 {
        std::array::from_fn(|j| (0..E).map(|e| self.p[j][e] * y[e]).sum())
    }

    /// out += Pᵀ v.
    #[inline(always)]
    fn pt_add(&self, v: &V3, out: &mut Rows) {
        for e in 0..E {
            out[e] += self.p[0][e] * v[0] + self.p[1][e] * v[1] + self.p[2][e] * v[2];
        }
    }
}

#[inline(always)]
fn dot3(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn mul3(m: &M3, v: &V3) -> V3 {
    std::array::from_fn(|i| dot3(&m[i], v))
}

/// A cone's Nesterov–Todd scaling as a matrix, from the parent's η and w̄: W v =
/// η (w̄₀ v₀ + w̄₁ᵀv₁, v₁ + (v₀ + w̄₁ᵀv₁ / (1 + w̄₀)) w̄₁), the form that keeps the digits
/// of cones near their boundary (as the parent's `soc_apply`).
#[inline(always)]
fn w_matrix(eta: f64, w: &V3) -> M3 {
    let q = 1.0 / (1.0 + w[0]);
    [
        [eta * w[0], eta * w[1], eta * w[2]],
        [
            eta * w[1],
            eta * (1.0 + q * w[1] * w[1]),
            eta * q * w[1] * w[2],
        ],
        [
            eta * w[2],
            eta * q * w[1] * w[2],
            eta * (1.0 + q * w[2] * w[2]),
        ],
    ]
}

/// u ∘ v (the Jordan product of one cone).
#[inline(always)]
fn jordan(u: &V3, v: &V3) -> V3 {
    [
        dot3(u, v),
        u[0] * v[1] + v[0] * u[1],
        u[0] * v[2] + v[0] * u[2],
    ]
}

/// x with λ ∘ x = r.
#[inline(always)]
fn jordan_solve(l: &V3, r: &V3) -> V3 {
    let x0 = (l[0] * r[0] - l[1] * r[1] - l[2] * r[2]) / soc_det(l);
    [x0, (r[1] - x0 * l[1]) / l[0], (r[2] - x0 * l[2]) / l[0]]
}

/// Whether u is strictly inside the cone.
#[inline(always)]
fn interior(u: &V3) -> bool {
    u[0] > 0.0 && soc_det(u) > 0.0
}

/// u + α du.
#[inline(always)]
fn axpy(u: &V3, alpha: f64, du: &V3) -> V3 {
    [
        u[0] + alpha * du[0],
        u[1] + alpha * du[1],
        u[2] + alpha * du[2],
    ]
}

/// The largest α ≤ `cap` with u + α du and u + α dv in every cone (u inside them). With
/// n = √det u and B the boost taking e to u/n, u + α d = n B (e + α ρ) for ρ = B⁻¹ d / n,
/// and e + α ρ is in the cone while α (‖ρ₁‖ − ρ₀) ≤ 1: one square root a cone and one a
/// direction, where solving det(u + α d) = 0 takes three.
fn max_step(u: &[V3], du: &[V3], dv: &[V3], cap: f64) -> f64 {
    let mut alpha = cap;
    for ((u, du), dv) in u.iter().zip(du).zip(dv) {
        let det = soc_det(u);
        if !(det > 0.0 && u[0] > 0.0) {
            return 0.0;
        }
        let inv = 1.0 / det.sqrt();
        let ub = [u[0] * inv, u[1] * inv, u[2] * inv];
        let q = 1.0 / (ub[0] + 1.0);
        for d in [du, dv] {
            let t = ub[0] * d[0] - ub[1] * d[1] - ub[2] * d[2];
            let f = (t + d[0]) * q;
            let (r1, r2) = (d[1] - f * ub[1], d[2] - f * ub[2]);
            let m = ((r1 * r1 + r2 * r2).sqrt() - t) * inv;
            if m * alpha > 1.0 {
                alpha = 1.0 / m;
            }
        }
    }
    alpha
}

/// max(a, b), NaN if either is (`f64::max` drops a NaN).
#[inline(always)]
fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// max |v|, NaN if any entry is (so that a lost iterate is seen).
fn norm_inf(v: &[V3]) -> f64 {
    v.iter()
        .flatten()
        .map(|x| x.abs())
        .fold(0.0, |m, a| if a > m || a.is_nan() { a } else { m })
}

/// One contact's term of S = Σ (W P)ᵀ (W P), into the upper triangle of `gram`: a Gram
/// matrix of W P, not Pᵀ W² P (W² formed from w̄ loses the small eigenvalues of cones near
/// their boundary).
#[inline(always)]
fn gram_add(gram: &mut [[f64; E]; E], contact: &Contact, w: &M3) {
    let p = &contact.p;
    let wp: [[f64; E]; 3] = std::array::from_fn(|j| {
        std::array::from_fn(|e| w[j][0] * p[0][e] + w[j][1] * p[1][e] + w[j][2] * p[2][e])
    });
    for (a, row) in gram.iter_mut().enumerate() {
        for (b, v) in row.iter_mut().enumerate().skip(a) {
            *v += wp[0][a] * wp[0][b] + wp[1][a] * wp[1][b] + wp[2][a] * wp[2][b];
        }
    }
}

/// The program's data, and the reduced system at the current scaling.
#[derive(Debug, Default)]
struct Work {
    contacts: Vec<Contact>,
    /// ±|Σ Pᵀ c| (c = (slack/κ, 0, 0) per contact): σ's column in the reduced system is
    /// γ e₇, the equality rows having been turned so (see [`Work::load`]).
    gamma: f64,
    /// The Householder vector that turned them: H = I − 2 h hᵀ / hᵀh.
    h: Rows,
    /// b of the turned rows, H e₇.
    b: Rows,
    /// Per contact W at the current scaling.
    w: Vec<M3>,
    /// The Cholesky factor of the reduced system's leading block, and its last column.
    chol: Option<nalgebra::Cholesky<f64, nalgebra::Const<{ E - 1 }>>>,
    last: Rows,
}

/// A Newton direction: dx (per contact), dσ, dy, dz, and W dz.
#[derive(Debug, Clone, Default)]
struct Step {
    dx: Vec<V3>,
    dsigma: f64,
    dy: Rows,
    dz: Vec<V3>,
    wdz: Vec<V3>,
}

impl Step {
    fn fit(&mut self, k: usize) {
        fit(&mut self.dx, k);
        fit(&mut self.dz, k);
        fit(&mut self.wdz, k);
    }

    /// self += other.
    fn add(&mut self, other: &Step) {
        let add = |a: &mut [V3], b: &[V3]| {
            for (a, b) in a.iter_mut().zip(b) {
                *a = axpy(a, 1.0, b);
            }
        };
        add(&mut self.dx, &other.dx);
        add(&mut self.dz, &other.dz);
        add(&mut self.wdz, &other.wdz);
        self.dsigma += other.dsigma;
        self.dy += other.dy;
    }
}

/// The right-hand side of a Newton system (see [`Work::newton`]).
#[derive(Debug, Clone, Default)]
struct Rhs {
    bx: Vec<V3>,
    bsigma: f64,
    by: Rows,
    bz: Vec<V3>,
}

impl Rhs {
    fn fit(&mut self, k: usize) {
        fit(&mut self.bx, k);
        fit(&mut self.bz, k);
        self.bsigma = 0.0;
        self.by = Rows::zeros();
    }
}

/// `v` as k zeros, keeping its allocation unless it is from a much larger grasp (so that
/// one huge file does not leave its memory held by every later solve, as the parent's
/// `refit`).
fn fit(v: &mut Vec<V3>, k: usize) {
    v.clear();
    if v.capacity() > 4 * k.max(1024) {
        v.shrink_to(k);
    }
    v.resize(k, [0.0; 3]);
}

/// Every per-contact vector of the iterations, kept per thread between solves (a batch
/// solves thousands of programs of one size).
#[derive(Debug, Default)]
struct Vectors {
    step: Step,
    affine: Step,
    spare: Step,
    res: Rhs,
    rhs: Rhs,
    /// x, s, z, the rest of one iteration's vectors, and the best iterate's x and z.
    v: [Vec<V3>; 14],
}

thread_local! {
    static WORK: std::cell::RefCell<(Work, Vectors)> = std::cell::RefCell::default();
}

impl Work {
    /// The program's data from the map; `None` when the grasp is not this module's shape.
    fn load(&mut self, map: &GraspMap, rank: &Rank, slack: f64) -> Option<()> {
        if map.wrench_dim() != E - 1 || rank.rank != E - 1 {
            return None;
        }
        let k = map.models.len();
        let contacts = &mut self.contacts;
        contacts.clear();
        let mut g = Rows::zeros();
        for (i, model) in map.models.iter().enumerate() {
            // (ℓ scales only torsion: a point contact's μ is the same in G_c's units.)
            let ContactModel::PointFriction { mu } = *model else {
                return None;
            };
            if !(mu > 0.0 && mu.is_finite()) || map.offsets[i] != 3 * i {
                return None;
            }
            // κ of `program::Variables` (conditioned): tangential entries are κ x.
            let kappa = mu.min(1.0);
            let scale = [kappa, kappa, 1.0];
            // Column j of the equality rows: V_r's row (orthonormal rows), then the
            // normalisation's 1 on the normal entry.
            let column = |j: usize| -> Rows {
                let col = 3 * i + j;
                let mut a = Rows::from_fn(|e, _| {
                    if e < E - 1 {
                        rank.svd.row_entry(e, col) * scale[j]
                    } else {
                        0.0
                    }
                });
                if j == 2 {
                    a[E - 1] = 1.0;
                }
                a
            };
            let a = mu / kappa;
            let c = slack / kappa;
            let (t1, t2, n) = (column(0), column(1), column(2));
            let contact = Contact {
                p: [
                    std::array::from_fn(|e| n[e] / a),
                    std::array::from_fn(|e| t1[e]),
                    std::array::from_fn(|e| t2[e]),
                ],
                a,
                a_inv: 1.0 / a,
                c,
            };
            for e in 0..E {
                g[e] += contact.p[0][e] * c;
            }
            contacts.push(contact);
        }
        // Turn the equality rows by the reflection H with H g = γ e₇ (rows H A, right-hand
        // side H b, duals H y): the program is the same, and σ's column of the reduced
        // system is then the last unit vector, which leaves a positive-definite 6 × 6 block
        // to factor (see [`Work::factor`]).
        let norm = g.norm();
        if !(norm > 0.0 && norm.is_finite()) {
            return None;
        }
        let gamma = if g[E - 1] > 0.0 { -norm } else { norm };
        let mut h = g;
        h[E - 1] -= gamma;
        let hh = h.dot(&h);
        let turn = |v: &mut [f64; E]| {
            let f = 2.0 * (0..E).map(|e| v[e] * h[e]).sum::<f64>() / hh;
            for e in 0..E {
                v[e] -= f * h[e];
            }
        };
        for contact in contacts.iter_mut() {
            contact.p.iter_mut().for_each(turn);
        }
        let mut b = [0.0; E];
        b[E - 1] = 1.0;
        turn(&mut b);
        self.b = Rows::from(b);
        self.h = h;
        self.gamma = gamma;
        if self.w.capacity() > 4 * k.max(1024) {
            self.w.shrink_to(k);
            self.contacts.shrink_to(k);
        }
        self.w.resize(k, [[0.0; 3]; 3]);
        self.chol = None;
        Some(())
    }

    /// W of every cone at (s, z), λ = W z, and the reduced system at that scaling,
    /// factored (in one pass); `Err` says why not: a point left the cones' interior, or
    /// the system is singular.
    fn scale(&mut self, s: &[V3], z: &[V3], lambda: &mut [V3]) -> Result<(), &'static str> {
        let mut gram = [[0.0; E]; E];
        let blocks = self.contacts.iter().zip(self.w.iter_mut());
        for ((contact, w), ((s, z), l)) in blocks.zip(s.iter().zip(z).zip(lambda)) {
            let mut wbar = [0.0; 3];
            let Some(eta) = soc_scaling(s, z, &mut wbar) else {
                return Err("left the cones");
            };
            *w = w_matrix(eta, &wbar);
            *l = mul3(w, z);
            gram_add(&mut gram, contact, w);
        }
        self.factor(&gram)
            .then_some(())
            .ok_or("singular Newton system")
    }

    /// The reduced system at W = I, factored (the start).
    fn factor_at_identity(&mut self) -> bool {
        let mut gram = [[0.0; E]; E];
        for (contact, w) in self.contacts.iter().zip(self.w.iter_mut()) {
            *w = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
            gram_add(&mut gram, contact, w);
        }
        self.factor(&gram)
    }

    /// The reduced system [S γe₇; γe₇ᵀ 0] from S's upper triangle (`gram`, see
    /// [`gram_add`]), factored; false if it is singular. The system is nonsingular exactly
    /// when S is positive definite on the border's complement, here S's leading 6 × 6
    /// block, which is factored by Cholesky; the last row and column then give dy₇ and dσ
    /// directly. (A first version factored all of S by Cholesky and eliminated the border
    /// after: near the optimum, at a relative gap of about 1e-9, that factorisation failed
    /// on files of the batch benchmark, which then kept an iterate 7e-10 off.)
    fn factor(&mut self, gram: &[[f64; E]; E]) -> bool {
        if !gram.iter().flatten().all(|v| v.is_finite()) {
            return false;
        }
        let inner = Inner::from_fn(|a, b| gram[a.min(b)][a.max(b)]);
        self.last = Rows::from_fn(|a, _| gram[a][E - 1]);
        self.chol = inner.cholesky();
        self.chol.is_some()
    }

    /// Solve, at the factored scaling,
    ///
    /// ```text
    /// [ 0  Aᵀ  Gᵀ ] [dx]   [bx]
    /// [ A  0   0  ] [dy] = [by]
    /// [ G  0  −W² ] [dz]   [bz]
    /// ```
    ///
    /// (x = (forces, σ)). A contact's rows give dz = P dy − D⁻ᵀ bx and dx = D⁻¹ (c dσ −
    /// W² dz − bz), so what is left is S dy − g dσ = Σ Pᵀ (W² D⁻ᵀ bx − bz) − by with
    /// gᵀ dy = bσ + Σ cᵀ D⁻ᵀ bx, with g = γ e₇: dy₇ from the last, a Cholesky solve for
    /// the rest of dy, and dσ from the last row of the first.
    fn newton(&self, rhs: &Rhs, out: &mut Step) {
        let chol = self
            .chol
            .as_ref()
            .expect("factored before the Newton solves");
        let mut r1 = -rhs.by;
        let mut r2 = rhs.bsigma;
        let blocks = self.contacts.iter().zip(&self.w);
        for ((contact, w), (bx, bz)) in blocks.zip(rhs.bx.iter().zip(&rhs.bz)) {
            let u = contact.d_inv_t(bx);
            r2 += contact.c * u[0];
            // Pᵀ (W (W u) − bz): W applied twice, never W² formed (see `factor`).
            let w2u = mul3(w, &mul3(w, &u));
            contact.pt_add(&[w2u[0] - bz[0], w2u[1] - bz[1], w2u[2] - bz[2]], &mut r1);
        }
        let y7 = r2 / self.gamma;
        let head = chol.solve(&InnerRows::from_fn(|a, _| r1[a] - self.last[a] * y7));
        out.dy = Rows::from_fn(|a, _| if a < E - 1 { head[a] } else { y7 });
        let dsigma = (self.last.dot(&out.dy) - r1[E - 1]) / self.gamma;
        out.dsigma = dsigma;
        let blocks = self
            .contacts
            .iter()
            .zip(&self.w)
            .zip(rhs.bx.iter().zip(&rhs.bz));
        let outs = out
            .dx
            .iter_mut()
            .zip(out.dz.iter_mut().zip(out.wdz.iter_mut()));
        for (((contact, w), (bx, bz)), (dx, (dz, wdz))) in blocks.zip(outs) {
            let u = contact.d_inv_t(bx);
            let py = contact.p_times(&out.dy);
            *dz = [py[0] - u[0], py[1] - u[1], py[2] - u[2]];
            *wdz = mul3(w, dz);
            let w2dz = mul3(w, wdz);
            let h = [
                contact.c * dsigma - w2dz[0] - bz[0],
                -w2dz[1] - bz[1],
                -w2dz[2] - bz[2],
            ];
            *dx = contact.d_inv(&h);
        }
    }

    /// The Newton system's residual at `step` (right-hand side less the left), into `res`.
    fn newton_residual(&self, rhs: &Rhs, step: &Step, res: &mut Rhs) {
        res.by = rhs.by;
        res.bsigma = rhs.bsigma;
        for (i, (contact, w)) in self.contacts.iter().zip(&self.w).enumerate() {
            let dz = &step.dz[i];
            let py = contact.p_times(&step.dy);
            // Aᵀ dy − Dᵀ dz = Dᵀ (P dy − dz).
            let lhs = contact.d_t(&[py[0] - dz[0], py[1] - dz[1], py[2] - dz[2]]);
            let bx = &rhs.bx[i];
            res.bx[i] = [bx[0] - lhs[0], bx[1] - lhs[1], bx[2] - lhs[2]];
            res.bsigma -= contact.c * dz[0];
            // A dx = Pᵀ D dx.
            let ddx = contact.d(&step.dx[i]);
            contact.pt_add(&ddx.map(|v| -v), &mut res.by);
            // G dx − W² dz = −D dx + c dσ − W² dz.
            let w2dz = mul3(w, &mul3(w, dz));
            let bz = &rhs.bz[i];
            res.bz[i] = [
                bz[0] - (-ddx[0] + contact.c * step.dsigma - w2dz[0]),
                bz[1] - (-ddx[1] - w2dz[1]),
                bz[2] - (-ddx[2] - w2dz[2]),
            ];
        }
    }

    /// [`Work::newton`], then (`refine`) one step of iterative refinement on the whole
    /// system's residual.
    fn solve(&self, rhs: &Rhs, refine: bool, out: &mut Step, spare: &mut Step, res: &mut Rhs) {
        self.newton(rhs, out);
        if refine {
            self.newton_residual(rhs, out, res);
            self.newton(res, spare);
            out.add(spare);
        }
    }
}

/// The iterate kept when the iterations stall: its worst measure, σ, y and its iteration
/// (x and z are kept in [`Vectors`]).
#[derive(Debug, Clone, Copy)]
struct Best {
    merit: f64,
    sigma: f64,
    y: Rows,
    at: u32,
}

/// Solve `closure::margin_program(map, rank, ρ, DEDICATED)` (`slack` = its slack weight,
/// 1 / max(1, ρ)); `None` when the grasp is not this solver's shape (then the parent
/// module's solver takes the program), a [`Failure`] when it does not converge.
pub fn margin(
    map: &GraspMap,
    rank: &Rank,
    slack: f64,
    settings: &SolverSettings,
) -> Option<Result<Solution, Failure>> {
    if !settings.dedicated {
        return None;
    }
    let run = |(work, vectors): &mut (Work, Vectors)| {
        work.load(map, rank, slack)?;
        Some(solve(work, vectors, settings))
    };
    WORK.with(|cell| match cell.try_borrow_mut() {
        Ok(mut both) => run(&mut both),
        Err(_) => run(&mut Default::default()),
    })
}

/// The parent's iterations ([`super::solve`]'s loop, which explains each step), on this
/// shape.
fn solve(
    work: &mut Work,
    vectors: &mut Vectors,
    settings: &SolverSettings,
) -> Result<Solution, Failure> {
    let fail = |status: &str, iterations| Failure {
        status: format!("dedicated solver (point contacts): {status}"),
        iterations,
    };
    let k = work.contacts.len();
    let tol = 0.1 * settings.tolerance;
    let degree = k as f64;
    let b = work.b;
    let turned = (work.h, 2.0 / work.h.dot(&work.h));

    // Start as the parent does: least squares at W = I, the margin lowered until every cone
    // holds its point at depth 1 (the program's strictly feasible line), the dual pushed
    // into the cones.
    if !work.factor_at_identity() {
        return Err(fail("singular at the start", 0));
    }
    let Vectors {
        step,
        affine,
        spare,
        res,
        rhs,
        v,
    } = vectors;
    for u in [&mut *step, affine, spare] {
        u.fit(k);
    }
    res.fit(k);
    rhs.fit(k);
    v.iter_mut().for_each(|v| fit(v, k));
    let [x, s, z, rx, rz, lambda, sds_a, dc, ds, sds, next_s, next_z, best_x, best_z] = v;
    rhs.by = b;
    work.solve(rhs, true, step, spare, res);
    x.copy_from_slice(&step.dx);
    let mut sigma = step.dsigma;
    for (s, dz) in s.iter_mut().zip(&step.dz) {
        *s = dz.map(|v| -v);
    }
    // (By the least power of two that does it, as the parent's search along σ finds it.)
    let mut needed = 0.0_f64;
    for (u, contact) in s.iter().zip(&work.contacts) {
        let depth = u[0] - (u[1] * u[1] + u[2] * u[2]).sqrt();
        needed = nan_max(needed, (1.0 - depth) / contact.c);
    }
    if !needed.is_finite() {
        return Err(fail("no finite start", 0));
    }
    let mut lower = 0.0;
    if needed > 0.0 {
        lower = 1.0;
        for _ in 0..64 {
            if lower >= needed {
                break;
            }
            lower *= 2.0;
        }
        lower = lower.max(needed);
    }
    sigma -= lower;
    for (u, contact) in s.iter_mut().zip(&work.contacts) {
        u[0] += lower * contact.c;
    }
    rhs.by = Rows::zeros();
    rhs.bsigma = 1.0;
    work.newton(rhs, step);
    let mut y = step.dy;
    z.copy_from_slice(&step.dz);
    let outside = z
        .iter()
        .map(|u| (u[1] * u[1] + u[2] * u[2]).sqrt() - u[0])
        .fold(f64::NEG_INFINITY, f64::max);
    if outside >= 0.0 {
        z.iter_mut().for_each(|u| u[0] += 1.0 + outside);
    }

    let (scale_p, scale_d) = (2.0, 2.0);
    let mut best: Option<Best> = None;
    let finish = |x: &[V3], sigma: f64, y: &Rows, z: &[V3], iterations| {
        let mut xs = Vec::with_capacity(3 * k + 1);
        xs.extend_from_slice(x.as_flattened());
        xs.push(sigma);
        // The program's own rows' duals: y = H ỹ.
        let (h, f) = turned;
        let y = y - h * (f * h.dot(y));
        let mut all = Vec::with_capacity(E + 3 * k);
        all.extend_from_slice(y.as_slice());
        all.extend_from_slice(z.as_flattened());
        Solution {
            status: Status::Solved,
            x: xs,
            z: all,
            iterations,
        }
    };
    macro_rules! give_up {
        ($why:expr, $it:expr) => {
            match best {
                Some(b) if b.merit <= settings.tolerance => {
                    Ok(finish(best_x, b.sigma, &b.y, best_z, b.at))
                }
                _ => Err(fail($why, $it)),
            }
        };
    }
    let cap = MAX_ITER.min(settings.max_iter);
    for it in 0..cap {
        // Residuals: rx = c + Aᵀy + Gᵀz, ry = A x − b, rz = G x + s (h = 0).
        let mut ry = -b;
        let mut rsigma: f64 = -1.0;
        let mut gap = 0.0;
        let blocks = work
            .contacts
            .iter()
            .zip(x.iter().zip(s.iter()))
            .zip(z.iter());
        for (((contact, (x, s)), z), (rx, rz)) in blocks.zip(rx.iter_mut().zip(rz.iter_mut())) {
            let py = contact.p_times(&y);
            *rx = contact.d_t(&[py[0] - z[0], py[1] - z[1], py[2] - z[2]]);
            rsigma += contact.c * z[0];
            let dx = contact.d(x);
            contact.pt_add(&dx, &mut ry);
            *rz = [s[0] - dx[0] + contact.c * sigma, s[1] - dx[1], s[2] - dx[2]];
            gap += dot3(s, z);
        }
        let pcost = -sigma;
        let dcost = -b.dot(&y);
        // (ry of the program's own rows, as the parent measures it: H ry.)
        let (h, f) = turned;
        let own_ry = ry - h * (f * h.dot(&ry));
        let pres = own_ry.iter().fold(norm_inf(rz), |m, v| nan_max(m, v.abs())) / scale_p;
        let dres = nan_max(norm_inf(rx), rsigma.abs()) / scale_d;
        let gap_abs = (pcost - dcost).abs().max(gap);
        let rel_gap = gap_abs / (1.0 + pcost.abs().min(dcost.abs()));
        let own = gap_abs / pcost.abs().max(dcost.abs());
        if !(pres.is_finite() && dres.is_finite() && rel_gap.is_finite()) {
            return give_up!("lost its way (a non-finite iterate)", it);
        }
        if pres <= tol && dres <= tol && (gap_abs <= 0.01 * tol || own <= tol) {
            return Ok(finish(x, sigma, &y, z, it));
        }
        let merit = pres.max(dres).max(rel_gap);
        match &mut best {
            _ if merit > settings.tolerance => {}
            Some(b) if merit >= b.merit => {}
            _ => {
                best = Some(Best {
                    merit,
                    sigma,
                    y,
                    at: it,
                });
                best_x.copy_from_slice(x);
                best_z.copy_from_slice(z);
            }
        }
        if let Some(b) = &best {
            if b.merit <= settings.tolerance && it >= b.at + 4 {
                return give_up!("stalled", it);
            }
        }
        let size = nan_max(nan_max(norm_inf(x), norm_inf(z)), y.amax().max(sigma.abs()));
        if size.is_nan() || size > 1e12 {
            return give_up!("diverging", it);
        }
        if let Err(why) = work.scale(s, z, lambda) {
            return give_up!(why, it);
        }
        let mu = gap / degree;

        // Predictor: complementarity target 0 (W dc = −s).
        for (b, r) in rhs.bx.iter_mut().zip(rx.iter()) {
            *b = r.map(|v| -v);
        }
        rhs.bsigma = -rsigma;
        rhs.by = -ry;
        for (b, (r, s)) in rhs.bz.iter_mut().zip(rz.iter().zip(s.iter())) {
            *b = [s[0] - r[0], s[1] - r[1], s[2] - r[2]];
        }
        work.newton(rhs, affine);
        for (o, (l, w)) in sds_a.iter_mut().zip(lambda.iter().zip(&affine.wdz)) {
            *o = [-l[0] - w[0], -l[1] - w[1], -l[2] - w[2]];
        }
        let alpha_a = max_step(lambda, sds_a, &affine.wdz, 1.0);
        let affine_gap: f64 = (lambda.iter().zip(sds_a.iter()))
            .zip(&affine.wdz)
            .map(|((l, ds), dz)| dot3(&axpy(l, alpha_a, ds), &axpy(l, alpha_a, dz)))
            .sum();
        let centring = (affine_gap / gap).clamp(0.0, 1.0).powi(3);

        // Corrector: λ∘λ + (W⁻¹ds)∘(W dz) − σμe, all over λ; bz = −rz − W dc.
        let target = centring * mu;
        let blocks = lambda.iter().zip(sds_a.iter().zip(&affine.wdz));
        let outs = dc
            .iter_mut()
            .zip(rhs.bz.iter_mut().zip(rz.iter().zip(&work.w)));
        for ((l, (a, b)), (dc, (bz, (r, w)))) in blocks.zip(outs) {
            let (ll, cross) = (jordan(l, l), jordan(a, b));
            let rc = [
                -ll[0] - cross[0] + target,
                -ll[1] - cross[1],
                -ll[2] - cross[2],
            ];
            *dc = jordan_solve(l, &rc);
            let wdc = mul3(w, dc);
            *bz = [-r[0] - wdc[0], -r[1] - wdc[1], -r[2] - wdc[2]];
        }
        let refine = rel_gap < 1e-4;
        work.solve(rhs, refine, step, spare, res);
        for ((o, ds), ((d, wz), w)) in sds
            .iter_mut()
            .zip(ds.iter_mut())
            .zip(dc.iter().zip(&step.wdz).zip(&work.w))
        {
            *o = [d[0] - wz[0], d[1] - wz[1], d[2] - wz[2]];
            *ds = mul3(w, o);
        }
        let to_boundary = max_step(lambda, sds, &step.wdz, f64::INFINITY);
        let mut fraction = step_fraction(alpha_a, pres <= tol, rel_gap);
        let mut alpha = (fraction * to_boundary).min(1.0);
        loop {
            if alpha.is_nan() || alpha <= 1e-12 {
                return give_up!("stalled", it);
            }
            let mut inside = true;
            let mut sz = 0.0;
            let mut least = f64::INFINITY;
            let points = next_s.iter_mut().zip(next_z.iter_mut());
            for ((ns, nz), ((s, ds), (z, dz))) in
                points.zip(s.iter().zip(ds.iter()).zip(z.iter().zip(&step.dz)))
            {
                *ns = axpy(s, alpha, ds);
                *nz = axpy(z, alpha, dz);
                inside &= interior(ns) && interior(nz);
                sz += dot3(ns, nz);
                least = least.min((soc_det(ns) * soc_det(nz)).sqrt());
            }
            let centred = || least >= NEIGHBOURHOOD * sz / degree;
            if step_stands(&mut fraction, &mut alpha, to_boundary, inside, centred) {
                break;
            }
        }
        std::mem::swap(s, next_s);
        std::mem::swap(z, next_z);
        for (v, d) in x.iter_mut().zip(&step.dx) {
            *v = axpy(v, alpha, d);
        }
        sigma += alpha * step.dsigma;
        y += step.dy * alpha;
    }
    give_up!("did not converge", cap)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closure::margin_program;
    use crate::grasp_map::rank;
    use crate::program::DEDICATED;
    use crate::settings::Settings;

    fn grasp(text: &str) -> (GraspMap, Rank) {
        let settings = Settings::default();
        let g = crate::input::parse_grasp(text, &settings).unwrap();
        let map = GraspMap::new(&g).unwrap();
        let r = rank(&map, &settings);
        (map, r)
    }

    const FOUR: &str = "[defaults]\ntype = \"point-with-friction\"\nmu = 0.3\n\
        [[contact]]\nposition = [1, 0, 0.2]\nnormal = [-1, 0.1, 0]\n\
        [[contact]]\nposition = [-1, 0.1, 0]\nnormal = [1, 0, 0.2]\nmu = 2.5\n\
        [[contact]]\nposition = [0, 1, -0.1]\nnormal = [0, -1, 0]\n\
        [[contact]]\nposition = [0.1, -1, 0.3]\nnormal = [0.2, 1, 0]\n";

    /// The data this module builds is the margin program's, row by row: each contact's
    /// P = D⁻ᵀ Aᵀ (of the turned rows H A) and D, and σ's coefficients, against
    /// `margin_program`'s sparse rows.
    #[test]
    fn its_program_is_the_margin_program() {
        let (map, r) = grasp(FOUR);
        let slack = 0.4;
        let mut work = Work::default();
        work.load(&map, &r, slack).expect("its shape");
        let (prog, got_slack) = margin_program(&map, &r, 2.5, DEDICATED);
        assert_eq!(got_slack, slack);
        let parts = prog.parts();
        let m = map.columns();
        // Dense rows of clarabel's A x + z = b.
        let rows = parts.b.len();
        let mut a = vec![vec![0.0; m + 1]; rows];
        for (j, col) in parts.cols.iter().enumerate() {
            for &(row, v) in col {
                a[row][j] += v;
            }
        }
        assert_eq!(rows, E + 3 * map.models.len());
        for (i, contact) in work.contacts.iter().enumerate() {
            // Equality columns: A_i = Pᵀ D, i.e. column j of A_i is Pᵀ (D e_j).
            for j in 0..3 {
                let mut ej = [0.0; 3];
                ej[j] = 1.0;
                let dj = contact.d(&ej);
                let mut col = Rows::zeros();
                contact.pt_add(&dj, &mut col);
                // (Its rows are the program's turned by H, an involution.)
                let h = work.h;
                let col = col - h * (2.0 * h.dot(&col) / h.dot(&h));
                for e in 0..E {
                    let want = a[e][3 * i + j];
                    assert!((col[e] - want).abs() < 1e-15, "A[{e}][{}]", 3 * i + j);
                }
            }
            // Cone rows: z = b − A x = D x − c σ e₀.
            for row in 0..3 {
                let r = E + 3 * i + row;
                for j in 0..3 {
                    let mut ej = [0.0; 3];
                    ej[j] = 1.0;
                    let want = -a[r][3 * i + j];
                    assert!((contact.d(&ej)[row] - want).abs() < 1e-15);
                }
                let sigma = if row == 0 { contact.c } else { 0.0 };
                assert!((a[r][m] - sigma).abs() < 1e-15);
                assert_eq!(parts.b[r], 0.0);
            }
        }
        assert_eq!(parts.q[m], -1.0);
        assert_eq!(parts.b[E - 1], 1.0);
    }

    /// The KKT conditions of `margin_program`'s rows at a solution, to `tol`: A x = b on the
    /// equality rows, b − A x and z in each second-order cone, q + Aᵀz = 0, and no gap.
    fn assert_kkt(prog: &crate::socp::Program, sol: &Solution, tol: f64) {
        let parts = prog.parts();
        let rows = parts.b.len();
        let mut ax = vec![0.0; rows];
        let mut stationarity = parts.q.to_vec();
        for (j, col) in parts.cols.iter().enumerate() {
            for &(r, v) in col {
                ax[r] += v * sol.x[j];
                stationarity[j] += v * sol.z[r];
            }
        }
        for v in &stationarity {
            assert!(v.abs() <= tol, "stationarity {v:e}");
        }
        for (r, (a, b)) in ax.iter().zip(parts.b).enumerate().take(E) {
            assert!((a - b).abs() <= tol, "row {r}");
        }
        for start in (E..rows).step_by(3) {
            let slack: Vec<f64> = (start..start + 3).map(|r| parts.b[r] - ax[r]).collect();
            let z = &sol.z[start..start + 3];
            for u in [&slack[..], z] {
                assert!(u[0] - (u[1] * u[1] + u[2] * u[2]).sqrt() >= -tol, "{u:?}");
            }
        }
        let gap: f64 = parts.q.iter().zip(&sol.x).map(|(a, b)| a * b).sum::<f64>()
            + parts.b.iter().zip(&sol.z).map(|(a, b)| a * b).sum::<f64>();
        assert!(gap.abs() <= tol, "gap {gap:e}");
    }

    /// Its answer is an optimum of the margin program (checked on the program's own rows),
    /// with the margin the parent module finds.
    #[test]
    fn it_solves_the_margin_program() {
        let (map, r) = grasp(FOUR);
        let settings = SolverSettings::default();
        for rho in [1.0, 2.5] {
            let slack = 1.0 / f64::max(rho, 1.0);
            let ours = margin(&map, &r, slack, &settings).unwrap().unwrap();
            let (prog, _) = margin_program(&map, &r, rho, DEDICATED);
            assert_kkt(&prog, &ours, 1e-9);
            let theirs = super::super::solve(&prog, &settings).unwrap();
            let m = map.columns();
            assert!(
                (ours.x[m] - theirs.x[m]).abs() < 1e-9,
                "{} {}",
                ours.x[m],
                theirs.x[m]
            );
        }
    }

    /// The step to the cone's boundary agrees with the parent's (the roots of
    /// det(u + α d) = 0) on random points and directions.
    #[test]
    fn the_step_to_the_boundary_is_the_parents() {
        let mut seed = 7u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..2000 {
            let (a, b) = (next(), next());
            let u = [(a * a + b * b).sqrt() + 0.01 + next().abs(), a, b];
            let du = [next(), next(), next()];
            let dv = [next() * 3.0, next(), next()];
            let ours = max_step(&[u], &[du], &[dv], f64::INFINITY);
            let qc = soc_det(&u).max(0.0);
            let theirs = super::super::soc_step(
                &u,
                qc,
                &dv,
                super::super::soc_step(&u, qc, &du, f64::INFINITY),
            );
            if theirs.is_finite() {
                assert!(
                    (ours - theirs).abs() <= 1e-9 * theirs,
                    "{ours} {theirs} {u:?} {du:?} {dv:?}"
                );
            } else {
                assert!(ours > 1e12 || ours.is_infinite(), "{ours}");
            }
        }
    }

    #[test]
    fn other_shapes_are_not_taken() {
        let settings = SolverSettings::default();
        let (map, r) = grasp(
            &FOUR
                .replace("point-with-friction", "soft-finger")
                .replace("mu = 0.3\n", "mu = 0.3\ngamma = 0.1\n"),
        );
        assert!(margin(&map, &r, 1.0, &settings).is_none());
        // Two contacts: rank 5.
        let two: String = FOUR
            .split("[[contact]]")
            .take(3)
            .collect::<Vec<_>>()
            .join("[[contact]]");
        let (map, r) = grasp(&two);
        assert!(r.rank < 6 && margin(&map, &r, 1.0, &settings).is_none());
    }
}
