//! The grasp map G (theory §2) and its rank on the length-normalised map (theory §3).

use nalgebra::{DMatrix, DVector, Vector3};

use crate::contact::{Basis, Cone, Space};
use crate::model::Grasp;
use crate::settings::Settings;

/// G in the file's units; G_n = D G, its torque rows divided by L (theory §3); and G_u,
/// the unit-free map the solvers use.
///
/// G_u differs from G_n only for soft fingers: their torsion variable is the contact torque
/// divided by L (column × L) and their cone uses γ/L. Every force, cone and wrench in G_u
/// is then free of the length unit, which keeps verdicts, certificates, loads and quality
/// unit-independent and the conic programs well scaled. Without soft fingers G_u = G_n.
#[derive(Debug, Clone)]
pub struct GraspMap {
    pub space: Space,
    /// p × m, in the file's units.
    pub g: DMatrix<f64>,
    /// p × m, length-normalised as theory §3 writes it (singular values, rank).
    pub g_n: DMatrix<f64>,
    /// p × m, unit-free (see above).
    pub g_u: DMatrix<f64>,
    /// L of theory §3.
    pub length: f64,
    /// Each contact's cone in unit-free variables (soft fingers: γ/L).
    pub cones: Vec<Cone>,
    /// First column of each contact in G (and `offsets[k] = m`).
    pub offsets: Vec<usize>,
}

