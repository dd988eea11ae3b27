//! The dedicated solver for the margin program (theory §4) and the load program (theory §6):
//! a primal–dual interior-point method with Nesterov–Todd scaling and Mehrotra's
//! predictor–corrector, written for their shape.
//!
//! Both programs have a handful of equality rows (the balance and the normalisation: at most
//! seven) however many contacts there are; every cone row touches one contact's force entries
//! and one shared variable (the margin s, or the peak normal force t), and the contacts touch
//! nothing else. So each contact's block of the Newton system is solved on its own, and what
//! is left is a system of at most 8 × 8 in the equality multipliers and the shared variable
//! (see [`Factor`] for how, and why W² rather than W⁻²). Unlike clarabel it has no
//! homogeneous embedding: it starts the margin program at a strictly feasible point and
//! detects no infeasibility (an infeasible load simply fails to converge).
//!
//! The margin program of a grasp of point contacts in space, the commonest, is solved by
//! [`point`] instead (`closure` tries it first): the same method, with the program's shape
//! known in advance and every block of fixed size.
//!
//! Nothing here decides a verdict. A program it cannot solve to its tolerance (an infeasible
//! load, a structure it does not know) is a [`Failure`], and the caller falls back to
//! clarabel; what it does solve is checked by the caller like any other solution.

mod fixed;
pub mod point;
pub mod soft;

use crate::settings::SolverSettings;
use crate::socp::{Failure, Program, Solution, Status};

/// The largest number of force entries one contact has (a soft finger's four).
const BLOCK: usize = 4;

/// Iterations before giving up (the programs here converge in 7–20).
const MAX_ITER: u32 = 80;

/// Refinement steps of each Newton solve (each only while it halves the residual).
const REFINE: usize = 1;

/// The step's usual fraction of the way to the cones' boundary.
const FRACTION: f64 = 0.99;

/// A longer step is tried once the predictor reaches this fraction of the way to the
/// optimum, and kept if the point it gives is inside the cones with every cone's det λ at
/// least `NEIGHBOURHOOD` μ.
const NEAR_OPTIMUM: f64 = 0.99;
const NEIGHBOURHOOD: f64 = 0.1;

/// `$body` with `$r` the cone's rows, written out twice: once with the usual three rows a
/// constant, so that the per-entry loops of the kernels it inlines (`#[inline(always)]`)
/// unroll, and once for any other dimension.
macro_rules! with_rows {
    ($cone:expr, |$r:ident| $body:block) => {{
        let cone: &Cone = $cone;
        if cone.dim == 3 {
            let $r = cone.start..cone.start + 3;
            $body
        } else {
            let $r = cone.start..cone.start + cone.dim;
            $body
        }
    }};
}

/// `$body` with `$f` the group of a [`Tight`], whichever its size: the same code for each
/// (their entries and sizes differ in type, so a closure or trait object would lose the
/// constant sizes the loops unroll on).
macro_rules! on_tight {
    ($tight:expr, |$f:ident| $body:block) => {
        match $tight {
            Tight::Three($f) => $body,
            Tight::One3($f) => $body,
            Tight::One4($f) => $body,
            Tight::Two3($f) => $body,
            Tight::Two4($f) => $body,
        }
    };
}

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
    h: Vec<f64>,
    cones: Vec<Cone>,
    /// Each group's variables (a contact's force entries) from slot 0, unused slots
    /// `usize::MAX`, and its cones.
    groups: Vec<[usize; BLOCK]>,
    /// Each group's block data.
    data: Vec<GroupData>,
    /// The padded blocks of the groups the tight path does not take, and every split
    /// group's split, apart from `data` (see [`GroupData`]).
    general: Vec<General>,
    splits: Vec<Split>,
    /// The reduced system's constant part: the shared variable's equality column, and the
    /// square blocks' terms in it (A_g q_g), padded with the identity.
    t_const: nalgebra::SMatrix<f64, { MAX_EQ + 1 }, { MAX_EQ + 1 }>,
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
        let crate::socp::Parts {
            n,
            q,
            cols,
            b,
            cones,
        } = prog.parts();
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
        // Sparse cone rows, (column, value) in column order: row r is
        // `entries[start[r]..start[r + 1]]`.
        let mut start = vec![0usize; cone_rows.len() + 1];
        for col in cols {
            for &(r, v) in col {
                if eq_of[r] == NONE && v != 0.0 {
                    start[cone_of[r] + 1] += 1;
                }
            }
        }
        for r in 0..cone_rows.len() {
            start[r + 1] += start[r];
        }
        let mut entries = vec![(0usize, 0.0f64); start[cone_rows.len()]];
        let mut fill = start.clone();
        for (j, col) in cols.iter().enumerate() {
            for &(r, v) in col {
                if eq_of[r] != NONE {
                    a[eq_of[r] * n + j] = v;
                } else if v != 0.0 {
                    entries[fill[cone_of[r]]] = (j, v);
                    fill[cone_of[r]] += 1;
                }
            }
        }
        let sparse = |r: usize| &entries[start[r]..start[r + 1]];
        // Groups: the variables a cone's rows touch, the shared one aside. Cones that share a
        // variable share a group.
        let mut slot = vec![(NONE, NONE); shared];
        let mut groups: Vec<[usize; BLOCK]> = Vec::new();
        let mut cone_group = Vec::with_capacity(my_cones.len());
        for cone in &my_cones {
            let vars = (cone.start..cone.start + cone.dim)
                .flat_map(sparse)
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
        for (r, row) in g.iter_mut().enumerate() {
            for &(j, v) in sparse(r) {
                if j == shared {
                    row[BLOCK] += v;
                } else {
                    row[slot[j].1] += v;
                }
            }
        }
        let mut group_cones = vec![Vec::new(); groups.len()];
        for (k, &g) in cone_group.iter().enumerate() {
            group_cones[g].push(k);
        }
        if eq_rows.len() > MAX_EQ {
            return None;
        }
        // The reduced system's constant part; each square group's term in it is taken
        // below, in group order.
        let mut t_const = nalgebra::SMatrix::<f64, { MAX_EQ + 1 }, { MAX_EQ + 1 }>::zeros();
        for e in 0..n_eq {
            t_const[(e, n_eq)] = a[e * n + shared];
            t_const[(n_eq, e)] = a[e * n + shared];
        }
        for i in n_eq + 1..=MAX_EQ {
            t_const[(i, i)] = 1.0;
        }
        let mut data = Vec::with_capacity(groups.len());
        let mut general = Vec::new();
        let mut splits = Vec::new();
        for (cs, vars) in group_cones.iter().zip(&groups) {
            let nv = vars.iter().take_while(|&&j| j != NONE).count();
            let n_rows: usize = cs.iter().map(|&c| my_cones[c].dim).sum();
            if n_rows > MAX_ROWS || n_rows < nv {
                return None;
            }
            let mut row_list = Small::default();
            let mut cone_list = Small::default();
            for &c in cs {
                cone_list.push(c);
                for r in my_cones[c].start..my_cones[c].start + my_cones[c].dim {
                    row_list.push(r);
                }
            }
            let rows = row_list.as_slice();
            let gm = nalgebra::SMatrix::<f64, MAX_ROWS, BLOCK>::from_fn(|i, v| {
                if i < rows.len() && v < nv {
                    g[rows[i]][v]
                } else {
                    0.0
                }
            });
            let g_shared = VR::from_fn(|i, _| rows.get(i).map_or(0.0, |&r| g[r][BLOCK]));
            let am = nalgebra::SMatrix::<f64, BLOCK, MAX_EQ>::from_fn(|v, e| {
                if v < nv && e < eq_rows.len() {
                    a[e * n + vars[v]]
                } else {
                    0.0
                }
            });
            let inverse = (rows.len() == nv)
                .then(|| {
                    let mut sq = nalgebra::SMatrix::<f64, BLOCK, BLOCK>::identity();
                    for i in 0..nv {
                        for v in 0..nv {
                            sq[(i, v)] = gm[(i, v)];
                        }
                    }
                    sq.try_inverse()
                })
                .flatten();
            let split = if inverse.is_some() {
                None
            } else {
                // A block neither square nor split is not the programs' shape.
                Some(split(&my_cones, cs, nv, &gm)?)
            };
            // P_g = Ĝ⁻ᵀ A_gᵀ for a square or split group (Ĝ its square part).
            let (pm, q) = match (&inverse, &split) {
                (Some(inv), _) => (inv.transpose() * am, inv * g_shared.fixed_rows::<BLOCK>(0)),
                (None, Some(sp)) => (sp.inverse.transpose() * am, V4::zeros()),
                (None, None) => (Default::default(), V4::zeros()),
            };
            let three = inverse.as_ref().filter(|_| nv == 3).map(|inv| Three {
                inverse: std::array::from_fn(|i| std::array::from_fn(|j| inv[(i, j)])),
                p: std::array::from_fn(|e| std::array::from_fn(|v| pm[(v, e)])),
                a: std::array::from_fn(|e| std::array::from_fn(|v| am[(v, e)])),
                g_shared: std::array::from_fn(|i| g_shared[i]),
                vars: std::array::from_fn(|v| vars[v]),
                rows: std::array::from_fn(|i| row_list.items[i]),
            });
            let few = |sp: &Split| {
                let (g, r) = (&g_shared, &row_list);
                match (nv, sp.k) {
                    (3, 1) => Few::new(sp, &pm, &am, g, vars, r).map(Tight::One3),
                    (4, 1) => Few::new(sp, &pm, &am, g, vars, r).map(Tight::One4),
                    (3, 2) => Few::new(sp, &pm, &am, g, vars, r).map(Tight::Two3),
                    (4, 2) => Few::new(sp, &pm, &am, g, vars, r).map(Tight::Two4),
                    _ => None,
                }
            };
            let tight = match (three, &split) {
                (Some(t), _) => Some(Tight::Three(t)),
                (None, Some(sp)) => few(sp),
                _ => None,
            };
            if inverse.is_some() {
                // dσ's response: dz = 0, dx = −q_g dσ... enters A dx; and gᵀdz = q_gᵀA_gᵀ dy
                // (q_g = G_g⁻¹ g_shared).
                let aq = am.tr_mul(&q);
                for e in 0..n_eq {
                    t_const[(e, n_eq)] -= aq[e];
                    t_const[(n_eq, e)] -= aq[e];
                }
            }
            let general = tight.is_none().then(|| {
                general.push(General {
                    g_shared,
                    a: am,
                    inverse,
                    p: pm,
                });
                general.len() - 1
            });
            let split = split.map(|sp| {
                splits.push(sp);
                splits.len() - 1
            });
            data.push(GroupData {
                nv,
                rows: row_list,
                cones: cone_list,
                split,
                general,
                tight,
            });
        }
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
            h,
            cones: my_cones,
            groups,
            data,
            general,
            splits,
            t_const,
        })
    }

    /// G x.
    fn g_times(&self, x: &[f64], out: &mut [f64]) {
        let shared = x[self.shared()];
        for (data, vars) in self.data.iter().zip(&self.groups) {
            let rows = data.rows.as_slice();
            if let Some(tight) = &data.tight {
                on_tight!(tight, |f| {
                    rows_times(&self.g, &f.vars, rows, x, shared, out)
                });
                continue;
            }
            let vars = &vars[..data.nv];
            for &r in data.rows.as_slice() {
                let row = &self.g[r];
                let mut v = row[BLOCK] * shared;
                for (k, &j) in vars.iter().enumerate() {
                    v += row[k] * x[j];
                }
                out[r] = v;
            }
        }
    }

    /// out += Gᵀ z.
    fn gt_times_add(&self, z: &[f64], out: &mut [f64]) {
        let shared = self.shared();
        for (data, vars) in self.data.iter().zip(&self.groups) {
            let rows = data.rows.as_slice();
            if let Some(tight) = &data.tight {
                on_tight!(tight, |f| {
                    rows_t_times_add(&self.g, &f.vars, rows, z, shared, out)
                });
                continue;
            }
            let vars = &vars[..data.nv];
            for &r in data.rows.as_slice() {
                let (row, zr) = (&self.g[r], z[r]);
                out[shared] += row[BLOCK] * zr;
                for (k, &j) in vars.iter().enumerate() {
                    out[j] += row[k] * zr;
                }
            }
        }
    }

    fn a_times(&self, x: &[f64], out: &mut [f64]) {
        for (o, row) in out.iter_mut().zip(self.a.chunks_exact(self.n)) {
            *o = dot(row, x);
        }
    }

    fn at_times_add(&self, y: &[f64], out: &mut [f64]) {
        for (row, &v) in self.a.chunks_exact(self.n).zip(y) {
            for (o, a) in out.iter_mut().zip(row) {
                *o += a * v;
            }
        }
    }
}

