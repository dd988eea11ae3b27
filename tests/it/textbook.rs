//! Values derived by hand from the chapter (Examples 5.2 and 5.3) and theory §2–§4.

use crate::common::*;

fn box_grasp(kind: &str, r: f64) -> String {
    format!(
        r#"
[defaults]
type = "{kind}"
mu = 0.5
gamma = 0.2
[[contact]]
position = [0.0, {m}, 0.0]
rotation = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
[[contact]]
position = [0.0, {r}, 0.0]
rotation = [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
"#,
        m = -r
    )
    .replace(
        if kind == "frictionless" {
            "mu = 0.5\ngamma = 0.2\n"
        } else if kind == "point-with-friction" {
            "gamma = 0.2\n"
        } else {
            "\u{0}"
        },
        "",
    )
}

fn assert_matrix(got: &[Vec<f64>], want: &[[f64; 8]], cols: usize) {
    for (r, row) in want.iter().enumerate() {
        for c in 0..cols {
            assert!(
                (got[r][c] - row[c]).abs() < 1e-12,
                "G[{r}][{c}] = {} ≠ {}",
                got[r][c],
                row[c]
            );
        }
    }
}

#[test]
fn box_with_soft_fingers_example_5_2() {
    let r = 0.5;
    let rec = analyze_text(&box_grasp("soft-finger", r));
    // Columns by hand: contact 1 axes x = e1, y = −e3, z = e2 at p = (0, −r, 0);
    // contact 2 axes x = e1, y = e3, z = −e2 at p = (0, r, 0); torque column [0; z].
    let want = [
        [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0],
        [0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        [0.0, r, 0.0, 0.0, 0.0, r, 0.0, 0.0],
        [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, -1.0],
        [r, 0.0, 0.0, 0.0, -r, 0.0, 0.0, 0.0],
    ];
    assert_matrix(&rec.grasp_map, &want, 8);
    assert_eq!(rec.rank, 6);
    assert!(rec.force_closure);
    // Best internal force: squeeze 1/2 each, no torque. Torsion counts as τ/L (theory §4):
    // s ≤ (γ/L)·f_n = 0.2/0.5 · 1/2 = 0.2 on the torsion rows, s ≤ μ f_n = 0.25 on the
    // friction rows, so s* = γ/(2L) = 0.2.
    assert!((rec.closure.margin.unwrap() - 0.2).abs() < 1e-6);
    assert_eq!(rec.contacts[1].columns, vec![4, 5, 6, 7]);
    assert_eq!(rec.characteristic_length, r);
    check_certificate(&rec);
}

#[test]
fn box_with_point_contacts_is_rank_five() {
    let rec = analyze_text(&box_grasp("point-with-friction", 1.0));
    assert_eq!(rec.rank, 5);
    assert!(!rec.force_closure);
    assert_eq!(rec.closure.reason.as_deref(), Some("rank-deficient"));
    // Nothing produces torque about y, the line through the contacts.
    let u = rec.closure.unresisted_wrench.clone().unwrap();
    assert!((u[4].abs() - 1.0).abs() < 1e-9, "{u:?}");
    // Squeezing is still an internal force: s* = μ/2.
    assert!((rec.closure.margin.unwrap() - 0.25).abs() < 1e-6);
    check_certificate(&rec);
}

#[test]
fn frictionless_box_is_rank_one() {
    let rec = analyze_text(&box_grasp("frictionless", 1.0));
    assert_eq!(rec.rank, 1);
    assert_eq!(rec.singular_values.len(), 2);
    assert!((rec.singular_values[0] - 2f64.sqrt()).abs() < 1e-12);
    assert!(rec.singular_values[1].abs() < 1e-12);
    assert!(!rec.force_closure);
    check_certificate(&rec);
}

#[test]
fn planar_rectangle_example_5_3() {
    let w = 2.0;
    let rec = analyze_text(&format!(
        r#"
space = "planar"
[defaults]
type = "point-with-friction"
mu = 0.3
[[contact]]
position = [{a}, 0.0]
normal = [1.0, 0.0]
[[contact]]
position = [{b}, 0.0]
normal = [-1.0, 0.0]
"#,
        a = -w / 2.0,
        b = w / 2.0
    ));
    // y = inward normal, x = (n_y, −n_x); columns (tangent, normal), torque x f_y − y f_x.
    let want = [
        [0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0],
        [-1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [w / 2.0, 0.0, w / 2.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ];
    assert_matrix(&rec.grasp_map, &want, 4);
    assert_eq!(rec.wrench_dim, 3);
    assert_eq!(rec.rank, 3);
    assert!(rec.force_closure);
    // Squeeze 1/2 each: |f_t| ≤ μ f_n − s gives s* = μ/2.
    assert!((rec.closure.margin.unwrap() - 0.15).abs() < 1e-6);
    assert_eq!(
        rec.contacts[0].rotation,
        vec![vec![0.0, 1.0], vec![-1.0, 0.0]]
    );
    check_certificate(&rec);
}

#[test]
fn planar_friction_cone_decides_tilted_pinch() {
    // Two planar contacts 2 apart; the left normal tilted by θ. The line between the
    // contacts lies inside both cones iff θ < atan μ (chapter: antipodal condition).
    let mu: f64 = 0.3;
    for (theta, closed) in [(0.9 * mu.atan(), true), (1.1 * mu.atan(), false)] {
        let rec = analyze_text(&format!(
            r#"
space = "planar"
[defaults]
type = "point-with-friction"
mu = {mu}
[[contact]]
position = [-1.0, 0.0]
angle = {a}
[[contact]]
position = [1.0, 0.0]
normal = [-1.0, 0.0]
"#,
            // angle of the frame: y-axis = normal = (cos θ, sin θ), so the frame turns by θ − π/2
            a = theta - std::f64::consts::FRAC_PI_2
        ));
        assert_eq!(rec.force_closure, closed, "θ = {theta}");
        check_certificate(&rec);
    }
}

#[test]
fn seven_frictionless_contacts_give_form_closure() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/grasps/form-closure-7.toml"
    ))
    .unwrap();
    let rec = analyze_text(&text);
    assert!(rec.force_closure);
    assert_eq!(rec.rank, 6);
    // With Σ f_n = 1 over 7 contacts and every f_n ≥ s, s* ≤ 1/7.
    let s = rec.closure.margin.unwrap();
    assert!(s > 0.0 && s <= 1.0 / 7.0 + 1e-9);
    check_certificate(&rec);
}

#[test]
fn six_frictionless_contacts_never_close() {
    // p + 1 = 7 frictionless contacts are necessary: drop one from the form-closure cube.
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/grasps/form-closure-7.toml"
    ))
    .unwrap();
    let cut = text.rfind("[[contact]]").unwrap();
    let end = text.find("[expect]").unwrap();
    let six = format!("{}{}", &text[..cut], &text[end..]);
    let rec = analyze_text(&six);
    assert!(!rec.force_closure);
    check_certificate(&rec);
}

