//! The JSON record of one analysed file (schema version 1). Field names are a contract with
//! users; the README documents each one.

use serde::Serialize;

use crate::closure::{Closure, Reason};
use crate::contact::Space;
use crate::error::InputError;
use crate::grasp_map::{GraspMap, Rank};
use crate::loads::LoadResult;
use crate::model::Grasp;
use crate::quality::Quality;

pub const SCHEMA_VERSION: u32 = 1;

/// One line of `grasp analyze` output: a report, or an input error.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum Record {
    Report(Box<Report>),
    Error(ErrorRecord),
}

#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub schema_version: u32,
    pub source: String,
    pub name: Option<String>,
    pub space: Space,
    pub wrench_dim: usize,
    pub characteristic_length: f64,
    pub contacts: Vec<ContactRecord>,
    pub grasp_map: Vec<Vec<f64>>,
    pub rank: usize,
    pub singular_values: Vec<f64>,
    pub force_closure: bool,
    pub closure: ClosureRecord,
    pub loads: Vec<LoadResult>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub quality: Option<Quality>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ContactRecord {
    pub index: usize,
    pub name: Option<String>,
    #[serde(rename = "type")]
    pub kind: crate::contact::ContactType,
    pub position: Vec<f64>,
    /// R_oc, row by row (planar: 2×2).
    pub rotation: Vec<Vec<f64>>,
    pub mu: Option<f64>,
    pub gamma: Option<f64>,
    pub max_normal_force: Option<f64>,
    pub columns: Vec<usize>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ClosureRecord {
    pub margin: Option<f64>,
    pub internal_force: Option<Vec<f64>>,
    pub unresisted_wrench: Option<Vec<f64>>,
    pub reason: Option<Reason>,
}

#[derive(Debug, Clone, Serialize)]
pub struct ErrorRecord {
    pub source: String,
    pub error: ErrorDetail,
}

#[derive(Debug, Clone, Serialize)]
pub struct ErrorDetail {
    pub message: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub line: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub column: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub key: Option<String>,
}

impl ErrorRecord {
    pub fn new(source: &str, e: &InputError) -> Self {
        ErrorRecord {
            source: source.to_string(),
            error: ErrorDetail {
                message: e.message.clone(),
                line: e.line,
                column: e.column,
                key: e.key.clone(),
            },
        }
    }

    /// `error: path:line:col: message`, the human form on stderr.
    pub fn human(&self) -> String {
        let mut place = self.source.clone();
        if let Some(l) = self.error.line {
            place.push_str(&format!(":{l}"));
            if let Some(c) = self.error.column {
                place.push_str(&format!(":{c}"));
            }
        }
        format!("error: {place}: {}", self.error.message)
    }
}

impl Record {
    pub fn source(&self) -> &str {
        match self {
            Record::Report(r) => &r.source,
            Record::Error(e) => &e.source,
        }
    }
}

/// Assemble the report of an analysed grasp.
pub fn report(
    source: &str,
    grasp: &Grasp,
    map: &GraspMap,
    rank: &Rank,
    closure: &Closure,
    loads: Vec<LoadResult>,
    quality: Option<Quality>,
) -> Report {
    let d = grasp.space.dim();
    let contacts = grasp
        .contacts
        .iter()
        .enumerate()
        .map(|(i, c)| ContactRecord {
            index: i,
            name: c.name.clone(),
            kind: c.kind,
            position: c.position.iter().take(d).copied().collect(),
            rotation: (0..d)
                .map(|r| (0..d).map(|k| c.rotation[(r, k)]).collect())
                .collect(),
            mu: c.mu,
            gamma: c.gamma,
            max_normal_force: c.max_normal_force,
            columns: map.range(i).collect(),
        })
        .collect();
    Report {
        schema_version: SCHEMA_VERSION,
        source: source.to_string(),
        name: grasp.name.clone(),
        space: grasp.space,
        wrench_dim: map.wrench_dim(),
        characteristic_length: map.length,
        contacts,
        grasp_map: map.rows(),
        rank: rank.rank,
        singular_values: rank.singular_values.clone(),
        force_closure: closure.force_closure,
        closure: ClosureRecord {
            margin: closure.margin,
            internal_force: closure.internal_force.clone(),
            unresisted_wrench: closure.unresisted_wrench.clone(),
            reason: closure.reason,
        },
        loads,
        quality,
    }
}
