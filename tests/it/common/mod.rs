//! Shared fixtures and checks: typed views of the JSON report (read back from the JSON
//! text, refusing unknown fields, not from the library's structs), the grasps several tests
//! use, a deterministic generator, and independent checks of the certificates, written from
//! the README's description rather than from the library's code.
#![allow(dead_code)]

use serde::Deserialize;

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rec {
    pub schema_version: u32,
    pub source: String,
    /// Only for JSON Lines records.
    pub id: Option<serde_json::Value>,
    pub name: Option<String>,
    pub space: String,
    pub wrench_dim: usize,
    pub characteristic_length: f64,
    /// Only for grasps with `object.shape`.
    pub shape: Option<serde_json::Value>,
    pub contacts: Vec<ContactRec>,
    pub grasp_map: Vec<Vec<f64>>,
    pub rank: usize,
    pub singular_values: Vec<f64>,
    pub force_closure: bool,
    pub closure: ClosureRec,
    pub loads: Vec<LoadRec>,
    pub quality: Option<QualityRec>,
    /// Only in `grasp check --format json` records.
    pub expect: Option<ExpectRec>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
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
    /// Only for contacts derived from the shape.
    pub gripper: Option<serde_json::Value>,
    pub jaw: Option<String>,
    pub normal_from: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClosureRec {
    pub margin: Option<f64>,
    pub internal_force: Option<Vec<f64>>,
    pub unresisted_wrench: Option<Vec<f64>>,
    pub reason: Option<String>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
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
#[serde(deny_unknown_fields)]
pub struct EpsRec {
    pub value: f64,
    pub lower: f64,
    pub upper: f64,
    pub weakest_wrench: Vec<f64>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QualityRec {
    pub characteristic_length: f64,
    pub epsilon_l1: EpsRec,
    pub epsilon_linf: Option<EpsRec>,
    pub min_singular_value: f64,
    pub isotropy: f64,
    pub ellipsoid_volume: f64,
    pub linearized: Option<LinearizedRec>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearizedRec {
    pub friction_cone_edges: usize,
    pub epsilon_l1: EpsRec,
    pub epsilon_linf: EpsRec,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectRec {
    pub passed: bool,
    pub failures: Vec<String>,
    pub checked: serde_json::Map<String, serde_json::Value>,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrRec {
    pub schema_version: u32,
    pub source: String,
    pub id: Option<serde_json::Value>,
    pub error: ErrDetail,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrDetail {
    pub kind: String,
    pub message: String,
    pub line: Option<usize>,
    pub column: Option<usize>,
    pub key: Option<String>,
}

pub fn options() -> grasp::Options {
    grasp::Options::default()
}

pub fn with_quality() -> grasp::Options {
    grasp::Options {
        quality: Some(grasp::QualityRequest::default()),
        ..options()
    }
}

/// The JSON text of one record, through the library's pipeline.
pub fn record_json(bytes: &[u8], options: &grasp::Options) -> String {
    let result = grasp::load(bytes, &options.settings)
        .and_then(|g| grasp::analyze(&g, options).map(|a| (g, a)));
    let analysed = grasp::batch::Analysed {
        source: "test.toml".into(),
        id: None,
        result,
    };
    serde_json::to_string(&analysed.record()).unwrap()
}

/// Analyse TOML text through the library and read the JSON record back.
pub fn analyze_text(text: &str) -> Rec {
    analyze_with(text, &options())
}

pub fn analyze_with(text: &str, options: &grasp::Options) -> Rec {
    let json = record_json(text.as_bytes(), options);
    serde_json::from_str(&json).unwrap_or_else(|e| panic!("not a report ({e}): {json}"))
}

pub fn analyze_err(text: &str) -> ErrRec {
    analyze_bytes_err(text.as_bytes())
}

pub fn analyze_bytes_err(bytes: &[u8]) -> ErrRec {
    let json = record_json(bytes, &options());
    serde_json::from_str(&json).unwrap_or_else(|e| panic!("not an error ({e}): {json}"))
}

/// The `grasp` binary.
pub fn grasp_cmd() -> assert_cmd::Command {
    assert_cmd::Command::cargo_bin("grasp").unwrap()
}

/// The chapter's box (Example 5.2): two soft fingers on opposite faces at y = ±r, normals
/// given as vectors.
pub fn soft_box(mu: f64, gamma: f64, r: f64) -> String {
    format!(
        "[defaults]\ntype = \"soft-finger\"\nmu = {mu:e}\ngamma = {gamma:e}\n\
         [[contact]]\nposition = [0.0, {m:e}, 0.0]\nnormal = [0.0, 1.0, 0.0]\n\
         [[contact]]\nposition = [0.0, {r:e}, 0.0]\nnormal = [0.0, -1.0, 0.0]\n",
        m = -r
    )
}

/// The same box held by two point contacts with friction (rank 5).
pub fn point_box(mu: f64, r: f64) -> String {
    soft_box(mu, 1.0, r)
        .replace("soft-finger", "point-with-friction")
        .replace("gamma = 1e0\n", "")
}

/// A deterministic uniform generator on [−1, 1) (xorshift).
pub struct XorShift(u64);

impl XorShift {
    pub fn new(seed: u64) -> XorShift {
        XorShift(seed | 1)
    }

    pub fn uniform(&mut self) -> f64 {
        let x = &mut self.0;
        *x ^= *x << 13;
        *x ^= *x >> 7;
        *x ^= *x << 17;
        (*x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }

    /// A standard normal sample (Box–Muller).
    pub fn normal(&mut self) -> f64 {
        let u = (self.uniform() + 1.0) / 2.0;
        let v = (self.uniform() + 1.0) / 2.0;
        (-2.0 * (1.0 - u).ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// One contact of a generated grasp.
#[derive(Debug, Clone)]
pub struct C {
    pub p: [f64; 3],
    pub n: [f64; 3],
    /// Index into [`KINDS`].
    pub kind: usize,
    pub mu: f64,
    pub gamma: f64,
}

pub const KINDS: [&str; 3] = ["frictionless", "point-with-friction", "soft-finger"];

pub fn fmt(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter()
            .map(|x| format!("{x:e}"))
            .collect::<Vec<_>>()
            .join(", ")
    )
}

/// A grasp file of these contacts after `header` (spatial unless the header says so; planar
/// contacts use the first two coordinates).
pub fn toml(cs: &[C], header: &str, world: bool) -> String {
    let planar = header.contains("planar");
    let d = if planar { 2 } else { 3 };
    let mut s = header.to_string();
    for c in cs {
        s += &format!(
            "[[contact]]\ntype = \"{}\"\nposition = {}\nnormal = {}\n",
            KINDS[c.kind],
            fmt(&c.p[..d]),
            fmt(&c.n[..d])
        );
        if c.kind > 0 {
            s += &format!("mu = {:e}\n", c.mu);
        }
        if c.kind == 2 {
            s += &format!("gamma = {:e}\n", c.gamma);
        }
        if world {
            s += "frame = \"world\"\n";
        }
    }
    s
}

/// Random contacts near the unit sphere with roughly inward normals, as [`toml`] takes them.
pub fn random_contacts(rng: &mut XorShift, k: usize, kinds: &[usize]) -> Vec<C> {
    (0..k)
        .map(|i| {
            let mut p = [rng.uniform(), rng.uniform(), rng.uniform()];
            let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt().max(1e-3);
            p.iter_mut().for_each(|v| *v /= n);
            C {
                p,
                n: [
                    -p[0] + 0.3 * rng.uniform(),
                    -p[1] + 0.3 * rng.uniform(),
                    -p[2] + 0.3 * rng.uniform(),
                ],
                kind: kinds[i % kinds.len()],
                mu: 0.4 + 0.3 * rng.uniform(),
                gamma: 0.1 + 0.05 * rng.uniform(),
            }
        })
        .collect()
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

fn norm(v: &[f64]) -> f64 {
    let big = v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    if big == 0.0 {
        return 0.0;
    }
    big * v.iter().map(|x| (x / big).powi(2)).sum::<f64>().sqrt()
}

/// The README's balance test: every row of G f (+ w) is zero to 1e-9 of the size of its
/// terms: force rows against Σ ‖f_i,force‖ (+ ‖w_force‖), torque rows against
/// Σ (|p_i| ‖f_i,force‖ + |τ_i|) (+ ‖w_torque‖).
pub fn assert_balanced(rec: &Rec, f: &[f64], w: Option<&[f64]>, what: &str) {
    let d = if rec.space == "planar" { 2 } else { 3 };
    let (mut force, mut torque) = (0.0, 0.0);
    for c in &rec.contacts {
        let (_, _, k) = layout(&rec.space, &c.kind);
        let forces: Vec<f64> = c
            .columns
            .iter()
            .enumerate()
            .filter(|(j, _)| Some(*j) != k)
            .map(|(_, &col)| f[col])
            .collect();
        let size = norm(&forces);
        force += size;
        torque += norm(&c.position) * size + k.map_or(0.0, |k| f[c.columns[k]].abs());
    }
    let (wf, wt) = w.map_or((0.0, 0.0), |w| (norm(&w[..d]), norm(&w[d..])));
    for r in 0..rec.wrench_dim {
        let gf: f64 = (0..f.len()).map(|j| rec.grasp_map[r][j] * f[j]).sum();
        let residual = (gf + w.map_or(0.0, |w| w[r])).abs();
        let scale = if r >= d { torque + wt } else { force + wf };
        assert!(
            residual <= 1e-9 * scale,
            "{what}: row {r} of the balance is off by {residual:e} (terms {scale:e})"
        );
    }
}

/// Check the closure certificate of a report by hand (theory §4), from G and the cones alone.
pub fn check_certificate(rec: &Rec) {
    if rec.force_closure {
        let f = rec.closure.internal_force.as_ref().expect("internal force");
        assert_balanced(rec, f, None, "internal force");
        let total: f64 = rec
            .contacts
            .iter()
            .map(|c| f[c.columns[layout(&rec.space, &c.kind).0]])
            .sum();
        assert!((total - 1.0).abs() < 1e-9, "Σ f_n = {total}");
        for c in &rec.contacts {
            let (n, t, k) = layout(&rec.space, &c.kind);
            let fc: Vec<f64> = c.columns.iter().map(|&j| f[j]).collect();
            let ft = norm(&t.iter().map(|&i| fc[i]).collect::<Vec<_>>());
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
        return;
    }
    assert!(rec.closure.internal_force.is_none());
    let reason = rec
        .closure
        .reason
        .as_deref()
        .expect("a reason when not closed");
    assert!(
        matches!(
            reason,
            "rank-deficient" | "no-internal-force-inside-cones" | "within-tolerance"
        ),
        "{reason}"
    );
    let Some(u) = rec.closure.unresisted_wrench.as_ref() else {
        // Only a grasp on the boundary may lack a certificate.
        assert_ne!(
            reason, "no-internal-force-inside-cones",
            "{:?}",
            rec.closure
        );
        return;
    };
    assert!(
        (norm(u) - 1.0).abs() < 1e-9,
        "unit wrench, |u| = {}",
        norm(u)
    );
    let d = if rec.space == "planar" { 2 } else { 3 };
    let (uf, ut) = (norm(&u[..d]), norm(&u[d..]));
    for (i, c) in rec.contacts.iter().enumerate() {
        let a = contact_dot(rec, i, u);
        let (n, t, k) = layout(&rec.space, &c.kind);
        if reason == "rank-deficient" {
            // Gᵀu = 0 relative to the size of each column's terms.
            for (j, &x) in a.iter().enumerate() {
                let scale = if Some(j) == k {
                    ut
                } else {
                    uf + norm(&c.position) * ut
                };
                assert!(
                    x.abs() <= 1e-9 * scale,
                    "Gᵀu = {x:e} for a rank-deficient grasp"
                );
            }
            continue;
        }
        // u · G_i f ≥ 0 on every cone, so −u is never produced by contact forces.
        let at = norm(&t.iter().map(|&j| a[j]).collect::<Vec<_>>());
        let mut slack = a[n] - c.mu.unwrap_or(0.0) * at;
        if let Some(k) = k {
            slack -= c.gamma.unwrap() * a[k].abs();
        }
        let size = norm(&a);
        assert!(
            slack >= -1e-12 * size,
            "contact {i}: dual-cone slack {slack} for u = {u:?}, margin {:?}",
            rec.closure.margin
        );
    }
}

pub fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// a and b agree to `tol` relative to their size.
pub fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * a.abs().max(b.abs()).max(f64::MIN_POSITIVE)
}
