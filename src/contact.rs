//! Contact models (theory §2, chapter Table 5.2): each model's basis, friction cone, support
//! function and dual-cone test live here, and closure, quality and loads all use them.
//!
//! A contact's force vector `f` has one entry per basis column, in the order of the table.
//! The solvers use unit-free variables ([`crate::grasp_map::GraspMap`]): there a soft
//! finger's fourth entry is its torque about the normal divided by L, and `gamma` is γ/L.

use serde::Serialize;

/// Wrench space of a grasp.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Space {
    /// Wrenches (fx, fy, fz, τx, τy, τz) ∈ R⁶.
    Spatial,
    /// Wrenches (fx, fy, τz) ∈ R³.
    Planar,
}

impl Space {
    /// p, the wrench dimension.
    pub fn wrench_dim(self) -> usize {
        match self {
            Space::Spatial => 6,
            Space::Planar => 3,
        }
    }

    /// Number of coordinates of a position or direction (3 or 2).
    pub fn dim(self) -> usize {
        match self {
            Space::Spatial => 3,
            Space::Planar => 2,
        }
    }

    /// Rows of the spatial wrench that make up this space's wrench (planar: fx, fy, τz).
    pub fn wrench_rows(self) -> &'static [usize] {
        match self {
            Space::Spatial => &[0, 1, 2, 3, 4, 5],
            Space::Planar => &[0, 1, 5],
        }
    }

    /// Whether wrench row `r` (in this space) is a torque row.
    pub fn is_torque_row(self, r: usize) -> bool {
        r >= self.dim()
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Space::Spatial => "spatial",
            Space::Planar => "planar",
        }
    }
}

/// The contact types of the file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ContactType {
    Frictionless,
    PointWithFriction,
    SoftFinger,
}

impl ContactType {
    pub const NAMES: [&'static str; 3] = ["frictionless", "point-with-friction", "soft-finger"];

    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "frictionless" => Some(ContactType::Frictionless),
            "point-with-friction" => Some(ContactType::PointWithFriction),
            "soft-finger" => Some(ContactType::SoftFinger),
            _ => None,
        }
    }

    pub fn as_str(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

/// One basis column of a contact, in the contact frame: a force along an axis or a torque
/// about one (axis 0 = x, 1 = y, 2 = z).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Basis {
    Force(usize),
    Torque(usize),
}

/// A contact model with its coefficients: what closure, quality and loads need of it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cone {
    pub kind: ContactType,
    pub space: Space,
    /// Coulomb friction (0 for frictionless).
    pub mu: f64,
    /// Torsional friction (0 unless soft finger); γ/L in unit-free variables.
    pub gamma: f64,
}

impl Cone {
    /// Basis columns B_ci in table order (theory §2).
    pub fn basis(&self) -> &'static [Basis] {
        use Basis::*;
        match (self.space, self.kind) {
            (Space::Spatial, ContactType::Frictionless) => &[Force(2)],
            (Space::Spatial, ContactType::PointWithFriction) => &[Force(0), Force(1), Force(2)],
            (Space::Spatial, ContactType::SoftFinger) => &[Force(0), Force(1), Force(2), Torque(2)],
            (Space::Planar, ContactType::Frictionless) => &[Force(1)],
            // Soft fingers are refused in the plane at validation; treat like point contacts.
            (Space::Planar, _) => &[Force(0), Force(1)],
        }
    }

    /// m_i, the number of columns of this contact in G.
    #[inline]
    pub fn columns(&self) -> usize {
        self.basis().len()
    }

    /// Index, inside this contact's columns, of the normal force.
    #[inline]
    pub fn normal_index(&self) -> usize {
        match (self.space, self.kind) {
            (_, ContactType::Frictionless) => 0,
            (Space::Spatial, _) => 2,
            (Space::Planar, _) => 1,
        }
    }

    /// Indices of the tangential force entries (0, 1 or 2 of them).
    #[inline]
    pub fn tangent_indices(&self) -> &'static [usize] {
        match (self.space, self.kind) {
            (_, ContactType::Frictionless) => &[],
            (Space::Spatial, _) => &[0, 1],
            (Space::Planar, _) => &[0],
        }
    }

    /// Index of the torsion entry of a soft finger.
    #[inline]
    pub fn torsion_index(&self) -> Option<usize> {
        (self.kind == ContactType::SoftFinger && self.space == Space::Spatial).then_some(3)
    }

    /// Support function of the cone section S_i = {f ∈ FC_i : f_n ≤ 1} (theory §5):
    /// h_i(a) = max(0, a_n + μ‖a_t‖ + γ|a_4|), with its maximiser written into `f`.
    #[inline]
    pub fn support(&self, a: &[f64], f: &mut [f64]) -> f64 {
        f.iter_mut().for_each(|v| *v = 0.0);
        let n = self.normal_index();
        let mut value = a[n];
        let t = self.tangent_indices();
        let at = t.iter().map(|&i| a[i] * a[i]).sum::<f64>().sqrt();
        value += self.mu * at;
        let torsion = self.torsion_index();
        if let Some(k) = torsion {
            value += self.gamma * a[k].abs();
        }
        if value <= 0.0 {
            return 0.0;
        }
        f[n] = 1.0;
        if at > 0.0 {
            let scale = self.mu / at;
            for &i in t {
                f[i] = a[i] * scale;
            }
        }
        if let Some(k) = torsion {
            f[k] = self.gamma * a[k].signum();
        }
        value
    }

    /// How far `a` is inside the dual cone FC_i*: a_n − μ‖a_t‖ − γ|a_4|. Non-negative
    /// means a · f ≥ 0 for every f ∈ FC_i (the test of theory §4's certificates).
    pub fn dual_slack(&self, a: &[f64]) -> f64 {
        let t = self.tangent_indices();
        let at = t.iter().map(|&i| a[i] * a[i]).sum::<f64>().sqrt();
        let mut s = a[self.normal_index()] - self.mu * at;
        if let Some(k) = self.torsion_index() {
            s -= self.gamma * a[k].abs();
        }
        s
    }

    /// How far `f` is inside FC_i: min(μ f_n − ‖f_t‖, γ f_n − |f_4|, f_n), the quantity the
    /// margin program of theory §4 maximises (for frictionless contacts just f_n).
    pub fn primal_slack(&self, f: &[f64]) -> f64 {
        let fn_ = f[self.normal_index()];
        let t = self.tangent_indices();
        if t.is_empty() {
            return fn_;
        }
        let ft = t.iter().map(|&i| f[i] * f[i]).sum::<f64>().sqrt();
        let mut s = self.mu * fn_ - ft;
        if let Some(k) = self.torsion_index() {
            s = s.min(self.gamma * fn_ - f[k].abs());
        }
        s
    }
}

