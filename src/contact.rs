//! Contact models (theory §2, chapter Table 5.2): each model's basis, friction cone, support
//! function and dual-cone test live here, and closure, quality and loads all use them.
//!
//! A contact's force vector `f` has one entry per basis column, in the order of the table.
//! The same model type serves every scaling of the torsion variable: in the file's units
//! `gamma` is γ (a length) and the torsion entry is τ; the programs and quality measure
//! torsion as τ/ℓ or τ/L (theory §3), and use the model made by [`ContactModel::per_length`].

/// Wrench space of a grasp.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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

    /// The contact-frame axis (0 = x, 1 = y, 2 = z) of the inward normal (theory §2).
    pub fn normal_axis(self) -> usize {
        match self {
            Space::Spatial => 2,
            Space::Planar => 1,
        }
    }
}

/// The contact types of the file format (`type = "…"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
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

    pub fn uses_mu(self) -> bool {
        self != ContactType::Frictionless
    }

    pub fn uses_gamma(self) -> bool {
        self == ContactType::SoftFinger
    }
}

/// A contact model with exactly its coefficients: only legal combinations exist (no soft
/// finger in the plane, no μ on a frictionless contact). Built by [`ContactModel::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ContactModel {
    /// A normal force only (spatial or planar).
    Frictionless,
    /// Planar Coulomb friction: |f_t| ≤ μ f_n.
    PlanarFriction { mu: f64 },
    /// Spatial Coulomb friction: ‖(f_x, f_y)‖ ≤ μ f_n.
    PointFriction { mu: f64 },
    /// Coulomb friction plus torsion about the normal: |τ| ≤ γ f_n.
    SoftFinger { mu: f64, gamma: f64 },
}

/// Why a contact model cannot be built from a type and coefficients.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ModelError {
    #[error("soft fingers do not exist in the plane")]
    SoftFingerInPlane,
    #[error("this contact type needs mu")]
    MissingMu,
    #[error("this contact type needs gamma")]
    MissingGamma,
    #[error("mu has no meaning for this contact type")]
    UnusedMu,
    #[error("gamma has no meaning for this contact type")]
    UnusedGamma,
}

/// One basis column of a contact, in its frame: a force along the normal, along a tangent
/// (0 = the frame's x axis, 1 = its y axis), or a torque about the normal.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Column {
    Tangent(usize),
    Normal,
    Torsion,
}

/// What a row of a contact's cone measures, for programs that add a margin to it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowRole {
    /// A slack that the margin program asks to exceed s (a friction or normal-force row).
    Slack,
    /// A torsion slack: measured in the torsion variable's units.
    TorsionSlack,
    /// A member of a second-order cone's tail (‖tail‖ ≤ head).
    Tail,
}

/// One row of a cone: Σ coefficient · f[index] over the contact's own entries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConeRow {
    pub terms: [(usize, f64); 2],
    pub len: usize,
    pub role: RowRole,
}

impl ConeRow {
    fn new(terms: &[(usize, f64)], role: RowRole) -> Self {
        let mut t = [(0, 0.0); 2];
        t[..terms.len()].copy_from_slice(terms);
        ConeRow {
            terms: t,
            len: terms.len(),
            role,
        }
    }

    pub fn terms(&self) -> &[(usize, f64)] {
        &self.terms[..self.len]
    }
}

/// FC_i as conic blocks: each row ≥ 0, or (head, tail…) in a second-order cone.
#[derive(Debug, Clone, PartialEq)]
pub enum ConeBlock {
    Nonneg(Vec<ConeRow>),
    SecondOrder(Vec<ConeRow>),
}

impl ContactModel {
    /// The one constructor: a file's type and coefficients in a given space.
    pub fn new(
        space: Space,
        kind: ContactType,
        mu: Option<f64>,
        gamma: Option<f64>,
    ) -> Result<Self, ModelError> {
        use ContactType::*;
        match (kind, mu, gamma) {
            (SoftFinger, _, _) if space == Space::Planar => Err(ModelError::SoftFingerInPlane),
            (Frictionless, Some(_), _) => Err(ModelError::UnusedMu),
            (Frictionless | PointWithFriction, _, Some(_)) => Err(ModelError::UnusedGamma),
            (Frictionless, None, None) => Ok(ContactModel::Frictionless),
            (PointWithFriction | SoftFinger, None, _) => Err(ModelError::MissingMu),
            (PointWithFriction, Some(mu), None) => Ok(match space {
                Space::Spatial => ContactModel::PointFriction { mu },
                Space::Planar => ContactModel::PlanarFriction { mu },
            }),
            (SoftFinger, Some(_), None) => Err(ModelError::MissingGamma),
            (SoftFinger, Some(mu), Some(gamma)) => Ok(ContactModel::SoftFinger { mu, gamma }),
        }
    }

