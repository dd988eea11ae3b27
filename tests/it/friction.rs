//! Friction headroom (the least friction that closes) and the odds under noise, against
//! closed forms, with every certificate re-checked at its own friction scale.

use crate::common::*;
use proptest::prelude::*;

fn with_friction() -> grasp::Options {
    grasp::Options {
        friction: true,
        ..options()
    }
}

fn friction_of(text: &str) -> serde_json::Value {
    let json = record_json(text.as_bytes(), &with_friction());
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert!(v.get("error").is_none(), "{json}");
    v
}

/// The report's contacts with μ and γ multiplied by `scale`, as the typed view.
fn scaled(json: &serde_json::Value, scale: f64) -> Rec {
    let mut v = json.clone();
    v.as_object_mut().unwrap().remove("friction");
    v.as_object_mut().unwrap().remove("robust");
    for c in v["contacts"].as_array_mut().unwrap() {
        for key in ["mu", "gamma"] {
            if let Some(x) = c[key].as_f64() {
                c[key] = serde_json::json!(x * scale);
            }
        }
    }
    serde_json::from_value(v).unwrap()
}

/// The friction certificates, checked by the tests' own checker at their scales: the
/// internal force as a force-closure certificate at `upper`, the unresisted wrench as a
/// dual one at `lower`. A bracket wider than 1e-6 is only allowed where `at` (the grasp
/// analysed with its coefficients scaled) shows the grasp on the boundary between the ends.
fn check_friction_certificates(json: &serde_json::Value) {
    check_friction_certificates_at(json, None)
}

fn check_friction_certificates_at(json: &serde_json::Value, at: Option<&dyn Fn(f64) -> Rec>) {
    let f = &json["friction"];
    let (lower, upper) = match f["min_scale"].as_object() {
        Some(b) => (b["lower"].as_f64().unwrap(), b["upper"].as_f64().unwrap()),
        None => return,
    };
    assert!(lower <= upper);
    if upper - lower > 1e-6 * upper {
        // Where no certificate exists that close to λ*: inside the bracket the grasp sits
        // on the boundary (margin 0 to the band's precision), neither closed nor
        // certifiably open.
        let at = at.unwrap_or_else(|| panic!("gap [{lower}, {upper}]"));
        for t in [0.25, 0.5, 0.75] {
            let rec = at(lower + t * (upper - lower));
            let margin = rec.closure.margin.unwrap_or(0.0);
            assert!(
                margin.abs() <= 1e-6,
                "gap [{lower}, {upper}] with margin {margin} inside"
            );
        }
    }
    if let Some(force) = f["internal_force"].as_array() {
        let mut rec = scaled(json, upper.max(1e-300));
        rec.force_closure = true;
        rec.closure.internal_force = Some(force.iter().map(|x| x.as_f64().unwrap()).collect());
        rec.closure.unresisted_wrench = None;
        rec.closure.reason = None;
        check_certificate(&rec);
    } else {
        panic!("no internal force at upper: {f}");
    }
    if lower > 0.0 {
        let w = f["unresisted_wrench"]
            .as_array()
            .expect("a certificate at lower");
        let mut rec = scaled(json, lower);
        rec.force_closure = false;
        rec.closure.internal_force = None;
        rec.closure.unresisted_wrench = Some(w.iter().map(|x| x.as_f64().unwrap()).collect());
        rec.closure.reason = Some("no-internal-force-inside-cones".into());
        check_certificate(&rec);
    }
}

/// The Nguyen pinch: contacts (0, −1) and (0.3, 1) with opposing normals close exactly
/// when the line between them, at tan θ = 0.3/2 from the normals, is inside both cones.
fn nguyen(mu: f64) -> String {
    format!(
        "space = \"planar\"\n[defaults]\ntype = \"point-with-friction\"\nmu = {mu}\n\
         [[contact]]\nposition = [0.0, -1.0]\nnormal = [0.0, 1.0]\n\
         [[contact]]\nposition = [0.3, 1.0]\nnormal = [0.0, -1.0]\n"
    )
}

#[test]
fn the_nguyen_pinch_needs_mu_0_15() {
    for mu in [0.05, 0.5, 3.0] {
        let v = friction_of(&nguyen(mu));
        let f = &v["friction"];
        let upper = f["min_scale"]["upper"].as_f64().unwrap();
        assert!(rel_close(upper * mu, 0.15, 1e-6), "μ = {mu}: {f}");
        assert!(rel_close(f["min_mu"].as_f64().unwrap(), 0.15, 1e-6), "{f}");
        assert_eq!(f["reason"], serde_json::Value::Null);
        check_friction_certificates(&v);
    }
}

