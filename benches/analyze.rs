//! Whole analyses (parse, G, SVD, SOCP) for k = 4 … 1024 contacts, and where the time goes.
//! Run: `cargo bench --bench analyze`.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use grasp::closure::{margin_program, MarginForm};
use grasp::grasp_map::{rank, GraspMap};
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

fn whole(c: &mut Criterion) {
    let options = Options::default();
    let mut g = c.benchmark_group("analyze");
    for k in [4, 16, 64, 256, 1024] {
        for kind in ["point-with-friction", "soft-finger"] {
            let text = sphere_grasp(k, kind);
            g.bench_with_input(BenchmarkId::new(kind, k), &text, |b, text| {
                b.iter(|| grasp::analyze_bytes("bench.toml", black_box(text.as_bytes()), &options))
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
        let map = GraspMap::new(&grasp);
        let prog = margin_program(&map, MarginForm::UnitFree);
        g.bench_function(BenchmarkId::new("parse", k), |b| {
            b.iter(|| grasp::input::parse_grasp(black_box(&text), &settings))
        });
        g.bench_function(BenchmarkId::new("grasp_map+svd", k), |b| {
            b.iter(|| rank(&GraspMap::new(black_box(&grasp)), &settings))
        });
        g.bench_function(BenchmarkId::new("socp_setup", k), |b| {
            b.iter(|| black_box(&prog).setup(&settings))
        });
        g.bench_function(BenchmarkId::new("socp_setup+solve", k), |b| {
            b.iter(|| black_box(&prog).solve(&settings))
        });
    }
    g.finish();
}

fn loads(c: &mut Criterion) {
    let settings = Settings::default();
    let mut g = c.benchmark_group("load");
    for k in [4, 256] {
        let text = sphere_grasp(k, "soft-finger");
        let grasp = grasp::input::parse_grasp(&text, &settings).unwrap();
        let map = GraspMap::new(&grasp);
        let w = [0.0, 0.0, -9.81, 0.0, 0.0, 0.0];
        let limits = vec![None; k];
        g.bench_function(BenchmarkId::new("least_grip", k), |b| {
            b.iter(|| grasp::loads::least_grip(&map, black_box(&w), &limits, &settings))
        });
    }
    g.finish();
}

fn quality(c: &mut Criterion) {
    use grasp::quality::{epsilon, Norm, QualityOptions, Sections};
    let settings = Settings::default();
    let options = QualityOptions {
        tolerance: 1e-3,
        max_steps: settings.epsilon_max_steps,
        max_queries: settings.epsilon_max_queries,
        friction_cone_edges: None,
        linf: true,
    };
    let mut g = c.benchmark_group("epsilon");
    for k in [3, 4, 8, 16, 64] {
        let text = sphere_grasp(k, "point-with-friction");
        let grasp = grasp::input::parse_grasp(&text, &settings).unwrap();
        let map = GraspMap::new(&grasp);
        for (name, norm) in [("l1", Norm::L1), ("linf", Norm::LInf)] {
            g.bench_function(BenchmarkId::new(name, k), |b| {
                b.iter(|| epsilon(black_box(&map), Sections::Exact, norm, &options))
            });
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(500));
    targets = whole, parts, loads, quality
}
criterion_main!(benches);
