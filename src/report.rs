//! The JSON wire format (schema version 2): every record `grasp` prints, in one place.
//! Field names and their order are a contract with users; the README documents each one.
//! The records borrow from the grasp and its analysis, so printing copies nothing.
//!
//! Changes from version 1: the top-level `singular_values` are those of the intrinsic G_c
//! and a soft finger's torsion counts as τ/L in `closure.margin` (theory §3–§4), both now
//! unit-free; `closure.reason` may be `"within-tolerance"`; certificates are null where
//! none passes its check; error records carry `schema_version` and `error.kind`.

use nalgebra::{DMatrix, Matrix3};
use serde::ser::{SerializeSeq, Serializer};
use serde::Serialize;

use crate::closure::{Reason, Verdict};
use crate::contact::Space;
use crate::error::{Error, ErrorKind};
use crate::friction::FrictionReason;
use crate::geometry::Shape;
use crate::grasp_map::{GraspMap, Rank};
use crate::loads::{Hold, LoadReason};
use crate::model::{Grasp, Id, Origin};
use crate::quality::{Epsilon, Quality};
use crate::Analysis;

pub const SCHEMA_VERSION: u32 = 2;

/// One line of `grasp analyze` output: a report, or an error.
#[derive(Debug, Serialize)]
#[serde(untagged)]
pub enum Record<'a> {
    Report(Box<Report<'a>>),
    Error(ErrorRecord<'a>),
}

impl Record<'_> {
    /// An error record's line for stderr; none for a report.
    pub fn human(&self) -> Option<String> {
        match self {
            Record::Error(e) => Some(e.human()),
            Record::Report(_) => None,
        }
    }
}

/// An analysed grasp's record: its head, then its tail, as one JSON object.
#[derive(Debug, Serialize)]
pub struct Report<'a> {
    #[serde(flatten)]
    pub head: Head<'a>,
    #[serde(flatten)]
    pub tail: Tail<'a>,
}

/// A report's fields up to its singular values: what the grasp and its map decide, before
/// any program is solved (a large grasp's report is mostly these: its contacts and G).
#[derive(Debug, Serialize)]
pub struct Head<'a> {
    pub schema_version: u32,
    pub source: &'a str,
    /// A JSON Lines record's `id`, echoed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<IdRecord<'a>>,
    pub name: Option<&'a str>,
    pub space: &'static str,
    pub wrench_dim: usize,
    pub characteristic_length: f64,
    /// `object.shape`, summarised, when the file gave one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub shape: Option<ShapeRecord<'a>>,
    pub contacts: Vec<ContactRecord<'a>>,
    pub grasp_map: Rows<'a>,
    pub rank: usize,
    pub singular_values: &'a [f64],
}

/// A report's fields from `force_closure` on: the verdict and whatever else was asked.
#[derive(Debug, Serialize)]
pub struct Tail<'a> {
    pub force_closure: bool,
    pub closure: ClosureRecord<'a>,
    pub loads: Vec<LoadRecord<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quality: Option<QualityRecord<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub friction: Option<FrictionRecord<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robust: Option<RobustRecord<'a>>,
}

#[derive(Debug, Serialize)]
pub struct Bracket {
    pub lower: f64,
    pub upper: f64,
}

#[derive(Debug, Serialize)]
pub struct FrictionRecord<'a> {
    pub min_scale: Option<Bracket>,
    pub min_mu: Option<f64>,
    pub internal_force: Option<&'a [f64]>,
    pub unresisted_wrench: Option<&'a [f64]>,
    pub reason: Option<&'static str>,
}

#[derive(Debug, Serialize)]
pub struct RobustRecord<'a> {
    pub samples: usize,
    pub seed: u64,
    pub force_closure_probability: f64,
    pub interval: [f64; 2],
    pub margin: Option<StatsRecord>,
    pub loads: Vec<LoadOddsRecord<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub epsilon_l1: Option<EpsilonStatsRecord>,
}

#[derive(Debug, Serialize)]
pub struct StatsRecord {
    pub mean: f64,
    pub p05: f64,
    pub p50: f64,
    pub p95: f64,
}

#[derive(Debug, Serialize)]
pub struct EpsilonStatsRecord {
    pub mean: f64,
    pub p05: f64,
    pub p50: f64,
}

#[derive(Debug, Serialize)]
pub struct LoadOddsRecord<'a> {
    pub name: Option<&'a str>,
    pub hold_probability: f64,
    pub interval: [f64; 2],
}

