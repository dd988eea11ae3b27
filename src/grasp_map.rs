//! The grasp map G (theory §2) in its three forms, and the rank of the intrinsic one
//! (theory §3).
//!
//! - G, in the file's units, about the object origin: what the report prints and what
//!   users check certificates against.
//! - G_L, length-normalised about the object origin (torque rows / L, torsion as τ/L):
//!   quality (theory §5) and the margin's torsion term.
//! - G_c, intrinsic: about the contacts' centroid c̄ over their spread ℓ (torsion as τ/ℓ).
//!   Rank, the top-level singular values and every program's balance constraint use it:
//!   it is well conditioned whatever the unit or wherever the object origin is.
//!
//! The three differ by an invertible wrench transform and a scaling of torsion entries, so
//! they share rank and internal forces. Force entries mean the same in all three.

use nalgebra::{DMatrix, DVector, Vector3};

use crate::contact::{Column, ContactModel, Space};
use crate::error::InputError;
use crate::model::Grasp;
use crate::settings::Settings;
use crate::vector;

#[derive(Debug, Clone)]
pub struct GraspMap {
    pub space: Space,
    /// Each contact's model, coefficients in the file's units.
    pub models: Vec<ContactModel>,
    /// First column of each contact (and `offsets[k] = m`).
    pub offsets: Vec<usize>,
    /// p × m, file units.
    pub g: DMatrix<f64>,
    /// p × m, length-normalised about the object origin (theory §3).
    pub g_l: DMatrix<f64>,
    /// p × m, intrinsic (theory §3).
    pub g_c: DMatrix<f64>,
    /// L of theory §3.
    pub length: f64,
    /// ℓ of theory §3: max_i |p_i − c̄|; L when all contacts coincide (to rounding,
    /// [`centroid_and_spread`]; README, "Contacts that coincide").
    pub spread: f64,
    /// c̄ of theory §3, the contacts' centroid (object frame).
    pub centroid: Vector3<f64>,
    /// |p_i| per contact: the lever arms of G's torque rows, for certificate checks.
    pub levers: Vec<f64>,
}