#[test]
fn a_single_contact_has_no_internal_force() {
    let rec = analyze_text(
        "[[contact]]\ntype = \"soft-finger\"\nmu = 0.5\ngamma = 0.1\nposition = [0, 0, 1]\nnormal = [0, 0, -1]\n",
    );
    assert_eq!(rec.closure.margin, None);
    assert_eq!(rec.rank, 4);
    assert!(!rec.force_closure);
    check_certificate(&rec);
}

#[test]
fn full_rank_without_internal_force_gets_a_dual_certificate() {
    // Six frictionless contacts with an invertible 6×6 G: G f = 0 forces f = 0, so no
    // internal force exists at all (margin null) although the rank is full; the
    // certificate comes from the solver's infeasibility proof.
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/grasps/form-closure-7.toml"
    ))
    .unwrap();
    let cut = text.rfind("[[contact]]").unwrap();
    let rec = analyze_text(&text[..cut]);
    assert_eq!(rec.rank, 6);
    assert_eq!(rec.closure.margin, None);
    assert_eq!(
        rec.closure.reason.as_deref(),
        Some("no-internal-force-inside-cones")
    );
    check_certificate(&rec);
}

#[test]
fn world_frame_example_matches_object_frame_example() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/grasps/");
    let a = analyze_text(&std::fs::read_to_string(format!("{dir}three-finger.toml")).unwrap());
    let b = analyze_text(&std::fs::read_to_string(format!("{dir}world-frame.toml")).unwrap());
    for (ca, cb) in a.contacts.iter().zip(&b.contacts) {
        for (x, y) in ca.position.iter().zip(&cb.position) {
            assert!((x - y).abs() < 1e-12);
        }
    }
    assert_eq!(a.force_closure, b.force_closure);
    assert!((a.closure.margin.unwrap() - b.closure.margin.unwrap()).abs() < 1e-7);
}

#[test]
fn extreme_friction_coefficients_keep_hand_values() {
    // Planar rectangle: s* = μ/2 for every μ (squeeze 1/2 each, no tangential force).
    for mu in [1e-4, 1e-2, 10.0, 1e3] {
        let rec = analyze_text(&format!(
            "space = \"planar\"\n[defaults]\ntype = \"point-with-friction\"\nmu = {mu}\n\
             [[contact]]\nposition = [-0.5, 0.0]\nnormal = [1.0, 0.0]\n\
             [[contact]]\nposition = [0.5, 0.0]\nnormal = [-1.0, 0.0]\n"
        ));
        let s = rec.closure.margin.unwrap();
        assert!((s - mu / 2.0).abs() <= 1e-6 * mu, "μ = {mu}: {s}");
        assert!(rec.force_closure);
        check_certificate(&rec);
    }
}