#[derive(Debug, Serialize)]
pub struct ContactRecord<'a> {
    pub index: usize,
    pub name: Option<&'a str>,
    /// The file format's name of the contact type.
    #[serde(rename = "type")]
    pub kind: &'static str,
    /// The first `d` coordinates (planar: 2).
    pub position: &'a [f64],
    /// R_oc, row by row (planar: 2×2).
    pub rotation: Block<'a>,
    pub mu: Option<f64>,
    pub gamma: Option<f64>,
    pub max_normal_force: Option<f64>,
    pub columns: Columns,
    /// For a gripper's contact: the gripper's name, or its index (from 0) when unnamed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gripper: Option<GripperRef<'a>>,
    /// For a gripper's contact: `"+"` or `"-"`, the jaw's side of the axis.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub jaw: Option<&'static str>,
    /// `"surface"` for a contact whose normal came from the object's shape.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub normal_from: Option<&'static str>,
}

/// A gripper named or numbered.
#[derive(Debug)]
pub enum GripperRef<'a> {
    Name(&'a str),
    Index(usize),
}

impl Serialize for GripperRef<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            GripperRef::Name(n) => s.serialize_str(n),
            GripperRef::Index(i) => s.serialize_u64(*i as u64),
        }
    }
}

/// `shape`: the kind and size of the object's shape.
#[derive(Debug, Serialize)]
pub struct ShapeRecord<'a> {
    pub kind: &'static str,
    /// box: full edge lengths.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub size: Option<[f64; 3]>,
    /// sphere and cylinder.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// cylinder (along z).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub length: Option<f64>,
    /// mesh: the file as given, its triangle count and bounding box.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub path: Option<&'a str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub triangles: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bounds: Option<[[f64; 3]; 2]>,
}

impl<'a> ShapeRecord<'a> {
    fn new(shape: &'a Shape) -> Self {
        let mut r = ShapeRecord {
            kind: shape.kind(),
            size: None,
            radius: None,
            length: None,
            path: None,
            triangles: None,
            bounds: None,
        };
        match shape {
            Shape::Box { size } => r.size = Some(*size),
            Shape::Sphere { radius } => r.radius = Some(*radius),
            Shape::Cylinder { radius, length } => {
                r.radius = Some(*radius);
                r.length = Some(*length);
            }
            Shape::Mesh(m) => {
                r.path = Some(&m.path);
                r.triangles = Some(m.triangles);
                r.bounds = Some([m.bounds.0, m.bounds.1]);
            }
        }
        r
    }
}

#[derive(Debug, Serialize)]
pub struct ClosureRecord<'a> {
    pub margin: Option<f64>,
    pub internal_force: Option<&'a [f64]>,
    pub unresisted_wrench: Option<&'a [f64]>,
    pub reason: Option<&'static str>,
}

#[derive(Debug, Serialize)]
pub struct LoadRecord<'a> {
    pub name: Option<&'a str>,
    /// The resolved external wrench on the object (object frame, at its origin).
    pub wrench: &'a [f64],
    pub holds: bool,
    pub peak_normal_force: Option<f64>,
    pub contact_forces: Option<&'a [f64]>,
    pub reason: Option<&'static str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_without_limits: Option<f64>,
}

#[derive(Debug, Serialize)]
pub struct QualityRecord<'a> {
    pub characteristic_length: f64,
    pub epsilon_l1: EpsilonRecord<'a>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub epsilon_linf: Option<EpsilonRecord<'a>>,
    pub min_singular_value: f64,
    pub isotropy: f64,
    pub ellipsoid_volume: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub linearized: Option<LinearizedRecord<'a>>,
}

#[derive(Debug, Serialize)]
pub struct EpsilonRecord<'a> {
    pub value: f64,
    pub lower: f64,
    pub upper: f64,
    pub weakest_wrench: &'a [f64],
}

#[derive(Debug, Serialize)]
pub struct LinearizedRecord<'a> {
    pub friction_cone_edges: usize,
    pub epsilon_l1: EpsilonRecord<'a>,
    pub epsilon_linf: EpsilonRecord<'a>,
}

/// An error record: the file (or line) that could not be analysed, and why.
#[derive(Debug, Serialize)]
pub struct ErrorRecord<'a> {
    pub schema_version: u32,
    pub source: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub id: Option<IdRecord<'a>>,
    pub error: ErrorDetail<'a>,
}

#[derive(Debug, Serialize)]
pub struct ErrorDetail<'a> {
    pub kind: &'static str,
    pub message: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub line: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub column: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub key: Option<&'a str>,
}

/// A record's `id`: a string or an integer, as written.
#[derive(Debug)]
pub struct IdRecord<'a>(&'a Id);

impl Serialize for IdRecord<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.0 {
            Id::Text(t) => s.serialize_str(t),
            Id::Integer(n) => s.serialize_i128(*n),
        }
    }
}

/// A matrix as a list of its rows.
#[derive(Debug)]
pub struct Rows<'a>(pub &'a DMatrix<f64>);

impl Serialize for Rows<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.0.nrows()))?;
        for r in 0..self.0.nrows() {
            seq.serialize_element(&Row(self.0, r))?;
        }
        seq.end()
    }
}