impl GraspMap {
    /// Build G, G_L and G_c. Fails only when a normalised entry would overflow (a
    /// `characteristic_length` or spread absurdly small against the positions or γ).
    pub fn new(grasp: &Grasp) -> Result<Self, InputError> {
        let space = grasp.space;
        let p = space.wrench_dim();
        let k = grasp.contacts.len();
        let length = grasp.characteristic_length();
        let positions: Vec<Vector3<f64>> = grasp.contacts.iter().map(|c| c.position()).collect();
        let (centroid, spread, coincide) = centroid_and_spread(&positions);
        // Contacts at one point have no spread to measure torques by; L is a length of the
        // grasp's own (README, "Contacts that coincide"), so a load's torque keeps its
        // weight against its force in any unit.
        let spread = if coincide { length } else { spread };
        let models: Vec<ContactModel> = grasp.contacts.iter().map(|c| c.model).collect();
        let mut offsets = Vec::with_capacity(k + 1);
        let mut m = 0;
        for model in &models {
            offsets.push(m);
            m += model.columns();
        }
        offsets.push(m);

        let mut g = DMatrix::zeros(p, m);
        let mut g_l = DMatrix::zeros(p, m);
        let mut g_c = DMatrix::zeros(p, m);
        let rows = space.wrench_rows();
        for (i, contact) in grasp.contacts.iter().enumerate() {
            let r = contact.pose.rotation.matrix();
            let at = positions[i];
            let about_centroid = if coincide {
                Vector3::zeros()
            } else {
                (at - centroid) / spread
            };
            for (j, column) in contact.model.basis().iter().enumerate() {
                // Ad^T_{g_oc^-1} applied to a basis wrench (theory §1); a torsion column
                // is (0, n) in G_L and G_c because their torsion variable is τ/L or τ/ℓ.
                let axis = |a: usize| -> Vector3<f64> { r.column(a).into() };
                let (force, torque, torque_l, torque_c) = match *column {
                    Column::Tangent(a) => {
                        let d = axis(a);
                        (
                            d,
                            at.cross(&d),
                            at.cross(&d) / length,
                            about_centroid.cross(&d),
                        )
                    }
                    Column::Normal => {
                        let d = axis(space.normal_axis());
                        (
                            d,
                            at.cross(&d),
                            at.cross(&d) / length,
                            about_centroid.cross(&d),
                        )
                    }
                    Column::Torsion => {
                        let n = axis(space.normal_axis());
                        (Vector3::zeros(), n, n, n)
                    }
                };
                let col = offsets[i] + j;
                for (row, &full) in rows.iter().enumerate() {
                    let pick = |t: &Vector3<f64>| {
                        if full < 3 {
                            force[full]
                        } else {
                            t[full - 3]
                        }
                    };
                    g[(row, col)] = pick(&torque);
                    g_l[(row, col)] = pick(&torque_l);
                    g_c[(row, col)] = pick(&torque_c);
                }
            }
            let overflow = |what: &str, key: String| {
                Err(InputError::at_key(
                    &key,
                    None,
                    format!("{what}: the normalised grasp map would overflow"),
                ))
            };
            let cols = offsets[i]..offsets[i + 1];
            if !cols
                .clone()
                .all(|c| g_l.column(c).iter().all(|x| x.is_finite()))
            {
                return overflow(
                    "is too small for contacts this far from the object origin",
                    "object.characteristic_length".into(),
                );
            }
            if !cols
                .clone()
                .all(|c| g_c.column(c).iter().all(|x| x.is_finite()))
            {
                return overflow(
                    "is too far from the other contacts",
                    format!("contact[{i}].position"),
                );
            }
            if let Some(gamma) = contact.model.gamma() {
                if !(gamma / length).is_finite() || !(gamma / spread).is_finite() {
                    return overflow(
                        "is too large for this grasp's size",
                        format!("contact[{i}].gamma"),
                    );
                }
            }
        }
        Ok(GraspMap {
            space,
            models,
            offsets,
            g,
            g_l,
            g_c,
            length,
            spread,
            centroid,
            levers: positions
                .iter()
                .map(|x| vector::norm(x.as_slice()))
                .collect(),
        })
    }

    pub fn wrench_dim(&self) -> usize {
        self.g.nrows()
    }

    pub fn columns(&self) -> usize {
        self.g.ncols()
    }

    /// The columns of contact `i`.
    pub fn range(&self, i: usize) -> std::ops::Range<usize> {
        self.offsets[i]..self.offsets[i + 1]
    }

    /// The same grasp with every friction coefficient (μ and γ) multiplied by `scale`: G is
    /// unchanged, the cones nest as `scale` grows.
    pub fn with_friction_scale(&self, scale: f64) -> GraspMap {
        GraspMap {
            models: self
                .models
                .iter()
                .map(|m| m.scaled_friction(scale))
                .collect(),
            ..self.clone()
        }
    }

    /// The models with torsion measured as τ/L (quality, theory §5).
    pub fn models_l(&self) -> Vec<ContactModel> {
        self.models
            .iter()
            .map(|m| m.per_length(self.length))
            .collect()
    }

    /// The models with torsion measured as τ/ℓ (the programs' variables).
    pub fn models_c(&self) -> Vec<ContactModel> {
        self.models
            .iter()
            .map(|m| m.per_length(self.spread))
            .collect()
    }

    /// The column index of contact `i`'s normal force.
    pub fn normal_column(&self, i: usize) -> usize {
        self.offsets[i] + self.models[i].normal_index()
    }

    /// Force entries in the programs' variables (torsion τ/ℓ) in file units (torsion τ).
    pub fn intrinsic_force_to_file(&self, f: &[f64]) -> Vec<f64> {
        self.rescale_torsion(f, self.spread)
    }

