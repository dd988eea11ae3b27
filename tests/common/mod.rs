//! Shared test helpers: typed views of the JSON report (read back from the JSON text, not
//! from the library's structs) and independent checks of the certificates.
#![allow(dead_code)]

use serde::Deserialize;

#[derive(Debug, Clone, Deserialize)]
pub struct Rec {
    pub schema_version: u32,
    pub source: String,
    pub name: Option<String>,
    pub space: String,
    pub wrench_dim: usize,
    pub characteristic_length: f64,
    pub contacts: Vec<ContactRec>,
    pub grasp_map: Vec<Vec<f64>>,
    pub rank: usize,
    pub singular_values: Vec<f64>,
    pub force_closure: bool,
    pub closure: ClosureRec,
    pub loads: Vec<LoadRec>,
    pub quality: Option<QualityRec>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct ContactRec {
    pub index: usize,
    pub name: Option<String>,
    #[serde(rename = "type")]
    pub kind: String,
    pub position: Vec<f64>,
    pub rotation: Vec<Vec<f64>>,
    pub mu: Option<f64>,
    pub gamma: Option<f64>,
    pub max_normal_force: Option<f64>,
    pub columns: Vec<usize>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct ClosureRec {
    pub margin: Option<f64>,
    pub internal_force: Option<Vec<f64>>,
    pub unresisted_wrench: Option<Vec<f64>>,
    pub reason: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct LoadRec {
    pub name: Option<String>,
    pub wrench: Vec<f64>,
    pub holds: bool,
    pub peak_normal_force: Option<f64>,
    pub contact_forces: Option<Vec<f64>>,
    pub reason: Option<String>,
    pub peak_without_limits: Option<f64>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct EpsRec {
    pub value: f64,
    pub lower: f64,
    pub upper: f64,
    pub weakest_wrench: Vec<f64>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct QualityRec {
    pub characteristic_length: f64,
    pub epsilon_l1: EpsRec,
    pub epsilon_linf: EpsRec,
    pub min_singular_value: f64,
    pub isotropy: f64,
    pub ellipsoid_volume: f64,
    pub linearized: Option<serde_json::Value>,
}

#[derive(Debug, Clone, Deserialize)]
pub struct ErrRec {
    pub source: String,
    pub error: ErrDetail,
}

#[derive(Debug, Clone, Deserialize)]
pub struct ErrDetail {
    pub message: String,
    pub line: Option<usize>,
    pub column: Option<usize>,
    pub key: Option<String>,
}

pub fn options() -> grasp::Options {
    grasp::Options::default()
}

/// Analyse TOML text through the library and read the JSON record back.
pub fn analyze_text(text: &str) -> Rec {
    analyze_with(text, &options())
}

pub fn analyze_with(text: &str, options: &grasp::Options) -> Rec {
    let out = grasp::analyze_bytes("test.toml", text.as_bytes(), options);
    let json = serde_json::to_string(&out.record).unwrap();
    serde_json::from_str(&json).unwrap_or_else(|e| panic!("not a report ({e}): {json}"))
}

pub fn analyze_err(text: &str) -> ErrRec {
    let out = grasp::analyze_bytes("test.toml", text.as_bytes(), &options());
    let json = serde_json::to_string(&out.record).unwrap();
    serde_json::from_str(&json).unwrap_or_else(|e| panic!("not an error ({e}): {json}"))
}

/// (G_i)ᵀ u for the columns of contact i.
pub fn contact_dot(rec: &Rec, i: usize, u: &[f64]) -> Vec<f64> {
    rec.contacts[i]
        .columns
        .iter()
        .map(|&j| {
            (0..rec.wrench_dim)
                .map(|r| rec.grasp_map[r][j] * u[r])
                .sum()
        })
        .collect()
}

/// Index of the normal entry and of the tangential / torsion entries, from theory §2's table.
pub fn layout(space: &str, kind: &str) -> (usize, Vec<usize>, Option<usize>) {
    match (space, kind) {
        (_, "frictionless") => (0, vec![], None),
        ("planar", _) => (1, vec![0], None),
        (_, "point-with-friction") => (2, vec![0, 1], None),
        (_, "soft-finger") => (2, vec![0, 1], Some(3)),
        _ => panic!("unknown contact {space} {kind}"),
    }
}

/// Check the closure certificate of a report by hand (theory §4), from G and the cones alone.
pub fn check_certificate(rec: &Rec) {
    let p = rec.wrench_dim;
    if rec.force_closure {
        let f = rec.closure.internal_force.as_ref().expect("internal force");
        let scale = f.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
        assert!(scale > 0.0);
        for r in 0..p {
            let gf: f64 = (0..f.len()).map(|j| rec.grasp_map[r][j] * f[j]).sum();
            assert!(gf.abs() < 1e-7 * scale.max(1.0), "G f row {r} = {gf}");
        }
        for c in &rec.contacts {
            let (n, t, k) = layout(&rec.space, &c.kind);
            let fc: Vec<f64> = c.columns.iter().map(|&j| f[j]).collect();
            let ft = t.iter().map(|&i| fc[i] * fc[i]).sum::<f64>().sqrt();
            assert!(fc[n] > 0.0, "normal force must be positive");
            if let Some(mu) = c.mu {
                assert!(ft < mu * fc[n], "friction cone: {ft} < {mu}·{}", fc[n]);
            }
            if let (Some(k), Some(g)) = (k, c.gamma) {
                assert!(fc[k].abs() < g * fc[n], "torsion cone");
            }
        }
        assert!(rec.closure.unresisted_wrench.is_none());
        assert!(rec.closure.reason.is_none());
    } else {
        let u = rec
            .closure
            .unresisted_wrench
            .as_ref()
            .expect("unresisted wrench");
        let norm = u.iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-9, "unit wrench, |u| = {norm}");
        // u · G_i f ≥ 0 on every cone, so −u is never produced by contact forces.
        for (i, c) in rec.contacts.iter().enumerate() {
            let a = contact_dot(rec, i, u);
            let (n, t, k) = layout(&rec.space, &c.kind);
            let at = t.iter().map(|&j| a[j] * a[j]).sum::<f64>().sqrt();
            let mut slack = a[n] - c.mu.unwrap_or(0.0) * at;
            if let Some(k) = k {
                slack -= c.gamma.unwrap() * a[k].abs();
            }
            assert!(
                slack > -1e-7,
                "contact {i}: dual-cone slack {slack} for u = {u:?}, margin {:?}, {:?}",
                rec.closure.margin,
                rec.contacts
            );
        }
        if rec.closure.reason.as_deref() == Some("rank-deficient") {
            for i in 0..rec.contacts.len() {
                for a in contact_dot(rec, i, u) {
                    assert!(a.abs() < 1e-9, "Gᵀu = 0 for a rank-deficient grasp");
                }
            }
        } else {
            assert_eq!(
                rec.closure.reason.as_deref(),
                Some("no-internal-force-inside-cones")
            );
        }
    }
}

pub fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}
