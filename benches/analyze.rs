//! Whole analyses (parse, G, SVD, SOCP) for k = 4 … 1024 contacts, and where the time goes.
//! Run: `cargo bench --bench analyze`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use grasp::batch::Analysed;
use grasp::closure::margin_program;
use grasp::grasp_map::{rank, GraspMap};
use grasp::socp::Attempt;
use grasp::{Options, Settings};
use std::hint::black_box;

/// k contacts on the unit sphere (a deterministic spiral), inward normals tilted a little.
pub fn sphere_grasp(k: usize, kind: &str) -> String {
    let mut s = format!("[defaults]\ntype = \"{kind}\"\nmu = 0.5\ngamma = 0.05\n");
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    for i in 0..k {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / k as f64;
        let r = (1.0 - z * z).sqrt();
        let (sn, cs) = (golden * i as f64).sin_cos();
        let p = [r * cs, r * sn, z];
        let n = [-p[0] + 0.1 * sn, -p[1] + 0.1 * cs, -p[2]];
        s += &format!(
            "[[contact]]\nposition = [{}, {}, {}]\nnormal = [{}, {}, {}]\n",
            p[0], p[1], p[2], n[0], n[1], n[2]
        );
    }
    if kind == "frictionless" {
        s = s.replace("mu = 0.5\ngamma = 0.05\n", "");
    } else if kind == "point-with-friction" {
        s = s.replace("gamma = 0.05\n", "");
    }
    s
}

/// Bytes to a JSON line: what `grasp analyze` does per file, less reading it.
fn line(bytes: &[u8], options: &Options) -> String {
    let result = grasp::load(bytes, &options.settings)
        .and_then(|g| grasp::analyze(&g, options).map(|a| (g, a)));
    let analysed = Analysed {
        source: "bench.toml".into(),
        id: None,
        result,
    };
    serde_json::to_string(&analysed.record()).unwrap()
}

fn whole(c: &mut Criterion) {
    let options = Options::default();
    let mut g = c.benchmark_group("analyze");
    for k in [4, 16, 64, 256, 1024] {
        for kind in ["point-with-friction", "soft-finger"] {
            let text = sphere_grasp(k, kind);
            assert!(line(text.as_bytes(), &options).contains("\"force_closure\":true"));
            g.bench_with_input(BenchmarkId::new(kind, k), &text, |b, text| {
                b.iter(|| line(black_box(text.as_bytes()), &options))
            });
        }
    }
    g.finish();
    // The same files with clarabel alone (the dedicated solver off): before and after it,
    // in the same run.
    let mut clarabel = Options::default();
    clarabel.settings.solver.dedicated = false;
    let mut g = c.benchmark_group("analyze_clarabel_only");
    for k in [4, 16, 64, 256, 1024] {
        for kind in ["point-with-friction", "soft-finger"] {
            let text = sphere_grasp(k, kind);
            g.bench_with_input(BenchmarkId::new(kind, k), &text, |b, text| {
                b.iter(|| line(black_box(text.as_bytes()), &clarabel))
            });
        }
    }
    g.finish();
}

