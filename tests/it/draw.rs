//! `grasp draw`: the SVG contract read back with an XML parser (contacts, cones and
//! certificate elements counted against the analysis report), the PNG, determinism, a
//! flipped normal seen in the picture, bad files, output targets, and the README picture.

use std::path::{Path, PathBuf};

use crate::common::{grasp_cmd as grasp, Rec};

/// The example grasps, in name order.
fn examples() -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir("grasps")
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    assert!(files.len() >= 7, "{files:?}");
    files
}

fn draw_stdout(args: &[&str]) -> String {
    let out = grasp().arg("draw").args(args).assert().success();
    let out = out.get_output();
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).unwrap()
}

fn report(file: &Path) -> Rec {
    let out = grasp().arg("analyze").arg(file).assert().success();
    serde_json::from_slice(&out.get_output().stdout).unwrap()
}

fn has_class(n: &roxmltree::Node, class: &str) -> bool {
    n.attribute("class")
        .is_some_and(|c| c.split_whitespace().any(|w| w == class))
}

fn count_class(n: roxmltree::Node, class: &str) -> usize {
    n.descendants().filter(|d| has_class(d, class)).count()
}

fn views<'a, 'i>(doc: &'a roxmltree::Document<'i>) -> Vec<roxmltree::Node<'a, 'i>> {
    doc.descendants()
        .filter(|n| n.has_tag_name("g") && has_class(n, "view"))
        .collect()
}

fn contact_groups<'a, 'i>(view: roxmltree::Node<'a, 'i>) -> Vec<(usize, roxmltree::Node<'a, 'i>)> {
    let mut groups: Vec<(usize, roxmltree::Node)> = view
        .descendants()
        .filter(|n| n.has_tag_name("g"))
        .filter_map(|n| Some((n.attribute("data-contact")?.parse().unwrap(), n)))
        .collect();
    groups.sort_by_key(|(i, _)| *i);
    groups
}