impl GraspMap {
    pub fn new(grasp: &Grasp) -> Self {
        let space = grasp.space;
        let p = space.wrench_dim();
        let length = grasp.characteristic_length();
        let cones: Vec<Cone> = grasp
            .contacts
            .iter()
            .map(|c| Cone {
                kind: c.kind,
                space,
                mu: c.mu.unwrap_or(0.0),
                gamma: c.gamma.unwrap_or(0.0) / length,
            })
            .collect();
        let mut offsets = Vec::with_capacity(cones.len() + 1);
        let mut m = 0;
        for cone in &cones {
            offsets.push(m);
            m += cone.columns();
        }
        offsets.push(m);

        let mut g = DMatrix::zeros(p, m);
        let mut g_n = DMatrix::zeros(p, m);
        let mut g_u = DMatrix::zeros(p, m);
        let rows = space.wrench_rows();
        for (i, (contact, cone)) in grasp.contacts.iter().zip(&cones).enumerate() {
            for (j, basis) in cone.basis().iter().enumerate() {
                // Ad^T_{g_oc^-1} applied to a basis wrench (theory §1).
                let (force, torque, torsion) = match *basis {
                    Basis::Force(axis) => {
                        let dir: Vector3<f64> = contact.rotation.column(axis).into();
                        (dir, contact.position.cross(&dir), false)
                    }
                    Basis::Torque(axis) => {
                        (Vector3::zeros(), contact.rotation.column(axis).into(), true)
                    }
                };
                let full = [force.x, force.y, force.z, torque.x, torque.y, torque.z];
                let col = offsets[i] + j;
                for (r, &fr) in rows.iter().enumerate() {
                    g[(r, col)] = full[fr];
                    g_n[(r, col)] = if space.is_torque_row(r) {
                        full[fr] / length
                    } else {
                        full[fr]
                    };
                    g_u[(r, col)] = if torsion { full[fr] } else { g_n[(r, col)] };
                }
            }
        }
        GraspMap {
            space,
            g,
            g_n,
            g_u,
            length,
            cones,
            offsets,
        }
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

    /// D w: torque rows divided by L. It takes a wrench in file units to normalised
    /// coordinates, and a dual vector of G_n's rows (a certificate) to file units.
    pub fn normalise_wrench(&self, w: &[f64]) -> DVector<f64> {
        DVector::from_iterator(
            w.len(),
            w.iter().enumerate().map(|(r, &x)| {
                if self.space.is_torque_row(r) {
                    x / self.length
                } else {
                    x
                }
            }),
        )
    }

    /// D⁻¹ u as a unit vector: a wrench direction in file units in normalised coordinates.
    pub fn direction_in_normalised(&self, u: &[f64]) -> Vec<f64> {
        let w: Vec<f64> = u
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
        unit(&w)
    }

    /// Whether G_u differs from G_n (soft fingers with L ≠ 1).
    pub fn has_scaled_torsion(&self) -> bool {
        self.length != 1.0 && self.cones.iter().any(|c| c.torsion_index().is_some())
    }

    /// A unit-free force vector (torsion entries = torque / L) in the file's units.
    pub fn to_file_units(&self, f: &[f64]) -> Vec<f64> {
        let mut out = f.to_vec();
        for (i, cone) in self.cones.iter().enumerate() {
            if let Some(k) = cone.torsion_index() {
                out[self.offsets[i] + k] *= self.length;
            }
        }
        out
    }

    /// Rows of G, for the report.
    pub fn rows(&self) -> Vec<Vec<f64>> {
        (0..self.g.nrows())
            .map(|r| self.g.row(r).iter().copied().collect())
            .collect()
    }
}

/// Rank, singular values and (when deficient) a left-null-space wrench of G_n.
#[derive(Debug, Clone)]
pub struct Rank {
    pub rank: usize,
    /// Singular values of G_n, descending; min(p, m) of them.
    pub singular_values: Vec<f64>,
    /// A unit wrench w (file units) with Gᵀ w = 0, when rank < p.
    pub left_null: Option<Vec<f64>>,
    /// When no internal force exists at all (no f with G f = 0 and Σ f_normal = 1): a
    /// normalised-coordinates wrench w with G_nᵀ w = N (N = 1 on every normal column), so
    /// that w · G_n f = Σ f_normal ≥ 0 on the cones. `None` when internal forces exist.
    pub no_internal_force: Option<Vec<f64>>,
}

/// SVD of G_n (theory §3), by faer: nalgebra's SVD can return wrong singular values when
/// vectors are requested (dimforge/nalgebra#1172), which would corrupt ranks. A map with fewer
/// columns than rows is padded with zero columns so that U is square and its trailing
/// columns span the left null space.
pub fn rank(map: &GraspMap, settings: &Settings) -> Rank {
    let p = map.wrench_dim();
    let m = map.columns();
    let cols = m.max(p);
    let a = faer::Mat::<f64>::from_fn(p, cols, |r, c| if c < m { map.g_n[(r, c)] } else { 0.0 });
    let Ok(svd) = a.thin_svd() else {
        // faer reports non-convergence only for non-finite input, which validation excludes.
        return Rank {
            rank: 0,
            singular_values: vec![f64::NAN; m.min(p)],
            left_null: None,
            no_internal_force: None,
        };
    };
    let (u, s, v) = (svd.U(), svd.S().column_vector(), svd.V());
    let mut order: Vec<usize> = (0..p).collect();
    order.sort_by(|&i, &j| s[j].total_cmp(&s[i]));
    let sv: Vec<f64> = order.iter().map(|&i| s[i]).collect();
    let smax = sv.first().copied().unwrap_or(0.0);
    let rank = sv
        .iter()
        .filter(|&&x| x > settings.rank_tolerance * smax && x > 0.0)
        .count();
    // G_nᵀ w = Gᵀ (D w): the wrench in file units is D w.
    let to_raw = |w: Vec<f64>| unit(map.normalise_wrench(&w).as_slice());
    // The left singular vector of the smallest singular value.
    let left_null = (rank < p).then(|| to_raw((0..p).map(|r| u[(r, order[p - 1])]).collect()));
    let no_internal_force = {
        // Is N (1 on every normal column) in the row space of G_n? Then G_n f = 0 forces
        // Σ f_normal = 0, and w = Σ_j u_j (v_j · N) / σ_j has G_nᵀ w = N.
        let mut normal = DVector::zeros(cols);
        for (i, c) in map.cones.iter().enumerate() {
            normal[map.offsets[i] + c.normal_index()] = 1.0;
        }
        let mut residual = normal.clone();
        let mut w = vec![0.0; p];
        for &j in order.iter().take(rank) {
            let c: f64 = (0..cols).map(|k| v[(k, j)] * normal[k]).sum();
            for k in 0..cols {
                residual[k] -= v[(k, j)] * c;
            }
            for (r, wr) in w.iter_mut().enumerate() {
                *wr += u[(r, j)] * c / s[j];
            }
        }
        (residual.norm() <= 1e-9 * normal.norm()).then_some(w)
    };
    Rank {
        rank,
        singular_values: sv.into_iter().take(m.min(p)).collect(),
        left_null,
        no_internal_force,
    }
}

/// `v / |v|` (zero stays zero), with entries below 1e-14 (rounding noise of an exact zero)
/// set to 0 so that certificates read cleanly.
pub fn unit(v: &[f64]) -> Vec<f64> {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n > 0.0 {
        v.iter()
            .map(|x| x / n)
            .map(|x| if x.abs() < 1e-14 { 0.0 } else { x })
            .collect()
    } else {
        v.to_vec()
    }
}
