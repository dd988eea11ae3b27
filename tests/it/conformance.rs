//! The conformance cases (copied from the project's shared conformance set): results
//! computed independently of `grasp` (dense SVD, a general conic modelling tool, convex
//! hulls of finely linearised cones).

use crate::common::*;
use serde::Deserialize;
use std::path::PathBuf;

#[derive(Debug, Deserialize)]
struct Expected {
    case: String,
    file: String,
    rank: usize,
    force_closure: bool,
    margin: Option<f64>,
    singular_values_intrinsic: Vec<f64>,
    singular_values_scaled: Vec<f64>,
    characteristic_length: f64,
    grasp_map: Vec<Vec<f64>>,
    epsilon_l1: [f64; 2],
    epsilon_linf: [f64; 2],
    load_peak_normal_force: Option<Vec<Option<f64>>>,
}

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/conformance")
}

fn cases() -> Vec<(Expected, String)> {
    let text = std::fs::read_to_string(dir().join("expected.jsonl")).unwrap();
    text.lines()
        .map(|l| {
            let e: Expected = serde_json::from_str(l).unwrap();
            let toml = std::fs::read_to_string(dir().join(&e.file)).unwrap();
            (e, toml)
        })
        .collect()
}

#[test]
fn all_cases_are_present() {
    assert_eq!(cases().len(), 23);
}

#[test]
fn grasp_map_rank_and_verdict() {
    for (e, toml) in cases() {
        let rec = analyze_text(&toml);
        assert_eq!(rec.rank, e.rank, "{}", e.case);
        assert_eq!(rec.force_closure, e.force_closure, "{}", e.case);
        assert!(
            close(rec.characteristic_length, e.characteristic_length, 1e-12),
            "{}",
            e.case
        );
        assert_eq!(rec.grasp_map.len(), e.grasp_map.len());
        for (row, erow) in rec.grasp_map.iter().zip(&e.grasp_map) {
            assert_eq!(row.len(), erow.len(), "{}", e.case);
            for (a, b) in row.iter().zip(erow) {
                assert!((a - b).abs() < 1e-9, "{}: G entry {a} vs {b}", e.case);
            }
        }
        // The top-level singular values are G_c's (theory §3).
        assert_eq!(
            rec.singular_values.len(),
            e.singular_values_intrinsic.len(),
            "{}",
            e.case
        );
        for (a, b) in rec.singular_values.iter().zip(&e.singular_values_intrinsic) {
            assert!((a - b).abs() < 1e-9, "{}: σ {a} vs {b}", e.case);
        }
    }
}

#[test]
fn margin_matches_the_independent_solver() {
    for (e, toml) in cases() {
        let rec = analyze_text(&toml);
        match (rec.closure.margin, e.margin) {
            (Some(a), Some(b)) => assert!((a - b).abs() < 1e-6, "{}: margin {a} vs {b}", e.case),
            (None, None) => {}
            (a, b) => panic!("{}: margin {a:?} vs {b:?}", e.case),
        }
    }
}

#[test]
fn every_certificate_checks_out() {
    for (e, toml) in cases() {
        let rec = analyze_text(&toml);
        check_certificate(&rec);
        let _ = e;
    }
}

#[test]
fn load_peak_normal_forces() {
    for (e, toml) in cases() {
        let Some(peaks) = e.load_peak_normal_force else {
            continue;
        };
        let rec = analyze_text(&toml);
        assert_eq!(rec.loads.len(), peaks.len());
        for (l, want) in rec.loads.iter().zip(&peaks) {
            match (l.peak_normal_force, want) {
                (Some(a), Some(b)) => {
                    assert!(l.holds);
                    assert!(close(a, *b, 1e-6), "{}: peak {a} vs {b}", e.case)
                }
                (None, None) => assert!(!l.holds),
                (a, b) => panic!("{}: {:?}: {a:?} vs {b:?}", e.case, l.name),
            }
        }
    }
}

#[test]
fn quality_brackets_overlap_the_reference() {
    let options = with_quality();
    for (e, toml) in cases() {
        let rec = analyze_with(&toml, &options);
        let q = rec.quality.expect("quality requested");
        for (name, got, want) in [
            ("L1", &q.epsilon_l1, e.epsilon_l1),
            ("Linf", q.epsilon_linf.as_ref().unwrap(), e.epsilon_linf),
        ] {
            // Both are proven brackets of the same exact value, so they must intersect.
            let tol = 1e-7;
            assert!(
                got.lower <= want[1] + tol && want[0] <= got.upper + tol,
                "{} {name}: ours [{}, {}] vs reference [{}, {}]",
                e.case,
                got.lower,
                got.upper,
                want[0],
                want[1]
            );
            assert!(got.lower <= got.value && got.value <= got.upper);
        }
        // σ_min, isotropy and volume come from G_L's singular values (theory §3, §5).
        let s = &e.singular_values_scaled;
        let p = rec.wrench_dim;
        let (smin, volume) = if s.len() < p {
            (0.0, 0.0)
        } else {
            (s[p - 1], s[..p].iter().product())
        };
        assert!((q.min_singular_value - smin).abs() < 1e-9, "{}", e.case);
        assert!((q.isotropy - smin / s[0]).abs() < 1e-9, "{}", e.case);
        assert!(
            (q.ellipsoid_volume - volume).abs() < 1e-9 * (1.0 + volume),
            "{}",
            e.case
        );
    }
}

#[test]
fn bad_files_are_refused_naming_the_key() {
    for (file, key) in [
        ("negative-mu.toml", Some("contact[0].mu")),
        ("not-a-rotation.toml", Some("contact[0].rotation")),
        ("soft-in-plane.toml", Some("contact[0].type")),
        ("syntax-error.toml", None),
        ("unknown-key.toml", Some("contact[0].friction")),
    ] {
        let text = std::fs::read_to_string(dir().join("bad").join(file)).unwrap();
        let err = analyze_err(&text);
        assert_eq!(err.error.kind, "input", "{file}");
        assert_eq!(
            err.error.key.as_deref(),
            key,
            "{file}: {}",
            err.error.message
        );
        assert!(err.error.line.is_some(), "{file}: a line is known");
        if let Some(k) = key {
            assert!(err.error.message.starts_with(k), "{}", err.error.message);
        }
    }
}