    /// The file format's name of this model.
    pub fn kind(&self) -> ContactType {
        match self {
            ContactModel::Frictionless => ContactType::Frictionless,
            ContactModel::PlanarFriction { .. } | ContactModel::PointFriction { .. } => {
                ContactType::PointWithFriction
            }
            ContactModel::SoftFinger { .. } => ContactType::SoftFinger,
        }
    }

    pub fn mu(&self) -> Option<f64> {
        match *self {
            ContactModel::Frictionless => None,
            ContactModel::PlanarFriction { mu }
            | ContactModel::PointFriction { mu }
            | ContactModel::SoftFinger { mu, .. } => Some(mu),
        }
    }

    pub fn gamma(&self) -> Option<f64> {
        match *self {
            ContactModel::SoftFinger { gamma, .. } => Some(gamma),
            _ => None,
        }
    }

    /// The same model with its torsion variable measured as τ/`length` (so γ becomes
    /// γ/`length`); models without torsion are unchanged.
    pub fn per_length(self, length: f64) -> Self {
        match self {
            ContactModel::SoftFinger { mu, gamma } => ContactModel::SoftFinger {
                mu,
                gamma: gamma / length,
            },
            other => other,
        }
    }

    /// The same model with every friction coefficient (μ and γ) multiplied by `scale`.
    pub fn scaled_friction(self, scale: f64) -> Self {
        match self {
            ContactModel::Frictionless => ContactModel::Frictionless,
            ContactModel::PlanarFriction { mu } => ContactModel::PlanarFriction { mu: mu * scale },
            ContactModel::PointFriction { mu } => ContactModel::PointFriction { mu: mu * scale },
            ContactModel::SoftFinger { mu, gamma } => ContactModel::SoftFinger {
                mu: mu * scale,
                gamma: gamma * scale,
            },
        }
    }

    /// Basis columns B_ci in table order (theory §2).
    pub fn basis(&self) -> &'static [Column] {
        use Column::*;
        match self {
            ContactModel::Frictionless => &[Normal],
            ContactModel::PlanarFriction { .. } => &[Tangent(0), Normal],
            ContactModel::PointFriction { .. } => &[Tangent(0), Tangent(1), Normal],
            ContactModel::SoftFinger { .. } => &[Tangent(0), Tangent(1), Normal, Torsion],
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
        match self {
            ContactModel::Frictionless => 0,
            ContactModel::PlanarFriction { .. } => 1,
            ContactModel::PointFriction { .. } | ContactModel::SoftFinger { .. } => 2,
        }
    }

