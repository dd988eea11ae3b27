//! Batch throughput, as the binary runs it (reading, parsing, analysing, formatting):
//! `grasp check` on a directory of 10,000 four-contact files with 1 and 2 worker threads,
//! and `grasp analyze` on the same grasps as 10,000 files and as one JSON Lines stream.
//! Run: `cargo bench --bench batch`; criterion reports grasps per second.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use grasp::batch::{self, InputFormat};
use grasp::check::{self, CheckOptions, Format, Summary};

const FILES: usize = 10_000;

/// Grasp `f` of the batch: four point contacts on a sphere, turned a little per file.
fn grasp_text(f: usize) -> String {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let mut s = String::from("[defaults]\ntype = \"point-with-friction\"\nmu = 0.5\n");
    for i in 0..4 {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / 4.0;
        let r = (1.0 - z * z).sqrt();
        let (sn, cs) = (golden * i as f64 + f as f64 * 1e-3).sin_cos();
        let p = [r * cs, r * sn, z];
        s += &format!(
            "[[contact]]\nposition = [{}, {}, {}]\nnormal = [{}, {}, {}]\n",
            p[0],
            p[1],
            p[2],
            -p[0] + 0.1 * sn,
            -p[1] + 0.1 * cs,
            -p[2]
        );
    }
    s
}

fn write_inputs(dir: &std::path::Path) {
    let files = dir.join("files");
    std::fs::create_dir_all(&files).unwrap();
    let mut stream = String::new();
    for f in 0..FILES {
        let text = grasp_text(f);
        std::fs::write(files.join(format!("g{f:05}.toml")), &text).unwrap();
        let json: serde_json::Value = toml::from_str(&text).unwrap();
        stream += &format!("{json}\n");
    }
    std::fs::write(dir.join("stream.jsonl"), stream).unwrap();
}

/// The whole `grasp check` batch into a sink.
fn check_dir(dir: &str, pool: &rayon::ThreadPool) -> Summary {
    check::run(
        batch::collect(&[dir]),
        InputFormat::Auto,
        &CheckOptions::default(),
        Format::Brief,
        &check::Style::default(),
        pool,
        &mut std::io::sink(),
        &mut std::io::sink(),
        &mut |_| {},
    )
    .unwrap()
}

/// The whole `grasp analyze` batch into a buffer; returns the number of lines.
fn analyze(path: &str, pool: &rayon::ThreadPool) -> usize {
    let mut out = Vec::with_capacity(FILES * 1200);
    let status = batch::analyze(
        batch::collect(&[path]),
        InputFormat::Auto,
        &grasp::Options::default(),
        false,
        pool,
        &mut out,
        &mut std::io::sink(),
    )
    .unwrap();
    assert_eq!(status, batch::ExitStatus::Success);
    out.iter().filter(|&&b| b == b'\n').count()
}

fn throughput(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    write_inputs(dir.path());
    let files = dir.path().join("files").display().to_string();
    let stream = dir.path().join("stream.jsonl").display().to_string();
    let mut g = c.benchmark_group("check");
    g.throughput(Throughput::Elements(FILES as u64));
    g.sample_size(10);
    for jobs in [1, 2] {
        let pool = batch::pool(Some(jobs)).unwrap();
        assert_eq!(check_dir(&files, &pool).passed, FILES);
        g.bench_function(BenchmarkId::new("jobs", jobs), |b| {
            b.iter(|| check_dir(&files, &pool))
        });
    }
    g.finish();
    let mut g = c.benchmark_group("analyze");
    g.throughput(Throughput::Elements(FILES as u64));
    g.sample_size(10);
    let pool = batch::pool(Some(2)).unwrap();
    for (name, path) in [("files", &files), ("stream", &stream)] {
        assert_eq!(analyze(path, &pool), FILES);
        g.bench_function(name, |b| b.iter(|| analyze(path, &pool)));
    }
    g.finish();
}

criterion_group!(benches, throughput);
criterion_main!(benches);