fn parts(c: &mut Criterion) {
    let settings = Settings::default();
    let mut g = c.benchmark_group("parts");
    for k in [4, 1024] {
        let text = sphere_grasp(k, "point-with-friction");
        let grasp = grasp::input::parse_grasp(&text, &settings).unwrap();
        let map = GraspMap::new(&grasp).unwrap();
        let (prog, _) = margin_program(
            &map,
            &rank(&map, &settings),
            1.0,
            grasp::program::Formulation::PLAIN,
        );
        let r = rank(&map, &settings);
        g.bench_function(BenchmarkId::new("parse", k), |b| {
            b.iter(|| grasp::input::parse_grasp(black_box(&text), &settings))
        });
        g.bench_function(BenchmarkId::new("grasp_map+svd", k), |b| {
            b.iter(|| rank(&GraspMap::new(black_box(&grasp)).unwrap(), &settings))
        });
        g.bench_function(BenchmarkId::new("socp_setup", k), |b| {
            b.iter(|| black_box(&prog).setup(&settings.solver, Attempt::Fast))
        });
        g.bench_function(BenchmarkId::new("socp_solve_reused", k), |b| {
            b.iter(|| black_box(&prog).solve(&settings.solver))
        });
        // The same margin program on the dedicated solver (its formulation: orthonormal
        // balance rows, conditioned entries), against clarabel's reused solve above.
        let (dedicated, _) = margin_program(&map, &r, 1.0, grasp::program::DEDICATED);
        assert!(dedicated
            .solve_with(&settings.solver, Attempt::Dedicated)
            .is_ok());
        g.bench_function(BenchmarkId::new("margin_dedicated", k), |b| {
            b.iter(|| black_box(&dedicated).solve_with(&settings.solver, Attempt::Dedicated))
        });
        // What `closure` runs for these grasps: the point-contact solver, no program built.
        assert!(
            grasp::ipm::point::margin(&map, &r, 1.0, &settings.solver).is_some_and(|s| s.is_ok())
        );
        g.bench_function(BenchmarkId::new("margin_point", k), |b| {
            b.iter(|| grasp::ipm::point::margin(black_box(&map), &r, 1.0, &settings.solver))
        });
        g.bench_function(BenchmarkId::new("margin_clarabel_fast", k), |b| {
            b.iter(|| black_box(&prog).solve_with(&settings.solver, Attempt::Fast))
        });
        g.bench_function(BenchmarkId::new("closure", k), |b| {
            b.iter(|| grasp::closure::closure(black_box(&map), &r, &settings))
        });
        // Soft fingers' margin: the general dedicated solver and `ipm::soft`.
        let soft = grasp::input::parse_grasp(&sphere_grasp(k, "soft-finger"), &settings).unwrap();
        let map = GraspMap::new(&soft).unwrap();
        let r = rank(&map, &settings);
        let (dedicated, _) = margin_program(&map, &r, 1.0, grasp::program::DEDICATED);
        g.bench_function(BenchmarkId::new("margin_dedicated_soft", k), |b| {
            b.iter(|| black_box(&dedicated).solve_with(&settings.solver, Attempt::Dedicated))
        });
        assert!(
            grasp::ipm::soft::margin(&map, &r, 1.0, &settings.solver).is_some_and(|s| s.is_ok())
        );
        g.bench_function(BenchmarkId::new("margin_soft", k), |b| {
            b.iter(|| grasp::ipm::soft::margin(black_box(&map), &r, 1.0, &settings.solver))
        });
    }
    g.finish();
}

fn loads(c: &mut Criterion) {
    let settings = Settings::default();
    let mut g = c.benchmark_group("load");
    // Soft fingers (`ipm::soft`'s load solver) and point contacts (`ipm::point`'s):
    // `least_grip*` and `least_grip_point*`.
    for (kind, suffix, k) in [4, 16, 64, 256]
        .into_iter()
        .flat_map(|k| [("soft-finger", "", k), ("point-with-friction", "_point", k)])
    {
        let text = sphere_grasp(k, kind);
        let grasp = grasp::input::parse_grasp(&text, &settings).unwrap();
        let map = GraspMap::new(&grasp).unwrap();
        let r = rank(&map, &settings);
        let load = grasp::model::Load {
            name: None,
            wrench: vec![0.0, 0.0, -9.81, 0.0, 0.0, 0.0],
            point: None,
            mass: None,
        };
        let limits = vec![None; k];
        // A force-closure grasp, no limits: as `grasp analyze` does it (the dedicated solver
        // first, at any size), and clarabel alone.
        for (name, feasible) in [("least_grip", true), ("least_grip_clarabel", false)] {
            g.bench_function(BenchmarkId::new(format!("{name}{suffix}"), k), |b| {
                b.iter(|| {
                    grasp::loads::least_grip(
                        &map,
                        &r,
                        black_box(&load),
                        &limits,
                        feasible,
                        &settings,
                    )
                })
            });
        }
    }
    g.finish();
}

fn quality(c: &mut Criterion) {
    use grasp::quality::{epsilon, Norm, Sections};
    let settings = Settings::default();
    let options = settings.epsilon.clone();
    let mut g = c.benchmark_group("epsilon");
    for k in [3, 4, 8, 16, 64] {
        let text = sphere_grasp(k, "point-with-friction");
        let grasp = grasp::input::parse_grasp(&text, &settings).unwrap();
        let map = GraspMap::new(&grasp).unwrap();
        for (name, norm) in [("l1", Norm::L1), ("linf", Norm::LInf)] {
            g.bench_function(BenchmarkId::new(name, k), |b| {
                b.iter(|| epsilon(black_box(&map), Sections::Exact, norm, &options))
            });
        }
    }
    g.finish();
}