    /// Force entries in file units in the programs' variables (torsion τ/ℓ).
    pub fn file_force_to_intrinsic(&self, f: &[f64]) -> Vec<f64> {
        self.rescale_torsion(f, 1.0 / self.spread)
    }

    fn rescale_torsion(&self, f: &[f64], factor: f64) -> Vec<f64> {
        let mut out = f.to_vec();
        for (i, model) in self.models.iter().enumerate() {
            if let Some(k) = model.torsion_index() {
                out[self.offsets[i] + k] *= factor;
            }
        }
        out
    }

    /// An external wrench (file units, at the object origin) as G_c's right-hand side:
    /// force unchanged, torque about c̄ over ℓ. A load with a known point of application
    /// gets its torque about c̄ directly, without cancelling two large torques.
    pub fn intrinsic_wrench(&self, w: &[f64], point: Option<&Vector3<f64>>) -> DVector<f64> {
        let (force, torque) = self.split(w);
        let about_centroid = match point {
            Some(x) => (x - self.centroid).cross(&force),
            None => torque - self.centroid.cross(&force),
        };
        self.join(&force, &(about_centroid / self.spread))
    }

    /// A dual vector u of G_c's rows (a certificate: u · G_c f) as the wrench w of G's rows
    /// with w · G f = u · G_c f, made a unit vector (theory §4's certificates are unit).
    /// Rounding noise of exact zeros is removed from u, whose entries are unit-free; in
    /// file units force and torque entries differ by the length unit, so nothing is
    /// snapped there.
    pub fn intrinsic_dual_to_file(&self, u: &[f64], snap: f64) -> Vec<f64> {
        let u = vector::unit_snapped(u, snap);
        let (uf, ut) = self.split(&u);
        let wt = ut / self.spread;
        let wf = uf - wt.cross(&self.centroid);
        let w = self.join(&wf, &wt);
        vector::try_unit(w.as_slice()).unwrap_or_else(|| w.as_slice().to_vec())
    }

    /// A wrench direction of G's rows (file units) in G_L's coordinates, as a unit vector:
    /// w · G f = u · G_L f_L with torque rows scaled by L.
    pub fn file_dual_to_normalised(&self, w: &[f64]) -> Vec<f64> {
        let scaled: Vec<f64> = w
            .iter()
            .enumerate()
            .map(|(r, &x)| {
                if self.space.is_torque_row(r) {
                    x * self.length
                } else {
                    x
                }
            })
            .collect();
        vector::try_unit(&scaled).unwrap_or(scaled)
    }

    /// A wrench of this space as spatial force and torque vectors.
    fn split(&self, w: &[f64]) -> (Vector3<f64>, Vector3<f64>) {
        match self.space {
            Space::Spatial => (
                Vector3::new(w[0], w[1], w[2]),
                Vector3::new(w[3], w[4], w[5]),
            ),
            Space::Planar => (Vector3::new(w[0], w[1], 0.0), Vector3::new(0.0, 0.0, w[2])),
        }
    }

    fn join(&self, force: &Vector3<f64>, torque: &Vector3<f64>) -> DVector<f64> {
        match self.space {
            Space::Spatial => DVector::from_column_slice(&[
                force.x, force.y, force.z, torque.x, torque.y, torque.z,
            ]),
            Space::Planar => DVector::from_column_slice(&[force.x, force.y, torque.z]),
        }
    }
}

/// The grasp's size max(ℓ, L) that bounds γ (`max_mu` times it; README, "The grasp file
/// format"): ℓ is L where all contacts coincide, as [`GraspMap::new`] takes it (`spread` is
/// then the number 1, not a length). From [`centroid_and_spread`]'s spread and coincidence.
pub fn torsion_size(spread: f64, coincide: bool, length: f64) -> f64 {
    if coincide {
        length
    } else {
        spread.max(length)
    }
}