#[test]
fn a_tilted_planar_pinch_needs_the_tangent_of_its_tilt() {
    // The conformance pinches: the left normal tilted by θ; closure iff tan θ < μ.
    for (theta, mu) in [(0.2, 0.3), (0.35, 0.3), (0.5, 0.6), (0.6, 0.6)] {
        let path = format!(
            "{}/tests/conformance/grasps/planar-tilted-{theta}-mu{mu}.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let v = friction_of(&std::fs::read_to_string(path).unwrap());
        let f = &v["friction"];
        assert!(
            rel_close(f["min_mu"].as_f64().unwrap(), f64::tan(theta), 1e-6),
            "{theta}: {f}"
        );
        assert_eq!(v["force_closure"], f64::tan(theta) < mu);
        check_friction_certificates(&v);
    }
}

#[test]
fn frictionless_and_never_closing_grasps_are_named() {
    // Seven frictionless contacts close already: with friction, λ* = 0.
    let cube = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/grasps/form-closure-7.toml"
    ))
    .unwrap()
    .replace(
        "type = \"frictionless\"",
        "type = \"point-with-friction\"\nmu = 0.4",
    );
    let v = friction_of(&cube);
    let f = &v["friction"];
    assert_eq!(f["reason"], "frictionless-closure");
    assert_eq!(f["min_scale"]["lower"], 0.0);
    assert_eq!(f["min_scale"]["upper"], 0.0);
    assert_eq!(f["min_mu"], 0.0);
    let mut rec = scaled(&v, 1e-12);
    rec.closure.internal_force = Some(
        f["internal_force"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect(),
    );
    check_certificate(&rec);
    // Rank 5: no friction helps (the certificate is a left null vector).
    let v = friction_of(&point_box(0.5, 1.0));
    assert_eq!(v["friction"]["reason"], "never-force-closure");
    assert_eq!(v["friction"]["min_scale"], serde_json::Value::Null);
    assert!(v["friction"]["unresisted_wrench"].is_array());
    // Three fingers all pushing up from below: full rank, but at unbounded friction every
    // cone is the half-space f_n ≥ 0, and pulling up is unresisted (a_t = 0, a_n ≥ 0).
    let below = "[defaults]\ntype = \"point-with-friction\"\nmu = 0.5\n\
        [[contact]]\nposition = [1.0, 0.0, -0.2]\nnormal = [0.0, 0.0, 1.0]\n\
        [[contact]]\nposition = [-0.5, 0.8, -0.2]\nnormal = [0.0, 0.0, 1.0]\n\
        [[contact]]\nposition = [-0.5, -0.8, -0.2]\nnormal = [0.0, 0.0, 1.0]\n";
    let v = friction_of(below);
    assert_eq!(v["rank"], 6);
    assert_eq!(v["friction"]["reason"], "never-force-closure");
    let w: Vec<f64> = v["friction"]["unresisted_wrench"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let rec: Rec = scaled(&v, 1.0);
    for (i, c) in rec.contacts.iter().enumerate() {
        let a = contact_dot(&rec, i, &w);
        assert!(a[0].abs() < 1e-9 && a[1].abs() < 1e-9, "a_t = 0: {a:?}");
        assert!(a[2] >= 0.0, "a_n ≥ 0: {a:?} ({c:?})");
    }
}

#[test]
fn soft_fingers_scale_mu_and_gamma_together() {
    // The box's squeeze has no tangential force or torsion, so it is strictly inside every
    // cone for every λ > 0 (and the grasp has full rank): λ* = 0, though the frictionless
    // grasp alone is rank-deficient.
    let v = friction_of(&soft_box(0.5, 0.2, 1.0));
    let f = &v["friction"];
    assert_eq!(f["reason"], "frictionless-closure", "{f}");
    assert_eq!(
        f["internal_force"],
        serde_json::json!([0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.5, 0.0])
    );
    // A tilted soft pinch: λ* > 0, certificates at both ends.
    let text =
        soft_box(0.3, 0.01, 1.0).replace("normal = [0.0, 1.0, 0.0]", "normal = [0.1, 1.0, 0.05]");
    let v = friction_of(&text);
    assert!(v["friction"]["min_scale"]["lower"].as_f64().unwrap() > 0.0);
    check_friction_certificates(&v);
}

#[test]
fn max_friction_scale_expectations_pass_and_fail() {
    let dir = tempfile::tempdir().unwrap();
    // μ = 0.5 needs λ* = 0.3: 0.35 passes, 0.25 fails.
    std::fs::write(
        dir.path().join("ok.toml"),
        nguyen(0.5) + "[expect]\nmax_friction_scale = 0.35\n",
    )
    .unwrap();
    std::fs::write(
        dir.path().join("tight.toml"),
        nguyen(0.5) + "[expect]\nmax_friction_scale = 0.25\n",
    )
    .unwrap();
    let out = grasp_cmd()
        .current_dir(dir.path())
        .args(["check", "."])
        .output()
        .unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(out.status.code(), Some(1), "{text}");
    assert!(text.contains("ok ./ok.toml"), "{text}");
    assert!(
        text.contains("FAIL ./tight.toml: expected friction scale ≤ 0.25, got 0.3"),
        "{text}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, .. ProptestConfig::default() })]

    /// λ* is a property of the grasp: the same in another unit and after a rigid motion.
    #[test]
    fn min_scale_is_invariant_under_units_and_rigid_motions(seed in any::<u64>(),
                                                          unit in prop::sample::select(vec![1e-6, 1e-3, 1e3, 1e6]),
                                                          angle in 0.0..std::f64::consts::TAU) {
        let mut rng = XorShift::new(seed);
        let cs = random_contacts(&mut rng, 3 + (seed % 3) as usize, &[1, 2]);
        let base = friction_of(&toml(&cs, "", false));
        let scaled_cs: Vec<C> = cs.iter().map(|c| C { p: c.p.map(|v| v * unit), gamma: c.gamma * unit, ..c.clone() }).collect();
        let (s, co) = angle.sin_cos();
        let turn = |v: [f64; 3]| [co * v[0] - s * v[1], s * v[0] + co * v[1], v[2]];
        let moved: Vec<C> = cs.iter().map(|c| {
            let p = turn(c.p);
            C { p: [p[0] + 3.0, p[1] - 2.0, p[2] + 1.0], n: turn(c.n), ..c.clone() }
        }).collect();
        let header = format!(
            "[object]\nposition = [3.0, -2.0, 1.0]\nquaternion = [{}, 0.0, 0.0, {}]\n",
            (angle / 2.0).cos(), (angle / 2.0).sin()
        );
        let at = |cs: Vec<C>, header: String, world: bool| move |x: f64| {
            let scaled: Vec<C> = cs.iter().map(|c| C { mu: c.mu * x, gamma: c.gamma * x, ..c.clone() }).collect();
            analyze_text(&toml(&scaled, &header, world))
        };
        for (other, at) in [
            (friction_of(&toml(&scaled_cs, "", false)), at(scaled_cs.clone(), String::new(), false)),
            (friction_of(&toml(&moved, &header, true)), at(moved.clone(), header.clone(), true)),
        ] {
            let (a, b) = (&base["friction"], &other["friction"]);
            prop_assert_eq!(&a["reason"], &b["reason"]);
            if let (Some(x), Some(y)) = (a["min_scale"].as_object(), b["min_scale"].as_object()) {
                let (xl, xu) = (x["lower"].as_f64().unwrap(), x["upper"].as_f64().unwrap());
                let (yl, yu) = (y["lower"].as_f64().unwrap(), y["upper"].as_f64().unwrap());
                // Both brackets hold λ*: they overlap (to the solver's accuracy).
                prop_assert!(xl <= yu * (1.0 + 1e-6) && yl <= xu * (1.0 + 1e-6), "{} vs {}", a, b);
            }
            check_friction_certificates_at(&other, Some(&at));
        }
        check_friction_certificates_at(&base, Some(&at(cs.clone(), String::new(), false)));
    }
}

// The odds under noise.

fn robust_of(text: &str, options: &grasp::Options) -> serde_json::Value {
    let json = record_json(text.as_bytes(), options);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    v["robust"].clone()
}

fn antipodal(mu: f64, sigma: f64, samples: usize, seed: u64) -> String {
    format!(
        "space = \"planar\"\n[defaults]\ntype = \"point-with-friction\"\nmu = {mu}\n\
         [[contact]]\nposition = [-1.0, 0.0]\nnormal = [1.0, 0.0]\n\
         [[contact]]\nposition = [1.0, 0.0]\nnormal = [-1.0, 0.0]\n\
         [uncertainty]\nnormal = {sigma}\nsamples = {samples}\nseed = {seed}\n"
    )
}

/// erf, from its series (adequate for |x| < 3 to 1e-12).
fn erf(x: f64) -> f64 {
    let mut term = x;
    let mut sum = x;
    for n in 1..200 {
        term *= -x * x / n as f64;
        sum += term / (2 * n + 1) as f64;
    }
    2.0 / std::f64::consts::PI.sqrt() * sum
}

#[test]
fn an_antipodal_pinch_with_normal_noise_closes_with_the_closed_form_probability() {
    // Closure iff both normals stay within atan μ of the line: P = erf(atan μ / (σ√2))².
    for (mu, sigma) in [(0.2, 0.2), (0.5, 0.3), (1.0, 0.5)] {
        let n = 4000;
        let r = robust_of(&antipodal(mu, sigma, n, 1), &options());
        let want = erf(f64::atan(mu) / (sigma * 2f64.sqrt())).powi(2);
        let got = r["force_closure_probability"].as_f64().unwrap();
        let sd = (want * (1.0 - want) / n as f64).sqrt();
        assert!(
            (got - want).abs() < 4.0 * sd,
            "μ {mu} σ {sigma}: {got} vs {want}"
        );
        let (lo, hi) = (
            r["interval"][0].as_f64().unwrap(),
            r["interval"][1].as_f64().unwrap(),
        );
        assert!(lo <= got && got <= hi);
    }
}

#[test]
fn no_noise_gives_the_verdict_itself() {
    for (text, closed) in [
        (antipodal(0.3, 0.0, 50, 0), true),
        (
            antipodal(0.3, 0.0, 50, 0).replace("normal = [1.0, 0.0]", "normal = [1.0, 0.5]"),
            false,
        ),
    ] {
        let r = robust_of(&text, &options());
        assert_eq!(
            r["force_closure_probability"],
            if closed { 1.0 } else { 0.0 },
            "{r}"
        );
        // Every sample is the grasp itself: its margin and ε_L1, to the bit (one analysis
        // stands for all of them).
        let v: serde_json::Value =
            serde_json::from_str(&record_json(text.as_bytes(), &with_quality())).unwrap();
        let r = &v["robust"];
        for q in ["p05", "p50", "p95"] {
            assert_eq!(r["margin"][q], v["closure"]["margin"], "{q}: {r}");
        }
        for q in ["p05", "p50"] {
            assert_eq!(
                r["epsilon_l1"][q], v["quality"]["epsilon_l1"]["value"],
                "{q}: {r}"
            );
        }
    }
}

#[test]
fn the_probability_grows_with_mu_on_fixed_seeds() {
    let mut last = 0.0;
    for mu in [0.05, 0.1, 0.2, 0.4, 0.8] {
        let p = robust_of(&antipodal(mu, 0.3, 500, 42), &options())["force_closure_probability"]
            .as_f64()
            .unwrap();
        assert!(p >= last, "μ {mu}: {p} < {last}");
        last = p;
    }
}

#[test]
fn the_interval_covers_the_true_probability_about_95_percent_of_the_time() {
    let (mu, sigma, n) = (0.3, 0.3, 60);
    let want = erf(f64::atan(mu) / (sigma * 2f64.sqrt())).powi(2);
    let trials = 200u64;
    let covered = (0..trials)
        .filter(|&seed| {
            let r = robust_of(&antipodal(mu, sigma, n, seed), &options());
            let (lo, hi) = (
                r["interval"][0].as_f64().unwrap(),
                r["interval"][1].as_f64().unwrap(),
            );
            lo <= want && want <= hi
        })
        .count();
    // Clopper–Pearson is conservative: at least 95 % in expectation.
    assert!(
        covered >= 180 && covered as u64 <= trials,
        "{covered} of {trials}"
    );
}

#[test]
fn output_is_deterministic_whatever_the_jobs_and_overrides_apply() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("g.toml");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/grasps/three-finger.toml"
    ))
    .unwrap()
    .replace(
        "[expect]",
        "[uncertainty]\nposition = 0.004\nnormal = 0.35\nmu = 0.1\nsamples = 300\n\n[expect]",
    );
    std::fs::write(&file, text).unwrap();
    let run = |args: &[&str]| {
        let out = grasp_cmd()
            .arg("analyze")
            .args(args)
            .arg(&file)
            .output()
            .unwrap();
        assert!(out.status.success());
        out.stdout
    };
    let one = run(&["--jobs", "1"]);
    assert_eq!(one, run(&["--jobs", "2"]));
    let v: serde_json::Value = serde_json::from_slice(&one).unwrap();
    let r = &v["robust"];
    assert_eq!(r["samples"], 300);
    assert_eq!(r["loads"].as_array().unwrap().len(), 2);
    assert_eq!(r["loads"][0]["name"], "ball weight");
    let p = r["force_closure_probability"].as_f64().unwrap();
    assert!(p > 0.0 && p < 1.0, "{r}");
    let other: serde_json::Value =
        serde_json::from_slice(&run(&["--samples", "200", "--seed", "7", "--quality"])).unwrap();
    assert_eq!(other["robust"]["samples"], 200);
    assert_eq!(other["robust"]["seed"], 7);
    let e = &other["robust"]["epsilon_l1"];
    assert!(
        e["p05"].as_f64().unwrap() <= e["p50"].as_f64().unwrap(),
        "{e}"
    );
}