    /// Indices of the tangential force entries (0, 1 or 2 of them).
    #[inline]
    pub fn tangent_indices(&self) -> &'static [usize] {
        match self {
            ContactModel::Frictionless => &[],
            ContactModel::PlanarFriction { .. } => &[0],
            ContactModel::PointFriction { .. } | ContactModel::SoftFinger { .. } => &[0, 1],
        }
    }

    /// Index of the torsion entry of a soft finger.
    #[inline]
    pub fn torsion_index(&self) -> Option<usize> {
        matches!(self, ContactModel::SoftFinger { .. }).then_some(3)
    }

    /// (μ, γ) with zeros where the model has none, for the closed forms below.
    #[inline]
    fn coefficients(&self) -> (f64, f64) {
        (self.mu().unwrap_or(0.0), self.gamma().unwrap_or(0.0))
    }

    /// Support function of the cone section S_i = {f ∈ FC_i : f_n ≤ 1} (theory §5):
    /// h_i(a) = max(0, a_n + μ‖a_t‖ + γ|a_4|), with its maximiser written into `f`.
    #[inline]
    pub fn support(&self, a: &[f64], f: &mut [f64]) -> f64 {
        f.iter_mut().for_each(|v| *v = 0.0);
        let (mu, gamma) = self.coefficients();
        let n = self.normal_index();
        let t = self.tangent_indices();
        let at = tangential_norm(t, a);
        let mut value = a[n] + mu * at;
        let torsion = self.torsion_index();
        if let Some(k) = torsion {
            value += gamma * a[k].abs();
        }
        if value <= 0.0 {
            return 0.0;
        }
        f[n] = 1.0;
        if at > 0.0 {
            let scale = mu / at;
            for &i in t {
                f[i] = a[i] * scale;
            }
        }
        if let Some(k) = torsion {
            f[k] = gamma * a[k].signum();
        }
        value
    }

    /// [`ContactModel::support`] on the N-edge inscribed pyramid of the spatial friction
    /// cone (edges μ(cos θ_k, sin θ_k, 1), θ_k = 2πk/N), the linearisation other tools
    /// use. Planar and frictionless cones are polyhedral already; torsion stays separable.
    pub fn pyramid_support(&self, edges: usize, a: &[f64], f: &mut [f64]) -> f64 {
        let (mu, gamma) = match *self {
            ContactModel::PointFriction { mu } => (mu, 0.0),
            ContactModel::SoftFinger { mu, gamma } => (mu, gamma),
            _ => return self.support(a, f),
        };
        let mut best = (f64::NEG_INFINITY, 0.0, 0.0);
        for k in 0..edges {
            let (s, c) = (std::f64::consts::TAU * k as f64 / edges as f64).sin_cos();
            let v = mu * (c * a[0] + s * a[1]);
            if v > best.0 {
                best = (v, mu * c, mu * s);
            }
        }
        let torsion = self.torsion_index();
        let mut value = a[2] + best.0;
        if let Some(k) = torsion {
            value += gamma * a[k].abs();
        }
        f.iter_mut().for_each(|x| *x = 0.0);
        if value <= 0.0 {
            return 0.0;
        }
        f[0] = best.1;
        f[1] = best.2;
        f[2] = 1.0;
        if let Some(k) = torsion {
            f[k] = gamma * a[k].signum();
        }
        value
    }

    /// How far `a` is inside the dual cone FC_i*: a_n − μ‖a_t‖ − γ|a_4|. Non-negative
    /// means a · f ≥ 0 for every f ∈ FC_i (the test of theory §4's certificates).
    pub fn dual_slack(&self, a: &[f64]) -> f64 {
        let (mu, gamma) = self.coefficients();
        let t = self.tangent_indices();
        let at = tangential_norm(t, a);
        let mut s = a[self.normal_index()] - mu * at;
        if let Some(k) = self.torsion_index() {
            s -= gamma * a[k].abs();
        }
        s
    }

    /// The size of the terms of [`ContactModel::dual_slack`] when each entry of `a` is at
    /// most `b` in magnitude (`b` ≥ 0): b_n + μ‖b_t‖ + γ b_4, the scale of its rounding.
    pub fn dual_scale(&self, b: &[f64]) -> f64 {
        let (mu, gamma) = self.coefficients();
        let mut s = b[self.normal_index()] + mu * tangential_norm(self.tangent_indices(), b);
        if let Some(k) = self.torsion_index() {
            s += gamma * b[k];
        }
        s
    }

    /// Each inequality of FC_i on its own, as (slack, coefficient, size of its terms):
    /// f_n (1, |f_n|) for a frictionless contact; μ f_n − ‖f_t‖ (μ, μ|f_n| + ‖f_t‖); for a
    /// soft finger also γ f_n − |f_4| (γ, γ|f_n| + |f_4|). In file units the torsion row is a
    /// torque and the friction row a force, so each is judged against its own terms.
    pub fn primal_rows(&self, f: &[f64]) -> ([(f64, f64, f64); 2], usize) {
        let (mu, gamma) = self.coefficients();
        let n = f[self.normal_index()];
        let t = self.tangent_indices();
        if t.is_empty() {
            return ([(n, 1.0, n.abs()), (0.0, 0.0, 0.0)], 1);
        }
        let ft = tangential_norm(t, f);
        let friction = (mu * n - ft, mu, mu * n.abs() + ft);
        match self.torsion_index() {
            Some(k) => (
                [
                    friction,
                    (gamma * n - f[k].abs(), gamma, gamma * n.abs() + f[k].abs()),
                ],
                2,
            ),
            None => ([friction, (0.0, 0.0, 0.0)], 1),
        }
    }

    /// FC_i as conic blocks over the contact's own entries (f ∈ FC_i iff every block holds).
    pub fn cone(&self) -> Vec<ConeBlock> {
        use RowRole::*;
        let n = self.normal_index();
        match *self {
            ContactModel::Frictionless => {
                vec![ConeBlock::Nonneg(vec![ConeRow::new(&[(n, 1.0)], Slack)])]
            }
            ContactModel::PlanarFriction { mu } => vec![ConeBlock::Nonneg(vec![
                ConeRow::new(&[(n, mu), (0, -1.0)], Slack),
                ConeRow::new(&[(n, mu), (0, 1.0)], Slack),
            ])],
            ContactModel::PointFriction { mu } => vec![Self::friction_block(mu, n)],
            ContactModel::SoftFinger { mu, gamma } => vec![
                Self::friction_block(mu, n),
                ConeBlock::Nonneg(vec![
                    ConeRow::new(&[(n, gamma), (3, -1.0)], TorsionSlack),
                    ConeRow::new(&[(n, gamma), (3, 1.0)], TorsionSlack),
                ]),
            ],
        }
    }

    fn friction_block(mu: f64, n: usize) -> ConeBlock {
        ConeBlock::SecondOrder(vec![
            ConeRow::new(&[(n, mu)], RowRole::Slack),
            ConeRow::new(&[(0, 1.0)], RowRole::Tail),
            ConeRow::new(&[(1, 1.0)], RowRole::Tail),
        ])
    }
}

