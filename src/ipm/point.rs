//! The margin program (theory §4) and the load program (§6) of a full-rank spatial grasp
//! whose contacts are all point contacts with friction: the parent module's method, with the
//! programs' shape known in advance instead of read from a [`crate::socp::Program`].
//!
//! That shape is the commonest grasp, and the one whose solve is most of a batch's time.
//! Each contact is one three-row second-order cone over its own three force entries (and,
//! in the load program, one non-negative row: its normal force under the peak), and one
//! variable is shared by all the cones: the margin σ, or the peak t. The equality rows are
//! G_c's row space (orthonormal, from the SVD), and for the margin the normalisation. So
//! every block has a size known at compile time, no sparse program is read, and the reduced
//! Newton system is 7 × 7, of which a 6 × 6 positive-definite block is factored (see
//! [`Margin::factor`] and [`Load::scale`]). The programs solved are exactly
//! `closure::margin_program(map, rank, ρ, program::DEDICATED)` and
//! `loads::load_program(map, rank, unit, no limits, _, program::DEDICATED)`, in their
//! variables and with their duals, so the callers read and check the answers as they do the
//! parent's; unit tests compare the programs row by row.
//!
//! The iterations ([`solve`]) are written once, over [`Shape`]: what differs between the
//! two programs is their rows, their start's move along the shared variable, and their
//! reduced system.

use super::{soc_det, soc_scaling, step_fraction, step_stands, MAX_ITER, NEIGHBOURHOOD};
use crate::contact::ContactModel;
use crate::grasp_map::{GraspMap, Rank};
use crate::settings::SolverSettings;
use crate::socp::{Failure, Solution, Status};
use nalgebra::{SMatrix, SVector};

/// Balance rows: p = 6 at full rank.
const P: usize = 6;
/// The margin program's equality rows: the balance and the normalisation.
const MARGIN_ROWS: usize = P + 1;
/// Cone rows per contact: the margin program's second-order cone; the load program's, and
/// its row under the peak.
const MARGIN_CONE: usize = 3;
const LOAD_CONE: usize = 4;
type Inner = SMatrix<f64, P, P>;
type InnerRows = SVector<f64, P>;
type Chol = nalgebra::Cholesky<f64, nalgebra::Const<P>>;
/// One contact's three force entries.
type V3 = [f64; 3];
type M3 = [[f64; 3]; 3];

/// One contact's constant data, over a program's E equality rows. With D the cone rows' map
/// from the contact's three variables x = (x_t1, x_t2, x_n) to its second-order cone vector
/// (a x_n, x_t1, x_t2), and A its columns of the equality rows, P = D⁻ᵀ Aᵀ: `p[j]` is row j
/// of P (E entries).
#[derive(Debug, Clone, Copy)]
struct Contact<const E: usize> {
    p: [[f64; E]; 3],
    /// μ/κ: the cone head's coefficient on the normal entry, and its inverse.
    a: f64,
    a_inv: f64,
    /// The margin program's slack/κ: the cone head's coefficient on σ (with a minus sign).
    c: f64,
}

impl<const E: usize> Contact<E> {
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
    fn p_times(&self, y: &SVector<f64, E>) -> V3 {
        std::array::from_fn(|j| (0..E).map(|e| self.p[j][e] * y[e]).sum())
    }

    /// out += Pᵀ v.
    #[inline(always)]
    fn pt_add(&self, v: &V3, out: &mut SVector<f64, E>) {
        for e in 0..E {
            out[e] += self.p[0][e] * v[0] + self.p[1][e] * v[1] + self.p[2][e] * v[2];
        }
    }
}

/// Every contact's [`Contact`] over E = 6 balance rows (and the margin's normalisation as
/// row 7 when E = 7), `slack` the margin's slack weight (0 for the load); `None` when the
/// grasp is not this module's shape.
fn contacts<const E: usize>(
    map: &GraspMap,
    rank: &Rank,
    slack: f64,
    out: &mut Vec<Contact<E>>,
) -> Option<()> {
    if map.wrench_dim() != P || rank.rank != P {
        return None;
    }
    out.clear();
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
        let column = |j: usize| -> [f64; E] {
            let col = 3 * i + j;
            let mut a: [f64; E] = std::array::from_fn(|e| {
                if e < P {
                    rank.svd.row_entry(e, col) * scale[j]
                } else {
                    0.0
                }
            });
            if j == 2 && E > P {
                a[P] = 1.0;
            }
            a
        };
        let a = mu / kappa;
        let (t1, t2, n) = (column(0), column(1), column(2));
        out.push(Contact {
            p: [n.map(|v| v / a), t1, t2],
            a,
            a_inv: 1.0 / a,
            c: slack / kappa,
        });
    }
    Some(())
}

