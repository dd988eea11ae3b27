//! The dedicated solver for the margin program (theory §4) and the load program (theory §6):
//! a primal–dual interior-point method with Nesterov–Todd scaling and Mehrotra's
//! predictor–corrector, written for their shape.
//!
//! Both programs have a handful of equality rows (the balance, and the normalisation) however
//! many contacts there are, every cone row touches one contact's force entries and one shared
//! variable (the margin s, or the peak normal force t), and the contacts touch nothing else.
//! So the Newton system, after the cone rows are eliminated, is an arrow: a block of at most
//! 4 × 4 per contact, bordered by the shared variable's row and column. It is solved in
//! scaled coordinates (the rows W⁻¹G, never W⁻²), each contact's block by its own Cholesky
//! factor, the border by its Schur complement, and the equality rows by their
//! (r + 1) × (r + 1) Schur complement; then refined against the unreduced system.
//!
//! Nothing here decides a verdict. A program it cannot solve to its tolerance (an infeasible
//! load, a structure it does not know) is a [`Failure`], and the caller falls back to
//! clarabel; what it does solve is checked by the caller like any other solution.

use nalgebra::{DMatrix, DVector};

use crate::settings::SolverSettings;
use crate::socp::{Failure, Program, Solution, Status};

/// The largest number of force entries one contact has (a soft finger's four).
const BLOCK: usize = 4;

/// Iterations before giving up (the programs converge in 10–30).
const MAX_ITER: u32 = 80;

/// A cone of the program, over a run of consecutive cone rows.
#[derive(Debug, Clone, Copy)]
struct Cone {
    /// First cone row.
    start: usize,
    /// 1 for a non-negative row, the dimension for a second-order cone.
    dim: usize,
    soc: bool,
}

/// The program in the solver's terms: minimise cᵀx subject to A x = b and G x + s = h with
/// s in the cones, where x's last entry is the shared variable.
#[derive(Debug, Clone)]
struct Problem {
    n: usize,
    c: Vec<f64>,
    /// Equality rows, dense, row-major (n_eq × n).
    a: Vec<f64>,
    b: Vec<f64>,
    /// Program row of each equality row, then of each cone row.
    eq_rows: Vec<usize>,
    cone_rows: Vec<usize>,
    /// Cone rows: coefficients on the row's group's local variables, then the shared one.
    g: Vec<[f64; BLOCK + 1]>,
    /// Group of each cone row.
    row_group: Vec<usize>,
    h: Vec<f64>,
    cones: Vec<Cone>,
    /// Each group's variables (a contact's force entries) from slot 0, unused slots
    /// `usize::MAX`, and its cones.
    groups: Vec<[usize; BLOCK]>,
    group_cones: Vec<Vec<usize>>,
    /// G_g⁻¹ for a group with as many cone rows as entries (its rows in cone order).
    inverse: Vec<Option<DMatrix<f64>>>,
}

impl Problem {
    fn n_eq(&self) -> usize {
        self.b.len()
    }

    fn shared(&self) -> usize {
        self.n - 1
    }

