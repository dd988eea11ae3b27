//! `grasp check` throughput: a directory of 10,000 four-contact grasp files, checked with
//! 1 and 2 worker threads (reading, parsing, analysing, comparing, formatting).
//! Run: `cargo bench --bench check`; criterion reports files per second.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use grasp::batch;
use grasp::check::{self, CheckOptions, Format, Summary};

const FILES: usize = 10_000;

fn write_files(dir: &std::path::Path) {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    for f in 0..FILES {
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
        std::fs::write(dir.join(format!("g{f:05}.toml")), s).unwrap();
    }
}

/// The whole `grasp check` batch, as the binary runs it, into a sink.
fn check_dir(dir: &str, pool: &rayon::ThreadPool) -> Summary {
    let entries = batch::collect(&[dir]);
    let options = CheckOptions::default();
    check::run(
        entries,
        batch::InputFormat::Auto,
        &options,
        Format::Brief,
        &check::Style::default(),
        pool,
        &mut std::io::sink(),
        &mut std::io::sink(),
        &mut |_| {},
    )
    .unwrap()
}

fn throughput(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    write_files(dir.path());
    let path = dir.path().display().to_string();
    let mut g = c.benchmark_group("check");
    g.throughput(Throughput::Elements(FILES as u64));
    g.sample_size(10);
    for jobs in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(jobs)
            .build()
            .unwrap();
        assert_eq!(check_dir(&path, &pool).passed, FILES);
        g.bench_function(BenchmarkId::new("jobs", jobs), |b| {
            b.iter(|| check_dir(&path, &pool))
        });
    }
    g.finish();
}

criterion_group!(benches, throughput);
criterion_main!(benches);