struct Row<'a>(&'a DMatrix<f64>, usize);

impl Serialize for Row<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.row(self.1).iter())
    }
}

/// The top-left d×d block of a rotation, row by row.
#[derive(Debug)]
pub struct Block<'a>(&'a Matrix3<f64>, usize);

impl Serialize for Block<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let d = self.1;
        let mut seq = s.serialize_seq(Some(d))?;
        for r in 0..d {
            let row: Vec<f64> = (0..d).map(|c| self.0[(r, c)]).collect();
            seq.serialize_element(&row)?;
        }
        seq.end()
    }
}

/// A range of column indices, as a list.
#[derive(Debug)]
pub struct Columns(std::ops::Range<usize>);

impl Serialize for Columns {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(self.0.clone())
    }
}

/// `space`.
pub fn space_name(space: Space) -> &'static str {
    match space {
        Space::Spatial => "spatial",
        Space::Planar => "planar",
    }
}

/// `closure.reason`.
pub fn reason_name(reason: Reason) -> &'static str {
    match reason {
        Reason::RankDeficient => "rank-deficient",
        Reason::NoInternalForceInsideCones => "no-internal-force-inside-cones",
        Reason::WithinTolerance => "within-tolerance",
    }
}

/// `loads[].reason`.
pub fn load_reason_name(reason: LoadReason) -> &'static str {
    match reason {
        LoadReason::NotBalanceableInsideCones => "not-balanceable-inside-cones",
        LoadReason::ExceedsForceLimits => "exceeds-force-limits",
    }
}

/// `error.kind`.
pub fn error_kind_name(kind: ErrorKind) -> &'static str {
    match kind {
        ErrorKind::Read => "read",
        ErrorKind::Input => "input",
        ErrorKind::Solver => "solver",
    }
}

impl<'a> Report<'a> {
    /// The report of an analysed grasp.
    pub fn new(source: &'a str, grasp: &'a Grasp, analysis: &'a Analysis) -> Self {
        Report {
            head: Head::new(source, grasp, &analysis.map, &analysis.rank),
            tail: Tail::new(grasp, analysis),
        }
    }
}

impl<'a> Head<'a> {
    /// The head of a grasp's report, from its map and rank.
    pub fn new(source: &'a str, grasp: &'a Grasp, map: &'a GraspMap, rank: &'a Rank) -> Self {
        let d = grasp.space.dim();
        let contacts = grasp
            .contacts
            .iter()
            .enumerate()
            .map(|(i, c)| ContactRecord {
                index: i,
                name: c.name.as_deref(),
                kind: c.model.kind().as_str(),
                position: &c.pose.translation.vector.as_slice()[..d],
                rotation: Block(c.pose.rotation.matrix(), d),
                mu: c.model.mu(),
                gamma: c.model.gamma(),
                max_normal_force: c.max_normal_force,
                columns: Columns(map.range(i)),
                gripper: match &c.origin {
                    Some(Origin::Gripper { index, name, .. }) => Some(match name {
                        Some(n) => GripperRef::Name(n),
                        None => GripperRef::Index(*index),
                    }),
                    _ => None,
                },
                jaw: match &c.origin {
                    Some(Origin::Gripper { jaw, .. }) => Some(jaw.sign()),
                    _ => None,
                },
                normal_from: matches!(c.origin, Some(Origin::SurfaceNormal)).then_some("surface"),
            })
            .collect();
        Head {
            schema_version: SCHEMA_VERSION,
            source,
            id: grasp.id.as_ref().map(IdRecord),
            name: grasp.name.as_deref(),
            space: space_name(grasp.space),
            wrench_dim: map.wrench_dim(),
            characteristic_length: map.length,
            shape: grasp.shape.as_ref().map(ShapeRecord::new),
            contacts,
            grasp_map: Rows(&map.g),
            rank: rank.rank,
            singular_values: &rank.singular_values,
        }
    }
}

