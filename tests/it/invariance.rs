//! Verdicts and metrics must not change when the grasp is moved rigidly, when contacts are
//! reordered, or when the length unit changes (theory §3, §7).

use crate::common::*;
use proptest::prelude::*;

fn contact() -> impl Strategy<Value = C> {
    (
        (0.0..std::f64::consts::TAU, -1.0f64..1.0),
        prop::array::uniform3(-0.4f64..0.4),
        0usize..3,
        0.2f64..1.0,
        0.02f64..0.3,
    )
        .prop_map(|((phi, z), noise, kind, mu, gamma)| {
            let r = (1.0 - z * z).sqrt();
            let p = [r * phi.cos(), r * phi.sin(), z];
            let n = [-p[0] + noise[0], -p[1] + noise[1], -p[2] + noise[2]];
            C {
                p,
                n,
                kind,
                mu,
                gamma,
            }
        })
}

fn grasp() -> impl Strategy<Value = Vec<C>> {
    prop::collection::vec(contact(), 2..7)
}

/// Planar contacts (no soft fingers in the plane) on the unit circle.
fn planar_grasp() -> impl Strategy<Value = Vec<C>> {
    prop::collection::vec(
        (
            0.0..std::f64::consts::TAU,
            -0.4f64..0.4,
            0usize..2,
            0.1f64..1.0,
        )
            .prop_map(|(phi, noise, kind, mu)| {
                let p = [phi.cos(), phi.sin(), 0.0];
                C {
                    p,
                    n: [-p[0] - noise * p[1], -p[1] + noise * p[0], 0.0],
                    kind,
                    mu,
                    gamma: 0.0,
                }
            }),
        2..6,
    )
}