/// G x over one group's `rows`, its N entries `vars` a constant number (a tight group).
#[inline(always)]
fn rows_times<const N: usize>(
    g: &[[f64; BLOCK + 1]],
    vars: &[usize; N],
    rows: &[usize],
    x: &[f64],
    shared: f64,
    out: &mut [f64],
) {
    let xv = vars.map(|j| x[j]);
    for &r in rows {
        let row = &g[r];
        let mut v = row[BLOCK] * shared;
        for k in 0..N {
            v += row[k] * xv[k];
        }
        out[r] = v;
    }
}

/// out += Gᵀ z over one group's `rows` (see [`rows_times`]); `shared` is the shared
/// variable's index.
#[inline(always)]
fn rows_t_times_add<const N: usize>(
    g: &[[f64; BLOCK + 1]],
    vars: &[usize; N],
    rows: &[usize],
    z: &[f64],
    shared: usize,
    out: &mut [f64],
) {
    let mut acc = [0.0; N];
    for &r in rows {
        let (row, zr) = (&g[r], z[r]);
        out[shared] += row[BLOCK] * zr;
        for k in 0..N {
            acc[k] += row[k] * zr;
        }
    }
    for (&j, a) in vars.iter().zip(acc) {
        out[j] += a;
    }
}

fn add(group: &mut [usize; BLOCK], slot: &mut [(usize, usize)], j: usize, g: usize) -> Option<()> {
    let k = group.iter().position(|&v| v == usize::MAX)?;
    group[k] = j;
    slot[j] = (g, k);
    Some(())
}

#[inline(always)]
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
#[inline(always)]
fn soc_det(s: &[f64]) -> f64 {
    let t = norm2(&s[1..]);
    (s[0] - t) * (s[0] + t)
}