    /// Read a program's rows; `None` if its structure is not the arrow this solver needs.
    fn new(prog: &Program) -> Option<Problem> {
        use clarabel::solver::SupportedConeT::*;
        let (n, q, cols, b, cones) = prog.parts();
        if n < 2 {
            return None;
        }
        let shared = n - 1;
        // Each program row's kind: equality, or the index of its cone row.
        let mut eq_rows = Vec::new();
        let mut cone_rows = Vec::new();
        let mut my_cones = Vec::new();
        let mut row = 0;
        for cone in cones {
            match *cone {
                ZeroConeT(d) => {
                    eq_rows.extend(row..row + d);
                    row += d;
                }
                NonnegativeConeT(d) => {
                    for r in row..row + d {
                        my_cones.push(Cone {
                            start: cone_rows.len(),
                            dim: 1,
                            soc: false,
                        });
                        cone_rows.push(r);
                    }
                    row += d;
                }
                SecondOrderConeT(d) => {
                    if d < 2 {
                        return None;
                    }
                    my_cones.push(Cone {
                        start: cone_rows.len(),
                        dim: d,
                        soc: true,
                    });
                    cone_rows.extend(row..row + d);
                    row += d;
                }
                _ => return None,
            }
        }
        if row != b.len() || eq_rows.is_empty() {
            return None;
        }
        // Where each program row went.
        const NONE: usize = usize::MAX;
        let mut eq_of = vec![NONE; b.len()];
        let mut cone_of = vec![NONE; b.len()];
        for (i, &r) in eq_rows.iter().enumerate() {
            eq_of[r] = i;
        }
        for (i, &r) in cone_rows.iter().enumerate() {
            cone_of[r] = i;
        }
        let n_eq = eq_rows.len();
        let mut a = vec![0.0; n_eq * n];
        // Sparse cone rows: (column, value).
        let mut sparse: Vec<Vec<(usize, f64)>> = vec![Vec::new(); cone_rows.len()];
        for (j, col) in cols.iter().enumerate() {
            for &(r, v) in col {
                if eq_of[r] != NONE {
                    a[eq_of[r] * n + j] = v;
                } else if v != 0.0 {
                    sparse[cone_of[r]].push((j, v));
                }
            }
        }
        // Groups: the variables a cone's rows touch, the shared one aside. Cones that share a
        // variable share a group.
        let mut slot = vec![(NONE, NONE); shared];
        let mut groups: Vec<[usize; BLOCK]> = Vec::new();
        let mut cone_group = Vec::with_capacity(my_cones.len());
        for cone in &my_cones {
            let rows = &sparse[cone.start..cone.start + cone.dim];
            let vars = rows
                .iter()
                .flatten()
                .map(|&(j, _)| j)
                .filter(|&j| j != shared);
            let mut group = NONE;
            for j in vars {
                match (slot[j].0, group) {
                    (NONE, NONE) => {
                        group = groups.len();
                        groups.push([NONE; BLOCK]);
                        add(&mut groups[group], &mut slot, j, group)?;
                    }
                    (NONE, g) => add(&mut groups[g], &mut slot, j, g)?,
                    (g, NONE) => group = g,
                    (g, h) if g == h => {}
                    // Two contacts tied together by one cone: not this solver's shape.
                    _ => return None,
                }
            }
            if group == NONE {
                // Only the shared variable: a bound on it; give it a group of its own.
                group = groups.len();
                groups.push([NONE; BLOCK]);
            }
            cone_group.push(group);
        }
        // Every variable but the shared one must be in some cone (or its block is singular).
        if slot.iter().any(|&(g, _)| g == NONE) {
            return None;
        }
        let mut g = vec![[0.0; BLOCK + 1]; cone_rows.len()];
        let mut row_group = vec![0; cone_rows.len()];
        for (k, cone) in my_cones.iter().enumerate() {
            for r in cone.start..cone.start + cone.dim {
                row_group[r] = cone_group[k];
                for &(j, v) in &sparse[r] {
                    if j == shared {
                        g[r][BLOCK] += v;
                    } else {
                        g[r][slot[j].1] += v;
                    }
                }
            }
        }
        let mut group_cones = vec![Vec::new(); groups.len()];
        for (k, &g) in cone_group.iter().enumerate() {
            group_cones[g].push(k);
        }
        let inverse = group_cones
            .iter()
            .zip(&groups)
            .map(|(cs, vars)| {
                let nv = vars.iter().take_while(|&&j| j != NONE).count();
                let rows: Vec<usize> = cs
                    .iter()
                    .flat_map(|&c| my_cones[c].start..my_cones[c].start + my_cones[c].dim)
                    .collect();
                if rows.len() != nv {
                    return None;
                }
                DMatrix::from_fn(nv, nv, |i, v| g[rows[i]][v]).try_inverse()
            })
            .collect();
        let h = cone_rows.iter().map(|&r| b[r]).collect();
        let b_eq = eq_rows.iter().map(|&r| b[r]).collect();
        Some(Problem {
            n,
            c: q.to_vec(),
            a,
            b: b_eq,
            eq_rows,
            cone_rows,
            g,
            row_group,
            h,
            cones: my_cones,
            groups,
            group_cones,
            inverse,
        })
    }

    /// G x.
    fn g_times(&self, x: &[f64], out: &mut [f64]) {
        let shared = x[self.shared()];
        for (r, row) in self.g.iter().enumerate() {
            let vars = &self.groups[self.row_group[r]];
            let mut v = row[BLOCK] * shared;
            for (k, &j) in vars.iter().enumerate() {
                if j != usize::MAX {
                    v += row[k] * x[j];
                }
            }
            out[r] = v;
        }
    }

    /// out += Gᵀ z (with rows `g`, the problem's own or scaled ones).
    fn gt_times_add(&self, g: &[[f64; BLOCK + 1]], z: &[f64], out: &mut [f64]) {
        let shared = self.shared();
        for (r, row) in g.iter().enumerate() {
            let vars = &self.groups[self.row_group[r]];
            out[shared] += row[BLOCK] * z[r];
            for (k, &j) in vars.iter().enumerate() {
                if j != usize::MAX {
                    out[j] += row[k] * z[r];
                }
            }
        }
    }

    fn a_times(&self, x: &[f64]) -> Vec<f64> {
        self.a.chunks_exact(self.n).map(|row| dot(row, x)).collect()
    }

    fn at_times_add(&self, y: &[f64], out: &mut [f64]) {
        for (row, &v) in self.a.chunks_exact(self.n).zip(y) {
            for (o, a) in out.iter_mut().zip(row) {
                *o += a * v;
            }
        }
    }
}