/// The shaft of an arrow path: its first segment `M bx by L tx ty`, in pixels (y down).
fn shaft(path: roxmltree::Node) -> ([f64; 2], [f64; 2]) {
    let d = path.attribute("d").unwrap();
    let t: Vec<&str> = d.split_whitespace().collect();
    assert_eq!((t[0], t[3]), ("M", "L"), "{d}");
    let n = |i: usize| t[i].parse::<f64>().unwrap();
    ([n(1), n(2)], [n(4), n(5)])
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

fn only<'a, 'i>(n: roxmltree::Node<'a, 'i>, class: &str) -> roxmltree::Node<'a, 'i> {
    let all: Vec<_> = n.descendants().filter(|d| has_class(d, class)).collect();
    assert_eq!(all.len(), 1, "one {class}");
    all[0]
}

/// Where each contact is drawn in a view: the centre of its `class="contact"` circle.
fn contact_points(view: roxmltree::Node) -> Vec<[f64; 2]> {
    contact_groups(view)
        .iter()
        .map(|(_, g)| {
            let c = only(*g, "contact");
            let f = |a: &str| c.attribute(a).unwrap().parse::<f64>().unwrap();
            [f("cx"), f("cy")]
        })
        .collect()
}

#[test]
fn every_example_shows_its_contacts_cones_and_certificate() {
    for file in examples() {
        let svg = draw_stdout(&[file.to_str().unwrap()]);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let root = doc.root_element();
        assert!(root.has_tag_name("svg"));
        let view_box: Vec<f64> = root
            .attribute("viewBox")
            .unwrap()
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        assert_eq!(view_box.len(), 4);
        assert!(view_box[2] > 0.0 && view_box[3] > 0.0);

        let rec = report(&file);
        let k = rec.contacts.len();
        let planar = rec.space == "planar";
        let vs = views(&doc);
        assert_eq!(vs.len(), if planar { 1 } else { 4 }, "{file:?}");
        let title = count_class(root, "title");
        assert_eq!(title, 1);
        let expected_title = rec.name.clone().unwrap();
        assert!(
            svg.contains(&expected_title),
            "{file:?}: title names the grasp"
        );

        // The unresisted wrench's parts, by the README's rule: a part is drawn when it is
        // more than 1e-9 of the wrench with torques times L.
        let unresisted = match (&rec.closure.unresisted_wrench, rec.force_closure) {
            (Some(w), false) => {
                let d = if planar { 2 } else { 3 };
                let l = rec.characteristic_length;
                let f = w[..d].iter().map(|x| x * x).sum::<f64>().sqrt();
                let t = w[d..].iter().map(|x| (x * l).powi(2)).sum::<f64>().sqrt();
                let size = f.hypot(t);
                usize::from(f > 1e-9 * size) + usize::from(t > 1e-9 * size)
            }
            _ => 0,
        };
        for view in vs {
            let groups = contact_groups(view);
            let indices: Vec<usize> = groups.iter().map(|(i, _)| *i).collect();
            assert_eq!(indices, (0..k).collect::<Vec<_>>(), "{file:?}");
            for ((_, g), c) in groups.iter().zip(&rec.contacts) {
                let friction = c.kind != "frictionless";
                assert_eq!(count_class(*g, "cone"), usize::from(friction), "{file:?}");
                assert_eq!(count_class(*g, "normal"), 1);
                assert_eq!(count_class(*g, "contact"), 1);
                assert_eq!(
                    count_class(*g, "torsion"),
                    usize::from(c.kind == "soft-finger")
                );
                assert_eq!(
                    count_class(*g, "internal-force"),
                    usize::from(rec.force_closure),
                    "{file:?}"
                );
            }
            let friction_contacts = rec.contacts.iter().filter(|c| c.kind != "frictionless");
            assert_eq!(count_class(view, "cone"), friction_contacts.count());
            assert_eq!(
                count_class(view, "internal-force"),
                if rec.force_closure { k } else { 0 }
            );
            assert_eq!(count_class(view, "unresisted"), unresisted, "{file:?}");
            assert_eq!(count_class(view, "load"), rec.loads.len(), "{file:?}");
        }
    }
}

#[test]
fn the_certificate_of_each_open_example_is_drawn() {
    // Independent of the rule above: the box's unresisted wrench is a pure torque (one
    // arc), the tray's too (rank 3, nothing resists turning about z).
    for (file, expected) in [
        ("grasps/box-point-contacts.toml", 1),
        ("grasps/tray.toml", 1),
    ] {
        let svg = draw_stdout(&["--view", "iso", file]);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        assert_eq!(
            count_class(doc.root_element(), "unresisted"),
            expected,
            "{file}"
        );
        assert_eq!(count_class(doc.root_element(), "internal-force"), 0);
    }
}

#[test]
fn frictionless_internal_forces_lie_along_the_normals() {
    // A frictionless contact can only push along its normal: in every view its share of the
    // internal force is drawn along the normal arrow.
    let svg = draw_stdout(&["grasps/form-closure-7.toml"]);
    let doc = roxmltree::Document::parse(&svg).unwrap();
    for view in views(&doc) {
        for (i, g) in contact_groups(view) {
            let (nb, nt) = shaft(only(g, "normal"));
            let (fb, ft) = shaft(only(g, "internal-force"));
            assert_eq!(nb, fb, "contact {i}: both start at the contact");
            let n = [nt[0] - nb[0], nt[1] - nb[1]];
            let f = [ft[0] - fb[0], ft[1] - fb[1]];
            let cross = n[0] * f[1] - n[1] * f[0];
            let dot = n[0] * f[0] + n[1] * f[1];
            // Coordinates are rounded to 0.01 px.
            assert!(cross.abs() <= 0.02 * (n[0].hypot(n[1]) + f[0].hypot(f[1])) + 0.05);
            assert!(dot >= 0.0, "contact {i}: same sense");
        }
    }
}

#[test]
fn weights_point_down_in_the_front_view() {
    let svg = draw_stdout(&["--view", "front", "grasps/tray.toml"]);
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let loads: Vec<_> = doc.descendants().filter(|n| has_class(n, "load")).collect();
    assert_eq!(loads.len(), 2);
    for l in loads {
        let (base, tip) = shaft(l);
        // SVG y grows downward; gravity is −z, drawn straight down.
        assert!(tip[1] > base[1] + 10.0 && (tip[0] - base[0]).abs() < 0.02);
    }
}

/// For every contact of a view: whether its normal arrow's tip is farther from the contacts'
/// centroid than its base (it points away from the object).
fn normals_point_away(svg: &str, view: &str) -> Vec<bool> {
    let doc = roxmltree::Document::parse(svg).unwrap();
    let view = views(&doc)
        .into_iter()
        .find(|v| v.attribute("data-view") == Some(view))
        .unwrap();
    let points = contact_points(view);
    let k = points.len() as f64;
    let centroid = [
        points.iter().map(|p| p[0]).sum::<f64>() / k,
        points.iter().map(|p| p[1]).sum::<f64>() / k,
    ];
    contact_groups(view)
        .iter()
        .map(|(_, g)| {
            let (base, tip) = shaft(only(*g, "normal"));
            dist(tip, centroid) > dist(base, centroid)
        })
        .collect()
}

#[test]
fn a_flipped_normal_points_away_from_the_object() {
    let t = tempfile::tempdir().unwrap();
    // Planar: the rectangle with its first normal written outward.
    let text = std::fs::read_to_string("grasps/planar-rectangle.toml").unwrap();
    assert_eq!(
        normals_point_away(&draw_stdout(&["grasps/planar-rectangle.toml"]), "plane"),
        [false, false]
    );
    let flipped = text.replacen("normal = [1.0, 0.0]", "normal = [-1.0, 0.0]", 1);
    assert_ne!(flipped, text);
    let path = t.path().join("flipped.toml");
    std::fs::write(&path, flipped).unwrap();
    let svg = draw_stdout(&[path.to_str().unwrap()]);
    assert_eq!(normals_point_away(&svg, "plane"), [true, false]);

    // Spatial: the three-finger grasp with its thumb's normal flipped, in the iso view.
    let text = std::fs::read_to_string("grasps/three-finger.toml").unwrap();
    let base = draw_stdout(&["grasps/three-finger.toml"]);
    assert_eq!(normals_point_away(&base, "iso"), [false, false, false]);
    let flipped = text.replacen("normal = [-1.0, 0.0, 0.0]", "normal = [1.0, 0.0, 0.0]", 1);
    assert_ne!(flipped, text);
    let path = t.path().join("flipped3.toml");
    std::fs::write(&path, flipped).unwrap();
    let svg = draw_stdout(&[path.to_str().unwrap()]);
    for view in ["iso", "top", "front"] {
        assert_eq!(
            normals_point_away(&svg, view),
            [true, false, false],
            "{view}"
        );
    }
    assert_ne!(svg, base, "the picture differs");
}

#[test]
fn drawing_is_deterministic() {
    for file in examples() {
        let f = file.to_str().unwrap();
        let a = draw_stdout(&[f]);
        let b = draw_stdout(&[f]);
        assert_eq!(a, b, "{f}");
    }
    let t = tempfile::tempdir().unwrap();
    let (x, y) = (t.path().join("x.png"), t.path().join("y.png"));
    for p in [&x, &y] {
        grasp()
            .args(["draw", "grasps/tray.toml", "-o"])
            .arg(p)
            .assert()
            .success();
    }
    assert_eq!(std::fs::read(&x).unwrap(), std::fs::read(&y).unwrap());
}

#[test]
fn png_has_the_pictures_size_and_is_not_blank() {
    let t = tempfile::tempdir().unwrap();
    for (file, view) in [
        ("grasps/three-finger.toml", "all"),
        ("grasps/planar-rectangle.toml", "all"),
        ("grasps/box-soft-fingers.toml", "iso"),
    ] {
        let png = t.path().join("x.png");
        grasp()
            .args(["draw", "--view", view, file, "-o"])
            .arg(&png)
            .assert()
            .success()
            .stdout("");
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let svg = draw_stdout(&["--view", view, file]);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let vb: Vec<f64> = doc
            .root_element()
            .attribute("viewBox")
            .unwrap()
            .split_whitespace()
            .map(|x| x.parse().unwrap())
            .collect();
        let pixmap = resvg::tiny_skia::Pixmap::decode_png(&bytes).unwrap();
        // Rendered at twice the SVG's size.
        assert_eq!(
            (pixmap.width() as f64, pixmap.height() as f64),
            (2.0 * vb[2], 2.0 * vb[3]),
            "{file}"
        );
        let pixels = pixmap.pixels();
        let white = pixels
            .iter()
            .filter(|p| (p.red(), p.green(), p.blue()) == (255, 255, 255))
            .count();
        assert!(white < pixels.len(), "{file}: not blank");
        // Something of each colour family is drawn: dark ink, and the cones' blue.
        let dark = pixels
            .iter()
            .filter(|p| p.red() < 80 && p.green() < 80 && p.blue() < 80)
            .count();
        let blue = pixels
            .iter()
            .filter(|p| p.blue() > 150 && p.red() < 190 && p.blue() > p.red() + 30)
            .count();
        assert!(
            dark > 1000 && blue > 1000,
            "{file}: dark {dark}, blue {blue}"
        );
        let mut distinct: Vec<[u8; 4]> = pixels
            .iter()
            .map(|p| [p.red(), p.green(), p.blue(), p.alpha()])
            .collect();
        distinct.sort();
        distinct.dedup();
        assert!(distinct.len() > 20, "{file}: pixels vary");
    }
}

#[test]
fn a_bad_file_gets_analyzes_error_and_no_picture() {
    for bad in [
        "tests/conformance/bad/negative-mu.toml",
        "tests/conformance/bad/syntax-error.toml",
        "no/such/file.toml",
    ] {
        let analyze = grasp().args(["analyze", bad]).assert().code(2);
        let expected = String::from_utf8(analyze.get_output().stderr.clone()).unwrap();
        assert!(expected.starts_with(&format!("error: {bad}")), "{expected}");
        let out = grasp().args(["draw", bad]).assert().code(2);
        let out = out.get_output();
        assert!(out.stdout.is_empty(), "no picture on stdout");
        assert_eq!(String::from_utf8(out.stderr.clone()).unwrap(), expected);

        let t = tempfile::tempdir().unwrap();
        let png = t.path().join("x.png");
        grasp()
            .args(["draw", bad, "-o"])
            .arg(&png)
            .assert()
            .code(2)
            .stdout("")
            .stderr(expected.clone());
        assert!(!png.exists(), "no picture file");
    }
    let keyed = grasp()
        .args(["draw", "tests/conformance/bad/negative-mu.toml"])
        .assert()
        .code(2);
    let stderr = String::from_utf8(keyed.get_output().stderr.clone()).unwrap();
    assert!(
        stderr.contains(":5:6: contact[0].mu must be > 0"),
        "{stderr}"
    );
}

#[test]
fn a_directory_gets_one_picture_per_file_named_after_it() {
    let t = tempfile::tempdir().unwrap();
    let dir = t.path().join("pictures");
    let out = grasp()
        .args([
            "draw",
            "grasps/tray.toml",
            "tests/conformance/bad/negative-mu.toml",
            "grasps/planar-rectangle.toml",
            "-o",
        ])
        .arg(&dir)
        .assert()
        .code(2)
        .stdout("");
    let stderr = String::from_utf8(out.get_output().stderr.clone()).unwrap();
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("negative-mu.toml:5:6"));
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    assert_eq!(names, ["planar-rectangle.svg", "tray.svg"]);
    let tray = std::fs::read_to_string(dir.join("tray.svg")).unwrap();
    assert_eq!(tray, draw_stdout(&["grasps/tray.toml"]));

    // PNG into a directory, and an existing one.
    grasp()
        .args(["draw", "--format", "png", "grasps/tray.toml", "-o"])
        .arg(&dir)
        .assert()
        .success();
    assert!(std::fs::read(dir.join("tray.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));
}

#[test]
fn output_forms_that_cannot_work_are_usage_errors() {
    let t = tempfile::tempdir().unwrap();
    let svg = t.path().join("x.svg");
    let two = ["grasps/tray.toml", "grasps/three-finger.toml"];
    for args in [
        vec!["-o", svg.to_str().unwrap()], // one file, two inputs
        vec![],                            // two SVG documents on one stdout
        vec!["-o", "x.pdf"],               // not a picture format
        vec!["--format", "png"],           // PNG on stdout
        vec!["--format", "png", "-o", svg.to_str().unwrap()], // contradiction
    ] {
        let out = grasp().arg("draw").args(&args).args(two).assert().code(2);
        let out = out.get_output();
        assert!(out.stdout.is_empty());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.starts_with("error: "), "{args:?}: {stderr}");
    }
    assert!(!svg.exists());
    // Same output name twice in a directory.
    let out = grasp()
        .args([
            "draw",
            "grasps/tray.toml",
            "tests/conformance/grasps/load-tray.toml",
        ])
        .args(["grasps/tray.toml", "-o"])
        .arg(t.path())
        .assert()
        .code(2);
    let stderr = String::from_utf8_lossy(&out.get_output().stderr).into_owned();
    assert!(stderr.contains("would both be drawn to"), "{stderr}");
    assert!(!t.path().join("tray.svg").exists());
}

#[test]
fn one_view_and_planar_views() {
    for (view, name) in [
        ("iso", "iso"),
        ("front", "front"),
        ("top", "top"),
        ("side", "side"),
    ] {
        let svg = draw_stdout(&["--view", view, "grasps/box-soft-fingers.toml"]);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let vs = views(&doc);
        assert_eq!(vs.len(), 1);
        assert_eq!(vs[0].attribute("data-view"), Some(name));
        assert_eq!(contact_groups(vs[0]).len(), 2);
    }
    // A planar grasp has its one view whatever --view says.
    let svg = draw_stdout(&["--view", "iso", "grasps/planar-rectangle.toml"]);
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let vs = views(&doc);
    assert_eq!(vs.len(), 1);
    assert_eq!(vs[0].attribute("data-view"), Some("plane"));
}

#[test]
fn the_title_shows_epsilon_when_asked() {
    let plain = draw_stdout(&["grasps/box-soft-fingers.toml"]);
    assert!(!plain.contains("ε_L1"));
    let with = draw_stdout(&["--quality", "grasps/box-soft-fingers.toml"]);
    // ε_L1 = γ/L = 0.2 for this box (README, "A first look").
    let doc = roxmltree::Document::parse(&with).unwrap();
    let title = doc
        .descendants()
        .find(|n| has_class(n, "title"))
        .unwrap()
        .text()
        .unwrap();
    let eps: f64 = title
        .split("ε_L1 ")
        .nth(1)
        .unwrap()
        .split_whitespace()
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((eps - 0.2).abs() < 1e-3, "{title}");
    assert!(
        title.contains("force-closure") && title.contains("margin 0.1"),
        "{title}"
    );
}

#[test]
fn stdin_is_drawn_like_a_file() {
    let text = std::fs::read("grasps/tray.toml").unwrap();
    let out = grasp()
        .args(["draw", "-"])
        .write_stdin(text)
        .assert()
        .success();
    let svg = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    assert_eq!(
        svg,
        draw_stdout(&["grasps/tray.toml"]),
        "named grasp: same bytes"
    );
}

/// The picture in the README is what `grasp draw` draws now. To refresh it:
/// `GRASP_UPDATE_PICTURES=1 cargo test --test it draw::readme`.
#[test]
fn readme_picture_is_current() {
    let committed = Path::new("docs/three-finger.svg");
    let now = draw_stdout(&["--quality", "grasps/three-finger.toml"]);
    if std::env::var_os("GRASP_UPDATE_PICTURES").is_some() {
        std::fs::write(committed, &now).unwrap();
    }
    let readme = std::fs::read_to_string("README.md").unwrap();
    assert!(
        readme.contains("](docs/three-finger.svg)"),
        "the README shows it"
    );
    let old = std::fs::read_to_string(committed).unwrap();
    assert!(
        old == now,
        "docs/three-finger.svg is stale: run GRASP_UPDATE_PICTURES=1 cargo test --test it draw::readme"
    );
}

/// Counts of the contract on a drawn grasp, against its report.
fn assert_contract(svg: &str, rec: &Rec, what: &str) {
    let doc = roxmltree::Document::parse(svg).unwrap_or_else(|e| panic!("{what}: {e}"));
    assert!(doc.root_element().attribute("viewBox").is_some());
    let vs = views(&doc);
    assert_eq!(
        vs.len(),
        if rec.space == "planar" { 1 } else { 4 },
        "{what}"
    );
    for view in vs {
        let groups = contact_groups(view);
        assert_eq!(groups.len(), rec.contacts.len(), "{what}");
        for ((i, g), c) in groups.iter().zip(&rec.contacts) {
            assert_eq!(*i, c.index);
            assert_eq!(
                count_class(*g, "cone"),
                usize::from(c.kind != "frictionless")
            );
            assert_eq!(count_class(*g, "normal"), 1);
            assert_eq!(
                count_class(*g, "internal-force"),
                usize::from(rec.force_closure),
                "{what}"
            );
        }
        if !rec.force_closure && rec.closure.unresisted_wrench.is_some() {
            assert!(count_class(view, "unresisted") >= 1, "{what}");
        }
    }
    // Every number is finite and every coordinate a plain decimal.
    for n in doc.descendants().filter(|n| n.has_tag_name("path")) {
        for t in n.attribute("d").unwrap().split_whitespace() {
            if t.len() > 1 || t.chars().all(|c| c.is_ascii_digit()) {
                let x: f64 = t.parse().unwrap_or_else(|_| panic!("{what}: {t}"));
                assert!(x.is_finite());
            }
        }
    }
}

#[test]
fn random_grasps_at_any_scale_are_drawn_by_the_contract() {
    use crate::common::{analyze_text, random_contacts, toml, XorShift};
    let mut rng = XorShift::new(14);
    let mut drawn = 0;
    for case in 0..36 {
        let k = 1 + case % 6;
        let planar = case % 3 == 2;
        let kinds: &[usize] = if planar { &[0, 1] } else { &[0, 1, 2] };
        let mut cs = random_contacts(&mut rng, k, kinds);
        let scale = [1.0, 1e-9, 1e9, 0.02][case % 4];
        for c in &mut cs {
            c.p.iter_mut().for_each(|x| *x *= scale);
            c.gamma *= scale;
        }
        let header = match (planar, case % 5) {
            (true, _) => "space = \"planar\"\n".to_string(),
            // A far origin: the object frame 1e6 sizes away.
            (false, 0) => format!("[object]\nposition = [{:e}, 0.0, 0.0]\n", 1e6 * scale),
            _ => String::new(),
        };
        let text = toml(&cs, &header, case % 5 == 0 && !planar);
        let rec = analyze_text(&text);
        let options = grasp::draw::DrawOptions::default();
        let g = grasp::load(text.as_bytes(), &options.analysis_options().settings).unwrap();
        let a = grasp::analyze(&g, &options.analysis_options()).unwrap();
        let svg = grasp::draw::svg("random.toml", &g, &a, options.view);
        assert_contract(&svg, &rec, &format!("case {case}:\n{text}"));
        assert_eq!(svg, grasp::draw::svg("random.toml", &g, &a, options.view));
        drawn += 1;
    }
    assert_eq!(drawn, 36);
}

#[test]
fn names_are_escaped_and_write_errors_are_reported() {
    let t = tempfile::tempdir().unwrap();
    let path = t.path().join("odd.toml");
    let text = std::fs::read_to_string("grasps/tray.toml")
        .unwrap()
        .replacen(
            "name = \"tray on three supports\"",
            "name = \"<tray> & \\\"cup\\\" \\u0007\"",
            1,
        );
    std::fs::write(&path, text).unwrap();
    let svg = draw_stdout(&[path.to_str().unwrap()]);
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let title = doc
        .descendants()
        .find(|n| has_class(n, "title"))
        .unwrap()
        .text()
        .unwrap()
        .to_string();
    assert!(title.starts_with("<tray> & \"cup\" \\u0007 · "), "{title}");

    let full = std::fs::File::create("/dev/full").unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_grasp"))
        .args(["draw", "grasps/tray.toml"])
        .stdout(full)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.starts_with("error: cannot write output: "),
        "{stderr}"
    );
}

/// The vertices of a view's `class="outline"` polygon, in pixels.
fn outline(view: roxmltree::Node) -> Vec<[f64; 2]> {
    let d = only(view, "outline").attribute("d").unwrap().to_string();
    let t: Vec<&str> = d
        .split_whitespace()
        .filter(|w| !matches!(*w, "M" | "L" | "Z"))
        .collect();
    t.chunks(2)
        .map(|p| [p[0].parse().unwrap(), p[1].parse().unwrap()])
        .collect()
}

/// Distance from p to the polygon's boundary.
fn to_boundary(p: [f64; 2], poly: &[[f64; 2]]) -> f64 {
    (0..poly.len())
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            let (ab, ap) = ([b[0] - a[0], b[1] - a[1]], [p[0] - a[0], p[1] - a[1]]);
            let t =
                ((ap[0] * ab[0] + ap[1] * ab[1]) / (ab[0] * ab[0] + ab[1] * ab[1])).clamp(0.0, 1.0);
            dist(p, [a[0] + t * ab[0], a[1] + t * ab[1]])
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn an_object_shape_is_outlined_and_the_jaw_contacts_lie_on_it() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let svg = draw_stdout(&[
        "--view",
        "front",
        root.join("grasps/box-jaw.toml").to_str().unwrap(),
    ]);
    let doc = roxmltree::Document::parse(&svg).unwrap();
    let view = views(&doc)[0];
    // A box seen from the front is its 10 × 4 cm rectangle (the scale: 0.1 wide, 0.04 tall).
    let poly = outline(view);
    assert_eq!(poly.len(), 4, "{poly:?}");
    let xs: Vec<f64> = poly.iter().map(|p| p[0]).collect();
    let ys: Vec<f64> = poly.iter().map(|p| p[1]).collect();
    let span = |v: &[f64]| {
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!((span(&xs) / span(&ys) - 2.5).abs() < 1e-3, "{poly:?}");
    for p in contact_points(view) {
        assert!(to_boundary(p, &poly) < 0.02, "{p:?} off {poly:?}");
    }
    // The bottle: the outline is the convex hull of the mesh's projection, so the body's
    // jaws lie on it in the front view, and every contact lies inside it or on it (the
    // neck's jaws inside: the hull bridges the shoulder's hollow).
    for which in ["front", "side"] {
        let svg = draw_stdout(&[
            "--view",
            which,
            root.join("grasps/bottle.toml").to_str().unwrap(),
        ]);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let view = views(&doc)[0];
        let poly = outline(view);
        let points = contact_points(view);
        for p in &points {
            assert!(
                inside(*p, &poly) || to_boundary(*p, &poly) < 0.02,
                "{which}: {p:?}"
            );
        }
        if which == "front" {
            for p in &points[..2] {
                assert!(to_boundary(*p, &poly) < 0.02, "{p:?} off {poly:?}");
            }
        }
    }
}

/// Whether p is inside the convex polygon (either orientation).
fn inside(p: [f64; 2], poly: &[[f64; 2]]) -> bool {
    let sides: Vec<f64> = (0..poly.len())
        .map(|i| {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        })
        .collect();
    sides.iter().all(|&s| s >= 0.0) || sides.iter().all(|&s| s <= 0.0)
}