#[inline(always)]
fn norm2(v: &[f64]) -> f64 {
    // The cones are tiny: no overflow worry at the programs' scale.
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

impl Scaling {
    /// The scaling at (s, z), in place; false if either has left the cones' interior.
    fn update(&mut self, cones: &[Cone], s: &[f64], z: &[f64]) -> bool {
        self.eta.clear();
        self.wbar.clear();
        self.wbar.resize(s.len(), 0.0);
        for cone in cones {
            if !cone.soc {
                let (s, z) = (s[cone.start], z[cone.start]);
                if !(s > 0.0 && z > 0.0) {
                    return false;
                }
                self.eta.push((s / z).sqrt());
                continue;
            }
            let eta = with_rows!(cone, |r| {
                soc_scaling(&s[r.clone()], &z[r.clone()], &mut self.wbar[r])
            });
            let Some(eta) = eta else {
                return false;
            };
            self.eta.push(eta);
        }
        true
    }

    /// v ← W v (`inverse`: W⁻¹ v), cone by cone.
    fn apply(&self, cones: &[Cone], v: &mut [f64], inverse: bool) {
        for (k, cone) in cones.iter().enumerate() {
            if cone.soc {
                with_rows!(cone, |r| {
                    soc_apply(self.eta[k], &self.wbar[r.clone()], &mut v[r], inverse)
                });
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

    /// v ← W² v, cone by cone, in closed form (W² = η² (2 w̄ w̄ᵀ − J) on a second-order
    /// cone).
    fn apply_w2(&self, cones: &[Cone], v: &mut [f64]) {
        for (k, cone) in cones.iter().enumerate() {
            let eta2 = self.eta[k] * self.eta[k];
            if !cone.soc {
                v[cone.start] *= eta2;
                continue;
            }
            with_rows!(cone, |r| {
                let (w, v) = (&self.wbar[r.clone()], &mut v[r]);
                let wv = 2.0 * dot(w, v);
                v[0] = eta2 * (wv * w[0] - v[0]);
                for k in 1..v.len() {
                    v[k] = eta2 * (wv * w[k] + v[k]);
                }
            });
        }
    }
}

/// One second-order cone's scaling at (s, z): w̄ into `w`, and η; `None` if either point
/// has left the cone's interior.
#[inline(always)]
fn soc_scaling(s: &[f64], z: &[f64], w: &mut [f64]) -> Option<f64> {
    let (ds, dz) = (soc_det(s), soc_det(z));
    if !(ds > 0.0 && dz > 0.0 && s[0] > 0.0 && z[0] > 0.0) {
        return None;
    }
    let (ns, nz) = (ds.sqrt(), dz.sqrt());
    let sz: f64 = s.iter().zip(z).map(|(a, b)| a * b).sum::<f64>() / (ns * nz);
    let gamma = ((1.0 + sz) / 2.0).sqrt();
    w[0] = (s[0] / ns + z[0] / nz) / (2.0 * gamma);
    for k in 1..w.len() {
        w[k] = (s[k] / ns - z[k] / nz) / (2.0 * gamma);
    }
    Some((ds / dz).sqrt().sqrt())
}

/// v ← W v (or W⁻¹ v) for one second-order cone's scaling η, w̄.
#[inline(always)]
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
        if !cone.soc {
            out[cone.start] = u[cone.start] * v[cone.start];
            continue;
        }
        with_rows!(cone, |r| {
            let (u, v) = (&u[r.clone()], &v[r.clone()]);
            let out = &mut out[r];
            out[0] = dot(u, v);
            for k in 1..out.len() {
                out[k] = u[0] * v[k] + v[0] * u[k];
            }
        });
    }
}

/// x with λ ∘ x = r, cone by cone.
fn jordan_solve(cones: &[Cone], lambda: &[f64], r: &[f64], out: &mut [f64]) {
    for cone in cones {
        if !cone.soc {
            out[cone.start] = r[cone.start] / lambda[cone.start];
            continue;
        }
        with_rows!(cone, |rg| {
            let (l, r) = (&lambda[rg.clone()], &r[rg.clone()]);
            let out = &mut out[rg];
            let det = soc_det(l);
            let l1r1: f64 = l[1..].iter().zip(&r[1..]).map(|(a, b)| a * b).sum();
            let x0 = (l[0] * r[0] - l1r1) / det;
            out[0] = x0;
            for k in 1..out.len() {
                out[k] = (r[k] - x0 * l[k]) / l[0];
            }
        });
    }
}

/// The largest α ≤ `cap` with both u + α du and u + α dv in every cone (one pass: the
/// two directions share u).
fn max_step(cones: &[Cone], u: &[f64], [du, dv]: [&[f64]; 2], cap: f64) -> f64 {
    let mut alpha = cap;
    for cone in cones {
        if !cone.soc {
            let u = u[cone.start];
            for d in [du[cone.start], dv[cone.start]] {
                if d < 0.0 {
                    alpha = alpha.min(-u / d);
                }
            }
            continue;
        }
        alpha = with_rows!(cone, |r| {
            let u = &u[r.clone()];
            let qc = soc_det(u).max(0.0);
            let alpha = soc_step(u, qc, &du[r.clone()], alpha);
            soc_step(u, qc, &dv[r], alpha)
        });
    }
    alpha
}

/// The least of `alpha` and the largest step α with u + α du in the second-order cone
/// (`qc`: u's determinant, at least 0).
#[inline(always)]
fn soc_step(u: &[f64], qc: f64, du: &[f64], mut alpha: f64) -> f64 {
    // (u₀ + α du₀)² − ‖u₁ + α du₁‖² ≥ 0 and u₀ + α du₀ ≥ 0.
    if du[0] < 0.0 {
        alpha = alpha.min(-u[0] / du[0]);
    }
    let qa = soc_det(du);
    let qb = 2.0 * (u[0] * du[0] - dot(&u[1..], &du[1..]));
    let disc = qb * qb - 4.0 * qa * qc;
    if disc < 0.0 {
        return alpha; // qa > 0: the quadratic never vanishes
    }
    let root = disc.sqrt();
    let q = -0.5 * (qb + qb.signum() * root);
    for t in [q / qa, qc / q] {
        if t.is_finite() && t > 0.0 {
            alpha = alpha.min(t);
        }
    }
    alpha
}

/// Equality rows the dedicated solver takes (p + 1 = 7 in space).
const MAX_EQ: usize = 7;
/// Cone rows one group may have (a soft finger's 5, a load's contact up to 7).
const MAX_ROWS: usize = 8;

type V4 = nalgebra::SVector<f64, BLOCK>;
type VR = nalgebra::SVector<f64, MAX_ROWS>;
type VT = nalgebra::SVector<f64, { MAX_EQ + 1 }>;

/// A group's rows or cones, inline (a group has at most `MAX_ROWS` rows, each cone one or
/// more): the groups are many small ones, and these are read every Newton step.
#[derive(Debug, Clone, Copy, Default)]
struct Small {
    items: [usize; MAX_ROWS],
    len: usize,
}

impl Small {
    fn push(&mut self, v: usize) {
        self.items[self.len] = v;
        self.len += 1;
    }

    fn as_slice(&self) -> &[usize] {
        &self.items[..self.len]
    }
}

/// What a group's block needs that does not change between iterations. The padded
/// blocks ([`General`]) and the split ([`Split`]) live in the problem's own vectors, by
/// index: most groups are [`Tight`] and need neither, and inline they made every group's
/// entry about 1.95 KB rather than 0.97 (at 1,024 point contacts the process then took
/// 1,905 page faults, 1,745 now).
#[derive(Debug, Clone)]
struct GroupData {
    nv: usize,
    /// Its cone rows (in cone order) and its cones.
    rows: Small,
    cones: Small,
    /// Where G_g is not square, where possible: a square part (rows that make G_g square,
    /// second-order cones first) and extra non-negative rows (a soft finger's second
    /// torsion row, a load's peak and limit rows), solved through a k × k Schur complement
    /// (index into `Problem::splits`).
    split: Option<usize>,
    /// The padded blocks, for a group the tight path does not take (index into
    /// `Problem::general`).
    general: Option<usize>,
    /// The usual groups, unpadded, for the Newton steps' own code (see [`Tight`]).
    tight: Option<Tight>,
}

/// A group's block over its entries padded to [`BLOCK`] and to [`MAX_EQ`] equality rows.
#[derive(Debug, Clone)]
struct General {
    /// The shared variable's column of its rows.
    g_shared: VR,
    /// A over its entries, transposed (entry × equality row).
    a: nalgebra::SMatrix<f64, BLOCK, MAX_EQ>,
    /// G_g⁻¹ when G_g is square (padded with the identity), with P_g = G_g⁻ᵀ A_gᵀ: then
    /// the block's share of the reduced system is −P_gᵀW²P_g, and all else about it is
    /// constant.
    inverse: Option<nalgebra::SMatrix<f64, BLOCK, BLOCK>>,
    p: nalgebra::SMatrix<f64, BLOCK, MAX_EQ>,
}

/// A group the Newton steps work in plain arrays of its own size, with no sizes to test at
/// run time: a point contact with friction in space ([`Three`]), and a square group but
/// for one non-negative row ([`One`]: a soft finger in the margin program, a point contact
/// under a load's peak row).
#[derive(Debug, Clone)]
enum Tight {
    Three(Three),
    One3(Few<3, 1>),
    One4(Few<4, 1>),
    Two3(Few<3, 2>),
    Two4(Few<4, 2>),
}

/// A [`Tight`] group's share of one scaling (`None` for the other groups).
#[derive(Debug, Clone, Copy)]
enum TightScaling {
    None,
    Three(M3),
    One3(FewScaling<3, 1>),
    One4(FewScaling<4, 1>),
    Two3(FewScaling<3, 2>),
    Two4(FewScaling<4, 2>),
}

/// A split group with K ≤ 2 extra rows ([`Split`]): Ĝ⁻¹, V (K columns), P_g and A_g of its
/// N entries, unpadded; its Schur complement S = VᵀW'²V + Ω² is K × K.
#[derive(Debug, Clone)]
struct Few<const N: usize, const K: usize> {
    /// Ĝ⁻¹, by row.
    inverse: [[f64; N]; N],
    /// V by column.
    v: [[f64; N]; K],
    /// P_g and A_g by equality row.
    p: [[f64; N]; MAX_EQ],
    a: [[f64; N]; MAX_EQ],
    /// The shared variable's column over the square rows and on the extra rows.
    g_square: [f64; N],
    g_extra: [f64; K],
    vars: [usize; N],
    /// The program's cone rows of the square part (in its order) and the extra rows.
    rows: [usize; N],
    extra: [usize; K],
}

/// What a [`Few`] group's solves need at one scaling: W'² over its square part, W'²V, and
/// the Cholesky factor of S (lower, by row).
#[derive(Debug, Clone, Copy)]
struct FewScaling<const N: usize, const K: usize> {
    w2: [[f64; N]; N],
    wv: [[f64; N]; K],
    chol: [[f64; K]; K],
}

/// What the second half of a solve needs of a [`Few`] group's first: r₁, r₂ and r₂ on
/// the extra rows.
type FewKept<const N: usize, const K: usize> = ([f64; N], [f64; N], [f64; K]);

impl<const N: usize, const K: usize> Few<N, K> {
    fn new(
        sp: &Split,
        p: &nalgebra::SMatrix<f64, BLOCK, MAX_EQ>,
        a: &nalgebra::SMatrix<f64, BLOCK, MAX_EQ>,
        g_shared: &VR,
        vars: &[usize; BLOCK],
        rows: &Small,
    ) -> Option<Few<N, K>> {
        (sp.k == K).then(|| Few {
            inverse: std::array::from_fn(|i| std::array::from_fn(|j| sp.inverse[(i, j)])),
            v: std::array::from_fn(|j| std::array::from_fn(|i| sp.v[(i, j)])),
            p: std::array::from_fn(|e| std::array::from_fn(|v| p[(v, e)])),
            a: std::array::from_fn(|e| std::array::from_fn(|v| a[(v, e)])),
            g_square: std::array::from_fn(|i| g_shared[sp.square[i]]),
            g_extra: std::array::from_fn(|j| g_shared[sp.extra[j]]),
            vars: std::array::from_fn(|v| vars[v]),
            rows: std::array::from_fn(|i| rows.items[sp.square[i]]),
            extra: std::array::from_fn(|j| rows.items[sp.extra[j]]),
        })
    }

    /// The scaling's share, from W'² over the square part and Ω² of the extra rows; `None`
    /// if S is not positive definite.
    #[inline(always)]
    fn scaling(&self, w2: [[f64; N]; N], omega: &V4) -> Option<FewScaling<N, K>> {
        let wv = self.v.map(|v| mul_n(&w2, &v));
        let mut s = [[0.0; K]; K];
        for i in 0..K {
            for j in 0..K {
                s[i][j] = dot_n(&self.v[i], &wv[j]);
            }
            s[i][i] += omega[i];
        }
        // Cholesky by hand: K is 1 or 2.
        let mut l = [[0.0; K]; K];
        for i in 0..K {
            for j in 0..=i {
                let mut sum = s[i][j];
                for (a, b) in l[i][..j].iter().zip(&l[j][..j]) {
                    sum -= a * b;
                }
                if i == j {
                    if !(sum > 0.0 && sum.is_finite()) {
                        return None;
                    }
                    l[i][i] = sum.sqrt();
                } else {
                    l[i][j] = sum / l[j][j];
                }
            }
        }
        Some(FewScaling { w2, wv, chol: l })
    }

    /// (dx, dz over the square rows, dz on the extra rows) with G_gᵀ dz = r₁ and
    /// G_g dx − W² dz = r₂ (as [`solve_split`]).
    #[inline(always)]
    fn solve(
        &self,
        w: &FewScaling<N, K>,
        r1: &[f64; N],
        r2: &[f64; N],
        r2e: &[f64; K],
    ) -> ([f64; N], [f64; N], [f64; K]) {
        let y0 = tr_mul_n(&self.inverse, r1);
        let wy = mul_n(&w.w2, &y0);
        let t: [f64; N] = std::array::from_fn(|i| r2[i] + wy[i]);
        let rhs = std::array::from_fn(|j| dot_n(&self.v[j], &t) - r2e[j]);
        let dze = chol_solve(&w.chol, rhs);
        let mut dzs = y0;
        for (v, d) in self.v.iter().zip(dze) {
            for (z, v) in dzs.iter_mut().zip(v) {
                *z -= v * d;
            }
        }
        let wz = mul_n(&w.w2, &dzs);
        let dx = mul_n(&self.inverse, &std::array::from_fn(|i| r2[i] + wz[i]));
        (dx, dzs, dze)
    }

    /// Its share of the reduced system at W'² (square part, padded) and Ω²: P_gᵀW'²P_g −
    /// MᵀS⁻¹M with M = VᵀW'²P_g (its response to the equality multipliers: r₂ = 0, so
    /// y₀ = P_g, dz_e = S⁻¹M, dz_s = P_g − V dz_e, and A_g dx = P_gᵀW'²dz_s) added to
    /// `gram`; and its response to the shared variable, A_g dx and gᵀdz (that column and
    /// row of the reduced system are equal, as it is symmetric). `None` if S is not
    /// positive definite.
    #[inline(always)]
    fn share(
        &self,
        w2: &M4,
        omega: &V4,
        gram: &mut [[f64; MAX_EQ]; MAX_EQ],
        n_eq: usize,
    ) -> Option<(FewScaling<N, K>, ([f64; MAX_EQ], f64))> {
        let w = self.scaling(
            std::array::from_fn(|i| std::array::from_fn(|j| w2[(i, j)])),
            omega,
        )?;
        let wp = self.p.map(|p| mul_n(&w.w2, &p));
        // M by column (one per equality row), and S⁻¹M.
        let m = self.p.map(|p| w.wv.map(|wv| dot_n(&wv, &p)));
        let c = m.map(|m| chol_solve(&w.chol, m));
        #[allow(clippy::needless_range_loop)]
        for e in 0..MAX_EQ {
            for f in e..MAX_EQ {
                gram[e][f] += dot_n(&self.p[e], &wp[f]) - dot_n(&m[e], &c[f]);
            }
        }
        let (fx, fz, fze) = self.solve(&w, &[0.0; N], &self.g_square, &self.g_extra);
        let mut af = [0.0; MAX_EQ];
        for (o, a) in af.iter_mut().zip(&self.a).take(n_eq) {
            *o = dot_n(a, &fx);
        }
        Some((
            w,
            (af, dot_n(&self.g_square, &fz) + dot_n(&self.g_extra, &fze)),
        ))
    }

    /// First half of a Newton solve: the block's response to its own right-hand side,
    /// taken from `rhs` (A_g dx, and gᵀdz in the shared row); returns what the second half
    /// needs.
    #[inline(always)]
    fn first(
        &self,
        w: &FewScaling<N, K>,
        [bx, bz]: [&[f64]; 2],
        rhs: &mut VT,
        n_eq: usize,
    ) -> FewKept<N, K> {
        let r1 = self.vars.map(|j| bx[j]);
        let r2 = self.rows.map(|r| bz[r]);
        let r2e = self.extra.map(|r| bz[r]);
        let (x, dz, dze) = self.solve(w, &r1, &r2, &r2e);
        for (r, a) in rhs.iter_mut().zip(&self.a).take(n_eq) {
            *r -= dot_n(a, &x);
        }
        rhs[n_eq] -= dot_n(&self.g_square, &dz) + dot_n(&self.g_extra, &dze);
        (r1, r2, r2e)
    }

    /// Second half: the block solved again with the multipliers and the shared variable's
    /// step in its right-hand side, into `out` (true: done).
    #[inline(always)]
    fn second(
        &self,
        w: &FewScaling<N, K>,
        (mut r1, r2, r2e): FewKept<N, K>,
        (dy, dshared): (&[f64], f64),
        out: &mut Step,
    ) -> bool {
        for (a, &d) in self.a.iter().zip(dy) {
            for (r, a) in r1.iter_mut().zip(a) {
                *r -= a * d;
            }
        }
        let r2 = std::array::from_fn(|i| r2[i] - self.g_square[i] * dshared);
        let r2e = std::array::from_fn(|j| r2e[j] - self.g_extra[j] * dshared);
        let (x, dz, dze) = self.solve(w, &r1, &r2, &r2e);
        for (&j, x) in self.vars.iter().zip(x) {
            out.dx[j] = x;
        }
        for (&r, z) in self.rows.iter().zip(dz) {
            out.dz[r] = z;
        }
        for (&r, z) in self.extra.iter().zip(dze) {
            out.dz[r] = z;
        }
        true
    }
}

/// The next response a tight group's first half kept (one per group of its kind, in order).
fn kept<T: Copy>(it: &mut std::slice::Iter<T>) -> T {
    *it.next().expect("one response per group")
}

/// `v.push(x)`, and true: a tight group's first half is done.
fn push<T>(v: &mut Vec<T>, x: T) -> bool {
    v.push(x);
    true
}

/// x with L Lᵀ x = b, L lower (by row).
#[inline(always)]
fn chol_solve<const K: usize>(l: &[[f64; K]; K], mut b: [f64; K]) -> [f64; K] {
    for i in 0..K {
        for k in 0..i {
            b[i] -= l[i][k] * b[k];
        }
        b[i] /= l[i][i];
    }
    for i in (0..K).rev() {
        for k in i + 1..K {
            b[i] -= l[k][i] * b[k];
        }
        b[i] /= l[i][i];
    }
    b
}

#[inline(always)]
fn mul_n<const N: usize>(m: &[[f64; N]; N], v: &[f64; N]) -> [f64; N] {
    std::array::from_fn(|i| dot_n(&m[i], v))
}

#[inline(always)]
fn tr_mul_n<const N: usize>(m: &[[f64; N]; N], v: &[f64; N]) -> [f64; N] {
    let mut out = [0.0; N];
    for (row, &x) in m.iter().zip(v) {
        for (o, r) in out.iter_mut().zip(row) {
            *o += r * x;
        }
    }
    out
}

#[inline(always)]
fn dot_n<const N: usize>(a: &[f64; N], b: &[f64; N]) -> f64 {
    a.iter().zip(b).fold(0.0, |acc, (x, y)| acc + x * y)
}

/// A square group of three force entries over three cone rows, in plain arrays: the same
/// G_g⁻¹, P_g and A_g as [`GroupData`]'s, without the padding to four entries and seven
/// equality rows, and with no sizes to test at run time.
#[derive(Debug, Clone)]
struct Three {
    /// G_g⁻¹, by row.
    inverse: [[f64; 3]; 3],
    /// P_g and A_g by equality row: `p[e][v]` is P_g's entry (v, e).
    p: [[f64; 3]; MAX_EQ],
    a: [[f64; 3]; MAX_EQ],
    g_shared: [f64; 3],
    vars: [usize; 3],
    rows: [usize; 3],
}

type M3 = [[f64; 3]; 3];

/// m v.
#[inline(always)]
fn mul3(m: &M3, v: &[f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
}

/// mᵀ v.
#[inline(always)]
fn tr_mul3(m: &M3, v: &[f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| m[0][i] * v[0] + m[1][i] * v[1] + m[2][i] * v[2])
}

#[inline(always)]
fn dot3(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Three {
    /// dx = G_g⁻¹ (r₂ + W² dz).
    #[inline(always)]
    fn x(&self, w2: &M3, r2: &[f64; 3], dz: &[f64; 3]) -> [f64; 3] {
        let w = mul3(w2, dz);
        mul3(&self.inverse, &[r2[0] + w[0], r2[1] + w[1], r2[2] + w[2]])
    }

    /// First half of a Newton solve: the block's response to its own right-hand side
    /// (dz = G_g⁻ᵀ r₁, dx from it), taken from `rhs`; returns dz and r₂ for the second.
    #[inline(always)]
    fn first(&self, w2: &M3, [bx, bz]: [&[f64]; 2], rhs: &mut VT, n_eq: usize) -> [[f64; 3]; 2] {
        let r1 = self.vars.map(|j| bx[j]);
        let r2 = self.rows.map(|r| bz[r]);
        let dz = tr_mul3(&self.inverse, &r1);
        let x = self.x(w2, &r2, &dz);
        for (r, a) in rhs.iter_mut().zip(&self.a).take(n_eq) {
            *r -= dot3(a, &x);
        }
        rhs[n_eq] -= dot3(&self.g_shared, &dz);
        [dz, r2]
    }

    /// Second half: dz = G_g⁻ᵀ(r₁ − A_gᵀdy) = dz₀ − P_g dy, and dx with the shared
    /// variable's step in r₂, into `out` (true: done).
    #[inline(always)]
    fn second(
        &self,
        w2: &M3,
        [mut dz, r2]: [[f64; 3]; 2],
        (dy, dshared): (&[f64], f64),
        out: &mut Step,
    ) -> bool {
        for (p, &d) in self.p.iter().zip(dy) {
            for (z, p) in dz.iter_mut().zip(p) {
                *z -= p * d;
            }
        }
        let r2 = std::array::from_fn(|i| r2[i] - self.g_shared[i] * dshared);
        let x = self.x(w2, &r2, &dz);
        for (&j, x) in self.vars.iter().zip(x) {
            out.dx[j] = x;
        }
        for (&r, z) in self.rows.iter().zip(dz) {
            out.dz[r] = z;
        }
        true
    }
}

#[derive(Debug, Clone)]
struct Split {
    /// Indices into the group's rows: the square part (nv of them), then the extras (k).
    square: [usize; BLOCK],
    extra: [usize; BLOCK],
    k: usize,
    /// Ĝ⁻¹ of the square part (padded with the identity) and V = Ĝ⁻ᵀ G_eᵀ (nv × k).
    inverse: nalgebra::SMatrix<f64, BLOCK, BLOCK>,
    v: nalgebra::SMatrix<f64, BLOCK, BLOCK>,
}

/// A group's rows split into a square part and extra non-negative rows (see [`Split`]).
fn split(
    cones: &[Cone],
    group_cones: &[usize],
    nv: usize,
    g: &nalgebra::SMatrix<f64, MAX_ROWS, BLOCK>,
) -> Option<Split> {
    let mut soc = Vec::new();
    let mut nonneg = Vec::new();
    let mut row = 0;
    for &c in group_cones {
        let cone = cones[c];
        for i in row..row + cone.dim {
            if cone.soc {
                soc.push(i);
            } else {
                nonneg.push(i);
            }
        }
        row += cone.dim;
    }
    if soc.len() > nv || row - nv > BLOCK || row <= nv {
        return None;
    }
    let order: Vec<usize> = soc.into_iter().chain(nonneg).collect();
    let mut square = [0; BLOCK];
    let mut extra = [0; BLOCK];
    square[..nv].copy_from_slice(&order[..nv]);
    let k = row - nv;
    extra[..k].copy_from_slice(&order[nv..]);
    let mut sq = nalgebra::SMatrix::<f64, BLOCK, BLOCK>::identity();
    for i in 0..nv {
        for v in 0..nv {
            sq[(i, v)] = g[(square[i], v)];
        }
    }
    let inverse = sq.try_inverse()?;
    // V = Ĝ⁻ᵀ G_eᵀ, column j for extra row j.
    let mut ge = nalgebra::SMatrix::<f64, BLOCK, BLOCK>::zeros();
    for j in 0..k {
        for v in 0..nv {
            ge[(v, j)] = g[(extra[j], v)];
        }
    }
    let v = inverse.transpose() * ge;
    Some(Split {
        square,
        extra,
        k,
        inverse,
        v,
    })
}

/// The Newton system's factorisation at one scaling.
///
/// Each contact's block of the system, [0 G_gᵀ; G_g −W_g²] over its force entries and its
/// cone rows, is solved on its own. When G_g is square, in closed form: dz = G_g⁻ᵀ r₁,
/// dx = G_g⁻¹ (r₂ + W² dz), so W², the only ill-conditioned factor, is applied and never
/// inverted. When G_g is square but for a few non-negative rows (a soft finger, a load's
/// rows), the extra rows go through a small Schur complement VᵀW²V + Ω², a sum of positive
/// terms. Other shapes are not taken (the programs have none). Eliminating the cone rows
/// through W⁻² instead (the normal equations) loses the digits the last iterations need.
/// What remains is a system in the equality multipliers and the shared variable, of size
/// n_eq + 1 (at most 8), equilibrated and solved by LU.
///
/// The usual groups ([`Tight`]: a point contact with friction, a soft finger, either under
/// a load's peak row) are worked in plain arrays of their own size; the padded nalgebra
/// blocks are kept for the rest. Their share of the reduced system is accumulated apart
/// and subtracted once.
struct Factor<'a> {
    groups: Vec<GroupFactor<'a>>,
    lu: nalgebra::LU<f64, nalgebra::Const<{ MAX_EQ + 1 }>, nalgebra::Const<{ MAX_EQ + 1 }>>,
    /// The symmetric scaling of the reduced system (its LU is of diag(b) T diag(b)).
    balance: VT,
    /// Per group the tight path does not take (by `GroupData::general`): W² over its
    /// square part, and its extra rows' entries.
    w2: Vec<(M4, V4)>,
    /// Per group: W² of a [`Three`] group (zeros for the others).
    tight: Vec<TightScaling>,
}

/// A Newton step's parts.
#[derive(Debug, Clone, Default)]
struct Step {
    dx: Vec<f64>,
    dy: Vec<f64>,
    dz: Vec<f64>,
}

impl Step {
    /// Sized for `p`, zeroed.
    fn fit(&mut self, p: &Problem) {
        for (v, len) in [
            (&mut self.dx, p.n),
            (&mut self.dy, p.n_eq()),
            (&mut self.dz, p.g.len()),
        ] {
            refit(v, len);
        }
    }

    /// self ← a + b, part by part.
    fn set_sum(&mut self, a: &Step, b: &Step) {
        for (out, (a, b)) in [
            (&mut self.dx, (&a.dx, &b.dx)),
            (&mut self.dy, (&a.dy, &b.dy)),
            (&mut self.dz, (&a.dz, &b.dz)),
        ] {
            out.iter_mut()
                .zip(a.iter().zip(b))
                .for_each(|(o, (x, y))| *o = x + y);
        }
    }
}

/// What the solves write and read between, sized once per program (and kept in [`Work`]): the
/// iterations allocate nothing.
#[derive(Debug, Clone, Default)]
struct Scratch {
    /// Per group, its response to its own right-hand side.
    own: Own,
    /// The refinement's correction and its candidate step.
    correction: Step,
    next: Step,
    res: Residual,
}

/// Each group's response to its own right-hand side, in group order: (dx, dz, r₂) for a
/// general group, (dz, r₂) for a [`Three`] (kept apart: it is most groups, and small).
#[derive(Debug, Clone, Default)]
struct Own {
    general: Vec<(V4, VR, VR)>,
    three: Vec<[[f64; 3]; 2]>,
    one3: Vec<FewKept<3, 1>>,
    one4: Vec<FewKept<4, 1>>,
    two3: Vec<FewKept<3, 2>>,
    two4: Vec<FewKept<4, 2>>,
}

/// The residual of a step, per block of rows, and its work vectors.
#[derive(Debug, Clone, Default)]
struct Residual {
    ex: Vec<f64>,
    ey: Vec<f64>,
    ez: Vec<f64>,
    t: Vec<f64>,
    gx: Vec<f64>,
    w2dz: Vec<f64>,
}

impl Scratch {
    /// Sized for `p`, zeroed.
    fn fit(&mut self, p: &Problem) {
        self.own.general.clear();
        self.own.three.clear();
        self.own.one3.clear();
        self.own.one4.clear();
        self.own.two3.clear();
        self.own.two4.clear();
        self.own.general.reserve(p.data.len());
        self.own.three.reserve(p.data.len());
        self.correction.fit(p);
        self.next.fit(p);
        let (n, n_eq, m) = (p.n, p.n_eq(), p.g.len());
        let r = &mut self.res;
        for (v, len) in [
            (&mut r.ex, n),
            (&mut r.ey, n_eq),
            (&mut r.ez, m),
            (&mut r.t, n),
            (&mut r.gx, m),
            (&mut r.w2dz, m),
        ] {
            refit(v, len);
        }
    }
}

/// A group's factor: only G_g⁻¹ when G_g is square (its solves are in closed form); for a
/// split group, its Schur complement's factor and its responses to the equality multipliers
/// (one column each) and to the shared variable.
enum GroupFactor<'a> {
    Square(&'a M4),
    /// A [`Tight`] group: its factor is its [`TightScaling`].
    Tight,
    /// A split group the tight path does not take (boxed: they are rare, and inline their
    /// 900 bytes made every group's entry that large, a megabyte at 1,024 contacts).
    Extra(Box<ExtraFactor<'a>>),
}

/// A split group's factor: the Cholesky factor of S = VᵀW'²V + Ω² (k × k, padded), and the
/// responses.
struct ExtraFactor<'a> {
    split: &'a Split,
    schur: nalgebra::Cholesky<f64, nalgebra::Const<BLOCK>>,
    ex: nalgebra::SMatrix<f64, BLOCK, MAX_EQ>,
    ez: nalgebra::SMatrix<f64, MAX_ROWS, MAX_EQ>,
    fx: V4,
    fz: VR,
}

/// W² over a group's rows, cone by cone in closed form: W = η H(w̄) with
/// H(w̄)² = 2 w̄ w̄ᵀ − J (J = diag(1, −1, …, −1)) for a second-order cone, w² for a
/// non-negative row. W² is block-diagonal over the cones; `set(i, j, v)` receives each
/// block's entries, by row in the group.
fn group_w2(
    cones: &[Cone],
    scaling: &Scaling,
    data: &GroupData,
    mut set: impl FnMut(usize, usize, f64),
) {
    let mut next = 0;
    for &c in data.cones.as_slice() {
        let cone = cones[c];
        let offset = next;
        next += cone.dim;
        let eta2 = scaling.eta[c] * scaling.eta[c];
        if !cone.soc {
            set(offset, offset, eta2);
            continue;
        }
        with_rows!(&cone, |r| {
            let w = &scaling.wbar[r];
            for a in 0..w.len() {
                for b in 0..w.len() {
                    let j = match (a, b) {
                        (0, 0) => 1.0,
                        _ if a == b => -1.0,
                        _ => 0.0,
                    };
                    set(offset + a, offset + b, eta2 * (2.0 * w[a] * w[b] - j));
                }
            }
        });
    }
}

/// W² over a split group's square part (`Split::square`) as a matrix, and its extra rows'
/// diagonal entries (each extra row is a non-negative cone of its own: [`split`] puts the
/// second-order cones in the square part), once per iteration.
fn split_w2(cones: &[Cone], scaling: &Scaling, data: &GroupData, sp: &Split) -> (M4, V4) {
    let mut full = [[0.0; MAX_ROWS]; MAX_ROWS];
    group_w2(cones, scaling, data, |i, j, v| full[i][j] = v);
    let m = M4::from_fn(|i, j| {
        if i < data.nv && j < data.nv {
            full[sp.square[i]][sp.square[j]]
        } else {
            0.0
        }
    });
    let omega = V4::from_fn(|j, _| {
        if j < sp.k {
            full[sp.extra[j]][sp.extra[j]]
        } else {
            0.0
        }
    });
    (m, omega)
}

/// W² over a square group's rows (in order) as a matrix.
fn square_group_w2(cones: &[Cone], scaling: &Scaling, data: &GroupData) -> M4 {
    let mut m = M4::zeros();
    group_w2(cones, scaling, data, |i, j, v| m[(i, j)] = v);
    m
}

type M4 = nalgebra::SMatrix<f64, BLOCK, BLOCK>;

/// (dx, dz) with G_gᵀ dz = r₁ and G_g dx − W² dz = r₂ for a split group: dz_e from the
/// Schur complement, then the square part in closed form.
fn solve_split(
    data: &GroupData,
    sp: &Split,
    schur: &nalgebra::Cholesky<f64, nalgebra::Const<BLOCK>>,
    w2: &M4,
    r1: &V4,
    r2: &VR,
) -> (V4, VR) {
    let nv = data.nv;
    let r2s = V4::from_fn(|i, _| if i < nv { r2[sp.square[i]] } else { 0.0 });
    let y0 = sp.inverse.tr_mul(r1);
    let mut rhs = sp.v.tr_mul(&(r2s + w2 * y0));
    for j in 0..BLOCK {
        rhs[j] = if j < sp.k {
            rhs[j] - r2[sp.extra[j]]
        } else {
            0.0
        };
    }
    let dze = schur.solve(&rhs);
    let dzs = y0 - sp.v * dze;
    let dx = sp.inverse * (r2s + w2 * dzs);
    let mut dz = VR::zeros();
    for i in 0..nv {
        dz[sp.square[i]] = dzs[i];
    }
    for j in 0..sp.k {
        dz[sp.extra[j]] = dze[j];
    }
    (dx, dz)
}

/// A block's share of the reduced system, from its responses: A dx and the shared row gᵀ dz.
fn subtract_responses(
    t: &mut nalgebra::SMatrix<f64, { MAX_EQ + 1 }, { MAX_EQ + 1 }>,
    data: &General,
    n_eq: usize,
    ex: &nalgebra::SMatrix<f64, BLOCK, MAX_EQ>,
    ez: &nalgebra::SMatrix<f64, MAX_ROWS, MAX_EQ>,
    fx: &V4,
    fz: &VR,
) {
    let ax = data.a.tr_mul(ex);
    let af = data.a.tr_mul(fx);
    let gz = data.g_shared.tr_mul(ez);
    for eq in 0..n_eq {
        for eq2 in 0..n_eq {
            t[(eq, eq2)] -= ax[(eq, eq2)];
        }
        t[(eq, n_eq)] -= af[eq];
        t[(n_eq, eq)] -= gz[eq];
    }
    t[(n_eq, n_eq)] -= data.g_shared.dot(fz);
}

/// t ← t − Pᵀ(WP) over the first `n_eq` rows and columns, summing over P's first `nv` rows
/// (P's columns are contiguous).
fn subtract_gram(
    t: &mut nalgebra::SMatrix<f64, { MAX_EQ + 1 }, { MAX_EQ + 1 }>,
    p: &nalgebra::SMatrix<f64, BLOCK, MAX_EQ>,
    wp: &nalgebra::SMatrix<f64, BLOCK, MAX_EQ>,
    n_eq: usize,
    nv: usize,
) {
    let (p, wp) = (p.as_slice(), wp.as_slice());
    for e in 0..n_eq {
        let pe = &p[e * BLOCK..e * BLOCK + nv];
        for f in e..n_eq {
            let wf = &wp[f * BLOCK..f * BLOCK + nv];
            let mut acc = 0.0;
            for v in 0..nv {
                acc += pe[v] * wf[v];
            }
            t[(e, f)] -= acc;
            if f != e {
                t[(f, e)] -= acc;
            }
        }
    }
}

/// dx = G_g⁻¹ (r₂ + W² dz) for a square group.
fn square_x(inverse: &M4, w2: &M4, r2: &VR, dz: &V4) -> V4 {
    inverse * (r2.fixed_rows::<BLOCK>(0) + w2 * dz)
}

impl<'a> Factor<'a> {
    /// A factor to be [`update`](Self::update)d (its LU is the identity's until then).
    fn new(p: &Problem) -> Factor<'a> {
        Factor {
            groups: Vec::with_capacity(p.data.len()),
            lu: nalgebra::SMatrix::<f64, { MAX_EQ + 1 }, { MAX_EQ + 1 }>::identity().lu(),
            balance: VT::repeat(1.0),
            w2: Vec::with_capacity(p.data.len()),
            tight: Vec::with_capacity(p.data.len()),
        }
    }

    /// Factor the system at `scaling`, reusing this one's storage; false if it is singular.
    fn update(&mut self, p: &'a Problem, scaling: &Scaling) -> bool {
        let n_eq = p.n_eq();
        let mut t = p.t_const;
        // Sized once and written in place: a group's kind does not change between scalings,
        // and pushing every entry anew (a tight one's 232 bytes, W²'s 160) was a fifth of
        // the update.
        if self.groups.len() != p.data.len() {
            self.groups.clear();
            self.groups.resize_with(p.data.len(), || GroupFactor::Tight);
            self.w2.clear();
            self.w2.resize(p.general.len(), (M4::zeros(), V4::zeros()));
            self.tight.clear();
            self.tight.resize(p.data.len(), TightScaling::None);
        }
        let groups = &mut self.groups;
        let w2s = &mut self.w2;
        let tights = &mut self.tight;
        let mut gram = [[0.0; MAX_EQ]; MAX_EQ];
        for (g, data) in p.data.iter().enumerate() {
            let nv = data.nv;
            if let Some(Tight::Three(three)) = &data.tight {
                let mut w2 = [[0.0; 3]; 3];
                group_w2(&p.cones, scaling, data, |i, j, v| w2[i][j] = v);
                // P_gᵀ W² P_g, summed over these groups and taken from t below (over all
                // MAX_EQ rows: P_g's padding is zero, so the sizes are constants).
                let wp = three.p.map(|p| mul3(&w2, &p));
                // Indexed: constant bounds the compiler unrolls (zipped iterators with a
                // skip do not, and cost 7 % of the solve).
                #[allow(clippy::needless_range_loop)]
                for e in 0..MAX_EQ {
                    for f in e..MAX_EQ {
                        gram[e][f] += dot3(&three.p[e], &wp[f]);
                    }
                }
                tights[g] = TightScaling::Three(w2);
                continue;
            }
            let split = data.split.map(|i| &p.splits[i]);
            if let (Some(tight), Some(sp)) = (&data.tight, split) {
                let (w2, omega) = split_w2(&p.cones, scaling, data, sp);
                let gr = &mut gram;
                let shared = match tight {
                    Tight::One3(f) => f.share(&w2, &omega, gr, n_eq).map(|(w, s)| {
                        tights[g] = TightScaling::One3(w);
                        s
                    }),
                    Tight::One4(f) => f.share(&w2, &omega, gr, n_eq).map(|(w, s)| {
                        tights[g] = TightScaling::One4(w);
                        s
                    }),
                    Tight::Two3(f) => f.share(&w2, &omega, gr, n_eq).map(|(w, s)| {
                        tights[g] = TightScaling::Two3(w);
                        s
                    }),
                    Tight::Two4(f) => f.share(&w2, &omega, gr, n_eq).map(|(w, s)| {
                        tights[g] = TightScaling::Two4(w);
                        s
                    }),
                    Tight::Three(_) => unreachable!("a square group has no split"),
                };
                let Some((af, ff)) = shared else {
                    return false;
                };
                for e in 0..n_eq {
                    t[(e, n_eq)] -= af[e];
                    t[(n_eq, e)] -= af[e];
                }
                t[(n_eq, n_eq)] -= ff;
                continue;
            }
            // (Every group the tight path does not take has its padded blocks.)
            let Some(gi) = data.general else {
                return false;
            };
            let gen = &p.general[gi];
            let (w2, omega) = match (&gen.inverse, split) {
                (Some(_), _) => (square_group_w2(&p.cones, scaling, data), V4::zeros()),
                (None, Some(sp)) => split_w2(&p.cones, scaling, data, sp),
                // Neither square nor split: Problem::new refuses such groups.
                (None, None) => return false,
            };
            w2s[gi] = (w2, omega);
            if let Some(inverse) = &gen.inverse {
                // −P_gᵀ W² P_g.
                // (Three-entry groups take the unpadded path above.)
                let wp = w2 * gen.p;
                subtract_gram(&mut t, &gen.p, &wp, n_eq, nv);
                groups[g] = GroupFactor::Square(inverse);
                continue;
            }
            if let Some(sp) = split {
                // S = VᵀW'²V + Ω².
                let mut schur = sp.v.tr_mul(&(w2 * sp.v));
                for j in 0..BLOCK {
                    for i in 0..BLOCK {
                        if i >= sp.k || j >= sp.k {
                            schur[(i, j)] = if i == j { 1.0 } else { 0.0 };
                        }
                    }
                    if j < sp.k {
                        schur[(j, j)] += omega[j];
                    }
                }
                let Some(schur) = nalgebra::Cholesky::new(schur) else {
                    return false;
                };
                let solve = |r1: &V4, r2: &VR| solve_split(data, sp, &schur, &w2, r1, r2);
                // The responses to the equality multipliers, all columns at once (r₂ = 0, so
                // y₀ = P_g): dz_e = S⁻¹ VᵀW'²P, dz_s = P − V dz_e, dx = Ĝ⁻¹ W'² dz_s.
                let dze = schur.solve(&sp.v.tr_mul(&(w2 * gen.p)));
                let dzs = gen.p - sp.v * dze;
                let ex = sp.inverse * (w2 * dzs);
                let mut ez = nalgebra::SMatrix::<f64, MAX_ROWS, MAX_EQ>::zeros();
                for i in 0..nv {
                    ez.set_row(sp.square[i], &dzs.row(i));
                }
                for j in 0..sp.k {
                    ez.set_row(sp.extra[j], &dze.row(j));
                }
                let (fx, fz) = solve(&V4::zeros(), &gen.g_shared);
                subtract_responses(&mut t, gen, n_eq, &ex, &ez, &fx, &fz);
                groups[g] = GroupFactor::Extra(Box::new(ExtraFactor {
                    split: sp,
                    schur,
                    ex,
                    ez,
                    fx,
                    fz,
                }));
                continue;
            }
            // Neither square nor split: Problem::new refuses such groups.
            return false;
        }
        for e in 0..MAX_EQ {
            for f in e..MAX_EQ {
                t[(e, f)] -= gram[e][f];
                if f != e {
                    t[(f, e)] -= gram[e][f];
                }
            }
        }
        // (Over the storage: nalgebra's element iterator cost 13 % of this update.)
        if !t.as_slice().iter().all(|v| v.is_finite()) {
            return false;
        }
        // Scaled symmetrically to unit diagonal where it has one: its entries span many
        // orders of magnitude near the optimum, and LU's pivoting then works on like sizes.
        let balance = VT::from_fn(|i, _| {
            let d = t[(i, i)].abs();
            if d > 0.0 {
                1.0 / d.sqrt()
            } else {
                1.0
            }
        });
        for (j, column) in t.column_iter_mut().enumerate() {
            let bj = balance[j];
            for (v, bi) in column.into_iter().zip(balance.iter()) {
                *v *= bi * bj;
            }
        }
        let lu = t.lu();
        if !lu.is_invertible() {
            return false;
        }
        self.lu = lu;
        self.balance = balance;
        true
    }

    /// One solve of Aᵀdy + Gᵀdz = bx, A dx = by, G dx − W²dz = bz, from the factors, into
    /// `out`.
    fn solve_once(&self, p: &Problem, [bx, by, bz]: [&[f64]; 3], out: &mut Step, own: &mut Own) {
        let n_eq = p.n_eq();
        let shared = p.shared();
        let mut rhs = VT::zeros();
        rhs.rows_mut(0, n_eq).copy_from_slice(by);
        rhs[n_eq] = bx[shared];
        // Each block's response to its own right-hand side (for a square block: dz, and
        // its r₂ kept for the second half).
        own.general.clear();
        own.three.clear();
        own.one3.clear();
        own.one4.clear();
        own.two3.clear();
        own.two4.clear();
        for (g, (gf, data)) in self.groups.iter().zip(&p.data).enumerate() {
            let (b, r) = ([bx, bz], &mut rhs);
            let tight = match (&data.tight, &self.tight[g]) {
                (Some(Tight::Three(f)), TightScaling::Three(w)) => {
                    push(&mut own.three, f.first(w, b, r, n_eq))
                }
                (Some(Tight::One3(f)), TightScaling::One3(w)) => {
                    push(&mut own.one3, f.first(w, b, r, n_eq))
                }
                (Some(Tight::One4(f)), TightScaling::One4(w)) => {
                    push(&mut own.one4, f.first(w, b, r, n_eq))
                }
                (Some(Tight::Two3(f)), TightScaling::Two3(w)) => {
                    push(&mut own.two3, f.first(w, b, r, n_eq))
                }
                (Some(Tight::Two4(f)), TightScaling::Two4(w)) => {
                    push(&mut own.two4, f.first(w, b, r, n_eq))
                }
                _ => false,
            };
            if tight {
                continue;
            }
            let Some(gi) = data.general else {
                unreachable!("a group the tight path does not take has its padded blocks")
            };
            let gen = &p.general[gi];
            let vars = &p.groups[g];
            let r1 = V4::from_fn(|v, _| if v < data.nv { bx[vars[v]] } else { 0.0 });
            let r2 = VR::from_fn(|i, _| data.rows.as_slice().get(i).map_or(0.0, |&r| bz[r]));
            let (x, z) = match gf {
                GroupFactor::Extra(f) => {
                    solve_split(data, f.split, &f.schur, &self.w2[gi].0, &r1, &r2)
                }
                GroupFactor::Square(inverse) => {
                    let dz = inverse.tr_mul(&r1);
                    let x = square_x(inverse, &self.w2[gi].0, &r2, &dz);
                    let mut z = VR::zeros();
                    z.fixed_rows_mut::<BLOCK>(0).copy_from(&dz);
                    (x, z)
                }
                GroupFactor::Tight => unreachable!("a tight group is solved above"),
            };
            let ax = gen.a.tr_mul(&x);
            for eq in 0..n_eq {
                rhs[eq] -= ax[eq];
            }
            rhs[n_eq] -= gen.g_shared.dot(&z);
            own.general.push((x, z, r2));
        }
        let scaled = rhs.component_mul(&self.balance);
        let sol = self
            .lu
            .solve(&scaled)
            .unwrap_or(scaled)
            .component_mul(&self.balance);
        let dy_t =
            nalgebra::SVector::<f64, MAX_EQ>::from_fn(|i, _| if i < n_eq { sol[i] } else { 0.0 });
        let dshared = sol[n_eq];
        let (mut general, mut threes) = (own.general.iter(), own.three.iter());
        let (mut one3, mut one4) = (own.one3.iter(), own.one4.iter());
        let (mut two3, mut two4) = (own.two3.iter(), own.two4.iter());
        let dy = &sol.as_slice()[..n_eq];
        for (g, (gf, data)) in self.groups.iter().zip(&p.data).enumerate() {
            let b = (dy, dshared);
            let tight = match (&data.tight, &self.tight[g]) {
                (Some(Tight::Three(f)), TightScaling::Three(w)) => {
                    f.second(w, kept(&mut threes), b, out)
                }
                (Some(Tight::One3(f)), TightScaling::One3(w)) => {
                    f.second(w, kept(&mut one3), b, out)
                }
                (Some(Tight::One4(f)), TightScaling::One4(w)) => {
                    f.second(w, kept(&mut one4), b, out)
                }
                (Some(Tight::Two3(f)), TightScaling::Two3(w)) => {
                    f.second(w, kept(&mut two3), b, out)
                }
                (Some(Tight::Two4(f)), TightScaling::Two4(w)) => {
                    f.second(w, kept(&mut two4), b, out)
                }
                _ => false,
            };
            if tight {
                continue;
            }
            let Some((x, z, r2)) = general.next() else {
                unreachable!("one response per group")
            };
            let (x, z) = match gf {
                GroupFactor::Extra(f) => (
                    x - f.ex * dy_t - f.fx * dshared,
                    z - f.ez * dy_t - f.fz * dshared,
                ),
                GroupFactor::Square(inverse) => {
                    let Some(gi) = data.general else {
                        unreachable!("a square group has its padded blocks")
                    };
                    let gen = &p.general[gi];
                    let dz4 = z.fixed_rows::<BLOCK>(0) - gen.p * dy_t;
                    let r2 = r2 - gen.g_shared * dshared;
                    let x = square_x(inverse, &self.w2[gi].0, &r2, &dz4);
                    let mut z = VR::zeros();
                    z.fixed_rows_mut::<BLOCK>(0).copy_from(&dz4);
                    (x, z)
                }
                GroupFactor::Tight => unreachable!("a tight group is solved above"),
            };
            let vars = &p.groups[g];
            for v in 0..data.nv {
                out.dx[vars[v]] = x[v];
            }
            for (i, &row) in data.rows.as_slice().iter().enumerate() {
                out.dz[row] = z[i];
            }
        }
        out.dx[shared] = dshared;
        out.dy.copy_from_slice(sol.rows(0, n_eq).as_slice());
    }

    /// The solve into `out`, refined against the unreduced system (W² applied in closed
    /// form) while that helps.
    fn solve(
        &self,
        p: &Problem,
        scaling: &Scaling,
        b: [&[f64]; 3],
        out: &mut Step,
        scratch: &mut Scratch,
    ) {
        self.solve_once(p, b, out, &mut scratch.own);
        let size = b.iter().map(|v| norm_inf(v)).fold(0.0, f64::max);
        let mut err = residual(p, scaling, b, out, &mut scratch.res);
        for _ in 0..REFINE {
            if err.is_nan() || err <= 1e-13 * size {
                break;
            }
            let Scratch {
                own,
                correction,
                next,
                res,
            } = scratch;
            self.solve_once(p, [&res.ex, &res.ey, &res.ez], correction, own);
            next.set_sum(out, correction);
            let e = residual(p, scaling, b, next, res);
            if e.is_nan() || e >= 0.5 * err {
                break; // refinement no longer helps: keep the best
            }
            std::mem::swap(out, next);
            err = e;
        }
    }

    /// The Newton step into `out`, with W dz into `wdz`.
    #[allow(clippy::too_many_arguments)]
    fn newton(
        &self,
        p: &Problem,
        scaling: &Scaling,
        b: [&[f64]; 3],
        refine: bool,
        out: &mut Step,
        wdz: &mut [f64],
        scratch: &mut Scratch,
    ) {
        if refine {
            self.solve(p, scaling, b, out, scratch);
        } else {
            self.solve_once(p, b, out, &mut scratch.own);
        }
        wdz.copy_from_slice(&out.dz);
        scaling.apply(&p.cones, wdz, false);
    }
}

/// The residual of `step` in the unreduced system with right-hand side `b`, into `s`'s ex,
/// ey and ez; returns its largest entry.
fn residual(
    p: &Problem,
    scaling: &Scaling,
    [bx, by, bz]: [&[f64]; 3],
    step: &Step,
    s: &mut Residual,
) -> f64 {
    s.t.iter_mut().for_each(|v| *v = 0.0);
    p.at_times_add(&step.dy, &mut s.t);
    p.gt_times_add(&step.dz, &mut s.t);
    for (e, (b, t)) in s.ex.iter_mut().zip(bx.iter().zip(&s.t)) {
        *e = b - t;
    }
    p.a_times(&step.dx, &mut s.ey);
    for (e, b) in s.ey.iter_mut().zip(by) {
        *e = b - *e;
    }
    p.g_times(&step.dx, &mut s.gx);
    s.w2dz.copy_from_slice(&step.dz);
    scaling.apply_w2(&p.cones, &mut s.w2dz);
    for (e, (b, (g, w))) in s.ez.iter_mut().zip(bz.iter().zip(s.gx.iter().zip(&s.w2dz))) {
        *e = b - g + w;
    }
    norm_inf(&s.ex).max(norm_inf(&s.ey)).max(norm_inf(&s.ez))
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
    // Along a direction whose opposite is strictly inside every cone each depth falls
    // (d/dt (u₀ − ‖u₁‖) ≤ v₀ + ‖v₁‖ < 0), so that side cannot succeed: skipped, not
    // doubled 64 times (the margin program's case, a twentieth of its solve).
    let falls = |sign: f64| {
        p.cones.iter().all(|cone| {
            let v = &v[cone.start..cone.start + cone.dim];
            let ahead = sign * v[0];
            if cone.soc {
                ahead + norm2(&v[1..]) < 0.0
            } else {
                ahead < 0.0
            }
        })
    };
    let mut trial = s.to_vec();
    for dir in [1.0, -1.0] {
        if falls(dir) {
            continue;
        }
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

/// Whether (s, z) is in the neighbourhood where every cone's det λ = √(det s det z) (its
/// share of sᵀz for a non-negative row) is at least `NEIGHBOURHOOD` μ: the centred point has
/// det λ = μ in every cone, and a cone far below it stalls the next predictor.
fn centred(cones: &[Cone], s: &[f64], z: &[f64], degree: f64) -> bool {
    let mu = dot(s, z) / degree;
    cones.iter().all(|cone| {
        let r = cone.start..cone.start + cone.dim;
        let (s, z) = (&s[r.clone()], &z[r]);
        let det = if cone.soc {
            (soc_det(s) * soc_det(z)).sqrt()
        } else {
            s[0] * z[0]
        };
        det >= NEIGHBOURHOOD * mu
    })
}

/// Whether u is strictly inside every cone (as the scaling needs it).
fn interior(cones: &[Cone], u: &[f64]) -> bool {
    cones.iter().all(|cone| {
        let u = &u[cone.start..cone.start + cone.dim];
        u[0] > 0.0 && (!cone.soc || soc_det(u) > 0.0)
    })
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

/// The step's fraction of the way to the cones' boundary: max(1 − relative gap,
/// `FRACTION`) once the predictor reaches `NEAR_OPTIMUM` of the way from a feasible point,
/// else `FRACTION`
/// (README, "Choices": the dedicated solver).
fn step_fraction(alpha_a: f64, feasible: bool, rel_gap: f64) -> f64 {
    if alpha_a > NEAR_OPTIMUM && feasible {
        (1.0 - rel_gap).max(FRACTION)
    } else {
        FRACTION
    }
}

/// One trial of a step of `alpha` (the point it gives `inside` the cones or not, `centred`
/// in the neighbourhood or not): whether it stands. If not, a long step that leaves the
/// cones or the neighbourhood becomes the usual one, and a usual one that leaves the cones
/// is shortened (rounding can put a point on the boundary).
fn step_stands(
    fraction: &mut f64,
    alpha: &mut f64,
    to_boundary: f64,
    inside: bool,
    centred: impl FnOnce() -> bool,
) -> bool {
    if *fraction > FRACTION && !(inside && centred()) {
        *fraction = FRACTION;
        *alpha = (FRACTION * to_boundary).min(1.0);
        false
    } else if !inside {
        *alpha *= 0.8;
        false
    } else {
        true
    }
}

/// An iterate kept: its worst measure, x, y, z and its iteration.
struct Best {
    merit: f64,
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    at: u32,
}

/// Every vector one solve works in, kept per thread between solves: a batch solves
/// thousands of programs of one size, and these are then allocated once, not per program.
#[derive(Debug, Clone, Default)]
struct Work {
    scratch: Scratch,
    step: Step,
    affine: Step,
    /// Vectors of length n, n_eq and m (see [`Work::fit`]).
    vectors: Vec<Vec<f64>>,
}

/// How many vectors of each length one solve uses.
const N_VECTORS: usize = 3;
const EQ_VECTORS: usize = 3;
const M_VECTORS: usize = 17;

impl Work {
    /// Size everything for `p`, zeroed.
    fn fit(&mut self, p: &Problem) {
        self.step.fit(p);
        self.affine.fit(p);
        self.scratch.fit(p);
        let lengths = std::iter::repeat_n(p.n, N_VECTORS)
            .chain(std::iter::repeat_n(p.n_eq(), EQ_VECTORS))
            .chain(std::iter::repeat_n(p.g.len(), M_VECTORS));
        self.vectors
            .resize_with(N_VECTORS + EQ_VECTORS + M_VECTORS, Vec::new);
        for (v, len) in self.vectors.iter_mut().zip(lengths) {
            refit(v, len);
        }
    }
}

/// `v` as `len` zeros; a vector kept from a much larger program is shrunk, so that one huge
/// file does not leave its memory held by every later solve.
fn refit(v: &mut Vec<f64>, len: usize) {
    v.clear();
    if v.capacity() > 4 * len.max(1024) {
        v.shrink_to(len);
    }
    v.resize(len, 0.0);
}

thread_local! {
    static WORK: std::cell::RefCell<Work> = std::cell::RefCell::default();
}

/// Solve the program, or say why not (the caller then falls back to clarabel).
pub fn solve(prog: &Program, settings: &SolverSettings) -> Result<Solution, Failure> {
    WORK.with(|cell| match cell.try_borrow_mut() {
        Ok(mut work) => solve_in(prog, settings, &mut work),
        Err(_) => solve_in(prog, settings, &mut Work::default()),
    })
}

fn solve_in(
    prog: &Program,
    settings: &SolverSettings,
    work: &mut Work,
) -> Result<Solution, Failure> {
    let fail = |status: &str, iterations| Failure {
        status: format!("dedicated solver: {status}"),
        iterations,
    };
    let p = Problem::new(prog).ok_or_else(|| fail("not the programs' shape", 0))?;
    // A tenth of clarabel's tolerance: where the two are compared, the difference is
    // clarabel's.
    let tol = 0.1 * settings.tolerance;
    let cones = &p.cones;
    let degree = cones.len() as f64;
    work.fit(&p);
    let Work {
        scratch,
        step,
        affine,
        vectors,
    } = work;
    let [zeros_n, rx, bx, zeros_eq, ry, by, zeros_m, wdz, e, rz, gx, bz, lambda, sds_a, ll, cross, rc, dc, ds, sds, next_s, next_z, wdz_a] =
        &mut vectors[..]
    else {
        unreachable!(
            "Work::fit makes {} vectors",
            N_VECTORS + EQ_VECTORS + M_VECTORS
        )
    };
    let mut factor = Factor::new(&p);

    // Start (as CVXOPT's cone programs do): the least-squares points at W = I, pushed into
    // the cones.
    for cone in cones {
        e[cone.start] = 1.0;
    }
    let mut scaling = Scaling {
        eta: vec![1.0; cones.len()],
        wbar: e.clone(),
    };
    if !factor.update(&p, &scaling) {
        return Err(fail("singular at the start", 0));
    }
    factor.newton(
        &p,
        &scaling,
        [zeros_n, &p.b, &p.h],
        true,
        step,
        wdz,
        scratch,
    );
    let mut x = step.dx.clone();
    let mut s: Vec<f64> = step.dz.iter().map(|v| -v).collect();
    // The margin program has a strictly feasible point on this line (a margin low enough,
    // or a peak high enough): starting there keeps A x = b and G x + s = h exact
    // throughout, and the iterations need only close the gap.
    if !shift_shared(&p, &mut x, &mut s) {
        into_cones(cones, &mut s);
    }
    let minus_c: Vec<f64> = p.c.iter().map(|v| -v).collect();
    // The dual start is not refined: the iterations correct its residual, and refining it
    // changed no answer on the corpus of tests/it/solver.rs (the primal one, refined,
    // keeps the margin program exactly feasible; unrefined it doubled the worst error).
    factor.newton(
        &p,
        &scaling,
        [&minus_c, zeros_eq, zeros_m],
        false,
        step,
        wdz,
        scratch,
    );
    let mut y = step.dy.clone();
    let mut z = step.dz.clone();
    into_cones(cones, &mut z);

    let scale_p = 1.0 + norm_inf(&p.b).max(norm_inf(&p.h));
    let scale_d = 1.0 + norm_inf(&p.c);
    // The best iterate so far, by its worst measure: returned if the iterations stall
    // after reaching clarabel's own tolerance.
    let mut best: Option<Best> = None;
    let finish = |x: Vec<f64>, y: &[f64], z: &[f64], iterations| {
        let mut all = vec![0.0; prog.parts().b.len()];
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
    let give_up = |best: Option<Best>, why: &str, it| match best {
        Some(b) if b.merit <= settings.tolerance => Ok(finish(b.x, &b.y, &b.z, b.at)),
        _ => Err(fail(why, it)),
    };
    let cap = MAX_ITER.min(settings.max_iter);
    for it in 0..cap {
        // Residuals.
        rx.copy_from_slice(&p.c);
        p.at_times_add(&y, rx);
        p.gt_times_add(&z, rx);
        p.a_times(&x, ry);
        ry.iter_mut().zip(&p.b).for_each(|(r, b)| *r -= b);
        p.g_times(&x, gx);
        for (r, (g, (s, h))) in rz.iter_mut().zip(gx.iter().zip(s.iter().zip(&p.h))) {
            *r = g + s - h;
        }
        let pcost = dot(&p.c, &x);
        let dcost = -dot(&p.b, &y) - dot(&p.h, &z);
        let gap = dot(&s, &z);
        let pres = norm_inf(ry).max(norm_inf(rz)) / scale_p;
        let dres = norm_inf(rx) / scale_d;
        let gap_abs = (pcost - dcost).abs().max(gap);
        let rel_gap = gap_abs / (1.0 + pcost.abs().min(dcost.abs()));
        // Small margins are wanted to their own digits, not only to 1e-10 of 1.
        let own = gap_abs / pcost.abs().max(dcost.abs());
        if !(pres.is_finite() && dres.is_finite() && rel_gap.is_finite()) {
            return give_up(best, "lost its way (a non-finite iterate)", it);
        }
        if pres <= tol && dres <= tol && (gap_abs <= 0.01 * tol || own <= tol) {
            return Ok(finish(x, &y, &z, it));
        }
        let merit = pres.max(dres).max(rel_gap);
        // (Only an iterate within clarabel's tolerance is ever returned in place of a
        // converged one, so none other is kept.)
        match &mut best {
            _ if merit > settings.tolerance => {}
            Some(b) if merit >= b.merit => {}
            Some(b) => {
                b.merit = merit;
                b.x.copy_from_slice(&x);
                b.y.copy_from_slice(&y);
                b.z.copy_from_slice(&z);
                b.at = it;
            }
            None => {
                best = Some(Best {
                    merit,
                    x: x.clone(),
                    y: y.clone(),
                    z: z.clone(),
                    at: it,
                })
            }
        }
        // Past clarabel's tolerance and no better for a few iterations: rounding has the
        // last word.
        if let Some(b) = &best {
            if b.merit <= settings.tolerance && it >= b.at + 4 {
                return give_up(best, "stalled", it);
            }
        }
        // A diverging iterate: an infeasible or unbounded program, not ours to certify.
        if norm_inf(&x).max(norm_inf(&z)).max(norm_inf(&y)) > 1e12 {
            return give_up(best, "diverging (infeasible?)", it);
        }
        if !scaling.update(cones, &s, &z) {
            return give_up(best, "left the cones", it);
        }
        if !factor.update(&p, &scaling) {
            return give_up(best, "singular Newton system", it);
        }
        lambda.copy_from_slice(&z);
        scaling.apply(cones, lambda, false);
        let mu = gap / degree;

        bx.iter_mut().zip(rx.iter()).for_each(|(b, r)| *b = -r);
        by.iter_mut().zip(ry.iter()).for_each(|(b, r)| *b = -r);
        // Predictor: complementarity target 0 (W dc = −s).
        for (b, (r, s)) in bz.iter_mut().zip(rz.iter().zip(&s)) {
            *b = -r + s;
        }
        // (The predictor only sets the centring and the second-order term: no refinement.)
        factor.newton(&p, &scaling, [bx, by, bz], false, affine, wdz_a, scratch);
        // W⁻¹ ds = −λ − W dz.
        for (o, (l, w)) in sds_a.iter_mut().zip(lambda.iter().zip(wdz_a.iter())) {
            *o = -l - w;
        }
        let alpha_a = max_step(cones, lambda, [sds_a, wdz_a], 1.0);
        // (s + α ds)ᵀ(z + α dz) in scaled coordinates: s = W λ, z = W⁻¹ λ, and W is
        // symmetric, so it is (λ + α W⁻¹ds)ᵀ(λ + α W dz).
        let affine_gap: f64 = (lambda.iter().zip(sds_a.iter()))
            .zip(wdz_a.iter())
            .map(|((l, ds), dz)| (l + alpha_a * ds) * (l + alpha_a * dz))
            .sum();
        let sigma = (affine_gap / gap).clamp(0.0, 1.0).powi(3);

        // Corrector: λ∘λ + (W⁻¹ds)∘(W dz) − σμe, all over λ.
        jordan(cones, lambda, lambda, ll);
        jordan(cones, sds_a, wdz_a, cross);
        for (o, (l, (c, e))) in rc.iter_mut().zip(ll.iter().zip(cross.iter().zip(e.iter()))) {
            *o = -l - c + sigma * mu * e;
        }
        jordan_solve(cones, lambda, rc, dc);
        // W dc, into ds for now.
        ds.copy_from_slice(dc);
        scaling.apply(cones, ds, false);
        for (b, (r, d)) in bz.iter_mut().zip(rz.iter().zip(ds.iter())) {
            *b = -r - d;
        }
        // Refined (a residual, and a second solve when it is not at rounding) only near the
        // optimum: before that the step's rounding is far below what the step changes, and
        // the residual alone was a tenth of the iteration.
        let refine = rel_gap < 1e-4;
        factor.newton(&p, &scaling, [bx, by, bz], refine, step, wdz, scratch);
        // ds = W (dc − W dz); the step to the boundary is measured at λ (well centred) in
        // scaled coordinates, on dc − W dz: W maps the cones onto themselves.
        for (o, (d, w)) in sds.iter_mut().zip(dc.iter().zip(wdz.iter())) {
            *o = d - w;
        }
        ds.copy_from_slice(sds);
        scaling.apply(cones, ds, false);
        let to_boundary = max_step(cones, lambda, [sds, wdz], f64::INFINITY);
        // Near the optimum the predictor goes (almost) all the way, and so does the step to
        // the boundary: a fixed fraction of it would cut the gap only a hundredfold an
        // iteration. There the fraction is 1 − (relative gap), if the point it gives is
        // inside the cones and centred (soft fingers: 7 iterations → 4–5; README, "Speed"). Only from a feasible
        // point: an infeasible one would reach the tolerance in fewer steps, with its
        // residual just under it rather than far below.
        let mut fraction = step_fraction(alpha_a, pres <= tol, rel_gap);
        let mut alpha = (fraction * to_boundary).min(1.0);
        // Rounding can still put a point on the boundary: step back until both are inside.
        loop {
            if alpha.is_nan() || alpha <= 1e-12 {
                return give_up(best, "stalled", it);
            }
            for (o, (v, d)) in next_s.iter_mut().zip(s.iter().zip(ds.iter())) {
                *o = v + alpha * d;
            }
            for (o, (v, d)) in next_z.iter_mut().zip(z.iter().zip(&step.dz)) {
                *o = v + alpha * d;
            }
            let inside = interior(cones, next_s) && interior(cones, next_z);
            let centred = || centred(cones, next_s, next_z, degree);
            if step_stands(&mut fraction, &mut alpha, to_boundary, inside, centred) {
                break;
            }
        }
        std::mem::swap(&mut s, next_s);
        std::mem::swap(&mut z, next_z);
        x.iter_mut()
            .zip(&step.dx)
            .for_each(|(v, d)| *v += alpha * d);
        y.iter_mut()
            .zip(&step.dy)
            .for_each(|(v, d)| *v += alpha * d);
    }
    give_up(best, "did not converge", cap)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A three-row second-order cone, then a non-negative row.
    fn soc_and_row() -> Vec<Cone> {
        vec![
            Cone {
                start: 0,
                dim: 3,
                soc: true,
            },
            Cone {
                start: 3,
                dim: 1,
                soc: false,
            },
        ]
    }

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
        let mut w = Scaling::default();
        assert!(w.update(&cones, &s, &z));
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
    fn w2_in_closed_form_is_w_applied_twice() {
        let cones = soc_and_row();
        let s = [2.0, 0.5, -1.2, 0.3];
        let z = [1.5, -0.9, 0.3, 4.0];
        let mut w = Scaling::default();
        assert!(w.update(&cones, &s, &z));
        let v = [0.3, -0.7, 1.1, 2.0];
        let (mut twice, mut closed) = (v, v);
        w.apply(&cones, &mut twice, false);
        w.apply(&cones, &mut twice, false);
        w.apply_w2(&cones, &mut closed);
        for k in 0..4 {
            assert!((twice[k] - closed[k]).abs() < 1e-13, "{twice:?} {closed:?}");
        }
        // W²z = s: the scaling's defining property, squared (W z = W⁻¹ s).
        let mut wz = z;
        w.apply_w2(&cones, &mut wz);
        for k in 0..4 {
            assert!((wz[k] - s[k]).abs() < 1e-13, "{wz:?} {s:?}");
        }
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
        let inside = [1.0, 0.5, 0.0];
        // (1, α, 0) leaves the cone at α = 1, whichever of the two directions it is.
        assert!((max_step(&cones, &u, [&du, &inside], 10.0) - 1.0).abs() < 1e-15);
        assert!((max_step(&cones, &u, [&inside, &du], 10.0) - 1.0).abs() < 1e-15);
        assert_eq!(max_step(&cones, &u, [&inside, &inside], 10.0), 10.0);
        // (1 − α, 0, α) leaves at α = 1/2, before (1, α, 0) does.
        let steeper = [-1.0, 0.0, 1.0];
        assert!((max_step(&cones, &u, [&du, &steeper], 10.0) - 0.5).abs() < 1e-15);
    }

    /// A solve in a thread's kept vectors gives the same bits as one in fresh vectors, after
    /// programs of other sizes.
    #[test]
    fn kept_vectors_change_nothing() {
        let toy = |k: usize| {
            let mut p = Program::new(k + 1);
            p.set_cost(k, -1.0);
            p.equal((0..k).map(|j| (j, 1.0 + j as f64)), 1.0);
            for j in 0..k {
                p.nonneg([(j, 1.0), (k, -1.0)], 0.0);
            }
            p
        };
        let settings = SolverSettings::default();
        let fresh = solve_in(&toy(3), &settings, &mut Work::default()).unwrap();
        for k in [9, 2, 3] {
            solve(&toy(k), &settings).unwrap();
        }
        let kept = solve(&toy(3), &settings).unwrap();
        assert_eq!(fresh.x, kept.x);
        assert_eq!(fresh.z, kept.z);
        assert_eq!(fresh.iterations, kept.iterations);
        // s* = 1 / Σ (1 + j): every x_j = s.
        assert!((kept.x[3] - 1.0 / 6.0).abs() < 1e-9, "{:?}", kept.x);
    }

    #[test]
    fn the_neighbourhood_takes_the_centre_and_refuses_a_cone_near_its_boundary() {
        let cones = soc_and_row();
        let centre = [1.0, 0.0, 0.0, 1.0];
        assert!(centred(&cones, &centre, &centre, 2.0));
        // det λ = √(0.002 · 1) ≈ 0.045 against μ ≈ 1.
        let edge = [1.0, 0.999, 0.0, 1.0];
        assert!(!centred(&cones, &edge, &centre, 2.0));
        assert!(!centred(&cones, &centre, &edge, 2.0));
        // A non-negative row with 0.01 of its share: 0.01 against μ ≈ 0.5.
        let low = [1.0, 0.0, 0.0, 0.01];
        assert!(!centred(&cones, &low, &centre, 2.0));
        // Off centre but inside the neighbourhood: det λ = √0.75 ≈ 0.87, μ = 1.
        let near = [1.0, 0.5, 0.0, 1.0];
        assert!(centred(&cones, &near, &centre, 2.0));
    }

    /// Near the optimum the steps go nearly all the way to the boundary: four soft fingers
    /// took 7 iterations at a fixed 0.99 of it, and take 5 now, to clarabel's margin.
    #[test]
    fn a_soft_finger_margin_ends_in_long_steps() {
        let text = "[defaults]\ntype = \"soft-finger\"\ngamma = 0.1\nmu = 0.5\n\
            [[contact]]\nposition = [0.6614378277661477, 0.0, 0.75]\n\
            normal = [-0.6614378277661477, 0.1, -0.75]\n\
            [[contact]]\nposition = [-0.713954346202245, 0.6540406650499073, 0.25]\n\
            normal = [0.7815033756283973, -0.7277775528577393, -0.25]\n\
            [[contact]]\nposition = [0.08464959396472493, -0.9645384628108966, -0.25]\n\
            normal = [-0.1842666980512077, 0.9732810352825926, 0.25]\n\
            [[contact]]\nposition = [0.402444478534368, 0.5249175570479622, -0.75]\n\
            normal = [-0.3230844034051984, -0.4640736709500759, 0.75]\n";
        let settings = crate::Settings::default();
        let grasp = crate::input::parse_grasp(text, &settings).unwrap();
        let map = crate::grasp_map::GraspMap::new(&grasp).unwrap();
        let r = crate::grasp_map::rank(&map, &settings);
        let (p, _) = crate::closure::margin_program(&map, &r, 1.0, crate::program::DEDICATED);
        let ours = solve(&p, &settings.solver).unwrap();
        assert!(ours.iterations <= 5, "{} iterations", ours.iterations);
        let m = map.columns();
        let theirs = p.solve(&settings.solver).unwrap();
        assert!(
            (ours.x[m] - theirs.x[m]).abs() <= 1e-9 * theirs.x[m].abs(),
            "{} {}",
            ours.x[m],
            theirs.x[m]
        );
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