/// µs per noise sample against µs per file (`robust`), and the friction search.
fn headroom_and_odds(c: &mut Criterion) {
    let settings = Settings::default();
    let mut g = c.benchmark_group("robust");
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/grasps/three-finger.toml"
    ))
    .unwrap();
    let grasp = grasp::input::parse_grasp(&text, &settings).unwrap();
    let noise = grasp::model::Uncertainty {
        position: 0.002,
        normal: 0.087,
        mu: 0.1,
        samples: 1000,
        seed: 0,
    };
    let options = Options::default();
    g.bench_function("file", |b| {
        b.iter(|| line(black_box(text.as_bytes()), &options))
    });
    // One sample, on one thread: perturb, G, rank, closure, both loads.
    let one = grasp::settings::Settings::default();
    g.bench_function("sample", |b| {
        let pool = grasp::batch::pool(Some(1)).unwrap();
        b.iter(|| pool.install(|| grasp::robust::robust(&grasp, &noise, 1, 0, false, &one)))
    });
    g.sample_size(10);
    g.bench_function("1000_samples_2_threads", |b| {
        let pool = grasp::batch::pool(Some(2)).unwrap();
        b.iter(|| pool.install(|| grasp::robust::robust(&grasp, &noise, 1000, 0, false, &one)))
    });
    g.finish();
    let mut g = c.benchmark_group("friction");
    for (name, file) in [
        ("three-finger", "three-finger.toml"),
        ("planar-rectangle", "planar-rectangle.toml"),
    ] {
        let text = std::fs::read_to_string(format!("{}/grasps/{file}", env!("CARGO_MANIFEST_DIR")))
            .unwrap();
        let grasp = grasp::input::parse_grasp(&text, &settings).unwrap();
        let map = GraspMap::new(&grasp).unwrap();
        let r = rank(&map, &settings);
        g.bench_function(name, |b| {
            b.iter(|| grasp::friction::min_friction(black_box(&map), &r, &settings))
        });
    }
    g.finish();
}

/// A vase (a wavy surface of revolution about z, 250 sides × 200 rings: 100,000 triangles)
/// as OBJ, and a grasp file with 100 parallel jaws closing on it at heights and angles
/// spread over it.
fn vase(dir: &std::path::Path) -> std::path::PathBuf {
    let (sides, rings) = (250, 201);
    let mut obj = String::from("v 0 0 -0.1\n");
    for j in 0..rings {
        let z = -0.1 + 0.2 * j as f64 / (rings - 1) as f64;
        let r = 0.04 + 0.01 * (30.0 * z).sin();
        for k in 0..sides {
            let a = k as f64 * std::f64::consts::TAU / sides as f64;
            obj += &format!("v {} {} {z}\n", r * a.cos(), r * a.sin());
        }
    }
    obj += "v 0 0 0.1\n";
    let ring = |j: usize, k: usize| 2 + j * sides + k % sides;
    let top = 2 + rings * sides;
    let mut triangles = 0;
    for k in 0..sides {
        obj += &format!("f 1 {} {}\n", ring(0, k + 1), ring(0, k));
        for j in 0..rings - 1 {
            obj += &format!(
                "f {} {} {}\n",
                ring(j, k),
                ring(j, k + 1),
                ring(j + 1, k + 1)
            );
            obj += &format!(
                "f {} {} {}\n",
                ring(j, k),
                ring(j + 1, k + 1),
                ring(j + 1, k)
            );
        }
        obj += &format!(
            "f {top} {} {}\n",
            ring(rings - 1, k),
            ring(rings - 1, k + 1)
        );
        triangles += 2 * rings;
    }
    assert_eq!(triangles, 100_500);
    std::fs::write(dir.join("vase.obj"), obj).unwrap();
    let mut grasp = String::from("[object]\nshape = { mesh = \"vase.obj\" }\n");
    for i in 0..100 {
        let z = -0.09 + 0.18 * i as f64 / 99.0;
        let (sn, cs) = (0.7 * i as f64).sin_cos();
        grasp += &format!(
            "[[gripper]]\ntype = \"parallel-jaw\"\ncenter = [0.0, 0.0, {z}]\naxis = [{cs}, {sn}, 0.1]\n\
             width = 0.2\ncontact = \"soft-finger\"\nmu = 0.5\npad_radius = 0.005\n"
        );
    }
    let file = dir.join("vase.toml");
    std::fs::write(&file, grasp).unwrap();
    file
}

fn geometry(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let file = vase(dir.path());
    let options = Options::default();
    let run = |analyse: bool| {
        let bytes = std::fs::read(&file).unwrap();
        let g = grasp::load_at(&bytes, &options.settings, file.parent()).unwrap();
        if analyse {
            let a = grasp::analyze(&g, &options).unwrap();
            assert!(a.closure.force_closure());
            serde_json::to_string(&grasp::report::Report::new("vase.toml", &g, &a)).unwrap()
        } else {
            String::new()
        }
    };
    let mut g = c.benchmark_group("geometry");
    g.sample_size(10);
    // Read the file and the mesh, check and index it, close 100 jaws: the contacts.
    g.bench_function("mesh_100k_load_100_grippers", |b| b.iter(|| run(false)));
    // All that, the analysis of the 200 contacts and the JSON: `grasp analyze` on the file.
    g.bench_function("mesh_100k_100_grippers_whole", |b| b.iter(|| run(true)));
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(500));
    targets = whole, parts, loads, quality, headroom_and_odds, geometry
}
criterion_main!(benches);