/// c̄ and ℓ of theory §3: the contacts' centroid and their largest distance from it, computed
/// without overflow where the result is finite (1 when they coincide); and whether they all
/// coincide, when G_c gives them no lever arms. They coincide when every coordinate of every
/// contact is the first contact's to [`crate::settings::COINCIDENCE`] of the larger of the
/// two: the numbers as written are the geometry, and only rounding is forgiven (so contacts
/// 1e200 along x from the origin and ±1 apart in y stay apart, as do two written 1e-12
/// apart at 1e6). Measured from the first contact, not the centroid, whose own rounding
/// grows with their number.
pub fn centroid_and_spread(positions: &[Vector3<f64>]) -> (Vector3<f64>, f64, bool) {
    let k = positions.len().max(1) as f64;
    // Divided first, so that the sum cannot overflow.
    let centroid = positions
        .iter()
        .fold(Vector3::zeros(), |acc, x| acc + x / k);
    let spread = positions
        .iter()
        .map(|x| vector::norm((x - centroid).as_slice()))
        .fold(0.0_f64, f64::max);
    let coincide = positions.first().is_none_or(|first| {
        positions.iter().all(|x| {
            (0..3).all(|j| {
                (x[j] - first[j]).abs()
                    <= crate::settings::COINCIDENCE * x[j].abs().max(first[j].abs())
            })
        })
    });
    if spread > 0.0 && !coincide {
        (centroid, spread, false)
    } else {
        (centroid, 1.0, true)
    }
}

/// The SVD of G_c (theory §3). nalgebra's is tried first on maps of up to
/// [`NALGEBRA_MAX_COLUMNS`] columns (0.6 of faer's time on the usual 6 × 12 map) and kept
/// only if it checks: nalgebra's SVD can return wrong singular values
/// when vectors are requested (dimforge/nalgebra#1172), which would corrupt ranks, so U and
/// V must be orthonormal and U Σ Vᵀ must give the map back, to rounding ([`checked`]).
/// Otherwise faer's is used. A map with fewer columns than rows is padded with zero columns
/// so that U is square and its trailing columns span the left null space.
#[derive(Debug, Clone)]
pub struct Svd {
    /// p × p, columns in descending order of σ.
    u: DMatrix<f64>,
    /// p values, descending (zeros for padding).
    s: Vec<f64>,
    /// max(m, p) × p, columns in descending order of σ.
    v: DMatrix<f64>,
    /// m, the real number of columns.
    m: usize,
}

/// Rank and singular values of G_c, and its SVD for the linear algebra of theory §4.
#[derive(Debug, Clone)]
pub struct Rank {
    pub rank: usize,
    /// Singular values of G_c, descending; min(p, m) of them.
    pub singular_values: Vec<f64>,
    pub svd: Svd,
}

impl Svd {
    pub fn of(a: &DMatrix<f64>) -> Option<Svd> {
        let small = a.ncols() <= NALGEBRA_MAX_COLUMNS;
        small
            .then(|| Svd::by_nalgebra(a))
            .flatten()
            .or_else(|| Svd::by_faer(a))
            .map(Svd::signed)
    }

    /// An SVD from a library's factors, `u(r, j)`, `σ(j)` and `v(r, j)` for j < p, with its
    /// singular values put in descending order.
    fn descending(
        (p, cols, m): (usize, usize, usize),
        u: impl Fn(usize, usize) -> f64,
        s: impl Fn(usize) -> f64,
        v: impl Fn(usize, usize) -> f64,
    ) -> Svd {
        let mut order: Vec<usize> = (0..p).collect();
        order.sort_by(|&i, &j| s(j).total_cmp(&s(i)));
        Svd {
            u: DMatrix::from_fn(p, p, |r, j| u(r, order[j])),
            s: order.iter().map(|&j| s(j)).collect(),
            v: DMatrix::from_fn(cols, p, |r, j| v(r, order[j])),
            m,
        }
    }

