//! The validated, typed grasp that analysis works on. Everything is in the object frame,
//! in the file's own units; [`crate::input`] builds it and guarantees its invariants
//! (finite numbers, proper rotations, legal contact models, loads that do not overflow).

use nalgebra::{IsometryMatrix3, Vector3};

pub use crate::contact::{ContactModel, ContactType, Space};
pub use crate::geometry::Shape;

/// A grasp read from one file or one JSON Lines record.
#[derive(Debug, Clone)]
pub struct Grasp {
    /// A JSON Lines record's `id`, echoed in its report.
    pub id: Option<Id>,
    pub name: Option<String>,
    pub space: Space,
    /// `object.characteristic_length`, if the file gave one.
    pub characteristic_length: Option<f64>,
    /// `object.shape`, if the file gave one (contacts from grippers and surface normals
    /// come from it, and are already among `contacts`).
    pub shape: Option<Shape>,
    /// Pose of the object frame in the world frame (`frame = "world"` and gravity use it).
    pub object_pose: IsometryMatrix3<f64>,
    pub contacts: Vec<Contact>,
    pub loads: Vec<Load>,
    /// `[uncertainty]`: noise to sample the grasp under.
    pub uncertainty: Option<Uncertainty>,
    pub expect: Expect,
}

/// The noise model of `[uncertainty]`: independent noise on each contact (README,
/// "The odds under noise").
#[derive(Debug, Clone, PartialEq)]
pub struct Uncertainty {
    /// σ of isotropic Gaussian noise on each contact position (a length, object frame).
    pub position: f64,
    /// σ of the normal's turn, in radians.
    pub normal: f64,
    /// σ of lognormal noise on μ and γ.
    pub mu: f64,
    pub samples: usize,
    pub seed: u64,
}

/// A JSON Lines record's `id`: a string or an integer, as written.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Id {
    Text(String),
    Integer(i128),
}

/// One contact, in the object frame. Planar contacts have z = 0 and a rotation about z.
#[derive(Debug, Clone, PartialEq)]
pub struct Contact {
    pub name: Option<String>,
    pub model: ContactModel,
    /// g_oc: translation = the contact point, rotation = R_oc (columns: the contact axes).
    pub pose: IsometryMatrix3<f64>,
    /// Largest allowed normal force, if limited.
    pub max_normal_force: Option<f64>,
    /// Where a contact derived from the object's shape came from.
    pub origin: Option<Origin>,
}

/// How a contact was derived from the object's shape.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// A jaw of `[[gripper]]` number `index` (from 0).
    Gripper {
        index: usize,
        name: Option<String>,
        jaw: Jaw,
    },
    /// A `[[contact]]` whose `normal = "surface"`.
    SurfaceNormal,
}

/// A parallel jaw's side of its axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Jaw {
    Plus,
    Minus,
}

impl Jaw {
    pub fn sign(self) -> &'static str {
        match self {
            Jaw::Plus => "+",
            Jaw::Minus => "-",
        }
    }
}

impl Contact {
    pub fn position(&self) -> Vector3<f64> {
        self.pose.translation.vector
    }
}

/// An external wrench on the object (theory §6), resolved to the object frame at its origin.
#[derive(Debug, Clone, PartialEq)]
pub struct Load {
    pub name: Option<String>,
    /// `wrench_dim` numbers, force first.
    pub wrench: Vec<f64>,
    /// For a `mass` load, where its force acts (the centre of mass): the programs take its
    /// torque about another point from this directly, with no cancellation.
    pub point: Option<Vector3<f64>>,
    /// For a `mass` load: the mass and gravity as the file gave them (world frame), so that
    /// the load can be written back as it was.
    pub mass: Option<(f64, Vector3<f64>)>,
}

/// What `grasp check` compares against (`[expect]`); every field optional.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Expect {
    /// Whether the file had an `[expect]` table at all (without one: force-closure expected).
    pub present: bool,
    /// 1-based line of the `[expect]` table, for annotations.
    pub line: Option<usize>,
    pub force_closure: Option<bool>,
    pub rank: Option<usize>,
    pub min_margin: Option<f64>,
    pub min_epsilon: Option<f64>,
    pub holds: Option<bool>,
    /// `friction.min_scale.upper` at most this.
    pub max_friction_scale: Option<f64>,
    /// `robust.interval`'s lower end at least this.
    pub min_force_closure_probability: Option<f64>,
}

impl Grasp {
    /// L of theory §3: the file's `characteristic_length`, else max_i |p_i|, else 1.
    pub fn characteristic_length(&self) -> f64 {
        if let Some(l) = self.characteristic_length {
            return l;
        }
        let r = self
            .contacts
            .iter()
            .map(|c| crate::vector::norm(c.position().as_slice()))
            .fold(0.0_f64, f64::max);
        if r > 0.0 {
            r
        } else {
            1.0
        }
    }
}
