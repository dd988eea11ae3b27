//! Holding a load (theory §6): least peak normal force, limits, and balancing forces checked
//! against G by the test itself.

use crate::common::*;

/// G f + w = 0 and f inside every cone and limit, checked from the report alone.
fn check_balance(rec: &Rec, i: usize) {
    let l = &rec.loads[i];
    let f = l.contact_forces.as_ref().expect("contact forces when held");
    let scale = 1.0 + l.wrench.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    for r in 0..rec.wrench_dim {
        let gf: f64 = (0..f.len()).map(|j| rec.grasp_map[r][j] * f[j]).sum();
        assert!(
            (gf + l.wrench[r]).abs() < 1e-6 * scale,
            "row {r}: G f + w = {}",
            gf + l.wrench[r]
        );
    }
    let peak = l.peak_normal_force.unwrap();
    let mut largest = 0.0_f64;
    for c in &rec.contacts {
        let (n, t, k) = layout(&rec.space, &c.kind);
        let fc: Vec<f64> = c.columns.iter().map(|&j| f[j]).collect();
        let ft = t.iter().map(|&j| fc[j] * fc[j]).sum::<f64>().sqrt();
        assert!(fc[n] > -1e-7 * scale);
        assert!(ft <= c.mu.unwrap_or(0.0) * fc[n] + 1e-6 * scale);
        if let Some(k) = k {
            assert!(fc[k].abs() <= c.gamma.unwrap() * fc[n] + 1e-6 * scale);
        }
        if let Some(limit) = c.max_normal_force {
            assert!(fc[n] <= limit + 1e-6 * scale);
        }
        largest = largest.max(fc[n]);
    }
    assert!(
        (largest - peak).abs() < 1e-6 * scale,
        "peak {peak} attained: {largest}"
    );
}

const TRAY: &str = r#"
[defaults]
type = "frictionless"
[[contact]]
position = [1.0, 0.0, -0.2]
normal = [0.0, 0.0, 1.0]
[[contact]]
position = [-0.5, 0.866, -0.2]
normal = [0.0, 0.0, 1.0]
[[contact]]
position = [-0.5, -0.866, -0.2]
normal = [0.0, 0.0, 1.0]
[[load]]
name = "weight"
wrench = [0.0, 0.0, -19.62, 0.0, 0.0, 0.0]
[[load]]
name = "off-centre"
wrench = [0.0, 0.0, -19.62, 3.0, -1.0, 0.0]
[[load]]
name = "lift"
wrench = [0.0, 0.0, 5.0, 0.0, 0.0, 0.0]
[[load]]
name = "push sideways"
wrench = [1.0, 0.0, -19.62, 0.0, 0.0, 0.0]
"#;

#[test]
fn tray_on_three_frictionless_supports() {
    let rec = analyze_text(TRAY);
    assert!(!rec.force_closure);
    assert_eq!(rec.loads.len(), 4);
    // The weight at the centre: a third on each support.
    let w = &rec.loads[0];
    assert!(w.holds);
    assert!((w.peak_normal_force.unwrap() - 19.62 / 3.0).abs() < 1e-6);
    check_balance(&rec, 0);
    // Off-centre: Σf = 19.62, Σ y f = −3, Σ x f = −1 solved by hand.
    let f1 = (19.62 / 2.0 - 1.0) / 1.5;
    let f23 = 19.62 - f1;
    let f3 = (f23 + 3.0 / 0.866) / 2.0;
    assert!((rec.loads[1].peak_normal_force.unwrap() - f3).abs() < 1e-6);
    check_balance(&rec, 1);
    // Supports only push: no lifting, and nothing resists sliding without friction.
    for i in [2, 3] {
        let l = &rec.loads[i];
        assert!(!l.holds);
        assert_eq!(l.peak_normal_force, None);
        assert_eq!(l.contact_forces, None);
        assert_eq!(l.reason.as_deref(), Some("not-balanceable-inside-cones"));
    }
}