    /// nalgebra's SVD (of Gᵀ, which is faster than of G), if it converges and passes
    /// [`checked`].
    fn by_nalgebra(a: &DMatrix<f64>) -> Option<Svd> {
        let (p, m) = a.shape();
        let cols = m.max(p);
        let padded_t = DMatrix::from_fn(cols, p, |c, r| if c < m { a[(r, c)] } else { 0.0 });
        // nalgebra's own tolerance; an iteration cap (its default has none) so that a
        // pathological map goes to faer instead of spinning.
        let svd = nalgebra::linalg::SVD::try_new_unordered(
            padded_t,
            true,
            true,
            5.0 * f64::EPSILON,
            NALGEBRA_MAX_ITER,
        )?;
        // Gᵀ = U' Σ V'ᵀ, so G = V' Σ U'ᵀ.
        let (u_t, v_t, s) = (svd.u?, svd.v_t?, svd.singular_values);
        let svd = Svd::descending(
            (p, cols, m),
            |r, j| v_t[(j, r)],
            |j| s[j],
            |r, j| u_t[(r, j)],
        );
        checked(&svd, a).then_some(svd)
    }

    fn by_faer(a: &DMatrix<f64>) -> Option<Svd> {
        let (p, m) = a.shape();
        let cols = m.max(p);
        let mat = faer::Mat::<f64>::from_fn(p, cols, |r, c| if c < m { a[(r, c)] } else { 0.0 });
        // faer reports non-convergence only for non-finite input, which validation excludes.
        let svd = mat.thin_svd();
        clear_upper_vector_state();
        let svd = svd.ok()?;
        let (u, s, v) = (svd.U(), svd.S().column_vector(), svd.V());
        Some(Svd::descending(
            (p, cols, m),
            |r, j| u[(r, j)],
            |j| s[j],
            |r, j| v[(r, j)],
        ))
    }

    /// Each singular pair (u_j, v_j) signed so that u_j's first entry of at least half its
    /// largest magnitude is positive: a pair's sign is arbitrary, and without this the two
    /// libraries (or two nearby maps) could print opposite unresisted wrenches.
    fn signed(mut self) -> Svd {
        for j in 0..self.u.ncols() {
            let top = self.u.column(j).amax();
            let lead = self
                .u
                .column(j)
                .iter()
                .copied()
                .find(|x| x.abs() >= 0.5 * top);
            if lead.is_some_and(|x| x < 0.0) {
                self.u.column_mut(j).neg_mut();
                self.v.column_mut(j).neg_mut();
            }
        }
        self
    }

    /// Singular values σ_j > `tol` · σ_max.
    pub fn rank(&self, tol: f64) -> usize {
        let smax = self.s.first().copied().unwrap_or(0.0);
        self.s
            .iter()
            .filter(|&&x| x > tol * smax && x > 0.0)
            .count()
    }

    /// `x` with its components along the matrix's range (the left singular vectors of
    /// σ_j > `tol` · σ_max) removed: what is left is orthogonal to every column.
    pub fn off_range(&self, x: &[f64], tol: f64) -> Vec<f64> {
        let p = self.u.nrows();
        let mut out = x.to_vec();
        for j in 0..self.rank(tol) {
            let c: f64 = (0..p).map(|r| self.u[(r, j)] * x[r]).sum();
            for (r, o) in out.iter_mut().enumerate() {
                *o -= self.u[(r, j)] * c;
            }
        }
        out
    }

    /// An orthonormal basis of the directions orthogonal to the range: the left singular
    /// vectors past `rank(tol)`.
    pub fn left_null_basis(&self, tol: f64) -> Vec<Vec<f64>> {
        (self.rank(tol)..self.u.ncols())
            .map(|j| self.u.column(j).iter().copied().collect())
            .collect()
    }

    /// A unit vector w with G_cᵀ w ≈ 0: the left singular vector of the least σ.
    pub fn left_null(&self) -> Vec<f64> {
        let p = self.u.nrows();
        self.u.column(p - 1).iter().copied().collect()
    }