/// ‖(v[i] for i in t)‖ for at most two entries, without overflow or underflow: √(a² + b²)
/// where that is exact to an ulp or so (ε's searches call this millions of times, and hypot
/// costs ten times more), hypot outside that range.
#[inline]
fn tangential_norm(t: &[usize], v: &[f64]) -> f64 {
    match t {
        [] => 0.0,
        [i] => v[*i].abs(),
        [i, j, ..] => {
            let (a, b) = (v[*i], v[*j]);
            let s = a * a + b * b;
            if (1e-290..1e290).contains(&s) {
                s.sqrt()
            } else {
                a.hypot(b)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn soft() -> ContactModel {
        ContactModel::SoftFinger {
            mu: 0.5,
            gamma: 0.2,
        }
    }

    #[test]
    fn only_legal_models_are_built() {
        use ContactType::*;
        let s = Space::Spatial;
        assert_eq!(
            ContactModel::new(Space::Planar, SoftFinger, Some(0.5), Some(0.1)),
            Err(ModelError::SoftFingerInPlane)
        );
        assert_eq!(
            ContactModel::new(s, Frictionless, Some(0.5), None),
            Err(ModelError::UnusedMu)
        );
        assert_eq!(
            ContactModel::new(s, PointWithFriction, Some(0.5), Some(0.1)),
            Err(ModelError::UnusedGamma)
        );
        assert_eq!(
            ContactModel::new(s, SoftFinger, Some(0.5), None),
            Err(ModelError::MissingGamma)
        );
        assert_eq!(
            ContactModel::new(Space::Planar, PointWithFriction, Some(0.3), None),
            Ok(ContactModel::PlanarFriction { mu: 0.3 })
        );
        assert_eq!(
            ContactModel::new(s, PointWithFriction, Some(0.3), None).map(|m| m.kind()),
            Ok(PointWithFriction)
        );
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
        // the maximiser lies on the cone section's boundary: every row tight
        let (rows, count) = c.primal_rows(&f);
        assert_eq!(count, 2);
        assert!(
            rows.iter().all(|(slack, _, _)| slack.abs() < 1e-12),
            "{rows:?}"
        );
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
        let planar = ContactModel::PlanarFriction { mu: 0.3 };
        assert_eq!(planar.basis().len(), 2);
        assert!((planar.dual_slack(&[-1.0, 1.0]) - 0.7).abs() < 1e-12);
    }

    #[test]
    fn torsion_per_length_and_friction_scaling() {
        let c = soft().per_length(0.5).scaled_friction(2.0);
        assert_eq!(
            c,
            ContactModel::SoftFinger {
                mu: 1.0,
                gamma: 0.8
            }
        );
        assert_eq!(
            ContactModel::Frictionless.per_length(3.0),
            ContactModel::Frictionless
        );
    }
}