fn box_with_weight(extra: &str) -> String {
    format!(
        r#"
[defaults]
type = "soft-finger"
mu = 0.5
gamma = 0.2
{extra}
[[contact]]
position = [0.0, -1.0, 0.0]
normal = [0.0, 1.0, 0.0]
[[contact]]
position = [0.0, 1.0, 0.0]
normal = [0.0, -1.0, 0.0]
[[load]]
name = "weight"
mass = 1.0
"#
    )
}

#[test]
fn textbook_box_under_gravity() {
    // Each finger carries mg/2 by friction (torque about x balances), so f_n = mg/(2μ).
    let rec = analyze_text(&box_with_weight(""));
    let l = &rec.loads[0];
    assert_eq!(l.wrench, vec![0.0, 0.0, -9.81, 0.0, 0.0, 0.0]);
    assert!(l.holds);
    assert!((l.peak_normal_force.unwrap() - 9.81).abs() < 1e-6);
    check_balance(&rec, 0);
}

#[test]
fn limits_make_a_load_fail() {
    let rec = analyze_text(&box_with_weight("max_normal_force = 9.0"));
    let l = &rec.loads[0];
    assert!(!l.holds);
    assert_eq!(l.reason.as_deref(), Some("exceeds-force-limits"));
    assert!((l.peak_without_limits.unwrap() - 9.81).abs() < 1e-6);
    // A limit above the need holds, and the forces respect it.
    let rec = analyze_text(&box_with_weight("max_normal_force = 10.0"));
    assert!(rec.loads[0].holds);
    check_balance(&rec, 0);
}

#[test]
fn a_contact_may_set_its_own_limit() {
    let text = box_with_weight("max_normal_force = 100.0").replacen(
        "normal = [0.0, 1.0, 0.0]",
        "normal = [0.0, 1.0, 0.0]\nmax_normal_force = 5.0",
        1,
    );
    let rec = analyze_text(&text);
    assert_eq!(rec.contacts[0].max_normal_force, Some(5.0));
    assert_eq!(rec.contacts[1].max_normal_force, Some(100.0));
    // y-force balance ties the two normal forces together, so 5 N caps both.
    assert_eq!(rec.loads[0].reason.as_deref(), Some("exceeds-force-limits"));
}

#[test]
fn mass_loads_use_the_object_pose_and_centre_of_mass() {
    // Object turned 90° about x. World gravity (0, 0, −10) per kg, 2 kg.
    let text = r#"
[object]
quaternion = [0.7071067811865476, 0.7071067811865476, 0.0, 0.0]
[[contact]]
type = "frictionless"
position = [0.0, 0.0, 1.0]
normal = [0.0, 0.0, -1.0]
[[load]]
mass = 2.0
gravity = [0.0, 0.0, -10.0]
center_of_mass = [0.5, 0.0, 0.0]
"#;
    let rec = analyze_text(text);
    let w = &rec.loads[0].wrench;
    // R = rot_x(90°) has rows (1,0,0), (0,0,−1), (0,1,0); Rᵀ (0, 0, −20) = (0, −20, 0);
    // torque c × f = (0.5, 0, 0) × (0, −20, 0) = (0, 0, −10).
    let want = [0.0, -20.0, 0.0, 0.0, 0.0, -10.0];
    for (a, b) in w.iter().zip(want) {
        assert!((a - b).abs() < 1e-9, "{w:?}");
    }
}

#[test]
fn planar_loads() {
    let text = r#"
space = "planar"
[defaults]
type = "point-with-friction"
mu = 0.5
[[contact]]
position = [-1.0, 0.0]
normal = [1.0, 0.0]
[[contact]]
position = [1.0, 0.0]
normal = [-1.0, 0.0]
[[load]]
mass = 1.0
"#;
    let rec = analyze_text(text);
    let l = &rec.loads[0];
    assert_eq!(l.wrench, vec![0.0, -9.81, 0.0]);
    // Same argument as the box: f_n = mg / (2μ).
    assert!((l.peak_normal_force.unwrap() - 9.81).abs() < 1e-6);
    check_balance(&rec, 0);
}