    /// Is `x` (one entry per column) in the row space of the matrix, using its `rank`
    /// largest singular values? Returns the relative residual |x − V Vᵀ x| / |x| and w with
    /// Aᵀ w = V Vᵀ x (exactly Aᵀ w = x when the residual is zero).
    pub fn row_space(&self, x: &[f64], rank: usize) -> (f64, Vec<f64>) {
        let p = self.u.nrows();
        let mut residual: Vec<f64> = x.to_vec();
        residual.resize(self.v.nrows(), 0.0);
        let mut w = vec![0.0; p];
        for j in 0..rank {
            let c: f64 = (0..self.m).map(|k| self.v[(k, j)] * x[k]).sum();
            for (k, r) in residual.iter_mut().enumerate() {
                *r -= self.v[(k, j)] * c;
            }
            for (r, wr) in w.iter_mut().enumerate() {
                *wr += self.u[(r, j)] * c / self.s[j];
            }
        }
        let scale = vector::norm(x);
        let rel = if scale > 0.0 {
            vector::norm(&residual) / scale
        } else {
            0.0
        };
        (rel, w)
    }

    /// A x = `rhs` written with orthonormal rows, on the `rank` largest singular values:
    /// V_rᵀ x = S_r⁻¹ U_rᵀ rhs (rows are the columns of V_r). `None` when `rhs` is off A's
    /// range there (to 1e-9 relative): then no x satisfies A x = rhs.
    pub fn row_form(&self, rhs: &[f64], rank: usize) -> Option<(Vec<Vec<f64>>, Vec<f64>)> {
        let b = self.row_rhs(rhs, rank)?;
        let rows = (0..rank)
            .map(|j| (0..self.m).map(|k| self.v[(k, j)]).collect())
            .collect();
        Some((rows, b))
    }

    /// The right-hand side of [`Svd::row_form`] alone, S_r⁻¹ U_rᵀ rhs (`None` as there).
    pub fn row_rhs(&self, rhs: &[f64], rank: usize) -> Option<Vec<f64>> {
        let p = self.u.nrows();
        let mut residual = rhs.to_vec();
        let mut b = Vec::with_capacity(rank);
        for j in 0..rank {
            let c: f64 = (0..p).map(|r| self.u[(r, j)] * rhs[r]).sum();
            for (r, x) in residual.iter_mut().enumerate() {
                *x -= self.u[(r, j)] * c;
            }
            b.push(c / self.s[j]);
        }
        if vector::norm(&residual) > 1e-9 * vector::norm(rhs) {
            return None;
        }
        Some(b)
    }

    /// Entry `column` of row `j` of [`Svd::row_form`]'s rows (V_r's column j).
    pub fn row_entry(&self, j: usize, column: usize) -> f64 {
        self.v[(column, j)]
    }

    /// A dual vector y of [`Svd::row_form`]'s rows as one of A's rows: w = U_r S_r⁻¹ y, so
    /// that w · A x = y · V_rᵀ x.
    pub fn from_row_dual(&self, y: &[f64], rank: usize) -> Vec<f64> {
        let p = self.u.nrows();
        (0..p)
            .map(|r| (0..rank).map(|j| self.u[(r, j)] * y[j] / self.s[j]).sum())
            .collect()
    }

    /// The least-norm δ with A δ = r (on the `rank` largest singular values): subtracting it
    /// from a solution x of A x ≈ b with residual r = A x − b brings the residual to rounding.
    pub fn least_norm(&self, r: &[f64], rank: usize) -> Vec<f64> {
        let mut delta = vec![0.0; self.m];
        for j in 0..rank {
            let c: f64 = (0..r.len()).map(|k| self.u[(k, j)] * r[k]).sum::<f64>() / self.s[j];
            for (k, d) in delta.iter_mut().enumerate() {
                *d += self.v[(k, j)] * c;
            }
        }
        delta
    }
}