/// Rotation matrix of a unit quaternion [w, x, y, z], written out independently of the library.
fn rot(q: [f64; 4]) -> [[f64; 3]; 3] {
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    let [w, x, y, z] = q.map(|v| v / n);
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - w * z),
            2.0 * (x * z + w * y),
        ],
        [
            2.0 * (x * y + w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - w * x),
        ],
        [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

fn apply(r: &[[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|j| r[i][j] * v[j]).sum())
}

fn same_verdict(a: &Rec, b: &Rec) {
    assert_eq!(a.rank, b.rank, "rank");
    assert_eq!(
        a.force_closure, b.force_closure,
        "verdict: {:?} vs {:?}",
        a.closure, b.closure
    );
    assert_eq!(a.closure.reason, b.closure.reason, "reason");
}

fn same_margin(a: &Rec, b: &Rec) {
    same_margin_to(a, b, 0.0);
}

/// Margins equal to 1e-6, plus `slack`.
fn same_margin_to(a: &Rec, b: &Rec, slack: f64) {
    match (a.closure.margin, b.closure.margin) {
        (Some(x), Some(y)) => assert!(
            (x - y).abs() < 1e-6 * (1.0 + x.abs()) + slack,
            "margin {x} vs {y} (slack {slack})"
        ),
        (None, None) => {}
        (x, y) => panic!("margin {x:?} vs {y:?}"),
    }
}

/// How far the margin moves when the positions move by the rounding that writing them
/// `far` from the origin does (a few ulps of `far`): some grasps' margins are that
/// sensitive to their geometry (a margin of -612 moves by 4e-3 when a contact moves by
/// 1e-8), which no tool can undo. Four times the change from one such nudge.
fn rounding_slack(cs: &[C], header: &str, far: f64, a: &Rec) -> f64 {
    let delta = 4.0 * far * f64::EPSILON;
    let nudged: Vec<C> = cs
        .iter()
        .enumerate()
        .map(|(i, x)| {
            let s = if i % 2 == 0 { delta } else { -delta };
            C {
                p: [x.p[0] + s, x.p[1] - s, x.p[2]],
                ..x.clone()
            }
        })
        .collect();
    let n = analyze_text(&toml(&nudged, header, false));
    match (a.closure.margin, n.closure.margin) {
        (Some(x), Some(y)) => 4.0 * (x - y).abs(),
        _ => 0.0,
    }
}

fn same_singular_values(a: &Rec, b: &Rec) {
    same_singular_values_to(a, b, 1e-8);
}

fn same_singular_values_to(a: &Rec, b: &Rec, tol: f64) {
    for (x, y) in a.singular_values.iter().zip(&b.singular_values) {
        assert!((x - y).abs() < tol * (1.0 + x.abs()), "σ {x} vs {y}");
    }
}

/// Positions written `far` from the origin keep only far · 2⁻⁵² of their digits, and G_c
/// sees them relative to ℓ (theory §3): that is how closely a moved grasp can match the
/// original at all. (Two contacts 6 mm apart moved 1e8 away: σ moves by 2.5e-6.)
fn far_tolerance(cs: &[C], far: f64) -> f64 {
    let k = cs.len() as f64;
    let c: Vec<f64> = (0..3)
        .map(|i| cs.iter().map(|x| x.p[i]).sum::<f64>() / k)
        .collect();
    let spread = cs
        .iter()
        .map(|x| (0..3).map(|i| (x.p[i] - c[i]).powi(2)).sum::<f64>().sqrt())
        .fold(0.0, f64::max);
    1e-8 + 1e-14 * far / spread.min(1.0)
}

/// The grasp moved rigidly by rotation `q` (a quaternion) and translation `t`, written in
/// world coordinates with the object's pose in `[object]`.
fn moved(cs: &[C], q: [f64; 4], t: [f64; 3]) -> String {
    let r = rot(q);
    let moved: Vec<C> = cs
        .iter()
        .map(|c| {
            let p = apply(&r, c.p);
            C {
                p: [p[0] + t[0], p[1] + t[1], p[2] + t[2]],
                n: apply(&r, c.n),
                ..c.clone()
            }
        })
        .collect();
    let header = format!(
        "[object]\nposition = {}\nquaternion = {}\n",
        fmt(&t),
        fmt(&q)
    );
    toml(&moved, &header, true)
}

/// The contacts in a deterministic permutation drawn from `seed`.
fn shuffled(cs: &[C], seed: u64) -> Vec<C> {
    let mut out = cs.to_vec();
    for i in (1..out.len()).rev() {
        let j = (seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(i as u64)
            >> 33) as usize
            % (i + 1);
        out.swap(i, j);
    }
    out
}

/// ε brackets of two analyses of the same grasp must overlap (each holds the true ε).
fn same_epsilon(a: &Rec, b: &Rec) {
    let (qa, qb) = (a.quality.as_ref().unwrap(), b.quality.as_ref().unwrap());
    for (x, y) in [
        (&qa.epsilon_l1, &qb.epsilon_l1),
        (
            qa.epsilon_linf.as_ref().unwrap(),
            qb.epsilon_linf.as_ref().unwrap(),
        ),
    ] {
        let slack = 1e-9 * (1.0 + x.upper.max(y.upper));
        assert!(
            x.lower <= y.upper + slack && y.lower <= x.upper + slack,
            "ε {x:?} vs {y:?}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, .. ProptestConfig::default() })]

    /// Quality, on fewer cases (each analysis computes two ε brackets): the same under a
    /// rigid motion given in world coordinates, and under reordering the contacts.
    #[test]
    fn epsilon_under_rigid_motion_and_reordering(cs in grasp(),
                                                 q in prop::array::uniform4(-1.0f64..1.0),
                                                 t in prop::array::uniform3(-5.0f64..5.0),
                                                 seed in any::<u64>()) {
        prop_assume!(q.iter().map(|x| x * x).sum::<f64>() > 0.1);
        let base = analyze_with(&toml(&cs, "", false), &with_quality());
        let rec = analyze_with(&moved(&cs, q, t), &with_quality());
        same_epsilon(&base, &rec);
        same_epsilon(&base, &analyze_with(&toml(&shuffled(&cs, seed), "", false), &with_quality()));
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    #[test]
    fn rigid_motion_in_world_coordinates(cs in grasp(),
                                         q in prop::array::uniform4(-1.0f64..1.0),
                                         t in prop::array::uniform3(-5.0f64..5.0)) {
        prop_assume!(q.iter().map(|x| x * x).sum::<f64>() > 0.1);
        let base = analyze_text(&toml(&cs, "", false));
        let rec = analyze_text(&moved(&cs, q, t));
        same_verdict(&base, &rec);
        same_margin(&base, &rec);
        same_singular_values(&base, &rec);
        check_certificate(&rec);
    }

    #[test]
    fn reordering_contacts(cs in grasp(), seed in any::<u64>()) {
        let a = analyze_text(&toml(&cs, "", false));
        let b = analyze_text(&toml(&shuffled(&cs, seed), "", false));
        same_verdict(&a, &b);
        same_margin(&a, &b);
        same_singular_values(&a, &b);
    }

    /// Every length × c (γ is a length too), c from 1e-9 to 1e9: verdict, rank, margin and
    /// singular values are unit-free (theory §3–§4, torsion as τ/L), and every certificate
    /// checks in the new unit.
    #[test]
    fn changing_the_length_unit(cs in grasp(), c in prop::sample::select(vec![1e-9, 1e-6, 1e-3, 0.0254, 1e3, 1e6, 1e9])) {
        let scaled: Vec<C> = cs.iter().map(|x| C {
            p: x.p.map(|v| v * c), gamma: x.gamma * c, ..x.clone()
        }).collect();
        let a = analyze_text(&toml(&cs, "", false));
        let b = analyze_text(&toml(&scaled, "", false));
        check_certificate(&a);
        check_certificate(&b);
        same_verdict(&a, &b);
        same_margin(&a, &b);
        same_singular_values(&a, &b);
    }

    /// The same in the plane.
    #[test]
    fn changing_the_length_unit_in_the_plane(cs in planar_grasp(), c in prop::sample::select(vec![1e-9, 1e-3, 1e3, 1e9])) {
        let scaled: Vec<C> = cs.iter().map(|x| C { p: x.p.map(|v| v * c), ..x.clone() }).collect();
        let a = analyze_text(&toml(&cs, "space = \"planar\"\n", false));
        let b = analyze_text(&toml(&scaled, "space = \"planar\"\n", false));
        check_certificate(&b);
        same_verdict(&a, &b);
        same_margin(&a, &b);
        same_singular_values(&a, &b);
    }

    /// The same contacts about an object origin up to 1e8 × the grasp's size away: G
    /// changes by an invertible wrench transform, so rank, verdict, the intrinsic singular
    /// values and (with L fixed, as the torsion term uses it) the margin stay, and every
    /// certificate still checks against the far-away G.
    #[test]
    fn moving_the_reference_point(cs in grasp(),
                                  dir in prop::array::uniform3(-1.0f64..1.0),
                                  far in prop::sample::select(vec![0.5, 10.0, 1e4, 1e6, 1e8])) {
        let n = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
        prop_assume!(n > 0.1);
        let t = dir.map(|v| v / n * far);
        let shifted: Vec<C> = cs.iter().map(|x| C {
            p: [x.p[0] + t[0], x.p[1] + t[1], x.p[2] + t[2]], ..x.clone()
        }).collect();
        let header = "[object]\ncharacteristic_length = 1.0\n";
        let a = analyze_text(&toml(&cs, header, false));
        let b = analyze_text(&toml(&shifted, header, false));
        check_certificate(&b);
        same_verdict(&a, &b);
        let slack = rounding_slack(&cs, header, far, &a);
        same_margin_to(&a, &b, slack);
        same_singular_values_to(&a, &b, far_tolerance(&cs, far));
        // Without a fixed L only the soft fingers' torsion term moves with the origin.
        if cs.iter().all(|x| x.kind < 2) {
            let c = analyze_text(&toml(&shifted, "", false));
            check_certificate(&c);
            same_verdict(&a, &c);
            same_margin_to(&a, &c, slack);
        }
    }

    /// The same in the plane.
    #[test]
    fn moving_the_reference_point_in_the_plane(cs in planar_grasp(),
                                               phi in 0.0..std::f64::consts::TAU,
                                               far in prop::sample::select(vec![10.0, 1e4, 1e8])) {
        let t = [far * phi.cos(), far * phi.sin()];
        let shifted: Vec<C> = cs.iter().map(|x| C {
            p: [x.p[0] + t[0], x.p[1] + t[1], 0.0], ..x.clone()
        }).collect();
        let a = analyze_text(&toml(&cs, "space = \"planar\"\n", false));
        let b = analyze_text(&toml(&shifted, "space = \"planar\"\n", false));
        check_certificate(&b);
        same_verdict(&a, &b);
        same_margin_to(&a, &b, rounding_slack(&cs, "space = \"planar\"\n", far, &a));
        same_singular_values_to(&a, &b, far_tolerance(&cs, far));
    }
}

/// Contacts that are apart, however little, stay apart: an adversarial review found the
/// first rule for coincidence (1e-12 of each coordinate, plus the world numbers' size)
/// merging two soft fingers 1e-6 apart at x = 1e6 (8,600 ulps), and two written 2e-7 apart
/// in the world frame 1e6 from its origin; and a point one ulp off the rest of 2,000
/// contacts was taken apart by the centroid's rounding.
#[test]
fn contacts_apart_by_more_than_rounding_stay_apart() {
    let pair = |a: [f64; 3], b: [f64; 3], header: &str, frame: &str| {
        format!(
            "{header}[defaults]\ntype = \"soft-finger\"\nmu = 0.5\ngamma = 2e-7\n\
             [[contact]]\n{frame}position = [{}, {}, {}]\nnormal = [1.0, 0.0, 0.0]\n\
             [[contact]]\n{frame}position = [{}, {}, {}]\nnormal = [-1.0, 0.0, 0.0]\n",
            a[0], a[1], a[2], b[0], b[1], b[2]
        )
    };
    // Two soft fingers squeezing along x, 1e-6 apart at x = 1e6: the box pinch, small.
    let apart = pair(
        [999999.9999995, 0.0, 0.0],
        [1000000.0000005, 0.0, 0.0],
        "[object]\ncharacteristic_length = 1e-6\n",
        "",
    );
    let rec = analyze_text(&apart);
    assert_eq!(rec.rank, 6, "{:?}", rec.singular_values);
    assert!(rec.force_closure);
    // The same pinch along y, 2e-7 wide, written in the world frame with the object 1e6 away.
    let pinch = |frame: &str, x: f64| {
        format!(
            "[object]\nposition = [{x}, 0.0, 0.0]\ncharacteristic_length = 1e-7\n\
             [defaults]\ntype = \"soft-finger\"\nmu = 0.5\ngamma = 2e-8\n\
             [[contact]]\n{frame}position = [{x}, -1e-7, 0.0]\nnormal = [0.0, 1.0, 0.0]\n\
             [[contact]]\n{frame}position = [{x}, 1e-7, 0.0]\nnormal = [0.0, -1.0, 0.0]\n"
        )
    };
    let world = analyze_text(&pinch("frame = \"world\"\n", 1e6));
    let object = analyze_text(&pinch("", 0.0).replace("position = [0, 0.0, 0.0]\n", ""));
    assert_eq!(world.rank, 6, "{:?}", world.singular_values);
    assert!(world.force_closure);
    same_margin(&object, &world);
    // 2,000 point contacts at one point and one an ulp off it, normals along ±x, ±y, ±z:
    // one point, so a pure torque is not balanceable (rank 3).
    let x = 0.7f64;
    let mut s = "[defaults]\ntype = \"point-with-friction\"\nmu = 0.5\n".to_string();
    let normals = [
        "[1, 0, 0]",
        "[-1, 0, 0]",
        "[0, 1, 0]",
        "[0, -1, 0]",
        "[0, 0, 1]",
        "[0, 0, -1]",
    ];
    for i in 0..2000 {
        let xi = if i == 1999 {
            f64::from_bits(x.to_bits() + 1)
        } else {
            x
        };
        s += &format!(
            "[[contact]]\nposition = [{xi:?}, 0.0, 0.0]\nnormal = {}\n",
            normals[i % 6]
        );
    }
    s += "[[load]]\nwrench = [0, 0, 0, 0, 0, 1]\n";
    let rec = analyze_text(&s);
    assert_eq!(rec.rank, 3, "{:?}", rec.singular_values);
    assert!(!rec.loads[0].holds);
}

/// The γ limit, 1e6 × the grasp's size max(ℓ, L), is the same in every unit where all
/// contacts coincide: ℓ there is L, as the grasp map takes it. It was the spread's stand-in
/// 1, a number rather than a length, so at 1e-9 m a γ of 2e6 × L passed while at 1 m and
/// 1e9 m it was refused (found by a review, 2026-12-21).
#[test]
fn the_gamma_limit_of_contacts_at_one_point_scales_with_the_unit() {
    for unit in [1e-9, 1.0, 1e9] {
        let text = |gamma: f64| {
            let mut s = format!("[defaults]\ntype = \"soft-finger\"\nmu = 0.5\ngamma = {gamma}\n");
            for n in [[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]] {
                s += &format!(
                    "[[contact]]\nposition = [{unit}, 0, 0]\nnormal = [{}, {}, {}]\n",
                    n[0], n[1], n[2]
                );
            }
            s
        };
        let e = analyze_err(&text(2e6 * unit));
        assert_eq!(
            e.error.key.as_deref(),
            Some("defaults.gamma"),
            "unit {unit}"
        );
        assert!(
            e.error.message.contains(&format!("max(ℓ, L) = {unit:e}")),
            "unit {unit}: {}",
            e.error.message
        );
        assert!(analyze_text(&text(5e5 * unit)).force_closure, "unit {unit}");
    }
}

/// Contacts at one point (to rounding) are one point, wherever it is. A fuzzer (2026-12-17)
/// found six soft fingers at one point failing the conic solver once that point left the
/// origin (the centroid of six equal points is an ulp off, and ℓ, that ulp, made lever arms
/// of size 1 out of it), and coincident planar contacts written in world coordinates
/// coming back force-closure with rank 3 (an ulp of transform noise, the same way).
#[test]
fn coincident_contacts_are_one_point_wherever_they_are() {
    let fingers = [
        ([-0.07, -0.03, 1.0], 0.0005),
        ([-0.83, 0.5, 0.26], 0.01),
        ([-0.08, 0.99, -0.13], 0.14),
        ([0.63, 0.07, -0.77], 0.002),
        ([-0.51, -0.28, 0.81], 0.0007),
        ([-0.27, 0.43, -0.86], 0.3),
    ];
    let at = |p: [f64; 3]| {
        let mut s = "[object]\ncharacteristic_length = 1.0\n\
                     [defaults]\ntype = \"soft-finger\"\nmu = 0.695\n"
            .to_string();
        for (n, gamma) in fingers {
            s += &format!(
                "[[contact]]\nposition = [{}, {}, {}]\nnormal = [{}, {}, {}]\ngamma = {gamma}\n",
                p[0], p[1], p[2], n[0], n[1], n[2]
            );
        }
        s
    };
    // Six torsion columns and the forces span every wrench (the normals are independent),
    // and no lever arm: rank 6 at every point; the margin is the same (L is given).
    let base = analyze_text(&at([0.0; 3]));
    assert_eq!(base.rank, 6);
    assert!(base.force_closure);
    for p in [
        [1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.1, 0.2, 0.3],
        [-0.6, 0.7, 0.4],
    ] {
        let rec = analyze_text(&at(p));
        assert_eq!(rec.rank, 6, "at {p:?}");
        assert!(rec.force_closure, "at {p:?}");
        same_margin(&base, &rec);
    }
    // Point contacts at one point exert no torque about it, so a weight whose centre of
    // mass is off that point (beside it, across gravity) is not balanceable, in any unit
    // (at 1e-9 m such a load failed the solver while ℓ was 1 for coincident contacts).
    for unit in [1e-9, 1.0, 1e9] {
        let p = [0.1 * unit, -0.2 * unit, 0.3 * unit];
        let mut s = "[defaults]\ntype = \"point-with-friction\"\nmu = 0.8\n".to_string();
        for n in [
            [-0.6, 0.8, 0.06],
            [-0.84, 0.04, -0.54],
            [-0.81, -0.05, 0.58],
            [0.6, -0.6, -0.5],
        ] {
            s += &format!(
                "[[contact]]\nposition = [{}, {}, {}]\nnormal = [{}, {}, {}]\n",
                p[0], p[1], p[2], n[0], n[1], n[2]
            );
        }
        s += &format!(
            "[[load]]\nmass = 1.5\ncenter_of_mass = [{}, {}, {}]\n",
            p[0] + 0.05 * unit,
            p[1],
            p[2]
        );
        let rec = analyze_text(&s);
        assert_eq!(rec.rank, 3, "unit {unit}: {:?}", rec.singular_values);
        let load = &rec.loads[0];
        assert!(!load.holds, "unit {unit}");
        assert_eq!(
            load.reason.as_deref(),
            Some("not-balanceable-inside-cones"),
            "unit {unit}"
        );
    }
    // Four planar point contacts at one point, two of them given in world coordinates
    // (object at angle 0.7, [0.3, -0.2]): no torque about that point is resisted, so rank
    // 2 and not force-closure, as with all four in the object frame; and so in any unit.
    // (A point with a coordinate 0 is not covered: written in the world frame it comes back
    // with that coordinate an ulp of the others, which no rule on the numbers alone can
    // tell from a contact written there; README, "Contacts that coincide".)
    for unit in [1e-9, 1.0, 1e9] {
        let (x, y) = (0.5 * unit, 0.25 * unit);
        let (t0, t1) = (0.3 * unit, -0.2 * unit);
        let (s, c) = 0.7f64.sin_cos();
        let world = [c * x - s * y + t0, s * x + c * y + t1];
        let (nx, ny) = (-s, c); // the object-frame normal (0, 1), turned
        let text = format!(
            "space = \"planar\"\n[object]\nposition = [{t0}, {t1}]\nangle = 0.7\n\
             [defaults]\ntype = \"point-with-friction\"\nmu = 0.5\n\
             [[contact]]\nposition = [{x}, {y}]\nnormal = [1, 0]\n\
             [[contact]]\nposition = [{x}, {y}]\nnormal = [-1, 0]\n\
             [[contact]]\nframe = \"world\"\nposition = [{}, {}]\nnormal = [{nx}, {ny}]\n\
             [[contact]]\nframe = \"world\"\nposition = [{}, {}]\nnormal = [{}, {}]\n",
            world[0], world[1], world[0], world[1], -nx, -ny
        );
        let rec = analyze_text(&text);
        assert_eq!(rec.rank, 2, "unit {unit}: {:?}", rec.singular_values);
        assert!(!rec.force_closure, "unit {unit}");
        assert_eq!(rec.closure.reason.as_deref(), Some("rank-deficient"));
    }
}