/// One linear expression over a contact's force entries, plus a multiple of the margin
/// variable s of theory §4 (`margin` is its coefficient: −1 where the program asks the
/// expression to exceed s, 0 in the plain cone).
#[derive(Debug, Clone, PartialEq)]
pub struct Expr {
    pub terms: Vec<(usize, f64)>,
    pub margin: f64,
    /// A soft finger's torsion row (theory §4 writes its margin in the file's units).
    pub torsion: bool,
}

/// The cones that make up FC_i, as expressions in the contact's entries.
#[derive(Debug, Clone, PartialEq)]
pub enum Block {
    /// Each expression ≥ 0.
    Nonneg(Vec<Expr>),
    /// (t, x…) with ‖x‖ ≤ t.
    Soc(Vec<Expr>),
}

impl Cone {
    /// FC_i as conic blocks (theory §4's constraints: f ∈ FC_i when s = 0).
    pub fn blocks(&self) -> Vec<Block> {
        let n = self.normal_index();
        let e = |terms: Vec<(usize, f64)>, margin: f64| Expr {
            terms,
            margin,
            torsion: false,
        };
        let torsion = |terms: Vec<(usize, f64)>| Expr {
            terms,
            margin: -1.0,
            torsion: true,
        };
        match (self.space, self.kind) {
            (_, ContactType::Frictionless) => vec![Block::Nonneg(vec![e(vec![(n, 1.0)], -1.0)])],
            (Space::Planar, _) => vec![Block::Nonneg(vec![
                e(vec![(n, self.mu), (0, -1.0)], -1.0),
                e(vec![(n, self.mu), (0, 1.0)], -1.0),
            ])],
            (Space::Spatial, kind) => {
                let mut blocks = vec![Block::Soc(vec![
                    e(vec![(n, self.mu)], -1.0),
                    e(vec![(0, 1.0)], 0.0),
                    e(vec![(1, 1.0)], 0.0),
                ])];
                if kind == ContactType::SoftFinger {
                    blocks.push(Block::Nonneg(vec![
                        torsion(vec![(n, self.gamma), (3, -1.0)]),
                        torsion(vec![(n, self.gamma), (3, 1.0)]),
                    ]));
                }
                blocks
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn soft() -> Cone {
        Cone {
            kind: ContactType::SoftFinger,
            space: Space::Spatial,
            mu: 0.5,
            gamma: 0.2,
        }
    }

    #[test]
    fn support_is_attained_by_its_maximiser() {
        let c = soft();
        let a = [3.0, 4.0, 1.0, -2.0];
        let mut f = [0.0; 4];
        let h = c.support(&a, &mut f);
        // 1 + 0.5·5 + 0.2·2
        assert!((h - 3.9).abs() < 1e-12);
        let af: f64 = a.iter().zip(&f).map(|(x, y)| x * y).sum();
        assert!((af - h).abs() < 1e-12);
        // the maximiser lies on the cone section's boundary
        assert!(c.primal_slack(&f).abs() < 1e-12);
        assert_eq!(f[2], 1.0);
    }

    #[test]
    fn support_is_zero_when_the_cone_points_away() {
        let c = soft();
        let mut f = [9.0; 4];
        assert_eq!(c.support(&[0.0, 0.0, -1.0, 0.0], &mut f), 0.0);
        assert_eq!(f, [0.0; 4]);
    }

    #[test]
    fn dual_slack_matches_definition() {
        let c = soft();
        // on the boundary of the dual cone: a_n = μ‖a_t‖ + γ|a_4|
        assert!(c.dual_slack(&[3.0, 4.0, 2.7, 1.0]).abs() < 1e-12);
        let planar = Cone {
            kind: ContactType::PointWithFriction,
            space: Space::Planar,
            mu: 0.3,
            gamma: 0.0,
        };
        assert_eq!(planar.basis().len(), 2);
        assert!((planar.dual_slack(&[-1.0, 1.0]) - 0.7).abs() < 1e-12);
    }
}