/// Sweeps nalgebra's SVD may take before faer is asked instead (a 6 × 12 map takes a few).
const NALGEBRA_MAX_ITER: usize = 1000;

/// The widest map nalgebra's SVD is tried on: beyond about 16 contacts faer's is as fast
/// (and the check costs as much again).
const NALGEBRA_MAX_COLUMNS: usize = 48;

/// `vzeroupper`, after faer: its matrix-product kernels (assembly, AVX-512 where the CPU
/// has it) return with the upper halves of the vector registers in use, and until they
/// are cleared the SSE code that follows on the thread (the margin solve, writing numbers)
/// runs slower. `grasp analyze` of 1,024 point contacts took 22.3 ms without this and
/// 17.6 ms with it (README, "Speed").
fn clear_upper_vector_state() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        #[target_feature(enable = "avx")]
        fn zero_upper() {
            std::arch::x86_64::_mm256_zeroupper();
        }
        // SAFETY: the CPU has AVX (checked above), all `vzeroupper` needs; it clears only
        // vector registers, which are caller-saved, so none holds a value across the call.
        unsafe { zero_upper() }
    }
}

/// Whether `svd` is an SVD of `a` to rounding: UᵀU = I and VᵀV = I entry by entry, and
/// |U Σ Vᵀ − A| ≤ |A|, both to [`SVD_CHECK`] (Frobenius norms, A padded as in [`Svd`]).
/// Then each σ is within about that much of |A| of the exact one (Weyl), far inside the
/// rank tolerance, whatever nalgebra did on the way.
fn checked(svd: &Svd, a: &DMatrix<f64>) -> bool {
    let (p, m) = a.shape();
    let (u, v, s) = (&svd.u, &svd.v, &svd.s);
    if !s.iter().all(|x| x.is_finite() && *x >= 0.0) {
        return false;
    }
    let orthonormal = |q: &DMatrix<f64>| {
        let rows = q.nrows();
        (0..p).all(|i| {
            (i..p).all(|j| {
                let d: f64 = (0..rows).map(|r| q[(r, i)] * q[(r, j)]).sum();
                let e = if i == j { 1.0 } else { 0.0 };
                (d - e).abs() <= SVD_CHECK
            })
        })
    };
    if !orthonormal(u) || !orthonormal(v) {
        return false;
    }
    // Over the padded map: its zero columns too.
    let mut err = 0.0;
    let mut size = 0.0;
    for c in 0..v.nrows() {
        for r in 0..p {
            let x: f64 = (0..p).map(|j| u[(r, j)] * s[j] * v[(c, j)]).sum();
            let want = if c < m { a[(r, c)] } else { 0.0 };
            err += (x - want).powi(2);
            size += want.powi(2);
        }
    }
    err.is_finite() && err.sqrt() <= SVD_CHECK * size.sqrt()
}

/// How far from exact a checked SVD may be, relative: a few hundred roundings.
const SVD_CHECK: f64 = 1e-13;

/// Rank and singular values of G_c (theory §3).
pub fn rank(map: &GraspMap, settings: &Settings) -> Rank {
    let p = map.wrench_dim();
    let m = map.columns();
    let svd = Svd::of(&map.g_c).unwrap_or_else(|| Svd {
        u: DMatrix::identity(p, p),
        s: vec![0.0; p],
        v: DMatrix::zeros(m.max(p), p),
        m,
    });
    Rank {
        rank: svd.rank(settings.rank_tolerance),
        singular_values: svd.s.iter().take(m.min(p)).copied().collect(),
        svd,
    }
}