#[test]
fn uncertainty_and_its_expectations_are_validated() {
    for (extra, key, words) in [
        (
            "[uncertainty]\nnormal = -0.1\n",
            "uncertainty.normal",
            "must be from 0 to 1e3",
        ),
        (
            "[uncertainty]\nsamples = 0\n",
            "uncertainty.samples",
            "whole number",
        ),
        (
            "[uncertainty]\nsamples = 2.5\n",
            "uncertainty.samples",
            "whole number",
        ),
        (
            "[uncertainty]\nsigma = 1\n",
            "uncertainty.sigma",
            "not a known key",
        ),
        (
            "[expect]\nmin_force_closure_probability = 0.9\n",
            "expect.min_force_closure_probability",
            "needs an [uncertainty]",
        ),
        (
            "[uncertainty]\n[expect]\nmin_force_closure_probability = 1.5\n",
            "expect.min_force_closure_probability",
            "from 0 to 1",
        ),
        (
            "[expect]\nmax_friction_scale = 0\n",
            "expect.max_friction_scale",
            "> 0",
        ),
    ] {
        let e = analyze_err(&(soft_box(0.5, 0.2, 1.0) + extra));
        assert_eq!(e.error.key.as_deref(), Some(key), "{}", e.error.message);
        assert!(e.error.message.contains(words), "{}", e.error.message);
    }
}