#[inline(always)]
fn dot3(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn mul3(m: &M3, v: &V3) -> V3 {
    std::array::from_fn(|i| dot3(&m[i], v))
}

/// A cone vector's second-order part.
#[inline(always)]
fn head<const R: usize>(v: &[f64; R]) -> V3 {
    [v[0], v[1], v[2]]
}

/// A contact's cone rows: one three-row second-order cone, then R − 3 non-negative rows.
/// u · v.
#[inline(always)]
fn dot<const R: usize>(a: &[f64; R], b: &[f64; R]) -> f64 {
    let mut d = dot3(&head(a), &head(b));
    for r in 3..R {
        d += a[r] * b[r];
    }
    d
}

/// A contact's Nesterov–Todd scaling: its second-order cone's as a matrix, from the
/// parent's η and w̄ (W v = η (w̄₀ v₀ + w̄₁ᵀv₁, v₁ + (v₀ + w̄₁ᵀv₁ / (1 + w̄₀)) w̄₁), the form
/// that keeps the digits of cones near their boundary, as the parent's `soc_apply`), and
/// each non-negative row's √(s/z) (entries 3.. of `lp`).
#[derive(Debug, Clone, Copy)]
struct Nt<const R: usize> {
    m: M3,
    lp: [f64; R],
}

impl<const R: usize> Nt<R> {
    const IDENTITY: Self = Nt {
        m: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        lp: [1.0; R],
    };

    /// The scaling at (s, z) and λ = W z; `None` if either has left the cones.
    #[inline(always)]
    fn at(s: &[f64; R], z: &[f64; R]) -> Option<(Self, [f64; R])> {
        let mut w = [0.0; 3];
        let eta = soc_scaling(&head(s), &head(z), &mut w)?;
        let q = 1.0 / (1.0 + w[0]);
        let m = [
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
        ];
        let mut lp = [0.0; R];
        let mut lambda = [0.0; R];
        lambda[..3].copy_from_slice(&mul3(&m, &head(z)));
        for r in 3..R {
            if !(s[r] > 0.0 && z[r] > 0.0) {
                return None;
            }
            lp[r] = (s[r] / z[r]).sqrt();
            lambda[r] = (s[r] * z[r]).sqrt();
        }
        Some((Nt { m, lp }, lambda))
    }

    /// W v.
    #[inline(always)]
    fn apply(&self, v: &[f64; R]) -> [f64; R] {
        let mut out = *v;
        out[..3].copy_from_slice(&mul3(&self.m, &head(v)));
        for r in 3..R {
            out[r] = self.lp[r] * v[r];
        }
        out
    }
}

/// u ∘ v (the Jordan product of a contact's cones).
#[inline(always)]
fn jordan<const R: usize>(u: &[f64; R], v: &[f64; R]) -> [f64; R] {
    let mut out = [0.0; R];
    out[0] = dot3(&head(u), &head(v));
    out[1] = u[0] * v[1] + v[0] * u[1];
    out[2] = u[0] * v[2] + v[0] * u[2];
    for r in 3..R {
        out[r] = u[r] * v[r];
    }
    out
}

/// x with λ ∘ x = r.
#[inline(always)]
fn jordan_solve<const R: usize>(l: &[f64; R], r: &[f64; R]) -> [f64; R] {
    let mut out = [0.0; R];
    let x0 = (l[0] * r[0] - l[1] * r[1] - l[2] * r[2]) / soc_det(&head(l));
    out[0] = x0;
    out[1] = (r[1] - x0 * l[1]) / l[0];
    out[2] = (r[2] - x0 * l[2]) / l[0];
    for k in 3..R {
        out[k] = r[k] / l[k];
    }
    out
}

/// Whether u is strictly inside the cones.
#[inline(always)]
fn interior<const R: usize>(u: &[f64; R]) -> bool {
    u[0] > 0.0 && soc_det(&head(u)) > 0.0 && (3..R).all(|r| u[r] > 0.0)
}

/// The least over a contact's cones of det λ (√(det s det z), s z on a non-negative row).
#[inline(always)]
fn least_det<const R: usize>(s: &[f64; R], z: &[f64; R]) -> f64 {
    let mut least = (soc_det(&head(s)) * soc_det(&head(z))).sqrt();
    for r in 3..R {
        least = least.min(s[r] * z[r]);
    }
    least
}

/// How far u is outside the cones at worst (‖u₁‖ − u₀, −u on a non-negative row).
#[inline(always)]
fn outside<const R: usize>(u: &[f64; R]) -> f64 {
    let cone = (u[1] * u[1] + u[2] * u[2]).sqrt() - u[0];
    u[3..].iter().fold(cone, |out, v| out.max(-v))
}

/// u + α du.
#[inline(always)]
fn axpy<const R: usize>(u: &[f64; R], alpha: f64, du: &[f64; R]) -> [f64; R] {
    std::array::from_fn(|r| u[r] + alpha * du[r])
}

/// u − v.
#[inline(always)]
fn sub<const R: usize>(u: &[f64; R], v: &[f64; R]) -> [f64; R] {
    std::array::from_fn(|r| u[r] - v[r])
}

/// The largest α ≤ `cap` with u + α du and u + α dv in every cone (u inside them). With
/// n = √det u and B the boost taking e to u/n, u + α d = n B (e + α ρ) for ρ = B⁻¹ d / n,
/// and e + α ρ is in the cone while α (‖ρ₁‖ − ρ₀) ≤ 1: one square root a cone and one a
/// direction, where solving det(u + α d) = 0 takes three.
fn max_step<const R: usize>(u: &[[f64; R]], du: &[[f64; R]], dv: &[[f64; R]], cap: f64) -> f64 {
    let mut alpha = cap;
    for ((u, du), dv) in u.iter().zip(du).zip(dv) {
        let det = soc_det(&head(u));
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
            for r in 3..R {
                if u[r].is_nan() || u[r] <= 0.0 {
                    return 0.0;
                }
                if d[r] < 0.0 {
                    alpha = alpha.min(-u[r] / d[r]);
                }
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
fn norm_inf<const R: usize>(v: &[[f64; R]]) -> f64 {
    v.iter()
        .flatten()
        .map(|x| x.abs())
        .fold(0.0, |m, a| if a > m || a.is_nan() { a } else { m })
}

/// The least power of two (from 1) at or above `needed`, `needed` itself if none is below
/// 2⁶⁴ (as the parent's search along the shared variable finds it); 0 if `needed` ≤ 0.
fn power_of_two_above(needed: f64) -> f64 {
    if needed <= 0.0 {
        return 0.0;
    }
    let mut lower = 1.0;
    for _ in 0..64 {
        if lower >= needed {
            break;
        }
        lower *= 2.0;
    }
    lower.max(needed)
}

/// W P, one contact's block of the reduced system's Gram factor.
#[inline(always)]
fn w_times_p<const E: usize>(w: &M3, p: &[[f64; E]; 3]) -> [[f64; E]; 3] {
    std::array::from_fn(|j| {
        std::array::from_fn(|e| w[j][0] * p[0][e] + w[j][1] * p[1][e] + w[j][2] * p[2][e])
    })
}

/// `rows`ᵀ `rows` added into the upper triangle of `gram`: the reduced system as a Gram
/// matrix of W P, not Pᵀ W² P (W² formed from w̄ loses the small eigenvalues of cones near
/// their boundary).
#[inline(always)]
fn gram_add<const E: usize>(gram: &mut [[f64; E]; E], rows: &[[f64; E]; 3]) {
    for (a, row) in gram.iter_mut().enumerate() {
        for (b, v) in row.iter_mut().enumerate().skip(a) {
            *v += rows[0][a] * rows[0][b] + rows[1][a] * rows[1][b] + rows[2][a] * rows[2][b];
        }
    }
}

/// The 6 × 6 leading block of a reduced system's upper triangle, factored (`None` if it is
/// not positive definite or not finite).
fn leading_cholesky<const E: usize>(gram: &[[f64; E]; E]) -> Option<Chol> {
    if !gram.iter().flatten().all(|v| v.is_finite()) {
        return None;
    }
    Inner::from_fn(|a, b| gram[a.min(b)][a.max(b)]).cholesky()
}

/// A Newton direction: dx (per contact), d of the shared variable, dy, dz, and W dz.
#[derive(Debug, Clone)]
struct Step<const E: usize, const R: usize> {
    dx: Vec<V3>,
    dshared: f64,
    dy: SVector<f64, E>,
    dz: Vec<[f64; R]>,
    wdz: Vec<[f64; R]>,
}

impl<const E: usize, const R: usize> Default for Step<E, R> {
    fn default() -> Self {
        Step {
            dx: Vec::new(),
            dshared: 0.0,
            dy: SVector::zeros(),
            dz: Vec::new(),
            wdz: Vec::new(),
        }
    }
}

impl<const E: usize, const R: usize> Step<E, R> {
    fn fit(&mut self, k: usize) {
        fit(&mut self.dx, k);
        fit(&mut self.dz, k);
        fit(&mut self.wdz, k);
    }

    /// self += other.
    fn add(&mut self, other: &Self) {
        for (a, b) in self.dx.iter_mut().zip(&other.dx) {
            *a = axpy(a, 1.0, b);
        }
        for (a, b) in self.dz.iter_mut().zip(&other.dz) {
            *a = axpy(a, 1.0, b);
        }
        for (a, b) in self.wdz.iter_mut().zip(&other.wdz) {
            *a = axpy(a, 1.0, b);
        }
        self.dshared += other.dshared;
        self.dy += other.dy;
    }
}

/// The right-hand side of a Newton system (see [`Shape::newton`]).
#[derive(Debug, Clone)]
struct Rhs<const E: usize, const R: usize> {
    bx: Vec<V3>,
    bshared: f64,
    by: SVector<f64, E>,
    bz: Vec<[f64; R]>,
}

impl<const E: usize, const R: usize> Default for Rhs<E, R> {
    fn default() -> Self {
        Rhs {
            bx: Vec::new(),
            bshared: 0.0,
            by: SVector::zeros(),
            bz: Vec::new(),
        }
    }
}

impl<const E: usize, const R: usize> Rhs<E, R> {
    fn fit(&mut self, k: usize) {
        fit(&mut self.bx, k);
        fit(&mut self.bz, k);
        self.bshared = 0.0;
        self.by = SVector::zeros();
    }
}

/// `v` as k zeros, keeping its allocation unless it is from a much larger grasp (so that
/// one huge file does not leave its memory held by every later solve, as the parent's
/// `refit`).
fn fit<const R: usize>(v: &mut Vec<[f64; R]>, k: usize) {
    v.clear();
    if v.capacity() > 4 * k.max(1024) {
        v.shrink_to(k);
    }
    v.resize(k, [0.0; R]);
}

/// Every per-contact vector of the iterations, kept per thread between solves (a batch
/// solves thousands of programs of one size).
#[derive(Debug, Default)]
struct Vectors<const E: usize, const R: usize> {
    step: Step<E, R>,
    affine: Step<E, R>,
    spare: Step<E, R>,
    res: Rhs<E, R>,
    rhs: Rhs<E, R>,
    /// x, rx and the best iterate's x.
    x: [Vec<V3>; 3],
    /// s, z, the rest of one iteration's cone vectors, and the best iterate's z.
    cone: [Vec<[f64; R]>; 11],
}

/// What a program adds to the shared iterations ([`solve`]): its rows and its reduced
/// Newton system, over E equality rows and R cone rows per contact. The Newton system, at
/// the current scaling W, is
///
/// ```text
/// [ 0  Aᵀ  Gᵀ ] [dx]   [bx]
/// [ A  0   0  ] [dy] = [by]
/// [ G  0  −W² ] [dz]   [bz]
/// ```
///
/// with x = (forces, the shared variable), in clarabel's form (A x = b, s = h − G x in the
/// cones, h = 0).
trait Shape<const E: usize, const R: usize> {
    /// The shared variable's cost: −1 for the margin (maximised), 1 for the peak.
    const COST: f64;
    /// For failures: "dedicated solver (…): why".
    const NAME: &'static str;

    fn count(&self) -> usize;
    /// b of the equality rows, as [`Shape::residual`] measures them.
    fn b(&self) -> SVector<f64, E>;
    /// A vector of the equality rows as the program's own rows (the margin's are turned).
    fn own(&self, v: &SVector<f64, E>) -> SVector<f64, E>;
    /// The primal and the dual residuals' scales (the parent's 1 + max(|b|, |h|) and
    /// 1 + |c|).
    fn scales(&self) -> (f64, f64);
    /// rx = c + Aᵀy + Gᵀz (per contact, into `rx`, and the shared variable's, returned),
    /// ry = A x − b and rz = G x + s (into `rz`), and sᵀz: (ry, rx of the shared, sᵀz).
    #[allow(clippy::too_many_arguments)]
    fn residual(
        &self,
        x: &[V3],
        shared: f64,
        s: &[[f64; R]],
        z: &[[f64; R]],
        y: &SVector<f64, E>,
        rx: &mut [V3],
        rz: &mut [[f64; R]],
    ) -> (SVector<f64, E>, f64, f64);
    /// The reduced system at W = I, factored (the start); false if it is singular.
    fn factor_at_identity(&mut self) -> bool;
    /// W of every contact at (s, z), λ = W z, and the reduced system at that scaling,
    /// factored; `Err` says why not.
    fn scale(
        &mut self,
        s: &[[f64; R]],
        z: &[[f64; R]],
        lambda: &mut [[f64; R]],
    ) -> Result<(), &'static str>;
    /// Contact i's W at the factored scaling.
    fn w(&self, i: usize) -> &Nt<R>;
    /// The Newton system solved at the factored scaling.
    fn newton(&self, rhs: &Rhs<E, R>, out: &mut Step<E, R>);
    /// The Newton system's residual at `step` (right-hand side less the left), into `res`.
    fn newton_residual(&self, rhs: &Rhs<E, R>, step: &Step<E, R>, res: &mut Rhs<E, R>);
    /// The start's move along the shared variable (`shared`, and s with it) that puts the
    /// least-squares point inside the cones; what it cannot reach is pushed into them.
    fn shift(&self, s: &mut [[f64; R]], shared: &mut f64) -> Result<(), &'static str>;

    /// [`Shape::newton`], then (`refine`) one step of iterative refinement on the whole
    /// system's residual.
    fn solve(
        &self,
        rhs: &Rhs<E, R>,
        refine: bool,
        out: &mut Step<E, R>,
        spare: &mut Step<E, R>,
        res: &mut Rhs<E, R>,
    ) {
        self.newton(rhs, out);
        if refine {
            self.newton_residual(rhs, out, res);
            self.newton(res, spare);
            out.add(spare);
        }
    }
}

/// The margin program: each contact's cone (a x_n − c σ, x_t1, x_t2), the balance and the
/// normalisation Σ x_n = 1 as equality rows; maximise σ.
#[derive(Debug, Default)]
struct Margin {
    contacts: Vec<Contact<MARGIN_ROWS>>,
    /// ±|Σ Pᵀ c| (c = (slack/κ, 0, 0) per contact): σ's column in the reduced system is
    /// γ e₇, the equality rows having been turned so (see [`Margin::load`]).
    gamma: f64,
    /// The Householder vector that turned them: H = I − 2 h hᵀ / hᵀh.
    h: SVector<f64, MARGIN_ROWS>,
    /// b of the turned rows, H e₇.
    b: SVector<f64, MARGIN_ROWS>,
    /// Per contact W at the current scaling.
    w: Vec<Nt<MARGIN_CONE>>,
    /// The Cholesky factor of the reduced system's leading block, and its last column.
    chol: Option<Chol>,
    last: SVector<f64, MARGIN_ROWS>,
}

impl Margin {
    /// The program's data from the map; `None` when the grasp is not this module's shape.
    fn load(&mut self, map: &GraspMap, rank: &Rank, slack: f64) -> Option<()> {
        contacts(map, rank, slack, &mut self.contacts)?;
        let k = self.contacts.len();
        let mut g = SVector::<f64, MARGIN_ROWS>::zeros();
        for contact in &self.contacts {
            for e in 0..MARGIN_ROWS {
                g[e] += contact.p[0][e] * contact.c;
            }
        }
        // Turn the equality rows by the reflection H with H g = γ e₇ (rows H A, right-hand
        // side H b, duals H y): the program is the same, and σ's column of the reduced
        // system is then the last unit vector, which leaves a positive-definite 6 × 6 block
        // to factor (see [`Margin::factor`]).
        let norm = g.norm();
        if !(norm > 0.0 && norm.is_finite()) {
            return None;
        }
        let gamma = if g[P] > 0.0 { -norm } else { norm };
        let mut h = g;
        h[P] -= gamma;
        let hh = h.dot(&h);
        let turn = |v: &mut [f64; MARGIN_ROWS]| {
            let f = 2.0 * (0..MARGIN_ROWS).map(|e| v[e] * h[e]).sum::<f64>() / hh;
            for e in 0..MARGIN_ROWS {
                v[e] -= f * h[e];
            }
        };
        for contact in self.contacts.iter_mut() {
            contact.p.iter_mut().for_each(turn);
        }
        let mut b = [0.0; MARGIN_ROWS];
        b[P] = 1.0;
        turn(&mut b);
        self.b = SVector::from(b);
        self.h = h;
        self.gamma = gamma;
        if self.w.capacity() > 4 * k.max(1024) {
            self.w.shrink_to(k);
            self.contacts.shrink_to(k);
        }
        self.w.resize(k, Nt::IDENTITY);
        self.chol = None;
        Some(())
    }

    /// The reduced system [S γe₇; γe₇ᵀ 0] from S's upper triangle (`gram`, see
    /// [`gram_add`]), factored; false if it is singular. The system is nonsingular exactly
    /// when S is positive definite on the border's complement, here S's leading 6 × 6
    /// block, which is factored by Cholesky; the last row and column then give dy₇ and dσ
    /// directly. (A first version factored all of S by Cholesky and eliminated the border
    /// after: near the optimum, at a relative gap of about 1e-9, that factorisation failed
    /// on files of the batch benchmark, which then kept an iterate 7e-10 off.)
    fn factor(&mut self, gram: &[[f64; MARGIN_ROWS]; MARGIN_ROWS]) -> bool {
        self.last = SVector::from_fn(|a, _| gram[a][P]);
        self.chol = leading_cholesky(gram);
        self.chol.is_some()
    }
}

impl Shape<MARGIN_ROWS, MARGIN_CONE> for Margin {
    const COST: f64 = -1.0;
    const NAME: &'static str = "point contacts";

    fn count(&self) -> usize {
        self.contacts.len()
    }

    fn b(&self) -> SVector<f64, MARGIN_ROWS> {
        self.b
    }

    fn own(&self, v: &SVector<f64, MARGIN_ROWS>) -> SVector<f64, MARGIN_ROWS> {
        v - self.h * (2.0 / self.h.dot(&self.h) * self.h.dot(v))
    }

    fn scales(&self) -> (f64, f64) {
        (2.0, 2.0)
    }

    fn residual(
        &self,
        x: &[V3],
        sigma: f64,
        s: &[V3],
        z: &[V3],
        y: &SVector<f64, MARGIN_ROWS>,
        rx: &mut [V3],
        rz: &mut [V3],
    ) -> (SVector<f64, MARGIN_ROWS>, f64, f64) {
        let mut ry = -self.b;
        let mut rsigma = Self::COST;
        let mut gap = 0.0;
        let blocks = self.contacts.iter().zip(x.iter().zip(s.iter())).zip(z);
        for (((contact, (x, s)), z), (rx, rz)) in blocks.zip(rx.iter_mut().zip(rz.iter_mut())) {
            let py = contact.p_times(y);
            *rx = contact.d_t(&sub(&py, z));
            rsigma += contact.c * z[0];
            let dx = contact.d(x);
            contact.pt_add(&dx, &mut ry);
            *rz = [s[0] - dx[0] + contact.c * sigma, s[1] - dx[1], s[2] - dx[2]];
            gap += dot3(s, z);
        }
        (ry, rsigma, gap)
    }

    fn factor_at_identity(&mut self) -> bool {
        let mut gram = [[0.0; MARGIN_ROWS]; MARGIN_ROWS];
        for (contact, w) in self.contacts.iter().zip(self.w.iter_mut()) {
            *w = Nt::IDENTITY;
            gram_add(&mut gram, &w_times_p(&w.m, &contact.p));
        }
        self.factor(&gram)
    }

    fn scale(&mut self, s: &[V3], z: &[V3], lambda: &mut [V3]) -> Result<(), &'static str> {
        let mut gram = [[0.0; MARGIN_ROWS]; MARGIN_ROWS];
        let blocks = self.contacts.iter().zip(self.w.iter_mut());
        for ((contact, w), ((s, z), l)) in blocks.zip(s.iter().zip(z).zip(lambda)) {
            let Some((at, wz)) = Nt::at(s, z) else {
                return Err("left the cones");
            };
            *w = at;
            *l = wz;
            gram_add(&mut gram, &w_times_p(&w.m, &contact.p));
        }
        self.factor(&gram)
            .then_some(())
            .ok_or("singular Newton system")
    }

    fn w(&self, i: usize) -> &Nt<MARGIN_CONE> {
        &self.w[i]
    }

    /// A contact's rows give dz = P dy − D⁻ᵀ bx and dx = D⁻¹ (c dσ − W² dz − bz), so what
    /// is left is S dy − g dσ = Σ Pᵀ (W² D⁻ᵀ bx − bz) − by with gᵀ dy = bσ + Σ cᵀ D⁻ᵀ bx,
    /// with g = γ e₇: dy₇ from the last, a Cholesky solve for the rest of dy, and dσ from
    /// the last row of the first.
    fn newton(&self, rhs: &Rhs<MARGIN_ROWS, MARGIN_CONE>, out: &mut Step<MARGIN_ROWS, 3>) {
        let chol = self
            .chol
            .as_ref()
            .expect("factored before the Newton solves");
        let mut r1 = -rhs.by;
        let mut r2 = rhs.bshared;
        let blocks = self.contacts.iter().zip(&self.w);
        for ((contact, w), (bx, bz)) in blocks.zip(rhs.bx.iter().zip(&rhs.bz)) {
            let u = contact.d_inv_t(bx);
            r2 += contact.c * u[0];
            // Pᵀ (W (W u) − bz): W applied twice, never W² formed (see `factor`).
            let w2u = mul3(&w.m, &mul3(&w.m, &u));
            contact.pt_add(&sub(&w2u, bz), &mut r1);
        }
        let y7 = r2 / self.gamma;
        let head = chol.solve(&InnerRows::from_fn(|a, _| r1[a] - self.last[a] * y7));
        out.dy = SVector::from_fn(|a, _| if a < P { head[a] } else { y7 });
        let dsigma = (self.last.dot(&out.dy) - r1[P]) / self.gamma;
        out.dshared = dsigma;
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
            *dz = sub(&contact.p_times(&out.dy), &u);
            *wdz = mul3(&w.m, dz);
            let w2dz = mul3(&w.m, wdz);
            let h = [
                contact.c * dsigma - w2dz[0] - bz[0],
                -w2dz[1] - bz[1],
                -w2dz[2] - bz[2],
            ];
            *dx = contact.d_inv(&h);
        }
    }

    fn newton_residual(
        &self,
        rhs: &Rhs<MARGIN_ROWS, MARGIN_CONE>,
        step: &Step<MARGIN_ROWS, MARGIN_CONE>,
        res: &mut Rhs<MARGIN_ROWS, MARGIN_CONE>,
    ) {
        res.by = rhs.by;
        res.bshared = rhs.bshared;
        for (i, (contact, w)) in self.contacts.iter().zip(&self.w).enumerate() {
            let dz = &step.dz[i];
            let py = contact.p_times(&step.dy);
            // Aᵀ dy − Dᵀ dz = Dᵀ (P dy − dz).
            let lhs = contact.d_t(&sub(&py, dz));
            res.bx[i] = sub(&rhs.bx[i], &lhs);
            res.bshared -= contact.c * dz[0];
            // A dx = Pᵀ D dx.
            let ddx = contact.d(&step.dx[i]);
            contact.pt_add(&ddx.map(|v| -v), &mut res.by);
            // G dx − W² dz = −D dx + c dσ − W² dz.
            let w2dz = mul3(&w.m, &mul3(&w.m, dz));
            let bz = &rhs.bz[i];
            res.bz[i] = [
                bz[0] - (-ddx[0] + contact.c * step.dshared - w2dz[0]),
                bz[1] - (-ddx[1] - w2dz[1]),
                bz[2] - (-ddx[2] - w2dz[2]),
            ];
        }
    }

    /// The margin lowered until every cone holds its point at depth 1 (the program's
    /// strictly feasible line), by the least power of two that does it.
    fn shift(&self, s: &mut [V3], sigma: &mut f64) -> Result<(), &'static str> {
        let mut needed = 0.0_f64;
        for (u, contact) in s.iter().zip(&self.contacts) {
            let depth = u[0] - (u[1] * u[1] + u[2] * u[2]).sqrt();
            needed = nan_max(needed, (1.0 - depth) / contact.c);
        }
        if !needed.is_finite() {
            return Err("no finite start");
        }
        let lower = power_of_two_above(needed);
        *sigma -= lower;
        for (u, contact) in s.iter_mut().zip(&self.contacts) {
            u[0] += lower * contact.c;
        }
        Ok(())
    }
}

/// The load program for a unit load, without force limits: each contact's cone
/// (a x_n, x_t1, x_t2) and its row t − x_n ≥ 0, the balance as equality rows; minimise t.
#[derive(Debug, Default)]
struct Load {
    contacts: Vec<Contact<P>>,
    b: InnerRows,
    w: Vec<Nt<LOAD_CONE>>,
    /// Per contact at the current scaling: e = W e₀ / a and 1 / β, β = ‖e‖² + ω² (ω: W of
    /// the row under the peak); see [`Load::newton`].
    peak: Vec<(V3, f64)>,
    /// The Cholesky factor of S + g gᵀ / h, g and h (see [`Load::factor`]).
    chol: Option<Chol>,
    g: InnerRows,
    h: f64,
}

impl Load {
    /// The program's data; `None` when the grasp is not this module's shape, or the unit
    /// load is off G_c's range (then no forces balance it: the parent's rows say so).
    fn load(&mut self, map: &GraspMap, rank: &Rank, unit: &[f64]) -> Option<()> {
        contacts(map, rank, 0.0, &mut self.contacts)?;
        let k = self.contacts.len();
        let rhs: Vec<f64> = unit.iter().map(|x| -x).collect();
        let b = rank.svd.row_rhs(&rhs, rank.rank)?;
        self.b = InnerRows::from_iterator(b);
        if self.w.capacity() > 4 * k.max(1024) {
            self.w.shrink_to(k);
            self.peak.shrink_to(k);
            self.contacts.shrink_to(k);
        }
        self.w.resize(k, Nt::IDENTITY);
        self.peak.resize(k, ([0.0; 3], 0.0));
        self.chol = None;
        Some(())
    }

    /// The reduced system at the scalings in `self.w`. A contact's rows leave its peak
    /// row's dual dz_p = (ρ − eᵀ W P dy − dt) / β (see [`Load::newton`]), and then
    ///
    /// ```text
    /// [ S   −g ] [dy]   [r₁]      S = Σ (W P)ᵀ (I − e eᵀ/β) (W P),
    /// [ gᵀ   h ] [dt] = [r₂],     g = Σ (W P)ᵀ e / β,  h = Σ 1/β,
    /// ```
    ///
    /// solved for dy by a Cholesky factor of S + g gᵀ / h (dt eliminated first; S alone
    /// becomes singular near the optimum on grasps where the bordered system is not), then
    /// dt = (r₂ − gᵀ dy) / h. That matrix is a Gram matrix, of the rows L W P of every
    /// contact and g / √h: I − e eᵀ/β = L², L = I − θ ê êᵀ with 1 − θ = ω/√β, so nothing
    /// is formed as the difference of two Gram matrices (the row under the peak of the
    /// contact that sets it has ω → 0 at the optimum, and I − e eᵀ/β is then nearly
    /// singular).
    fn factor(&mut self) -> bool {
        let mut gram = [[0.0; P]; P];
        let mut g = InnerRows::zeros();
        let mut h = 0.0;
        for ((contact, w), peak) in self.contacts.iter().zip(&self.w).zip(&mut self.peak) {
            let wp = w_times_p(&w.m, &contact.p);
            let e = [w.m[0][0], w.m[1][0], w.m[2][0]].map(|v| v * contact.a_inv);
            let omega = w.lp[3];
            let ee = dot3(&e, &e);
            let beta = ee + omega * omega;
            let inv_beta = 1.0 / beta;
            *peak = (e, inv_beta);
            // θ = 1 − ω/√β = (‖e‖²/β) / (1 + ω/√β), without the cancellation.
            let root = omega * inv_beta.sqrt();
            let theta = ee * inv_beta / (1.0 + root);
            let norm = ee.sqrt();
            let unit = e.map(|v| v / norm);
            let along: [f64; P] = std::array::from_fn(|a| {
                unit[0] * wp[0][a] + unit[1] * wp[1][a] + unit[2] * wp[2][a]
            });
            let lwp: [[f64; P]; 3] = std::array::from_fn(|j| {
                std::array::from_fn(|a| wp[j][a] - theta * unit[j] * along[a])
            });
            gram_add(&mut gram, &lwp);
            for a in 0..P {
                g[a] += (wp[0][a] * e[0] + wp[1][a] * e[1] + wp[2][a] * e[2]) * inv_beta;
            }
            h += inv_beta;
        }
        // The peak's own term, g gᵀ / h, as one more row of the Gram factor.
        let root = h.sqrt();
        let row: [f64; P] = std::array::from_fn(|a| g[a] / root);
        gram_add(&mut gram, &[row, [0.0; P], [0.0; P]]);
        self.g = g;
        self.h = h;
        self.chol = leading_cholesky(&gram);
        self.chol.is_some() && h.is_finite() && h > 0.0
    }

    /// ρ of a contact's elimination (see [`Load::newton`]) and u = D⁻ᵀ bx, W u.
    #[inline(always)]
    fn rho(
        contact: &Contact<P>,
        w: &Nt<LOAD_CONE>,
        e: &V3,
        bx: &V3,
        bz: &[f64; LOAD_CONE],
    ) -> (f64, V3, V3) {
        let u = contact.d_inv_t(bx);
        let wu = mul3(&w.m, &u);
        (dot3(e, &wu) - bz[0] * contact.a_inv - bz[3], u, wu)
    }
}

impl Shape<P, LOAD_CONE> for Load {
    const COST: f64 = 1.0;
    const NAME: &'static str = "point contacts, load";

    fn count(&self) -> usize {
        self.contacts.len()
    }

    fn b(&self) -> InnerRows {
        self.b
    }

    fn own(&self, v: &InnerRows) -> InnerRows {
        *v
    }

    fn scales(&self) -> (f64, f64) {
        (1.0 + self.b.amax(), 2.0)
    }

    fn residual(
        &self,
        x: &[V3],
        t: f64,
        s: &[[f64; LOAD_CONE]],
        z: &[[f64; LOAD_CONE]],
        y: &InnerRows,
        rx: &mut [V3],
        rz: &mut [[f64; LOAD_CONE]],
    ) -> (InnerRows, f64, f64) {
        let mut ry = -self.b;
        let mut rt = Self::COST;
        let mut gap = 0.0;
        let blocks = self.contacts.iter().zip(x.iter().zip(s.iter())).zip(z);
        for (((contact, (x, s)), z), (rx, rz)) in blocks.zip(rx.iter_mut().zip(rz.iter_mut())) {
            // Gᵀ z: −Dᵀ of the cone's rows, +1 on x_n and −1 on t from the peak's.
            let py = contact.p_times(y);
            let mut r = contact.d_t(&sub(&py, &head(z)));
            r[2] += z[3];
            *rx = r;
            rt -= z[3];
            let dx = contact.d(x);
            contact.pt_add(&dx, &mut ry);
            *rz = [s[0] - dx[0], s[1] - dx[1], s[2] - dx[2], s[3] + x[2] - t];
            gap += dot(s, z);
        }
        (ry, rt, gap)
    }

    fn factor_at_identity(&mut self) -> bool {
        self.w.iter_mut().for_each(|w| *w = Nt::IDENTITY);
        self.factor()
    }

    fn scale(
        &mut self,
        s: &[[f64; LOAD_CONE]],
        z: &[[f64; LOAD_CONE]],
        lambda: &mut [[f64; LOAD_CONE]],
    ) -> Result<(), &'static str> {
        for (w, ((s, z), l)) in self.w.iter_mut().zip(s.iter().zip(z).zip(lambda)) {
            let Some((at, wz)) = Nt::at(s, z) else {
                return Err("left the cones");
            };
            *w = at;
            *l = wz;
        }
        self.factor().then_some(()).ok_or("singular Newton system")
    }

    fn w(&self, i: usize) -> &Nt<LOAD_CONE> {
        &self.w[i]
    }

    /// A contact's variable rows give dz_c = P dy + (dz_p / a) e₀ − u (its cone's rows;
    /// u = D⁻ᵀ bx), its cone's rows dx = −D⁻¹ (W² dz_c + bz_c), and its peak row then
    /// dz_p = (ρ − eᵀ W P dy − dt) / β with ρ = eᵀ W u − bz₀ / a − bz_p. What is left is
    /// [`Load::factor`]'s system with r₁ = Σ Pᵀ (W (W u − e ρ/β) − bz_c) − by and
    /// r₂ = bt + Σ ρ/β.
    fn newton(&self, rhs: &Rhs<P, LOAD_CONE>, out: &mut Step<P, LOAD_CONE>) {
        let chol = self
            .chol
            .as_ref()
            .expect("factored before the Newton solves");
        let mut r1 = -rhs.by;
        let mut r2 = rhs.bshared;
        let blocks = self.contacts.iter().zip(&self.w).zip(&self.peak);
        for (((contact, w), (e, inv_beta)), (bx, bz)) in blocks.zip(rhs.bx.iter().zip(&rhs.bz)) {
            let (rho, _, wu) = Self::rho(contact, w, e, bx, bz);
            let f = rho * inv_beta;
            let v = mul3(
                &w.m,
                &[wu[0] - e[0] * f, wu[1] - e[1] * f, wu[2] - e[2] * f],
            );
            contact.pt_add(&sub(&v, &head(bz)), &mut r1);
            r2 += f;
        }
        out.dy = chol.solve(&(r1 + self.g * (r2 / self.h)));
        let dt = (r2 - self.g.dot(&out.dy)) / self.h;
        out.dshared = dt;
        let blocks = self
            .contacts
            .iter()
            .zip(&self.w)
            .zip(&self.peak)
            .zip(rhs.bx.iter().zip(&rhs.bz));
        let outs = out
            .dx
            .iter_mut()
            .zip(out.dz.iter_mut().zip(out.wdz.iter_mut()));
        for ((((contact, w), (e, inv_beta)), (bx, bz)), (dx, (dz, wdz))) in blocks.zip(outs) {
            let (rho, u, _) = Self::rho(contact, w, e, bx, bz);
            let py = contact.p_times(&out.dy);
            let dzp = (rho - dot3(e, &mul3(&w.m, &py)) - dt) * inv_beta;
            let dzc = [
                py[0] + dzp * contact.a_inv - u[0],
                py[1] - u[1],
                py[2] - u[2],
            ];
            let wdzc = mul3(&w.m, &dzc);
            let w2dz = mul3(&w.m, &wdzc);
            *dx = contact.d_inv(&[-w2dz[0] - bz[0], -w2dz[1] - bz[1], -w2dz[2] - bz[2]]);
            *dz = [dzc[0], dzc[1], dzc[2], dzp];
            *wdz = [wdzc[0], wdzc[1], wdzc[2], w.lp[3] * dzp];
        }
    }

    fn newton_residual(
        &self,
        rhs: &Rhs<P, LOAD_CONE>,
        step: &Step<P, LOAD_CONE>,
        res: &mut Rhs<P, LOAD_CONE>,
    ) {
        res.by = rhs.by;
        res.bshared = rhs.bshared;
        for (i, (contact, w)) in self.contacts.iter().zip(&self.w).enumerate() {
            let dz = &step.dz[i];
            let py = contact.p_times(&step.dy);
            // Aᵀ dy + Gᵀ dz = Dᵀ (P dy − dz_c) + dz_p on x_n; −Σ dz_p on t.
            let mut lhs = contact.d_t(&sub(&py, &head(dz)));
            lhs[2] += dz[3];
            res.bx[i] = sub(&rhs.bx[i], &lhs);
            res.bshared += dz[3];
            // A dx = Pᵀ D dx.
            let dx = &step.dx[i];
            let ddx = contact.d(dx);
            contact.pt_add(&ddx.map(|v| -v), &mut res.by);
            // G dx − W² dz: −D dx − W² dz_c on the cone; dx_n − dt − ω² dz_p under the peak.
            let w2dz = mul3(&w.m, &mul3(&w.m, &head(dz)));
            let omega = w.lp[3];
            let bz = &rhs.bz[i];
            res.bz[i] = [
                bz[0] - (-ddx[0] - w2dz[0]),
                bz[1] - (-ddx[1] - w2dz[1]),
                bz[2] - (-ddx[2] - w2dz[2]),
                bz[3] - (dx[2] - step.dshared - omega * (omega * dz[3])),
            ];
        }
    }

    /// The peak raised until every row under it is at least 1 deep (those rows then hold
    /// exactly), by the least power of two that does it; cones still outside are pushed in.
    fn shift(&self, s: &mut [[f64; LOAD_CONE]], t: &mut f64) -> Result<(), &'static str> {
        let needed = s.iter().fold(0.0_f64, |m, u| nan_max(m, 1.0 - u[3]));
        if !needed.is_finite() {
            return Err("no finite start");
        }
        let raise = power_of_two_above(needed);
        *t += raise;
        s.iter_mut().for_each(|u| u[3] += raise);
        let out = s
            .iter()
            .map(|u| (u[1] * u[1] + u[2] * u[2]).sqrt() - u[0])
            .fold(f64::NEG_INFINITY, nan_max);
        if !out.is_finite() {
            return Err("no finite start");
        }
        if out >= 0.0 {
            s.iter_mut().for_each(|u| u[0] += 1.0 + out);
        }
        Ok(())
    }
}