impl<'a> Tail<'a> {
    /// The rest of an analysed grasp's report.
    pub fn new(grasp: &'a Grasp, analysis: &'a Analysis) -> Self {
        let closure = &analysis.closure;
        let (internal_force, unresisted_wrench, reason) = match &closure.verdict {
            Verdict::Closed { internal_force } => (Some(internal_force.as_slice()), None, None),
            Verdict::Open {
                reason,
                unresisted_wrench,
            } => (
                None,
                unresisted_wrench.as_deref(),
                Some(reason_name(*reason)),
            ),
        };
        let loads = grasp
            .loads
            .iter()
            .zip(&analysis.loads)
            .map(|(load, hold)| {
                let (peak, forces, without) = match hold {
                    Hold::Held {
                        peak,
                        contact_forces,
                    } => (Some(*peak), Some(contact_forces.as_slice()), None),
                    Hold::NotBalanceable => (None, None, None),
                    Hold::ExceedsLimits {
                        peak_without_limits,
                    } => (None, None, Some(*peak_without_limits)),
                };
                LoadRecord {
                    name: load.name.as_deref(),
                    wrench: &load.wrench,
                    holds: hold.holds(),
                    peak_normal_force: peak,
                    contact_forces: forces,
                    reason: hold.reason().map(load_reason_name),
                    peak_without_limits: without,
                }
            })
            .collect();
        Tail {
            force_closure: closure.force_closure(),
            closure: ClosureRecord {
                margin: closure.margin,
                internal_force,
                unresisted_wrench,
                reason,
            },
            loads,
            quality: analysis.quality.as_ref().map(QualityRecord::new),
            friction: analysis.friction.as_ref().map(|f| FrictionRecord {
                min_scale: f.min_scale.map(|(lower, upper)| Bracket { lower, upper }),
                min_mu: f.min_mu,
                internal_force: f.internal_force.as_deref(),
                unresisted_wrench: f.unresisted_wrench.as_deref(),
                reason: f.reason.map(friction_reason_name),
            }),
            robust: analysis.robust.as_ref().map(|r| RobustRecord {
                samples: r.samples,
                seed: r.seed,
                force_closure_probability: r.force_closure_probability,
                interval: [r.interval.0, r.interval.1],
                margin: r.margin.as_ref().map(|m| StatsRecord {
                    mean: m.mean,
                    p05: m.p05,
                    p50: m.p50,
                    p95: m.p95,
                }),
                loads: grasp
                    .loads
                    .iter()
                    .zip(&r.loads)
                    .map(|(load, odds)| LoadOddsRecord {
                        name: load.name.as_deref(),
                        hold_probability: odds.hold_probability,
                        interval: [odds.interval.0, odds.interval.1],
                    })
                    .collect(),
                epsilon_l1: r.epsilon_l1.as_ref().map(|e| EpsilonStatsRecord {
                    mean: e.mean,
                    p05: e.p05,
                    p50: e.p50,
                }),
            }),
        }
    }
}

/// `friction.reason`.
pub fn friction_reason_name(reason: FrictionReason) -> &'static str {
    match reason {
        FrictionReason::FrictionlessClosure => "frictionless-closure",
        FrictionReason::NeverForceClosure => "never-force-closure",
    }
}

impl<'a> EpsilonRecord<'a> {
    fn new(e: &'a Epsilon) -> Self {
        EpsilonRecord {
            value: e.value,
            lower: e.lower,
            upper: e.upper,
            weakest_wrench: &e.weakest_wrench,
        }
    }
}

impl<'a> QualityRecord<'a> {
    fn new(q: &'a Quality) -> Self {
        QualityRecord {
            characteristic_length: q.characteristic_length,
            epsilon_l1: EpsilonRecord::new(&q.epsilon_l1),
            epsilon_linf: q.epsilon_linf.as_ref().map(EpsilonRecord::new),
            min_singular_value: q.min_singular_value,
            isotropy: q.isotropy,
            ellipsoid_volume: q.ellipsoid_volume,
            linearized: q.linearized.as_ref().map(|l| LinearizedRecord {
                friction_cone_edges: l.friction_cone_edges,
                epsilon_l1: EpsilonRecord::new(&l.epsilon_l1),
                epsilon_linf: EpsilonRecord::new(&l.epsilon_linf),
            }),
        }
    }
}

impl<'a> ErrorRecord<'a> {
    pub fn new(source: &'a str, id: Option<&'a Id>, e: &'a Error) -> Self {
        let input = e.as_input();
        ErrorRecord {
            schema_version: SCHEMA_VERSION,
            source,
            id: id.map(IdRecord),
            error: ErrorDetail {
                kind: error_kind_name(e.kind()),
                message: e.to_string(),
                line: input.and_then(|i| i.line),
                column: input.and_then(|i| i.column),
                key: input.and_then(|i| i.key.as_deref()),
            },
        }
    }

    /// `SOURCE:LINE:COL` as far as known (a JSON Lines record's source names its line
    /// already: `FILE:LINE:COL`).
    pub fn place(&self) -> String {
        let mut place = self.source.to_string();
        if let Some(l) = self.error.line {
            let suffix = format!(":{l}");
            if !place.ends_with(&suffix) {
                place.push_str(&suffix);
            }
            if let Some(c) = self.error.column {
                place.push_str(&format!(":{c}"));
            }
        }
        place
    }

    /// `error: SOURCE:LINE:COL: message`, the human form on stderr, on one line: every
    /// echoed value is escaped ([`crate::text::escape`]).
    pub fn human(&self) -> String {
        format!(
            "error: {}: {}",
            crate::text::escape(&self.place()),
            crate::text::escape(&self.error.message)
        )
    }
}