fn add(group: &mut [usize; BLOCK], slot: &mut [(usize, usize)], j: usize, g: usize) -> Option<()> {
    let k = group.iter().position(|&v| v == usize::MAX)?;
    group[k] = j;
    slot[j] = (g, k);
    Some(())
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm_inf(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

/// The Nesterov–Todd scaling of one cone at a pair (s, z) of interior points: W z = W⁻¹ s.
/// A non-negative row keeps w = √(s/z); a second-order cone keeps η and the unit
/// hyperbolic vector w̄ (w̄ᵀJw̄ = 1), and W = η [w̄₀ w̄₁ᵀ; w̄₁ I + w̄₁w̄₁ᵀ/(1 + w̄₀)].
#[derive(Debug, Clone, Default)]
struct Scaling {
    /// Per cone: η (non-negative rows: w).
    eta: Vec<f64>,
    /// w̄ of the second-order cones, over their rows (unused for non-negative rows).
    wbar: Vec<f64>,
}

/// sᵀJs = s₀² − ‖s₁‖², as (s₀ − ‖s₁‖)(s₀ + ‖s₁‖) so that points near the boundary keep
/// their digits.
fn soc_det(s: &[f64]) -> f64 {
    let t = norm2(&s[1..]);
    (s[0] - t) * (s[0] + t)
}

fn norm2(v: &[f64]) -> f64 {
    // The cones are tiny: no overflow worry at the programs' scale.
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

impl Scaling {
    fn new(cones: &[Cone], s: &[f64], z: &[f64]) -> Option<Scaling> {
        let mut eta = Vec::with_capacity(cones.len());
        let mut wbar = vec![0.0; s.len()];
        for cone in cones {
            let r = cone.start..cone.start + cone.dim;
            let (s, z) = (&s[r.clone()], &z[r.clone()]);
            if !cone.soc {
                if !(s[0] > 0.0 && z[0] > 0.0) {
                    return None;
                }
                eta.push((s[0] / z[0]).sqrt());
                continue;
            }
            let (ds, dz) = (soc_det(s), soc_det(z));
            if !(ds > 0.0 && dz > 0.0 && s[0] > 0.0 && z[0] > 0.0) {
                return None;
            }
            let (ns, nz) = (ds.sqrt(), dz.sqrt());
            let sz: f64 = s.iter().zip(z).map(|(a, b)| a * b).sum::<f64>() / (ns * nz);
            let gamma = ((1.0 + sz) / 2.0).sqrt();
            let w = &mut wbar[r];
            w[0] = (s[0] / ns + z[0] / nz) / (2.0 * gamma);
            for k in 1..cone.dim {
                w[k] = (s[k] / ns - z[k] / nz) / (2.0 * gamma);
            }
            eta.push((ds / dz).sqrt().sqrt());
        }
        Some(Scaling { eta, wbar })
    }

    /// v ← W v (`inverse`: W⁻¹ v), cone by cone.
    fn apply(&self, cones: &[Cone], v: &mut [f64], inverse: bool) {
        for (k, cone) in cones.iter().enumerate() {
            let r = cone.start..cone.start + cone.dim;
            if cone.soc {
                soc_apply(self.eta[k], &self.wbar[r.clone()], &mut v[r], inverse);
            } else {
                let v = &mut v[cone.start];
                *v = if inverse {
                    *v / self.eta[k]
                } else {
                    *v * self.eta[k]
                };
            }
        }
    }
}

/// v ← W v (or W⁻¹ v) for one second-order cone's scaling η, w̄.
fn soc_apply(eta: f64, w: &[f64], v: &mut [f64], inverse: bool) {
    let w1v1: f64 = w[1..].iter().zip(&v[1..]).map(|(a, b)| a * b).sum();
    let (sign, scale) = if inverse {
        (-1.0, 1.0 / eta)
    } else {
        (1.0, eta)
    };
    let v0 = v[0];
    let head = w[0] * v0 + sign * w1v1;
    let t = sign * v0 + w1v1 / (1.0 + w[0]);
    for k in 1..v.len() {
        v[k] = scale * (v[k] + t * w[k]);
    }
    v[0] = scale * head;
}

/// u ∘ v, the Jordan product, cone by cone.
fn jordan(cones: &[Cone], u: &[f64], v: &[f64], out: &mut [f64]) {
    for cone in cones {
        let r = cone.start..cone.start + cone.dim;
        let (u, v) = (&u[r.clone()], &v[r.clone()]);
        let out = &mut out[r];
        if !cone.soc {
            out[0] = u[0] * v[0];
            continue;
        }
        out[0] = dot(u, v);
        for k in 1..cone.dim {
            out[k] = u[0] * v[k] + v[0] * u[k];
        }
    }
}

/// x with λ ∘ x = r, cone by cone.
fn jordan_solve(cones: &[Cone], lambda: &[f64], r: &[f64], out: &mut [f64]) {
    for cone in cones {
        let rg = cone.start..cone.start + cone.dim;
        let (l, r) = (&lambda[rg.clone()], &r[rg.clone()]);
        let out = &mut out[rg];
        if !cone.soc {
            out[0] = r[0] / l[0];
            continue;
        }
        let det = soc_det(l);
        let l1r1: f64 = l[1..].iter().zip(&r[1..]).map(|(a, b)| a * b).sum();
        let x0 = (l[0] * r[0] - l1r1) / det;
        out[0] = x0;
        for k in 1..cone.dim {
            out[k] = (r[k] - x0 * l[k]) / l[0];
        }
    }
}

/// The largest α ≤ `cap` with u + α du in every cone.
fn max_step(cones: &[Cone], u: &[f64], du: &[f64], cap: f64) -> f64 {
    let mut alpha = cap;
    for cone in cones {
        let r = cone.start..cone.start + cone.dim;
        let (u, du) = (&u[r.clone()], &du[r]);
        if !cone.soc {
            if du[0] < 0.0 {
                alpha = alpha.min(-u[0] / du[0]);
            }
            continue;
        }
        // (u₀ + α du₀)² − ‖u₁ + α du₁‖² ≥ 0 and u₀ + α du₀ ≥ 0.
        if du[0] < 0.0 {
            alpha = alpha.min(-u[0] / du[0]);
        }
        let qa = soc_det(du);
        let qb = 2.0 * (u[0] * du[0] - dot(&u[1..], &du[1..]));
        let qc = soc_det(u).max(0.0);
        let disc = qb * qb - 4.0 * qa * qc;
        if disc < 0.0 {
            continue; // qa > 0: the quadratic never vanishes
        }
        let root = disc.sqrt();
        let q = -0.5 * (qb + qb.signum() * root);
        for t in [q / qa, qc / q] {
            if t.is_finite() && t > 0.0 {
                alpha = alpha.min(t);
            }
        }
    }
    alpha
}

/// The Newton system's factorisation at one scaling.
///
/// Each contact's block of the system, [0 G_gᵀ; G_g −W_g²] over its force entries and its
/// cone rows, is factored on its own (a dense LU of at most 12 × 12). W² is applied, never
/// W⁻²: near the optimum W has entries both huge and tiny, and eliminating the cone rows
/// through W⁻² (the normal equations) loses the digits that the last iterations need. What
/// remains is a system in the equality multipliers and the shared variable, of size
/// n_eq + 1 (at most 8), solved by LU.
struct Factor {
    groups: Vec<GroupFactor>,
    lu: nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>,
    /// The symmetric scaling of the reduced system (its LU is of diag(b) T diag(b)).
    balance: Vec<f64>,
    /// W² per cone row block (for the refinement's residuals), as the scaling itself.
    scaling: Scaling,
}

/// How a group's block is solved: in closed form when G_g is square (dz = G_g⁻ᵀ r₁,
/// dx = G_g⁻¹ (r₂ + W² dz): the only ill-conditioned factor, W², is applied, never
/// inverted), else by LU.
enum Block {
    Square {
        inverse: DMatrix<f64>,
        w2: DMatrix<f64>,
    },
    Lu(nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>),
}

impl Block {
    /// [dx; dz] with G_gᵀ dz = r₁, G_g dx − W² dz = r₂, over r = [r₁; r₂] in place.
    fn solve_mut(&self, nv: usize, r: &mut DVector<f64>) -> bool {
        match self {
            Block::Lu(lu) => lu.solve_mut(r),
            Block::Square { inverse, w2 } => {
                let dz = inverse.tr_mul(&r.rows(0, nv));
                let dx = inverse * (r.rows(nv, nv) + w2 * &dz);
                r.rows_mut(0, nv).copy_from(&dx);
                r.rows_mut(nv, nv).copy_from(&dz);
                true
            }
        }
    }

    fn solve_columns(&self, nv: usize, m: &mut DMatrix<f64>) -> bool {
        (0..m.ncols()).all(|j| {
            let mut c = m.column(j).into_owned();
            let ok = self.solve_mut(nv, &mut c);
            m.set_column(j, &c);
            ok
        })
    }
}

struct GroupFactor {
    lu: Block,
    /// The group's force entries (its first `nv` slots) and cone rows, in the block's order.
    nv: usize,
    rows: Vec<usize>,
    /// The block's responses to the equality multipliers (K_g⁻¹ [A_gᵀ; 0], one column per
    /// equality row) and to the shared variable (K_g⁻¹ [0; g_shared]).
    e: DMatrix<f64>,
    f: DVector<f64>,
}

impl Factor {
    fn new(p: &Problem, scaling: &Scaling) -> Option<Factor> {
        let n_eq = p.n_eq();
        let shared = p.shared();
        let mut groups = Vec::with_capacity(p.groups.len());
        let mut t = DMatrix::<f64>::zeros(n_eq + 1, n_eq + 1);
        for e in 0..n_eq {
            t[(e, n_eq)] = p.a[e * p.n + shared];
            t[(n_eq, e)] = p.a[e * p.n + shared];
        }
        let mut column = Vec::new();
        for (g, vars) in p.groups.iter().enumerate() {
            let nv = vars.iter().take_while(|&&j| j != usize::MAX).count();
            let rows: Vec<usize> = p.group_cones[g]
                .iter()
                .flat_map(|&c| p.cones[c].start..p.cones[c].start + p.cones[c].dim)
                .collect();
            let d = nv + rows.len();
            let mut k = DMatrix::<f64>::zeros(d, d);
            for (i, &r) in rows.iter().enumerate() {
                for v in 0..nv {
                    k[(nv + i, v)] = p.g[r][v];
                    k[(v, nv + i)] = p.g[r][v];
                }
            }
            // −W² on the diagonal blocks, cone by cone.
            let mut offset = nv;
            for &c in &p.group_cones[g] {
                let cone = p.cones[c];
                let eta = scaling.eta[c];
                if !cone.soc {
                    k[(offset, offset)] = -eta * eta;
                } else {
                    let w = &scaling.wbar[cone.start..cone.start + cone.dim];
                    for j in 0..cone.dim {
                        column.clear();
                        column.resize(cone.dim, 0.0);
                        column[j] = 1.0;
                        soc_apply(eta, w, &mut column, false);
                        soc_apply(eta, w, &mut column, false);
                        for (i, v) in column.iter().enumerate() {
                            k[(offset + i, offset + j)] = -v;
                        }
                    }
                }
                offset += cone.dim;
            }
            if !k.iter().all(|v| v.is_finite()) {
                return None;
            }
            let lu = match &p.inverse[g] {
                Some(inverse) => Block::Square {
                    inverse: inverse.clone(),
                    w2: -k.view((nv, nv), (nv, nv)).into_owned(),
                },
                None => Block::Lu(k.lu()),
            };
            let mut e = DMatrix::<f64>::zeros(d, n_eq);
            for eq in 0..n_eq {
                for v in 0..nv {
                    e[(v, eq)] = p.a[eq * p.n + vars[v]];
                }
            }
            let mut f = DVector::<f64>::zeros(d);
            for (i, &r) in rows.iter().enumerate() {
                f[nv + i] = p.g[r][BLOCK];
            }
            if !lu.solve_columns(nv, &mut e) || !lu.solve_mut(nv, &mut f) {
                return None;
            }
            // The reduced system's terms: A dx and the shared row gᵀ dz, through the block.
            for eq in 0..n_eq {
                let a = &p.a[eq * p.n..(eq + 1) * p.n];
                for eq2 in 0..n_eq {
                    let ax: f64 = (0..nv).map(|v| a[vars[v]] * e[(v, eq2)]).sum();
                    t[(eq, eq2)] -= ax;
                }
                let ax: f64 = (0..nv).map(|v| a[vars[v]] * f[v]).sum();
                t[(eq, n_eq)] -= ax;
            }
            for eq2 in 0..n_eq {
                let gz: f64 = (0..rows.len())
                    .map(|i| p.g[rows[i]][BLOCK] * e[(nv + i, eq2)])
                    .sum();
                t[(n_eq, eq2)] -= gz;
            }
            let gz: f64 = (0..rows.len())
                .map(|i| p.g[rows[i]][BLOCK] * f[nv + i])
                .sum();
            t[(n_eq, n_eq)] -= gz;
            groups.push(GroupFactor { lu, nv, rows, e, f });
        }
        if !t.iter().all(|v| v.is_finite()) {
            return None;
        }
        if std::env::var_os("GRASP_IPM_TRACE").is_some() {
            let sv = t.clone().singular_values();
            eprintln!("   T cond {:e} max {:e}", sv.max() / sv.min(), sv.max());
        }
        // Scaled symmetrically to unit diagonal where it has one: its entries span many
        // orders of magnitude near the optimum, and LU's pivoting then works on like sizes.
        let balance: Vec<f64> = (0..=n_eq)
            .map(|i| {
                let d = t[(i, i)].abs();
                if d > 0.0 {
                    1.0 / d.sqrt()
                } else {
                    1.0
                }
            })
            .collect();
        for i in 0..=n_eq {
            for j in 0..=n_eq {
                t[(i, j)] *= balance[i] * balance[j];
            }
        }
        let lu = t.lu();
        if !lu.is_invertible() {
            return None;
        }
        Some(Factor {
            groups,
            lu,
            balance,
            scaling: scaling.clone(),
        })
    }

    /// One solve of Aᵀdy + Gᵀdz = bx, A dx = by, G dx − W²dz = bz, from the factors.
    fn solve_once(&self, p: &Problem, bx: &[f64], by: &[f64], bz: &[f64]) -> [Vec<f64>; 3] {
        let n_eq = p.n_eq();
        let shared = p.shared();
        // Each block's response to its own right-hand side.
        let mut own = Vec::with_capacity(self.groups.len());
        let mut rhs = DVector::<f64>::zeros(n_eq + 1);
        rhs.rows_mut(0, n_eq).copy_from_slice(by);
        rhs[n_eq] = bx[shared];
        for (g, gf) in self.groups.iter().enumerate() {
            let vars = &p.groups[g];
            let mut r = DVector::<f64>::zeros(gf.nv + gf.rows.len());
            for v in 0..gf.nv {
                r[v] = bx[vars[v]];
            }
            for (i, &row) in gf.rows.iter().enumerate() {
                r[gf.nv + i] = bz[row];
            }
            gf.lu.solve_mut(gf.nv, &mut r);
            for eq in 0..n_eq {
                let a = &p.a[eq * p.n..(eq + 1) * p.n];
                rhs[eq] -= (0..gf.nv).map(|v| a[vars[v]] * r[v]).sum::<f64>();
            }
            rhs[n_eq] -= (0..gf.rows.len())
                .map(|i| p.g[gf.rows[i]][BLOCK] * r[gf.nv + i])
                .sum::<f64>();
            own.push(r);
        }
        for (r, b) in rhs.iter_mut().zip(&self.balance) {
            *r *= b;
        }
        let mut sol = self.lu.solve(&rhs).unwrap_or(rhs);
        for (r, b) in sol.iter_mut().zip(&self.balance) {
            *r *= b;
        }
        let dy: Vec<f64> = sol.rows(0, n_eq).iter().copied().collect();
        let dshared = sol[n_eq];
        let mut dx = vec![0.0; p.n];
        let mut dz = vec![0.0; p.g.len()];
        for (g, (gf, mut r)) in self.groups.iter().zip(own).enumerate() {
            r -= &gf.e * sol.rows(0, n_eq) + &gf.f * dshared;
            let vars = &p.groups[g];
            for v in 0..gf.nv {
                dx[vars[v]] = r[v];
            }
            for (i, &row) in gf.rows.iter().enumerate() {
                dz[row] = r[gf.nv + i];
            }
        }
        dx[shared] = dshared;
        [dx, dy, dz]
    }

    /// The solve, refined against the unreduced system (W² applied in closed form).
    fn solve(&self, p: &Problem, bx: &[f64], by: &[f64], bz: &[f64]) -> [Vec<f64>; 3] {
        let mut best = self.solve_once(p, bx, by, bz);
        let size = norm_inf(bx).max(norm_inf(by)).max(norm_inf(bz));
        let residual = |[dx, dy, dz]: &[Vec<f64>; 3]| {
            let mut ex = bx.to_vec();
            let mut t = vec![0.0; p.n];
            p.at_times_add(dy, &mut t);
            p.gt_times_add(&p.g, dz, &mut t);
            ex.iter_mut().zip(&t).for_each(|(e, v)| *e -= v);
            let ey: Vec<f64> = p.a_times(dx).iter().zip(by).map(|(a, b)| b - a).collect();
            let mut gx = vec![0.0; p.g.len()];
            p.g_times(dx, &mut gx);
            let mut w2dz = dz.clone();
            self.scaling.apply(&p.cones, &mut w2dz, false);
            self.scaling.apply(&p.cones, &mut w2dz, false);
            let ez: Vec<f64> = (0..p.g.len()).map(|r| bz[r] - gx[r] + w2dz[r]).collect();
            let err = norm_inf(&ex).max(norm_inf(&ey)).max(norm_inf(&ez));
            (err, [ex, ey, ez])
        };
        let (mut err, mut res) = residual(&best);
        for _ in 0..3 {
            if std::env::var_os("GRASP_IPM_TRACE").is_some() {
                eprintln!("   refine err {:e}", err / size);
            }
            if !(err > 1e-15 * size) {
                break;
            }
            let [ex, ey, ez] = &res;
            let [cx, cy, cz] = self.solve_once(p, ex, ey, ez);
            let mut next = best.clone();
            next[0].iter_mut().zip(&cx).for_each(|(x, c)| *x += c);
            next[1].iter_mut().zip(&cy).for_each(|(y, c)| *y += c);
            next[2].iter_mut().zip(&cz).for_each(|(z, c)| *z += c);
            let (e, r) = residual(&next);
            if !(e < 0.5 * err) {
                break; // refinement no longer helps: keep the best
            }
            (best, err, res) = (next, e, r);
        }
        best
    }

    /// The Newton step, with W dz beside it.
    fn newton(
        &self,
        p: &Problem,
        scaling: &Scaling,
        bx: &[f64],
        by: &[f64],
        bz: &[f64],
    ) -> [Vec<f64>; 4] {
        let [dx, dy, dz] = self.solve(p, bx, by, bz);
        let mut wdz = dz.clone();
        scaling.apply(&p.cones, &mut wdz, false);
        [dx, dy, dz, wdz]
    }
}

/// Move the shared variable until s = h − G x is inside every cone, each cone at least 1
/// deep (s changes by −g_shared per unit of it). False if no such move exists.
fn shift_shared(p: &Problem, x: &mut [f64], s: &mut [f64]) -> bool {
    let shared = p.shared();
    let v: Vec<f64> = p.g.iter().map(|row| -row[BLOCK]).collect();
    let deep = |u: &[f64]| {
        p.cones.iter().all(|cone| {
            let u = &u[cone.start..cone.start + cone.dim];
            let depth = if cone.soc {
                u[0] - norm2(&u[1..])
            } else {
                u[0]
            };
            depth >= 1.0
        })
    };
    if deep(s) {
        return true;
    }
    let mut trial = s.to_vec();
    for dir in [1.0, -1.0] {
        let mut t = 1.0;
        for _ in 0..64 {
            for r in 0..s.len() {
                trial[r] = s[r] + dir * t * v[r];
            }
            if deep(&trial) {
                s.copy_from_slice(&trial);
                x[shared] += dir * t;
                return true;
            }
            t *= 2.0;
        }
    }
    false
}

/// Whether u is strictly inside every cone (as the scaling needs it).
fn interior(cones: &[Cone], u: &[f64]) -> bool {
    cones.iter().all(|cone| {
        let u = &u[cone.start..cone.start + cone.dim];
        u[0] > 0.0 && (!cone.soc || soc_det(u) > 0.0)
    })
}

/// The identity of the cones' algebra (1 on each head).
fn identity(cones: &[Cone], len: usize) -> Vec<f64> {
    let mut e = vec![0.0; len];
    for cone in cones {
        e[cone.start] = 1.0;
    }
    e
}

/// u moved into the cones' interior: unchanged if it is inside, else shifted along the
/// identity by 1 + how far outside it is.
fn into_cones(cones: &[Cone], u: &mut [f64]) {
    let mut outside = f64::NEG_INFINITY;
    for cone in cones {
        let r = cone.start..cone.start + cone.dim;
        let u = &u[r];
        let depth = if cone.soc {
            u[0] - norm2(&u[1..])
        } else {
            u[0]
        };
        outside = outside.max(-depth);
    }
    if outside >= 0.0 {
        for cone in cones {
            u[cone.start] += 1.0 + outside;
        }
    }
}

/// Solve the program, or say why not (the caller then falls back to clarabel).
pub fn solve(prog: &Program, settings: &SolverSettings) -> Result<Solution, Failure> {
    let fail = |status: &str, iterations| Failure {
        status: format!("dedicated solver: {status}"),
        iterations,
    };
    let p = Problem::new(prog).ok_or_else(|| fail("not the programs' shape", 0))?;
    // A tenth of clarabel's tolerance: where the two are compared, the difference is
    // clarabel's.
    let tol = 0.1 * settings.tolerance;
    let (n, n_eq, m) = (p.n, p.n_eq(), p.g.len());
    let cones = &p.cones;
    let degree = cones.len() as f64;

    // Start (as CVXOPT's cone programs do): the least-squares points at W = I, pushed into
    // the cones.
    let unit = Scaling {
        eta: vec![1.0; cones.len()],
        wbar: identity(cones, m),
    };
    let factor = Factor::new(&p, &unit).ok_or_else(|| fail("singular at the start", 0))?;
    let zeros_n = vec![0.0; n];
    let [mut x, _, sneg, _] = factor.newton(&p, &unit, &zeros_n, &p.b, &p.h);
    let mut s: Vec<f64> = sneg.iter().map(|v| -v).collect();
    // The margin program has a strictly feasible point on this line (a margin low enough,
    // or a peak high enough): starting there keeps A x = b and G x + s = h exact
    // throughout, and the iterations need only close the gap.
    if !shift_shared(&p, &mut x, &mut s) {
        into_cones(cones, &mut s);
    }
    let minus_c: Vec<f64> = p.c.iter().map(|v| -v).collect();
    let [_, mut y, mut z, _] = factor.newton(&p, &unit, &minus_c, &vec![0.0; n_eq], &vec![0.0; m]);
    into_cones(cones, &mut z);

    let e = identity(cones, m);
    let scale_p = 1.0 + norm_inf(&p.b).max(norm_inf(&p.h));
    let scale_d = 1.0 + norm_inf(&p.c);
    let mut gx = vec![0.0; m];
    // The best iterate so far, by its worst measure: returned if the iterations stall
    // after reaching clarabel's own tolerance.
    let mut best: Option<(f64, Vec<f64>, Vec<f64>, Vec<f64>, u32)> = None;
    let finish = |x: Vec<f64>, y: &[f64], z: &[f64], iterations| {
        let mut all = vec![0.0; prog.parts().3.len()];
        for (k, &r) in p.eq_rows.iter().enumerate() {
            all[r] = y[k];
        }
        for (k, &r) in p.cone_rows.iter().enumerate() {
            all[r] = z[k];
        }
        Solution {
            status: Status::Solved,
            x,
            z: all,
            iterations,
        }
    };
    let give_up = |best: Option<(f64, Vec<f64>, Vec<f64>, Vec<f64>, u32)>, why: &str, it| match best
    {
        Some((merit, x, y, z, at)) if merit <= settings.tolerance => Ok(finish(x, &y, &z, at)),
        _ => Err(fail(why, it)),
    };
    for it in 0..MAX_ITER {
        // Residuals.
        let mut rx = p.c.clone();
        p.at_times_add(&y, &mut rx);
        p.gt_times_add(&p.g, &z, &mut rx);
        let ry: Vec<f64> = p.a_times(&x).iter().zip(&p.b).map(|(a, b)| a - b).collect();
        p.g_times(&x, &mut gx);
        let rz: Vec<f64> = (0..m).map(|r| gx[r] + s[r] - p.h[r]).collect();
        let pcost = dot(&p.c, &x);
        let dcost = -dot(&p.b, &y) - dot(&p.h, &z);
        let gap = dot(&s, &z);
        let pres = norm_inf(&ry).max(norm_inf(&rz)) / scale_p;
        let dres = norm_inf(&rx) / scale_d;
        let gap_abs = (pcost - dcost).abs().max(gap);
        let rel_gap = gap_abs / (1.0 + pcost.abs().min(dcost.abs()));
        // Small margins are wanted to their own digits, not only to 1e-10 of 1.
        let own = gap_abs / pcost.abs().max(dcost.abs());
        if !(pres.is_finite() && dres.is_finite() && rel_gap.is_finite()) {
            return give_up(best, "lost its way (a non-finite iterate)", it);
        }
        if std::env::var_os("GRASP_IPM_TRACE").is_some() {
            eprintln!(
                "{it:3} pres {pres:9.2e} dres {dres:9.2e} gap {rel_gap:9.2e} pcost {pcost:.12e}"
            );
        }
        if pres <= tol && dres <= tol && (gap_abs <= 0.01 * tol || own <= tol) {
            return Ok(finish(x, &y, &z, it));
        }
        let merit = pres.max(dres).max(rel_gap);
        if best.as_ref().is_none_or(|b| merit < b.0) {
            best = Some((merit, x.clone(), y.clone(), z.clone(), it));
        }
        // Past clarabel's tolerance and no better for a few iterations: rounding has the
        // last word.
        if let Some((merit, _, _, _, at)) = &best {
            if *merit <= settings.tolerance && it >= at + 4 {
                return give_up(best, "stalled", it);
            }
        }
        // A diverging iterate: an infeasible or unbounded program, not ours to certify.
        if norm_inf(&x).max(norm_inf(&z)).max(norm_inf(&y)) > 1e12 {
            return give_up(best, "diverging (infeasible?)", it);
        }
        let Some(scaling) = Scaling::new(cones, &s, &z) else {
            return give_up(best, "left the cones", it);
        };
        let Some(factor) = Factor::new(&p, &scaling) else {
            return give_up(best, "singular Newton system", it);
        };
        let mut lambda = z.clone();
        scaling.apply(cones, &mut lambda, false);
        let mu = gap / degree;

        let bx: Vec<f64> = rx.iter().map(|v| -v).collect();
        let by: Vec<f64> = ry.iter().map(|v| -v).collect();
        // Predictor: complementarity target 0 (W dc = −s).
        let bz: Vec<f64> = (0..m).map(|r| -rz[r] + s[r]).collect();
        let [_, _, dz_a, wdz_a] = factor.newton(&p, &scaling, &bx, &by, &bz);
        // W⁻¹ ds = −λ − W dz.
        let sds_a: Vec<f64> = (0..m).map(|r| -lambda[r] - wdz_a[r]).collect();
        let mut ds_a = sds_a.clone();
        scaling.apply(cones, &mut ds_a, false);
        let alpha_a =
            max_step(cones, &lambda, &sds_a, 1.0).min(max_step(cones, &lambda, &wdz_a, 1.0));
        let affine_gap: f64 = (0..m)
            .map(|r| (s[r] + alpha_a * ds_a[r]) * (z[r] + alpha_a * dz_a[r]))
            .sum();
        let sigma = (affine_gap / gap).clamp(0.0, 1.0).powi(3);

        // Corrector: λ∘λ + (W⁻¹ds)∘(W dz) − σμe, all over λ.
        let mut ll = vec![0.0; m];
        jordan(cones, &lambda, &lambda, &mut ll);
        let mut cross = vec![0.0; m];
        jordan(cones, &sds_a, &wdz_a, &mut cross);
        let rc: Vec<f64> = (0..m)
            .map(|r| -ll[r] - cross[r] + sigma * mu * e[r])
            .collect();
        let mut dc = vec![0.0; m];
        jordan_solve(cones, &lambda, &rc, &mut dc);
        let mut wdc = dc.clone();
        scaling.apply(cones, &mut wdc, false);
        let bz: Vec<f64> = (0..m).map(|r| -rz[r] - wdc[r]).collect();
        let [dx, dy, dz, wdz] = factor.newton(&p, &scaling, &bx, &by, &bz);
        // ds = W (dc − W dz).
        let mut ds: Vec<f64> = (0..m).map(|r| dc[r] - wdz[r]).collect();
        scaling.apply(cones, &mut ds, false);

        // The step to the boundary, measured at λ (well centred) in scaled coordinates: W
        // maps the cones onto themselves.
        let sds: Vec<f64> = (0..m).map(|r| dc[r] - wdz[r]).collect();
        let mut alpha = (0.99 * max_step(cones, &lambda, &sds, f64::INFINITY))
            .min(0.99 * max_step(cones, &lambda, &wdz, f64::INFINITY))
            .min(1.0);
        // Rounding can still put a point on the boundary: step back until both are inside.
        let mut next = (s.clone(), z.clone());
        loop {
            if !(alpha > 1e-12) {
                return give_up(best, "stalled", it);
            }
            for r in 0..m {
                next.0[r] = s[r] + alpha * ds[r];
                next.1[r] = z[r] + alpha * dz[r];
            }
            if interior(cones, &next.0) && interior(cones, &next.1) {
                break;
            }
            alpha *= 0.8;
        }
        (s, z) = next;
        x.iter_mut().zip(&dx).for_each(|(v, d)| *v += alpha * d);
        y.iter_mut().zip(&dy).for_each(|(v, d)| *v += alpha * d);
    }
    give_up(best, "did not converge", MAX_ITER)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn soc(dim: usize) -> Vec<Cone> {
        vec![Cone {
            start: 0,
            dim,
            soc: true,
        }]
    }

    #[test]
    fn the_scaling_maps_z_and_s_to_the_same_point() {
        let cones = soc(3);
        let s = [2.0, 0.5, -1.2];
        let z = [1.5, -0.9, 0.3];
        let w = Scaling::new(&cones, &s, &z).unwrap();
        let (mut wz, mut ws) = (z.to_vec(), s.to_vec());
        w.apply(&cones, &mut wz, false);
        w.apply(&cones, &mut ws, true);
        for k in 0..3 {
            assert!((wz[k] - ws[k]).abs() < 1e-14, "{wz:?} {ws:?}");
        }
        // W⁻¹ undoes W.
        let mut v = vec![0.3, -0.7, 1.1];
        w.apply(&cones, &mut v, false);
        w.apply(&cones, &mut v, true);
        assert!((v[0] - 0.3).abs() < 1e-14 && (v[1] + 0.7).abs() < 1e-14);
    }

    #[test]
    fn jordan_solve_inverts_the_product() {
        let cones = soc(3);
        let l = [2.0, 0.5, -1.2];
        let r = [0.4, 1.0, -2.0];
        let mut x = [0.0; 3];
        jordan_solve(&cones, &l, &r, &mut x);
        let mut back = [0.0; 3];
        jordan(&cones, &l, &x, &mut back);
        for k in 0..3 {
            assert!((back[k] - r[k]).abs() < 1e-14);
        }
    }

    #[test]
    fn the_step_stops_on_the_cone_boundary() {
        let cones = soc(3);
        let u = [1.0, 0.0, 0.0];
        let du = [0.0, 1.0, 0.0];
        // (1, α, 0) leaves the cone at α = 1.
        assert!((max_step(&cones, &u, &du, 10.0) - 1.0).abs() < 1e-15);
        let du = [1.0, 0.5, 0.0];
        assert_eq!(max_step(&cones, &u, &du, 10.0), 10.0);
    }

    /// The toy margin of socp's tests: minimise −s subject to x + y = 1, x ≥ s, y ≥ s,
    /// |x − y| ≤ x + y; s* = 1/2.
    #[test]
    fn a_toy_margin_is_solved() {
        let mut p = Program::new(3);
        p.set_cost(2, -1.0);
        p.equal([(0, 1.0), (1, 1.0)], 1.0);
        p.nonneg([(0, 1.0), (2, -1.0)], 0.0);
        p.nonneg([(1, 1.0), (2, -1.0)], 0.0);
        p.soc([vec![(0, 1.0), (1, 1.0)], vec![(0, 1.0), (1, -1.0)]]);
        // x and y in two groups tied by the cone: not the programs' shape.
        assert!(solve(&p, &SolverSettings::default()).is_err());
        let mut p = Program::new(3);
        p.set_cost(2, -1.0);
        p.equal([(0, 1.0), (1, 1.0)], 1.0);
        p.nonneg([(0, 1.0), (2, -1.0)], 0.0);
        p.nonneg([(1, 1.0), (2, -1.0)], 0.0);
        let sol = solve(&p, &SolverSettings::default()).unwrap();
        assert!((sol.x[2] - 0.5).abs() < 1e-9, "{:?}", sol.x);
        // The multiplier of x + y = 1 is the margin's sensitivity to it: ∂s*/∂1 = 1/2, with
        // clarabel's sign (q + Aᵀz = 0: −1 + z_x + z_y... ).
        let reference = p.solve(&SolverSettings::default()).unwrap();
        for (a, b) in sol.z.iter().zip(&reference.z) {
            assert!((a - b).abs() < 1e-8, "{:?} {:?}", sol.z, reference.z);
        }
    }
}
