//! Contacts from geometry: jaws closing on boxes, spheres, cylinders and meshes, surface
//! normals, and `grasp contacts`. Expected contacts come from closed forms and ray–plane
//! algebra written here, not from parry.

use crate::common::*;

/// A unit vector, normalised here.
fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    [v[0] / n, v[1] / n, v[2] / n]
}

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn add_scaled(a: [f64; 3], t: f64, b: [f64; 3]) -> [f64; 3] {
    [a[0] + t * b[0], a[1] + t * b[1], a[2] + t * b[2]]
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn dist(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

/// A contact's inward normal: the third column of its rotation (theory §2).
fn normal_of(c: &ContactRec) -> [f64; 3] {
    [c.rotation[0][2], c.rotation[1][2], c.rotation[2][2]]
}

fn gripper(center: [f64; 3], axis: [f64; 3], width: f64) -> String {
    format!(
        "[[gripper]]\ntype = \"parallel-jaw\"\ncenter = {}\naxis = {}\nwidth = {width:e}\n\
         contact = \"soft-finger\"\nmu = 0.5\ngamma = 0.001\n",
        fmt(&center),
        fmt(&axis)
    )
}

/// The first point of the ray o + t·d (t ≥ 0) in the box |x_i| ≤ h_i, and the inward normal
/// of the face it enters (the slab method).
fn box_hit(h: [f64; 3], o: [f64; 3], d: [f64; 3]) -> Option<([f64; 3], [f64; 3])> {
    let (mut t0, mut t1, mut axis) = (0.0_f64, f64::INFINITY, None);
    for i in 0..3 {
        if d[i] == 0.0 {
            if o[i].abs() > h[i] {
                return None;
            }
            continue;
        }
        let (a, b) = ((-h[i] - o[i]) / d[i], (h[i] - o[i]) / d[i]);
        let (near, far) = (a.min(b), a.max(b));
        if near > t0 {
            t0 = near;
            axis = Some(i);
        }
        t1 = t1.min(far);
    }
    let i = axis?;
    if t0 > t1 {
        return None;
    }
    // Entering through the face whose outward normal opposes d: inward normal along d's sign.
    let mut n = [0.0; 3];
    n[i] = d[i].signum();
    Some((add_scaled(o, t0, d), n))
}

#[test]
fn jaws_on_boxes_spheres_and_cylinders_meet_the_closed_forms() {
    let mut rng = XorShift::new(7);
    let h = [0.05, 0.03, 0.02];
    let mut checked = 0;
    for _ in 0..40 {
        let axis = unit([rng.normal(), rng.normal(), rng.normal()]);
        let center = [
            0.01 * rng.normal(),
            0.01 * rng.normal(),
            0.005 * rng.normal(),
        ];
        let width = 0.4;
        // Box.
        let text = format!(
            "[object]\nshape = {{ box = [0.1, 0.06, 0.04] }}\n{}",
            gripper(center, axis, width)
        );
        let rec = analyze_text(&text);
        for (k, sign) in [(0, 1.0), (1, -1.0)] {
            let start = add_scaled(center, sign * width / 2.0, axis);
            let d = axis.map(|x| -sign * x);
            let (p, n) = box_hit(h, start, d).expect("the ray passes through the centre region");
            let c = &rec.contacts[k];
            assert!(
                dist(&c.position, &p) < 1e-9,
                "box {k}: {:?} vs {p:?}",
                c.position
            );
            assert!(
                dist(&normal_of(c), &n) < 1e-9,
                "box {k}: {:?} vs {n:?}",
                normal_of(c)
            );
        }
        // Sphere: |s + t d| = r.
        let r = 0.05;
        let text = format!(
            "[object]\nshape = {{ sphere = {r} }}\n{}",
            gripper(center, axis, width)
        );
        let rec = analyze_text(&text);
        for (k, sign) in [(0, 1.0), (1, -1.0)] {
            let s = add_scaled(center, sign * width / 2.0, axis);
            let d = axis.map(|x| -sign * x);
            let b = dot(s, d);
            let t = -b - (b * b - (dot(s, s) - r * r)).sqrt();
            let p = add_scaled(s, t, d);
            let c = &rec.contacts[k];
            assert!(dist(&c.position, &p) < 1e-9, "sphere {k}");
            assert!(dist(&normal_of(c), &p.map(|x| -x / r)) < 1e-9, "sphere {k}");
        }
        // Cylinder (radius 0.03, length 0.1, along z): the side or a cap, whichever is first.
        let (cr, half) = (0.03, 0.05);
        let text = format!(
            "[object]\nshape = {{ cylinder = [{cr}, {}] }}\n{}",
            2.0 * half,
            gripper(center, axis, width)
        );
        let rec = analyze_text(&text);
        for (k, sign) in [(0, 1.0), (1, -1.0)] {
            let s = add_scaled(center, sign * width / 2.0, axis);
            let d = axis.map(|x| -sign * x);
            let mut best: Option<(f64, [f64; 3])> = None;
            // Side: |(s + t d)_xy| = r, with |z| ≤ half.
            let (a, b, cc) = (
                d[0] * d[0] + d[1] * d[1],
                s[0] * d[0] + s[1] * d[1],
                s[0] * s[0] + s[1] * s[1] - cr * cr,
            );
            if a > 0.0 && b * b - a * cc >= 0.0 {
                let t = (-b - (b * b - a * cc).sqrt()) / a;
                let p = add_scaled(s, t, d);
                if t >= 0.0 && p[2].abs() <= half {
                    best = Some((t, [-p[0] / cr, -p[1] / cr, 0.0]));
                }
            }
            // Caps: z = ±half, with |xy| ≤ r.
            for z in [-half, half] {
                if d[2] != 0.0 {
                    let t = (z - s[2]) / d[2];
                    let p = add_scaled(s, t, d);
                    if t >= 0.0
                        && p[0] * p[0] + p[1] * p[1] <= cr * cr
                        && best.is_none_or(|(bt, _)| t < bt)
                    {
                        best = Some((t, [0.0, 0.0, -z.signum()]));
                    }
                }
            }
            let (t, n) = best.expect("the ray meets the cylinder");
            let p = add_scaled(s, t, d);
            let c = &rec.contacts[k];
            assert!(dist(&c.position, &p) < 1e-9, "cylinder {k}");
            assert!(dist(&normal_of(c), &n) < 1e-9, "cylinder {k}");
            checked += 1;
        }
    }
    assert_eq!(checked, 80);
}

#[test]
fn box_edges_take_the_face_most_facing_the_jaw() {
    // Aimed at the edge x = 0.05, y = 0.03 at 30° from x (the + jaw starts 0.2 out along
    // the axis): the +x face faces the ray more.
    let (s, c) = (30f64.to_radians().sin(), 30f64.to_radians().cos());
    let text = format!(
        "[object]\nshape = {{ box = [0.1, 0.06, 0.04] }}\n{}",
        gripper([0.05, 0.03, 0.0], [c, s, 0.0], 0.4)
    );
    let rec = analyze_text(&text);
    assert!(dist(&rec.contacts[0].position, &[0.05, 0.03, 0.0]) < 1e-9);
    assert!(dist(&normal_of(&rec.contacts[0]), &[-1.0, 0.0, 0.0]) < 1e-12);
    // At 60°, the +y face.
    let (s, c) = (60f64.to_radians().sin(), 60f64.to_radians().cos());
    let text = format!(
        "[object]\nshape = {{ box = [0.1, 0.06, 0.04] }}\n{}",
        gripper([0.05, 0.03, 0.0], [c, s, 0.0], 0.4)
    );
    let rec = analyze_text(&text);
    assert!(dist(&normal_of(&rec.contacts[0]), &[0.0, -1.0, 0.0]) < 1e-12);
}

// Meshes.

type Tris = (Vec<[f64; 3]>, Vec<[usize; 3]>);

fn obj_text(vertices: &[[f64; 3]], triangles: &[[usize; 3]]) -> String {
    let mut s = String::new();
    for v in vertices {
        s += &format!("v {:e} {:e} {:e}\n", v[0], v[1], v[2]);
    }
    for t in triangles {
        s += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    s
}

/// Binary STL: a face's normal is written as zero (readers recompute it).
fn stl_binary(vertices: &[[f64; 3]], triangles: &[[usize; 3]]) -> Vec<u8> {
    let mut b = vec![0u8; 80];
    b.extend((triangles.len() as u32).to_le_bytes());
    for t in triangles {
        b.extend([0u8; 12]);
        for &i in t {
            for x in vertices[i] {
                b.extend((x as f32).to_le_bytes());
            }
        }
        b.extend([0u8; 2]);
    }
    b
}

fn stl_ascii(vertices: &[[f64; 3]], triangles: &[[usize; 3]]) -> String {
    let mut s = "solid t\n".to_string();
    for t in triangles {
        s += "facet normal 0 0 0\nouter loop\n";
        for &i in t {
            let v = vertices[i].map(|x| x as f32);
            s += &format!("vertex {:e} {:e} {:e}\n", v[0], v[1], v[2]);
        }
        s += "endloop\nendfacet\n";
    }
    s + "endsolid t\n"
}

/// The bottle shipped as `grasps/meshes/bottle.obj`: a 24-sided surface of revolution about
/// z (faces, not vertices, on the x and y axes), 22 cm tall, centred on the origin.
fn bottle() -> Tris {
    let profile = [
        (0.035, -0.11),
        (0.035, 0.04),
        (0.03, 0.06),
        (0.018, 0.075),
        (0.013, 0.085),
        (0.013, 0.11),
    ];
    let n = 24;
    let mut v = vec![[0.0, 0.0, -0.11]];
    for &(r, z) in &profile {
        for k in 0..n {
            let a = (k as f64 + 0.5) * std::f64::consts::TAU / n as f64;
            let round = |x: f64| (x * 1e9).round() / 1e9;
            v.push([round(r * a.cos()), round(r * a.sin()), z]);
        }
    }
    v.push([0.0, 0.0, 0.11]);
    let ring = |j: usize, k: usize| 1 + j * n + k % n;
    let top = v.len() - 1;
    let mut t = Vec::new();
    for k in 0..n {
        t.push([0, ring(0, k + 1), ring(0, k)]);
        for j in 0..profile.len() - 1 {
            t.push([ring(j, k), ring(j, k + 1), ring(j + 1, k + 1)]);
            t.push([ring(j, k), ring(j + 1, k + 1), ring(j + 1, k)]);
        }
        t.push([
            top,
            ring(profile.len() - 1, k),
            ring(profile.len() - 1, k + 1),
        ]);
    }
    (v, t)
}

fn repo(path: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

#[test]
fn the_shipped_bottle_is_the_generated_one() {
    let (v, t) = bottle();
    let text = format!(
        "# A bottle, generated by tests/it/geometry.rs (bottle); metres, z up, centred.\n{}",
        obj_text(&v, &t)
    );
    let path = repo("grasps/meshes/bottle.obj");
    if std::env::var_os("GRASP_REGENERATE").is_some() {
        std::fs::write(&path, &text).unwrap();
    }
    let shipped = std::fs::read_to_string(&path).unwrap();
    assert_eq!(
        shipped, text,
        "grasps/meshes/bottle.obj is stale: GRASP_REGENERATE=1 cargo test shipped_bottle"
    );
}

fn mesh_grasp(dir: &std::path::Path, name: &str, body: &str, grippers: &str) -> Rec {
    let file = dir.join("g.toml");
    std::fs::write(
        &file,
        format!("[object]\nshape = {{ mesh = \"{name}\" }}\n{body}{grippers}"),
    )
    .unwrap();
    let json = record_at(&file);
    serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}: {json}"))
}

/// Analyse a file through the library as `grasp analyze` does (mesh paths relative to it).
fn record_at(file: &std::path::Path) -> String {
    let bytes = std::fs::read(file).unwrap();
    let settings = grasp::Settings::default();
    let g = grasp::load_at(&bytes, &settings, file.parent());
    match g {
        Ok(g) => {
            let a = grasp::analyze(&g, &options()).unwrap();
            serde_json::to_string(&grasp::report::Report::new("g.toml", &g, &a)).unwrap()
        }
        Err(e) => panic!("{e}"),
    }
}

fn mesh_error(dir: &std::path::Path, file_name: &str, contents: &[u8], shape: &str) -> String {
    std::fs::write(dir.join(file_name), contents).unwrap();
    let text = format!(
        "[object]\nshape = {shape}\n[[contact]]\ntype = \"frictionless\"\nposition = [0, 0, 0]\nnormal = [1, 0, 0]\n"
    );
    let file = dir.join("g.toml");
    std::fs::write(&file, &text).unwrap();
    let out = grasp_cmd()
        .args(["analyze", file.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["error"]["key"], "object.shape.mesh", "{v}");
    v["error"]["message"].as_str().unwrap().to_string()
}

#[test]
fn obj_and_stl_of_the_same_triangles_give_the_same_contacts() {
    let dir = tempfile::tempdir().unwrap();
    // The bottle with its vertices rounded to float32, as STL stores them.
    let (v, t) = bottle();
    let v32: Vec<[f64; 3]> = v.iter().map(|p| p.map(|x| x as f32 as f64)).collect();
    std::fs::write(dir.path().join("b.obj"), obj_text(&v32, &t)).unwrap();
    std::fs::write(dir.path().join("b.stl"), stl_binary(&v, &t)).unwrap();
    std::fs::write(dir.path().join("a.stl"), stl_ascii(&v, &t)).unwrap();
    let grippers = gripper([0.0, 0.0, -0.03], [1.0, 0.0, 0.0], 0.12)
        + &gripper([0.002, 0.0, 0.095], [0.0, 1.0, 0.0], 0.05);
    let obj = mesh_grasp(dir.path(), "b.obj", "", &grippers);
    // The body's faces are 0.035·cos(7.5°) from the axis (rounded vertices: to 1e-7).
    let apothem = 0.035 * 7.5f64.to_radians().cos();
    assert!(dist(&obj.contacts[0].position, &[apothem, 0.0, -0.03]) < 1e-7);
    assert!(dist(&normal_of(&obj.contacts[0]), &[-1.0, 0.0, 0.0]) < 1e-7);
    for name in ["b.stl", "a.stl"] {
        let stl = mesh_grasp(dir.path(), name, "", &grippers);
        for (a, b) in obj.contacts.iter().zip(&stl.contacts) {
            assert!(dist(&a.position, &b.position) < 1e-12, "{name}");
            assert!(dist(&normal_of(a), &normal_of(b)) < 1e-12, "{name}");
        }
        assert_eq!(obj.closure.margin, stl.closure.margin, "{name}");
    }
}

/// An L-shaped prism: the union of [0,2]×[0,1] and [0,1]×[0,2], z in [-0.5, 0.5].
fn l_prism() -> Tris {
    let p = [
        [0.0, 0.0],
        [2.0, 0.0],
        [2.0, 1.0],
        [1.0, 1.0],
        [1.0, 2.0],
        [0.0, 2.0],
    ];
    let mut v: Vec<[f64; 3]> = p.iter().map(|q| [q[0], q[1], -0.5]).collect();
    v.extend(p.iter().map(|q| [q[0], q[1], 0.5]));
    let mut t = Vec::new();
    // Caps: a fan from (0, 0), which sees every vertex; counter-clockwise seen from outside.
    for i in 1..5 {
        t.push([0, i + 1, i]);
        t.push([6, 6 + i, 6 + i + 1]);
    }
    for i in 0..6 {
        let j = (i + 1) % 6;
        t.push([i, j, 6 + j]);
        t.push([i, 6 + j, 6 + i]);
    }
    (v, t)
}

#[test]
fn a_jaw_in_a_non_convex_mesh_meets_the_inner_face_first() {
    let dir = tempfile::tempdir().unwrap();
    let (v, t) = l_prism();
    std::fs::write(dir.path().join("l.obj"), obj_text(&v, &t)).unwrap();
    // At y = 1.5 the +x jaw, coming from x = 3, passes the notch and meets x = 1 (the inner
    // face), not x = 2 (the bounding box); the − jaw meets x = 0.
    let rec = mesh_grasp(
        dir.path(),
        "l.obj",
        "",
        &gripper([1.0, 1.5, 0.1], [1.0, 0.0, 0.0], 4.0),
    );
    assert!(dist(&rec.contacts[0].position, &[1.0, 1.5, 0.1]) < 1e-12);
    assert!(dist(&normal_of(&rec.contacts[0]), &[-1.0, 0.0, 0.0]) < 1e-12);
    assert!(dist(&rec.contacts[1].position, &[0.0, 1.5, 0.1]) < 1e-12);
    assert!(dist(&normal_of(&rec.contacts[1]), &[1.0, 0.0, 0.0]) < 1e-12);
    // A surface normal on the inner face, and on the outer one.
    let rec = mesh_grasp(
        dir.path(),
        "l.obj",
        "[[contact]]\ntype = \"frictionless\"\nposition = [1.0, 1.2, 0.0]\nnormal = \"surface\"\n\
         [[contact]]\ntype = \"frictionless\"\nposition = [1.5, 1.0, 0.2]\nnormal = \"surface\"\n",
        "",
    );
    assert!(dist(&normal_of(&rec.contacts[0]), &[-1.0, 0.0, 0.0]) < 1e-12);
    assert!(dist(&normal_of(&rec.contacts[1]), &[0.0, -1.0, 0.0]) < 1e-12);
}

/// An icosphere of radius 1: an icosahedron whose triangles are split in four `level` times,
/// new vertices pushed onto the sphere.
fn icosphere(level: usize) -> Tris {
    let g = (1.0 + 5f64.sqrt()) / 2.0;
    let mut v: Vec<[f64; 3]> = [
        [-1.0, g, 0.0],
        [1.0, g, 0.0],
        [-1.0, -g, 0.0],
        [1.0, -g, 0.0],
        [0.0, -1.0, g],
        [0.0, 1.0, g],
        [0.0, -1.0, -g],
        [0.0, 1.0, -g],
        [g, 0.0, -1.0],
        [g, 0.0, 1.0],
        [-g, 0.0, -1.0],
        [-g, 0.0, 1.0],
    ]
    .iter()
    .map(|p| unit(*p))
    .collect();
    let mut t: Vec<[usize; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..level {
        let mut mid = std::collections::HashMap::new();
        let mut split = |a: usize, b: usize, v: &mut Vec<[f64; 3]>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                let (p, q) = (v[a], v[b]);
                v.push(unit([p[0] + q[0], p[1] + q[1], p[2] + q[2]]));
                v.len() - 1
            })
        };
        let mut next = Vec::with_capacity(4 * t.len());
        for [a, b, c] in t {
            let (ab, bc, ca) = (
                split(a, b, &mut v),
                split(b, c, &mut v),
                split(c, a, &mut v),
            );
            next.extend([[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        t = next;
    }
    (v, t)
}

#[test]
fn icospheres_converge_to_the_sphere() {
    let dir = tempfile::tempdir().unwrap();
    let axis = unit([0.3, -0.5, 0.81]);
    let mut errors = Vec::new();
    for level in 0..5 {
        let (v, t) = icosphere(level);
        // Its largest edge, as an angle: the hit lies within it of the face's centre.
        let alpha = t
            .iter()
            .flat_map(|f| [(f[0], f[1]), (f[1], f[2]), (f[2], f[0])])
            .map(|(a, b)| dot(v[a], v[b]).clamp(-1.0, 1.0).acos())
            .fold(0.0, f64::max);
        let name = format!("ico{level}.obj");
        std::fs::write(dir.path().join(&name), obj_text(&v, &t)).unwrap();
        let rec = mesh_grasp(dir.path(), &name, "", &gripper([0.0; 3], axis, 4.0));
        let c = &rec.contacts[0];
        let point = dist(&c.position, &axis);
        let normal = dist(&normal_of(c), &axis.map(|x| -x));
        // Through the centre the ray meets each face at right angles to within α: the gap
        // to the sphere is at most 1 − cos α, the normal within α.
        assert!(
            point <= 1.0 - alpha.cos() + 1e-12,
            "level {level}: {point} vs α {alpha}"
        );
        assert!(normal <= alpha, "level {level}");
        errors.push(point);
    }
    assert!(errors[4] < 1e-3, "{errors:?}");
    assert!(errors[4] < errors[0] / 50.0, "{errors:?}");
}

#[test]
fn moving_object_and_grippers_together_changes_nothing() {
    let text = std::fs::read_to_string(repo("grasps/bottle.toml")).unwrap();
    let dir = repo("grasps");
    let base = grasp::load_at(text.as_bytes(), &grasp::Settings::default(), Some(&dir)).unwrap();
    let base_rec = analyze_grasp(&base);
    let mut rng = XorShift::new(11);
    for _ in 0..4 {
        // A random rotation (a unit quaternion) and a far translation.
        let q = unit4([rng.normal(), rng.normal(), rng.normal(), rng.normal()]);
        let rot = |v: [f64; 3]| quat_rotate(q, v);
        let shift = [1e3 * rng.normal(), 1e3 * rng.normal(), 1e3 * rng.normal()];
        let mut moved = format!(
            "name = \"bottle, moved\"\n[object]\nshape = {{ mesh = \"meshes/bottle.obj\" }}\n\
             position = {}\nquaternion = {}\n",
            fmt(&shift),
            fmt(&q)
        );
        for (center, axis, width, pad) in [
            ([0.0, 0.0, -0.03], [1.0, 0.0, 0.0], 0.12, 0.01),
            ([0.0, 0.0, 0.095], [0.0, 1.0, 0.0], 0.05, 0.006),
        ] {
            let c = add_scaled(rot(center), 1.0, shift);
            moved += &format!(
                "[[gripper]]\ntype = \"parallel-jaw\"\nframe = \"world\"\ncenter = {}\naxis = {}\n\
                 width = {width}\ncontact = \"soft-finger\"\nmu = 0.6\npad_radius = {pad}\n",
                fmt(&c),
                fmt(&rot(axis))
            );
        }
        // The load turns with the object: gravity in the world frame, turned.
        moved += &format!(
            "[[load]]\nname = \"weight\"\nmass = 0.5\ngravity = {}\n",
            fmt(&rot([0.0, 0.0, -9.81]))
        );
        let g = grasp::load_at(moved.as_bytes(), &grasp::Settings::default(), Some(&dir))
            .unwrap_or_else(|e| panic!("{e}\n{moved}"));
        let rec = analyze_grasp(&g);
        assert_eq!(rec.rank, base_rec.rank);
        assert_eq!(rec.force_closure, base_rec.force_closure);
        let (a, b) = (
            base_rec.closure.margin.unwrap(),
            rec.closure.margin.unwrap(),
        );
        assert!(rel_close(a, b, 1e-6), "{a} vs {b}");
        for (x, y) in base_rec.contacts.iter().zip(&rec.contacts) {
            assert!(dist(&x.position, &y.position) < 1e-9, "{x:?} vs {y:?}");
            assert!(dist(&normal_of(x), &normal_of(y)) < 1e-9);
        }
        let (p, r) = (
            base_rec.loads[0].peak_normal_force.unwrap(),
            rec.loads[0].peak_normal_force.unwrap(),
        );
        assert!(rel_close(p, r, 1e-6), "{p} vs {r}");
    }
}

fn unit4(q: [f64; 4]) -> [f64; 4] {
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    q.map(|x| x / n)
}

/// v turned by the unit quaternion q = [w, x, y, z].
fn quat_rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let u = [q[1], q[2], q[3]];
    let t = cross(u, v).map(|x| 2.0 * x);
    let c = cross(u, t);
    [
        v[0] + q[0] * t[0] + c[0],
        v[1] + q[0] * t[1] + c[1],
        v[2] + q[0] * t[2] + c[2],
    ]
}

fn analyze_grasp(g: &grasp::Grasp) -> Rec {
    let a = grasp::analyze(g, &options()).unwrap();
    let json = serde_json::to_string(&grasp::report::Report::new("x", g, &a)).unwrap();
    serde_json::from_str(&json).unwrap()
}

#[test]
fn flipped_and_broken_meshes_are_refused_naming_the_key() {
    let dir = tempfile::tempdir().unwrap();
    let (v, t) = l_prism();
    let flipped: Vec<[usize; 3]> = t.iter().map(|f| [f[0], f[2], f[1]]).collect();
    let shape = "{ mesh = \"m.obj\" }";
    for (contents, words) in [
        (obj_text(&v, &flipped), "inside out"),
        (obj_text(&v, &t[..t.len() - 1]), "not a closed surface"),
        (String::new(), "no triangles"),
        (
            "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n".into(),
            "no triangles",
        ),
        (
            obj_text(&v, &t).replacen("v 0e0", "v NaN", 1),
            "not a finite number",
        ),
        (
            obj_text(
                &v.iter().map(|p| p.map(|x| x * 1e300)).collect::<Vec<_>>(),
                &t,
            ),
            "too large",
        ),
        ("f 1 2 3\n".into(), "m.obj"),
        ("this is not obj\n".into(), "m.obj"),
    ] {
        let m = mesh_error(dir.path(), "m.obj", contents.as_bytes(), shape);
        assert!(m.contains(words), "{words}: {m}");
    }
    // Non-manifold: the L prism twice (every edge in four triangles), and one triangle turned.
    let (mut v2, mut t2) = l_prism();
    let n = v2.len();
    v2.extend(v.iter().map(|p| [p[0], p[1], p[2]]));
    t2.extend(t.iter().map(|f| f.map(|i| i + n)));
    let m = mesh_error(dir.path(), "m.obj", obj_text(&v2, &t2).as_bytes(), shape);
    assert!(m.contains("not a closed surface"), "{m}");
    let mut turned = t.clone();
    turned[3] = [t[3][0], t[3][2], t[3][1]];
    let m = mesh_error(dir.path(), "m.obj", obj_text(&v, &turned).as_bytes(), shape);
    assert!(m.contains("not consistently oriented"), "{m}");
    // Missing files and other extensions.
    let m = mesh_error(dir.path(), "x.obj", b"", "{ mesh = \"missing.obj\" }");
    assert!(
        m.contains("missing.obj") && m.contains("cannot be read"),
        "{m}"
    );
    let m = mesh_error(dir.path(), "m.ply", b"ply\n", "{ mesh = \"m.ply\" }");
    assert!(m.contains(".obj or .stl"), "{m}");
    let m = mesh_error(
        dir.path(),
        "m.stl",
        b"solid x\n garbage",
        "{ mesh = \"m.stl\" }",
    );
    assert!(m.contains("m.stl"), "{m}");
    // Zero-area triangles are dropped: the prism with a sliver added still loads.
    let mut sliver = t.clone();
    sliver.push([0, 1, 1]);
    std::fs::write(dir.path().join("s.obj"), obj_text(&v, &sliver)).unwrap();
    let rec = mesh_grasp(
        dir.path(),
        "s.obj",
        "",
        &gripper([1.0, 1.5, 0.1], [1.0, 0.0, 0.0], 4.0),
    );
    assert!(dist(&rec.contacts[0].position, &[1.0, 1.5, 0.1]) < 1e-12);
}

#[test]
fn bad_shapes_grippers_and_surface_normals_are_refused_naming_the_key() {
    let frictionless =
        "[[contact]]\ntype = \"frictionless\"\nposition = [0.05, 0, 0]\nnormal = [-1, 0, 0]\n";
    let jaw = gripper([0.0; 3], [1.0, 0.0, 0.0], 0.2);
    let cases: Vec<(String, &str, &str)> = vec![
        (
            format!("[object]\nshape = {{ box = [0.1, -1, 0.1] }}\n{frictionless}"),
            "object.shape.box[1]",
            "> 0",
        ),
        (
            format!("[object]\nshape = {{ sphere = 1, box = [1, 1, 1] }}\n{frictionless}"),
            "object.shape",
            "exactly one",
        ),
        (
            format!("[object]\nshape = {{ cone = 1 }}\n{frictionless}"),
            "object.shape.cone",
            "not a known key",
        ),
        (
            format!("[object]\nshape = {{ cylinder = [1] }}\n{frictionless}"),
            "object.shape.cylinder",
            "2",
        ),
        (
            format!("[object]\nshape = {{ sphere = nan }}\n{frictionless}"),
            "object.shape.sphere",
            "",
        ),
        (
            "space = \"planar\"\n[object]\nshape = { sphere = 1 }\n[[contact]]\ntype = \"frictionless\"\nposition = [1, 0]\nnormal = [-1, 0]\n".into(),
            "object.shape",
            "spatial",
        ),
        (
            "[[contact]]\ntype = \"frictionless\"\nposition = [0.05, 0, 0]\nnormal = \"surface\"\n".into(),
            "contact[0].normal",
            "needs object.shape",
        ),
        (
            "[object]\nshape = { box = [0.1, 0.1, 0.1] }\n[[contact]]\ntype = \"frictionless\"\nposition = [0.06, 0, 0]\nnormal = \"surface\"\n".into(),
            "contact[0].position",
            "from the box surface",
        ),
        (
            "[object]\nshape = { box = [0.1, 0.1, 0.1] }\n[[contact]]\ntype = \"frictionless\"\nposition = [0.05, 0.05, 0]\nnormal = \"surface\"\n".into(),
            "contact[0].position",
            "edge or a vertex",
        ),
        (
            "[object]\nshape = { box = [0.1, 0.1, 0.1] }\n[[contact]]\ntype = \"frictionless\"\nposition = [0.05, 0, 0]\nnormal = \"outward\"\n".into(),
            "contact[0].normal",
            "",
        ),
        (jaw.clone(), "gripper[0]", "needs object.shape"),
        (
            format!("[object]\nshape = {{ sphere = 0.05 }}\n{}", gripper([0.0, 0.2, 0.0], [1.0, 0.0, 0.0], 0.2)),
            "gripper[0]",
            "meets nothing",
        ),
        (
            format!("[object]\nshape = {{ sphere = 0.05 }}\n{}", gripper([0.0; 3], [1.0, 0.0, 0.0], 0.05)),
            "gripper[0]",
            "starts inside",
        ),
        (
            format!("[object]\nshape = {{ sphere = 0.05 }}\n{}", jaw.replace("parallel-jaw", "three-finger")),
            "gripper[0].type",
            "parallel-jaw",
        ),
        (
            format!("[object]\nshape = {{ sphere = 0.05 }}\n{}", gripper([0.0; 3], [0.0, 0.0, 0.0], 0.2)),
            "gripper[0].axis",
            "non-zero",
        ),
        (
            format!("[object]\nshape = {{ sphere = 0.05 }}\n{}", gripper([0.0; 3], [1.0, 0.0, 0.0], -0.2)),
            "gripper[0].width",
            "> 0",
        ),
        (
            format!("[object]\nshape = {{ sphere = 0.05 }}\n{}", jaw.replace("gamma = 0.001", "gamma = 0.001\npad_radius = 0.01")),
            "gripper[0].gamma",
            "conflicts with pad_radius",
        ),
        (
            format!("[object]\nshape = {{ sphere = 0.05 }}\n{}", jaw.replace("width", "opening")),
            "gripper[0].opening",
            "not a known key",
        ),
        (
            format!("[object]\nshape = {{ sphere = 0.05 }}\n{}", jaw.replace("center = [0e0, 0e0, 0e0]\n", "")),
            "gripper[0].center",
            "is required",
        ),
    ];
    for (text, key, words) in cases {
        let e = analyze_err(&text);
        assert_eq!(
            e.error.key.as_deref(),
            Some(key),
            "{text}\n{}",
            e.error.message
        );
        assert!(
            e.error.message.contains(words),
            "{key}: {}",
            e.error.message
        );
    }
}

#[test]
fn jaw_errors_name_the_gripper_and_the_jaw() {
    let text = format!(
        "[object]\nshape = {{ sphere = 0.05 }}\n{}",
        gripper([0.0, 0.2, 0.0], [1.0, 0.0, 0.0], 0.2).replace(
            "type = \"parallel-jaw\"",
            "type = \"parallel-jaw\"\nname = \"left hand\""
        )
    );
    let e = analyze_err(&text);
    assert!(
        e.error.message.contains("\"left hand\""),
        "{}",
        e.error.message
    );
    assert!(
        e.error.message.contains("the jaw on the + side"),
        "{}",
        e.error.message
    );
    assert!(e.error.line.is_some(), "{e:?}");
}

#[test]
fn pad_radius_gives_the_disc_gamma_and_surface_normals_follow_the_shape() {
    let text = format!(
        "[object]\nshape = {{ box = [0.1, 0.06, 0.04] }}\n{}\
         [[contact]]\ntype = \"frictionless\"\nposition = [0.01, 0.03, 0.0]\nnormal = \"surface\"\n",
        gripper([0.0; 3], [1.0, 0.0, 0.0], 0.2).replace("gamma = 0.001", "pad_radius = 0.01")
    );
    let rec = analyze_text(&text);
    // Contacts in the file's order: the [[contact]] first, then the gripper's + and − jaws.
    assert!(dist(&normal_of(&rec.contacts[0]), &[0.0, -1.0, 0.0]) < 1e-15);
    assert!(rel_close(
        rec.contacts[1].gamma.unwrap(),
        2.0 / 3.0 * 0.5 * 0.01,
        1e-15
    ));
    assert!(dist(&rec.contacts[1].position, &[0.05, 0.0, 0.0]) < 1e-15);
    assert!(dist(&rec.contacts[2].position, &[-0.05, 0.0, 0.0]) < 1e-15);
    let json: serde_json::Value =
        serde_json::from_str(&record_json(text.as_bytes(), &options())).unwrap();
    assert_eq!(json["contacts"][0]["normal_from"], "surface");
    assert_eq!(json["contacts"][1]["gripper"], 0);
    assert_eq!(json["contacts"][1]["jaw"], "+");
    assert_eq!(json["contacts"][2]["jaw"], "-");
    assert_eq!(json["shape"]["kind"], "box");
    assert_eq!(json["shape"]["size"], serde_json::json!([0.1, 0.06, 0.04]));
}

#[test]
fn written_contacts_analyse_to_the_same_report() {
    let dir = tempfile::tempdir().unwrap();
    let out = grasp_cmd()
        .args(["contacts", "grasps/", "-o"])
        .arg(dir.path())
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut seen = 0;
    for entry in std::fs::read_dir(repo("grasps")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let name = path.file_name().unwrap();
        let written = std::fs::read_to_string(dir.path().join(name)).unwrap();
        assert!(
            !written.contains("[[gripper]]") && !written.contains("shape"),
            "{written}"
        );
        let reports = [path.clone(), dir.path().join(name)].map(|p| {
            let out = grasp_cmd().arg("analyze").arg(&p).output().unwrap();
            let mut v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
            // What only the original can say: its source, shape, and contacts' origins.
            let o = v.as_object_mut().unwrap();
            o.remove("source");
            o.remove("shape");
            for c in o["contacts"].as_array_mut().unwrap() {
                let c = c.as_object_mut().unwrap();
                for k in ["gripper", "jaw", "normal_from"] {
                    c.remove(k);
                }
            }
            v
        });
        assert_eq!(reports[0], reports[1], "{}", path.display());
        seen += 1;
    }
    assert!(seen >= 10, "{seen}");
    // One file on stdout; several need a directory; the input is never written over.
    let out = grasp_cmd()
        .args(["contacts", "grasps/box-jaw.toml"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    assert!(String::from_utf8(out.stdout)
        .unwrap()
        .contains("[[contact]]"));
    let out = grasp_cmd()
        .args(["contacts", "grasps/box-jaw.toml", "grasps/tray.toml"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8(out.stderr)
        .unwrap()
        .contains("--output-dir"));
    let copy = dir.path().join("box-jaw.toml");
    let before = std::fs::read(&copy).unwrap();
    let out = grasp_cmd()
        .arg("contacts")
        .arg(&copy)
        .arg("-o")
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8(out.stderr)
        .unwrap()
        .contains("is the input itself"));
    assert_eq!(std::fs::read(&copy).unwrap(), before);
    // A bad file is reported and the others are written.
    let bad = tempfile::tempdir().unwrap();
    std::fs::write(bad.path().join("a.toml"), "[[contact]]\nmu = nan\n").unwrap();
    std::fs::copy(repo("grasps/tray.toml"), bad.path().join("b.toml")).unwrap();
    let target = tempfile::tempdir().unwrap();
    let out = grasp_cmd()
        .arg("contacts")
        .arg(bad.path())
        .arg("-o")
        .arg(target.path())
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8(out.stderr).unwrap().contains("a.toml"));
    assert!(target.path().join("b.toml").exists());
    assert!(!target.path().join("a.toml").exists());
}

#[test]
fn contacts_from_shapes_scale_with_the_unit() {
    // The box jaw and an L-prism mesh jaw in units from 1e-9 to 1e9: contacts scale, normals,
    // verdicts and margins do not change.
    let dir = tempfile::tempdir().unwrap();
    let (v, t) = l_prism();
    let box_jaw = |u: f64| {
        format!(
            "[object]\nshape = {{ box = [{:e}, {:e}, {:e}] }}\n{}",
            0.1 * u,
            0.06 * u,
            0.04 * u,
            gripper([0.0, 0.01 * u, 0.005 * u], [1.0, 0.2, 0.1], 0.3 * u)
                .replace("gamma = 0.001", &format!("pad_radius = {:e}", 0.01 * u))
        )
    };
    let base = analyze_text(&box_jaw(1.0));
    let prism = |u: f64| {
        let name = format!("l{u:e}.obj");
        let scaled: Vec<[f64; 3]> = v.iter().map(|p| p.map(|x| x * u)).collect();
        std::fs::write(dir.path().join(&name), obj_text(&scaled, &t)).unwrap();
        mesh_grasp(
            dir.path(),
            &name,
            "",
            &(gripper([1.0 * u, 1.5 * u, 0.1 * u], [1.0, 0.1, 0.0], 4.0 * u)
                + &gripper([0.5 * u, 0.5 * u, 0.0], [0.0, 0.0, 1.0], 2.0 * u))
                .replace("gamma = 0.001", &format!("gamma = {:e}", 0.001 * u)),
        )
    };
    let base_prism = prism(1.0);
    for u in [1e-9, 1e-3, 1e3, 1e9] {
        for (a, b) in [(&base, analyze_text(&box_jaw(u))), (&base_prism, prism(u))] {
            assert_eq!(
                (a.rank, a.force_closure),
                (b.rank, b.force_closure),
                "unit {u}"
            );
            let (x, y) = (a.closure.margin.unwrap(), b.closure.margin.unwrap());
            assert!(rel_close(x, y, 1e-6), "unit {u}: {x} vs {y}");
            for (p, q) in a.contacts.iter().zip(&b.contacts) {
                let scaled: Vec<f64> = p.position.iter().map(|x| x * u).collect();
                assert!(dist(&scaled, &q.position) < 1e-9 * u, "unit {u}");
                assert!(dist(&normal_of(p), &normal_of(q)) < 1e-9, "unit {u}");
            }
        }
    }
}