thread_local! {
    static MARGIN: std::cell::RefCell<(Margin, Vectors<MARGIN_ROWS, MARGIN_CONE>)> =
        std::cell::RefCell::default();
    static LOAD: std::cell::RefCell<(Load, Vectors<P, LOAD_CONE>)> =
        std::cell::RefCell::default();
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
    let run = |(work, vectors): &mut (Margin, Vectors<MARGIN_ROWS, MARGIN_CONE>)| {
        work.load(map, rank, slack)?;
        Some(solve(work, vectors, settings))
    };
    MARGIN.with(|cell| match cell.try_borrow_mut() {
        Ok(mut both) => run(&mut both),
        Err(_) => run(&mut Default::default()),
    })
}

/// Solve `loads::load_program(map, rank, unit, no limits, _, DEDICATED)` for the unit load
/// `unit` (intrinsic); `None` when the grasp is not this solver's shape, or `unit` is off
/// G_c's range (the parent's program says so), a [`Failure`] when it does not converge
/// (as on a load that cannot be held: there is no infeasibility detection).
pub fn load(
    map: &GraspMap,
    rank: &Rank,
    unit: &[f64],
    settings: &SolverSettings,
) -> Option<Result<Solution, Failure>> {
    if !settings.dedicated {
        return None;
    }
    let run = |(work, vectors): &mut (Load, Vectors<P, LOAD_CONE>)| {
        work.load(map, rank, unit)?;
        Some(solve(work, vectors, settings))
    };
    LOAD.with(|cell| match cell.try_borrow_mut() {
        Ok(mut both) => run(&mut both),
        Err(_) => run(&mut Default::default()),
    })
}

