//! The grasp map G (theory §2) and its rank on the length-normalised map (theory §3).

use nalgebra::{DMatrix, DVector, Vector3};

use crate::contact::{Basis, Cone, Space};
use crate::model::Grasp;
use crate::settings::Settings;

/// G in the file's units, and G_n = D G, the same map with its torque rows divided by L
/// (theory §3). Contact forces keep the file's units in both.
#[derive(Debug, Clone)]
pub struct GraspMap {
    pub space: Space,
    /// p × m, in the file's units.
    pub g: DMatrix<f64>,
    /// p × m, length-normalised.
    pub g_n: DMatrix<f64>,
    /// L of theory §3.
    pub length: f64,
    /// Each contact's cone.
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
                gamma: c.gamma.unwrap_or(0.0),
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
        let rows = space.wrench_rows();
        for (i, (contact, cone)) in grasp.contacts.iter().zip(&cones).enumerate() {
            for (j, basis) in cone.basis().iter().enumerate() {
                // Ad^T_{g_oc^-1} applied to a basis wrench (theory §1).
                let (force, torque) = match *basis {
                    Basis::Force(axis) => {
                        let dir: Vector3<f64> = contact.rotation.column(axis).into();
                        (dir, contact.position.cross(&dir))
                    }
                    Basis::Torque(axis) => (Vector3::zeros(), contact.rotation.column(axis).into()),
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
                }
            }
        }
        GraspMap {
            space,
            g,
            g_n,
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

    /// Torque rows divided by L: the map from raw wrenches to normalised ones.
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
}

/// SVD of G_n (theory §3). A map with fewer columns than rows is padded with zero columns so
/// that U is square and its trailing columns span the left null space.
pub fn rank(map: &GraspMap, settings: &Settings) -> Rank {
    let p = map.wrench_dim();
    let m = map.columns();
    let a = if m < p {
        let mut a = DMatrix::zeros(p, p);
        a.columns_mut(0, m).copy_from(&map.g_n);
        a
    } else {
        map.g_n.clone()
    };
    let svd = a.svd(true, false);
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&i, &j| svd.singular_values[j].total_cmp(&svd.singular_values[i]));
    let sv: Vec<f64> = order.iter().map(|&i| svd.singular_values[i]).collect();
    let smax = sv.first().copied().unwrap_or(0.0);
    let rank = sv
        .iter()
        .filter(|&&s| s > settings.rank_tolerance * smax && s > 0.0)
        .count();
    let left_null = (rank < p).then(|| {
        let u = svd.u.as_ref().expect("U was requested");
        // The left singular vector of the smallest singular value; G_nᵀ w = 0 ⇔ Gᵀ (D w) = 0.
        let w: Vec<f64> = u.column(order[p - 1]).iter().copied().collect();
        let raw: Vec<f64> = (0..p)
            .map(|r| {
                if map.space.is_torque_row(r) {
                    w[r] / map.length
                } else {
                    w[r]
                }
            })
            .collect();
        unit(&raw)
    });
    Rank {
        rank,
        singular_values: sv.into_iter().take(m.min(p)).collect(),
        left_null,
    }
}

/// `v / |v|` (zero stays zero).
pub fn unit(v: &[f64]) -> Vec<f64> {
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n > 0.0 {
        v.iter().map(|x| x / n).collect()
    } else {
        v.to_vec()
    }
}