#[test]
fn min_force_closure_probability_uses_the_interval_lower_end() {
    let dir = tempfile::tempdir().unwrap();
    // P ≈ 0.458 with 2000 samples: 0.4 passes, 0.46 does not (the lower end is below it).
    for (name, p) in [("likely.toml", 0.4), ("unlikely.toml", 0.46)] {
        std::fs::write(
            dir.path().join(name),
            antipodal(0.2, 0.2, 2000, 3)
                + &format!("[expect]\nmin_force_closure_probability = {p}\n"),
        )
        .unwrap();
    }
    let out = grasp_cmd()
        .current_dir(dir.path())
        .args(["check", "."])
        .output()
        .unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(text.contains("ok ./likely.toml"), "{text}");
    assert!(
        text.contains("FAIL ./unlikely.toml: expected force-closure probability ≥ 0.46"),
        "{text}"
    );
}

/// Sampled γ stays under the limit a file must meet, 1e6 × max(ℓ, L), with ℓ = L where all
/// contacts coincide. That cap took the spread's stand-in 1 there, so below L = 1 samples
/// could carry γ up to 1e6 in any unit: four soft fingers at one point with γ = 9e5 L gave
/// odds of 0.97 at 1 m and 10³ m and a solver failure at 1e-3 m and 1e-9 m, on the same
/// draws (found by a review, 2026-12-21). Now the same odds in every unit.
#[test]
fn sampled_gamma_of_contacts_at_one_point_is_capped_alike_in_every_unit() {
    let text = |x: f64| {
        let mut s = format!(
            "[defaults]\ntype = \"soft-finger\"\nmu = 0.5\ngamma = {}\n",
            9e5 * x
        );
        for n in [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]] {
            s += &format!(
                "[[contact]]\nposition = [{x}, 0, 0]\nnormal = [{}, {}, {}]\n",
                n[0], n[1], n[2]
            );
        }
        s + "[uncertainty]\nposition = 0.0\nnormal = 0.0\nmu = 6.0\nsamples = 300\nseed = 1\n"
    };
    let odds = |x: f64| robust_of(&text(x), &options())["force_closure_probability"].clone();
    let at_one = odds(1.0);
    assert!(at_one.as_f64().is_some(), "{at_one}");
    for x in [1e-9, 1e-3, 1e3] {
        assert_eq!(odds(x), at_one, "x {x}");
    }
}