/// The iterate kept when the iterations stall: its worst measure, the shared variable, y
/// and its iteration (x and z are kept in [`Vectors`]).
#[derive(Debug, Clone, Copy)]
struct Best<const E: usize> {
    merit: f64,
    shared: f64,
    y: SVector<f64, E>,
    at: u32,
}

/// The parent's iterations ([`super::solve`]'s loop, which explains each step), on a shape.
fn solve<const E: usize, const R: usize, S: Shape<E, R>>(
    work: &mut S,
    vectors: &mut Vectors<E, R>,
    settings: &SolverSettings,
) -> Result<Solution, Failure> {
    let fail = |status: &str, iterations| Failure {
        status: format!("dedicated solver ({}): {status}", S::NAME),
        iterations,
    };
    let k = work.count();
    let tol = 0.1 * settings.tolerance;
    // (Each non-negative row is a cone of degree 1.)
    let degree = (k * (R - 2)) as f64;
    let b = work.b();

    // Start as the parent does: least squares at W = I, moved along the shared variable
    // into the cones (a strictly feasible point where the program has one on that line),
    // the dual pushed into the cones.
    if !work.factor_at_identity() {
        return Err(fail("singular at the start", 0));
    }
    let Vectors {
        step,
        affine,
        spare,
        res,
        rhs,
        x,
        cone,
    } = vectors;
    for u in [&mut *step, affine, spare] {
        u.fit(k);
    }
    res.fit(k);
    rhs.fit(k);
    x.iter_mut().for_each(|v| fit(v, k));
    cone.iter_mut().for_each(|v| fit(v, k));
    let [x, rx, best_x] = x;
    let [s, z, rz, lambda, sds_a, dc, ds, sds, next_s, next_z, best_z] = cone;
    rhs.by = b;
    work.solve(rhs, true, step, spare, res);
    x.copy_from_slice(&step.dx);
    let mut shared = step.dshared;
    for (s, dz) in s.iter_mut().zip(&step.dz) {
        *s = dz.map(|v| -v);
    }
    if let Err(why) = work.shift(s, &mut shared) {
        return Err(fail(why, 0));
    }
    rhs.by = SVector::zeros();
    rhs.bshared = -S::COST;
    work.newton(rhs, step);
    let mut y = step.dy;
    z.copy_from_slice(&step.dz);
    let out = z.iter().map(outside).fold(f64::NEG_INFINITY, f64::max);
    if out >= 0.0 {
        for u in z.iter_mut() {
            u[0] += 1.0 + out;
            u[3..].iter_mut().for_each(|v| *v += 1.0 + out);
        }
    }

    let (scale_p, scale_d) = work.scales();
    let mut best: Option<Best<E>> = None;
    let finish = |work: &S, x: &[V3], shared: f64, y: &SVector<f64, E>, z: &[[f64; R]], it| {
        let mut xs = Vec::with_capacity(3 * k + 1);
        xs.extend_from_slice(x.as_flattened());
        xs.push(shared);
        // The program's own rows' duals (the margin's: y = H ỹ), then each contact's cone,
        // then each non-negative row over the contacts (the programs' row order).
        let mut all = Vec::with_capacity(E + R * k);
        all.extend_from_slice(work.own(y).as_slice());
        all.extend(z.iter().flat_map(head));
        for r in 3..R {
            all.extend(z.iter().map(|u| u[r]));
        }
        Solution {
            status: Status::Solved,
            x: xs,
            z: all,
            iterations: it,
        }
    };
    macro_rules! give_up {
        ($why:expr, $it:expr) => {
            match best {
                Some(b) if b.merit <= settings.tolerance => {
                    Ok(finish(work, best_x, b.shared, &b.y, best_z, b.at))
                }
                _ => Err(fail($why, $it)),
            }
        };
    }
    let cap = MAX_ITER.min(settings.max_iter);
    for it in 0..cap {
        // Residuals: rx = c + Aᵀy + Gᵀz, ry = A x − b, rz = G x + s (h = 0).
        let (ry, rshared, gap) = work.residual(x, shared, s, z, &y, rx, rz);
        let pcost = S::COST * shared;
        let dcost = -b.dot(&y);
        // (ry of the program's own rows, as the parent measures it.)
        let own_ry = work.own(&ry);
        let pres = own_ry.iter().fold(norm_inf(rz), |m, v| nan_max(m, v.abs())) / scale_p;
        let dres = nan_max(norm_inf(rx), rshared.abs()) / scale_d;
        let gap_abs = (pcost - dcost).abs().max(gap);
        let rel_gap = gap_abs / (1.0 + pcost.abs().min(dcost.abs()));
        let own = gap_abs / pcost.abs().max(dcost.abs());
        if !(pres.is_finite() && dres.is_finite() && rel_gap.is_finite()) {
            return give_up!("lost its way (a non-finite iterate)", it);
        }
        if pres <= tol && dres <= tol && (gap_abs <= 0.01 * tol || own <= tol) {
            return Ok(finish(work, x, shared, &y, z, it));
        }
        let merit = pres.max(dres).max(rel_gap);
        match &mut best {
            _ if merit > settings.tolerance => {}
            Some(b) if merit >= b.merit => {}
            _ => {
                best = Some(Best {
                    merit,
                    shared,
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
        let size = nan_max(
            nan_max(norm_inf(x), norm_inf(z)),
            y.amax().max(shared.abs()),
        );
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
        rhs.bshared = -rshared;
        rhs.by = -ry;
        for (b, (r, s)) in rhs.bz.iter_mut().zip(rz.iter().zip(s.iter())) {
            *b = sub(s, r);
        }
        work.newton(rhs, affine);
        for (o, (l, w)) in sds_a.iter_mut().zip(lambda.iter().zip(&affine.wdz)) {
            *o = std::array::from_fn(|r| -l[r] - w[r]);
        }
        let alpha_a = max_step(lambda, sds_a, &affine.wdz, 1.0);
        let affine_gap: f64 = (lambda.iter().zip(sds_a.iter()))
            .zip(&affine.wdz)
            .map(|((l, ds), dz)| dot(&axpy(l, alpha_a, ds), &axpy(l, alpha_a, dz)))
            .sum();
        let centring = (affine_gap / gap).clamp(0.0, 1.0).powi(3);

        // Corrector: λ∘λ + (W⁻¹ds)∘(W dz) − σμe, all over λ; bz = −rz − W dc.
        let target = centring * mu;
        let blocks = lambda.iter().zip(sds_a.iter().zip(&affine.wdz));
        let outs = dc.iter_mut().zip(rhs.bz.iter_mut().zip(rz.iter()));
        for (i, ((l, (a, b)), (dc, (bz, r)))) in blocks.zip(outs).enumerate() {
            let (ll, cross) = (jordan(l, l), jordan(a, b));
            let mut rc: [f64; R] = std::array::from_fn(|r| -ll[r] - cross[r]);
            rc[0] += target;
            rc[3..].iter_mut().for_each(|v| *v += target);
            *dc = jordan_solve(l, &rc);
            let wdc = work.w(i).apply(dc);
            *bz = std::array::from_fn(|j| -r[j] - wdc[j]);
        }
        let refine = rel_gap < 1e-4;
        work.solve(rhs, refine, step, spare, res);
        for (i, (o, ds)) in sds.iter_mut().zip(ds.iter_mut()).enumerate() {
            *o = sub(&dc[i], &step.wdz[i]);
            *ds = work.w(i).apply(o);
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
                sz += dot(ns, nz);
                least = least.min(least_det(ns, nz));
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
        shared += alpha * step.dshared;
        y += step.dy * alpha;
    }
    give_up!("did not converge", cap)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closure::margin_program;
    use crate::grasp_map::rank;
    use crate::loads::load_program;
    use crate::program::DEDICATED;
    use crate::settings::Settings;
    use clarabel::solver::SupportedConeT;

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

    /// A unit load of FOUR (intrinsic): weight and a twist.
    fn unit_load(map: &GraspMap) -> Vec<f64> {
        let w = map.intrinsic_wrench(&[0.1, -0.2, -9.81, 0.3, 0.05, -0.2], None);
        let n = w.norm();
        w.iter().map(|v| v / n).collect()
    }

    /// Dense rows of a program's A (clarabel's A x + s = b).
    fn dense(prog: &crate::socp::Program) -> Vec<Vec<f64>> {
        let parts = prog.parts();
        let mut a = vec![vec![0.0; parts.n]; parts.b.len()];
        for (j, col) in parts.cols.iter().enumerate() {
            for &(row, v) in col {
                a[row][j] += v;
            }
        }
        a
    }

    /// A contact's columns of the equality rows, A_i = Pᵀ D (column j is Pᵀ (D e_j)).
    fn columns<const E: usize>(contact: &Contact<E>) -> [SVector<f64, E>; 3] {
        std::array::from_fn(|j| {
            let mut ej = [0.0; 3];
            ej[j] = 1.0;
            let mut col = SVector::zeros();
            contact.pt_add(&contact.d(&ej), &mut col);
            col
        })
    }

    /// The data this module builds is the margin program's, row by row: each contact's
    /// P = D⁻ᵀ Aᵀ (of the turned rows H A) and D, and σ's coefficients, against
    /// `margin_program`'s sparse rows.
    #[test]
    fn its_program_is_the_margin_program() {
        let (map, r) = grasp(FOUR);
        let slack = 0.4;
        let mut work = Margin::default();
        work.load(&map, &r, slack).expect("its shape");
        let (prog, got_slack) = margin_program(&map, &r, 2.5, DEDICATED);
        assert_eq!(got_slack, slack);
        let parts = prog.parts();
        let m = map.columns();
        let a = dense(&prog);
        assert_eq!(a.len(), MARGIN_ROWS + 3 * map.models.len());
        for (i, contact) in work.contacts.iter().enumerate() {
            for (j, col) in columns(contact).iter().enumerate() {
                // (Its rows are the program's turned by H, an involution: own() undoes it.)
                let col = work.own(col);
                for e in 0..MARGIN_ROWS {
                    let want = a[e][3 * i + j];
                    assert!((col[e] - want).abs() < 1e-15, "A[{e}][{}]", 3 * i + j);
                }
            }
            // Cone rows: z = b − A x = D x − c σ e₀.
            for row in 0..3 {
                let r = MARGIN_ROWS + 3 * i + row;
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
        assert_eq!(parts.q[m], Margin::COST);
        assert_eq!(parts.b[MARGIN_ROWS - 1], 1.0);
        let b = work.own(&work.b());
        for e in 0..MARGIN_ROWS {
            assert!((b[e] - parts.b[e]).abs() < 1e-15);
        }
    }

    /// Likewise the load program's rows: the balance rows and their right-hand side, each
    /// contact's cone, and the rows under the peak (after all the cones, in contact order).
    #[test]
    fn its_program_is_the_load_program() {
        let (map, r) = grasp(FOUR);
        let unit = unit_load(&map);
        let mut work = Load::default();
        work.load(&map, &r, &unit).expect("its shape");
        let k = map.models.len();
        let limits = vec![None; k];
        let (_, prog) = load_program(&map, &r, &unit, &limits, 3.0, DEDICATED).unwrap();
        let parts = prog.parts();
        let m = map.columns();
        let a = dense(&prog);
        assert_eq!(a.len(), P + 4 * k);
        use SupportedConeT::*;
        assert!(matches!(
            parts.cones,
            [ZeroConeT(6), SecondOrderConeT(3), .., NonnegativeConeT(n)] if *n == k
        ));
        for (i, contact) in work.contacts.iter().enumerate() {
            for (j, col) in columns(contact).iter().enumerate() {
                for e in 0..P {
                    assert!((col[e] - a[e][3 * i + j]).abs() < 1e-15);
                }
            }
            for row in 0..3 {
                let r = P + 3 * i + row;
                for j in 0..3 {
                    let mut ej = [0.0; 3];
                    ej[j] = 1.0;
                    assert!((contact.d(&ej)[row] + a[r][3 * i + j]).abs() < 1e-15);
                }
                assert_eq!(a[r][m], 0.0);
            }
            // t − x_n ≥ 0: b − A x with A's row (x_n: 1, t: −1).
            let r = P + 3 * k + i;
            for (j, &got) in a[r][..m].iter().enumerate() {
                let want = if j == 3 * i + 2 { 1.0 } else { 0.0 };
                assert_eq!(got, want, "peak row {i}, column {j}");
            }
            assert_eq!(a[r][m], -1.0);
        }
        assert_eq!(parts.q[m], Load::COST);
        for e in 0..P {
            assert!((work.b[e] - parts.b[e]).abs() < 1e-15);
        }
        assert!(parts.b[P..].iter().all(|&v| v == 0.0));
    }

    /// The KKT conditions of a program's own rows at a solution, to `tol`: A x = b on the
    /// equality rows, b − A x and z in each cone, q + Aᵀz = 0, and no gap.
    fn assert_kkt(prog: &crate::socp::Program, sol: &Solution, tol: f64) {
        let parts = prog.parts();
        let rows = parts.b.len();
        assert_eq!(sol.z.len(), rows);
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
        let mut start = 0;
        for cone in parts.cones {
            use SupportedConeT::*;
            let (dim, soc) = match *cone {
                ZeroConeT(d) => {
                    let rows = start..start + d;
                    for (r, (a, b)) in ax[rows.clone()].iter().zip(&parts.b[rows]).enumerate() {
                        assert!((a - b).abs() <= tol, "row {}", start + r);
                    }
                    start += d;
                    continue;
                }
                NonnegativeConeT(d) => (d, false),
                SecondOrderConeT(d) => (d, true),
                _ => unreachable!("the programs' cones"),
            };
            let slack: Vec<f64> = (start..start + dim).map(|r| parts.b[r] - ax[r]).collect();
            let z = &sol.z[start..start + dim];
            for u in [&slack[..], z] {
                if soc {
                    let tail = u[1..].iter().map(|v| v * v).sum::<f64>().sqrt();
                    assert!(u[0] - tail >= -tol, "{u:?}");
                } else {
                    assert!(u.iter().all(|&v| v >= -tol), "{u:?}");
                }
            }
            start += dim;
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

    /// Likewise the load program, for loads in several directions.
    #[test]
    fn it_solves_the_load_program() {
        let (map, r) = grasp(FOUR);
        let settings = SolverSettings::default();
        let k = map.models.len();
        let m = map.columns();
        for w in [
            [0.1, -0.2, -9.81, 0.3, 0.05, -0.2],
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            [-3.0, 2.0, 1.0, -0.5, 0.5, 0.1],
        ] {
            let w = map.intrinsic_wrench(&w, None);
            let unit: Vec<f64> = (&w / w.norm()).iter().copied().collect();
            let ours = load(&map, &r, &unit, &settings).unwrap().unwrap();
            let (_, prog) = load_program(&map, &r, &unit, &vec![None; k], 1.0, DEDICATED).unwrap();
            assert_kkt(&prog, &ours, 1e-9);
            let theirs = super::super::solve(&prog, &settings).unwrap();
            let (t, want) = (ours.x[m], theirs.x[m]);
            assert!((t - want).abs() < 1e-9 * want, "{t} {want}");
        }
    }

    /// Each shape's reduced solve is the Newton system's solution: at random points inside
    /// the cones and random right-hand sides, the whole system's residual is at rounding.
    #[test]
    fn the_newton_systems_are_solved() {
        let mut seed = 11u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let (map, r) = grasp(FOUR);
        let k = map.models.len();
        fn check<const E: usize, const R: usize, S: Shape<E, R>>(
            work: &mut S,
            k: usize,
            next: &mut impl FnMut() -> f64,
        ) {
            let mut point = || -> [f64; R] {
                let mut u: [f64; R] = std::array::from_fn(|_| next());
                u[0] = (u[1] * u[1] + u[2] * u[2]).sqrt() + 0.05 + next().abs();
                for v in u.iter_mut().skip(3) {
                    *v = 0.05 + v.abs();
                }
                u
            };
            let s: Vec<[f64; R]> = (0..k).map(|_| point()).collect();
            let z: Vec<[f64; R]> = (0..k).map(|_| point()).collect();
            let mut lambda = vec![[0.0; R]; k];
            work.scale(&s, &z, &mut lambda).unwrap();
            let mut rhs = Rhs::<E, R>::default();
            rhs.fit(k);
            rhs.bx
                .iter_mut()
                .for_each(|v| *v = std::array::from_fn(|_| next()));
            rhs.bz
                .iter_mut()
                .for_each(|v| *v = std::array::from_fn(|_| next()));
            rhs.by = SVector::from_fn(|_, _| next());
            rhs.bshared = next();
            let (mut step, mut res) = (Step::<E, R>::default(), Rhs::<E, R>::default());
            step.fit(k);
            res.fit(k);
            work.newton(&rhs, &mut step);
            work.newton_residual(&rhs, &step, &mut res);
            let worst = norm_inf(&res.bx)
                .max(norm_inf(&res.bz))
                .max(res.by.amax())
                .max(res.bshared.abs());
            assert!(worst < 1e-12, "residual {worst:e}");
            // W dz is what it says.
            for i in 0..k {
                let want = work.w(i).apply(&step.dz[i]);
                for (a, b) in want.iter().zip(&step.wdz[i]) {
                    assert!((a - b).abs() < 1e-12);
                }
            }
        }
        for _ in 0..50 {
            let mut margin = Margin::default();
            margin.load(&map, &r, 0.5).unwrap();
            check(&mut margin, k, &mut next);
            let mut load = Load::default();
            load.load(&map, &r, &unit_load(&map)).unwrap();
            check(&mut load, k, &mut next);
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
            // A non-negative row after the cone: its own ratio where it binds first.
            let (p, dp) = (0.01 + next().abs(), next());
            let with = max_step(
                &[[u[0], u[1], u[2], p]],
                &[[du[0], du[1], du[2], dp]],
                &[[dv[0], dv[1], dv[2], 0.0]],
                f64::INFINITY,
            );
            let row = if dp < 0.0 { -p / dp } else { f64::INFINITY };
            assert_eq!(with, ours.min(row));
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
        assert!(load(&map, &r, &unit_load(&map), &settings).is_none());
        // Two contacts: rank 5.
        let two: String = FOUR
            .split("[[contact]]")
            .take(3)
            .collect::<Vec<_>>()
            .join("[[contact]]");
        let (map, r) = grasp(&two);
        assert!(r.rank < 6 && margin(&map, &r, 1.0, &settings).is_none());
        assert!(load(&map, &r, &unit_load(&map), &settings).is_none());
        // Off: neither.
        let (map, r) = grasp(FOUR);
        let off = SolverSettings {
            dedicated: false,
            ..SolverSettings::default()
        };
        assert!(margin(&map, &r, 1.0, &off).is_none());
        assert!(load(&map, &r, &unit_load(&map), &off).is_none());
    }
}