/// Singular values of G_L, descending, min(p, m) of them (theory §5's measures).
pub fn singular_values_l(map: &GraspMap) -> Vec<f64> {
    let (p, m) = map.g_l.shape();
    match Svd::of(&map.g_l) {
        Some(svd) => svd.s.into_iter().take(m.min(p)).collect(),
        None => vec![0.0; m.min(p)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_chacha::rand_core::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// A p × m matrix of rank at most `r`, entries of size `scale`.
    fn random(rng: &mut ChaCha8Rng, p: usize, m: usize, r: usize, scale: f64) -> DMatrix<f64> {
        let mut draw = |rows, cols| {
            DMatrix::from_fn(rows, cols, |_, _| {
                let x: f64 = StandardNormal.sample(&mut *rng);
                x
            })
        };
        let left = draw(p, r);
        let right = draw(r, m);
        left * right * scale
    }

    #[test]
    fn nalgebras_checked_svd_agrees_with_faers() {
        let mut rng = ChaCha8Rng::seed_from_u64(1172);
        let (mut cases, mut by_nalgebra) = (0, 0);
        for p in [3, 6] {
            for m in 1..=30 {
                for r in 1..=p.min(m) {
                    for scale in [1e-9, 1.0, 1e9] {
                        let a = random(&mut rng, p, m, r, scale);
                        // Each signed, as `Svd::of` gives them.
                        let faer = Svd::by_faer(&a)
                            .map(Svd::signed)
                            .expect("faer converges on finite input");
                        cases += 1;
                        let Some(ours) = Svd::by_nalgebra(&a).map(Svd::signed) else {
                            continue;
                        };
                        by_nalgebra += 1;
                        let smax = faer.s[0];
                        for (x, y) in ours.s.iter().zip(&faer.s) {
                            assert!(
                                (x - y).abs() <= 1e-12 * smax,
                                "{p}×{m} rank {r}: σ {x} vs {y}"
                            );
                        }
                        assert_eq!(ours.rank(1e-9), faer.rank(1e-9), "{p}×{m} rank {r}");
                        // Signed alike: a singular vector of a well-separated σ is the same
                        // vector from either library, not its negative.
                        for j in 0..r {
                            let gap = (0..p)
                                .filter(|&i| i != j)
                                .map(|i| (faer.s[i] - faer.s[j]).abs())
                                .fold(f64::INFINITY, f64::min);
                            if gap > 1e-3 * smax {
                                let d = (ours.u.column(j) - faer.u.column(j)).amax();
                                assert!(d <= 1e-8, "{p}×{m} rank {r}: u_{j} differs by {d}");
                            }
                        }
                        assert_eq!(ours.rank(1e-9), r, "{p}×{m} rank {r}");
                        // U's trailing columns span the left null space: orthogonal to A.
                        for j in r..p {
                            let u = ours.u.column(j);
                            let leak = (u.transpose() * &a).amax();
                            assert!(leak <= 1e-12 * smax, "{p}×{m} rank {r}: uᵀA = {leak}");
                        }
                    }
                }
            }
        }
        // The point of the nalgebra path: it is the one nearly always taken.
        assert!(by_nalgebra * 10 >= cases * 9, "{by_nalgebra} of {cases}");
    }

    #[test]
    fn an_svd_that_does_not_give_the_map_back_fails_its_check() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let a = random(&mut rng, 6, 12, 6, 1.0);
        let good = Svd::by_faer(&a).unwrap();
        assert!(checked(&good, &a));
        // One singular value off by 1e-10 relative: U Σ Vᵀ is no longer A.
        let mut wrong = good.clone();
        wrong.s[2] *= 1.0 + 1e-10;
        assert!(!checked(&wrong, &a));
        // Two singular values swapped (the vectors not): the kind of error nalgebra#1172 is.
        let mut swapped = good.clone();
        swapped.s.swap(0, 5);
        assert!(!checked(&swapped, &a));
        // U not orthonormal, though U Σ Vᵀ is A: a column scaled, its σ scaled back.
        let mut skewed = good.clone();
        skewed.u.column_mut(1).scale_mut(2.0);
        skewed.s[1] /= 2.0;
        assert!(!checked(&skewed, &a));
        let mut negative = good;
        negative.s[5] = -negative.s[5];
        assert!(!checked(&negative, &a));
    }
}