#[test]
fn zero_load_needs_no_grip() {
    let rec =
        analyze_text(&TRAY.replace("[0.0, 0.0, -19.62, 0.0, 0.0, 0.0]", "[0, 0, 0, 0, 0, 0]"));
    assert!(rec.loads[0].holds);
    assert!(rec.loads[0].peak_normal_force.unwrap().abs() < 1e-6);
}

#[test]
fn bad_loads_are_refused() {
    let base = box_with_weight("");
    for (text, key) in [
        (base.replace("mass = 1.0", "mass = -1.0"), "load[0].mass"),
        (base.replace("mass = 1.0", "mass = nan"), "load[0].mass"),
        (
            base.replace("mass = 1.0", "wrench = [1, 2]"),
            "load[0].wrench",
        ),
        (
            base.replace("mass = 1.0", "wrench = [0, 0, 0, 0, 0, 0]\nmass = 1.0"),
            "load[0].mass",
        ),
        (
            base.replace("mass = 1.0", "mass = 1.0\ngravity = [0, -9.81]"),
            "load[0].gravity",
        ),
        (
            base.replace("mass = 1.0", "mass = 1.0\ncom = [0, 0, 0]"),
            "load[0].com",
        ),
        (
            base.replace(
                "mass = 1.0",
                "wrench = [0, 0, 0, 0, 0, 0]\ncenter_of_mass = [0, 0, 0]",
            ),
            "load[0].center_of_mass",
        ),
    ] {
        let e = analyze_err(&text);
        assert_eq!(e.error.key.as_deref(), Some(key), "{}", e.error.message);
    }
}

#[test]
fn loads_are_invariant_under_units() {
    // Peak normal force is a force: it must not change with the length unit.
    let base = analyze_text(TRAY);
    let mm = TRAY
        .replace("[1.0, 0.0, -0.2]", "[1000.0, 0.0, -200.0]")
        .replace("[-0.5, 0.866, -0.2]", "[-500.0, 866.0, -200.0]")
        .replace("[-0.5, -0.866, -0.2]", "[-500.0, -866.0, -200.0]")
        .replace("3.0, -1.0, 0.0]", "3000.0, -1000.0, 0.0]");
    let rec = analyze_text(&mm);
    for (a, b) in base.loads.iter().zip(&rec.loads) {
        assert_eq!(a.holds, b.holds);
        if let (Some(x), Some(y)) = (a.peak_normal_force, b.peak_normal_force) {
            assert!((x - y).abs() < 1e-6 * x.max(1.0), "{x} vs {y}");
        }
    }
}

#[test]
fn loads_are_invariant_under_rigid_moves() {
    // The tray turned 90° about z and moved, contacts and gravity given in the world.
    let moved = r#"
[object]
position = [5.0, -2.0, 1.0]
quaternion = [0.7071067811865476, 0.0, 0.0, 0.7071067811865476]
[defaults]
type = "frictionless"
[[contact]]
frame = "world"
position = [5.0, -1.0, 0.8]
normal = [0.0, 0.0, 1.0]
[[contact]]
frame = "world"
position = [4.134, -2.5, 0.8]
normal = [0.0, 0.0, 1.0]
[[contact]]
frame = "world"
position = [5.866, -2.5, 0.8]
normal = [0.0, 0.0, 1.0]
[[load]]
mass = 2.0
center_of_mass = [0.1, 0.2, 0.0]
"#;
    let still = TRAY.split("[[load]]").next().unwrap().to_string()
        + "[[load]]\nmass = 2.0\ncenter_of_mass = [0.1, 0.2, 0.0]\n";
    let a = analyze_text(&still);
    let b = analyze_text(moved);
    for (x, y) in a.loads[0].wrench.iter().zip(&b.loads[0].wrench) {
        assert!((x - y).abs() < 1e-9);
    }
    let (x, y) = (
        a.loads[0].peak_normal_force.unwrap(),
        b.loads[0].peak_normal_force.unwrap(),
    );
    assert!((x - y).abs() < 1e-6, "{x} vs {y}");
}
