//! Trust at every scale: one test per defect found by trying the tool adversarially, each
//! with its reproducer, plus scans of random grasps at extreme units, origins and
//! magnitudes. Every certificate is re-checked independently (`common::check_certificate`).

use crate::common::*;

fn example(name: &str) -> String {
    std::fs::read_to_string(format!("{}/grasps/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// Every `position = [...]` and `center_of_mass = [...]` of a file moved by `t`.
fn shift_positions(text: &str, t: &[f64]) -> String {
    text.lines()
        .map(|l| {
            let Some(rest) = l.strip_prefix("position = [") else {
                return l.to_string();
            };
            let v: Vec<f64> = rest
                .split(']')
                .next()
                .unwrap()
                .split(',')
                .map(|x| x.trim().parse::<f64>().unwrap())
                .collect();
            let moved: Vec<f64> = v.iter().zip(t).map(|(a, b)| a + b).collect();
            format!("position = {}", fmt(&moved))
        })
        .collect::<Vec<_>>()
        .join("\n")
}

// 1. Object origin far from the contacts.

#[test]
fn a_point_contact_grasp_far_from_its_origin_keeps_verdict_margin_and_certificate() {
    let base = analyze_text(&example("three-finger.toml"));
    for far in [1e4, 1e5, 1e6, 1e8] {
        let text = shift_positions(&example("three-finger.toml"), &[far * 0.04, 0.0, 0.0]);
        let rec = analyze_text(&text);
        assert_eq!(rec.rank, 6, "shifted by {far} sizes");
        assert!(
            rec.force_closure,
            "shifted by {far} sizes: {:?}",
            rec.closure
        );
        assert!(rel_close(
            rec.closure.margin.unwrap(),
            base.closure.margin.unwrap(),
            1e-6
        ));
        check_certificate(&rec);
    }
}

#[test]
fn random_grasps_far_from_their_origin_match_the_grasp_at_the_origin() {
    let mut rng = XorShift::new(2024);
    for trial in 0..100 {
        let k = 2 + trial % 6;
        let cs = random_contacts(&mut rng, k, &[0, 1, 2]);
        let header = "[object]\ncharacteristic_length = 1.0\n";
        let base = analyze_text(&toml(&cs, header, false));
        let t = [1e4 * rng.uniform(), 1e4 * rng.uniform(), 1e4];
        let far: Vec<C> = cs
            .iter()
            .map(|c| C {
                p: [c.p[0] + t[0], c.p[1] + t[1], c.p[2] + t[2]],
                ..c.clone()
            })
            .collect();
        let rec = analyze_text(&toml(&far, header, false));
        assert_eq!(rec.rank, base.rank, "trial {trial}");
        assert_eq!(rec.force_closure, base.force_closure, "trial {trial}");
        if let (Some(a), Some(b)) = (rec.closure.margin, base.closure.margin) {
            assert!(
                (a - b).abs() <= 1e-7 * (1.0 + b.abs()),
                "trial {trial}: {a} vs {b}"
            );
        }
        check_certificate(&rec);
    }
}

// 2. Soft fingers in tiny or huge units, and far away.

#[test]
fn the_soft_finger_box_in_any_unit_is_rank_six_and_force_closure() {
    for s in [1e-9, 1e-3, 1.0, 1e3, 1e10] {
        let rec = analyze_text(&soft_box(0.5, 0.2 * s, s));
        assert_eq!(rec.rank, 6, "× {s}");
        assert!(rec.force_closure, "× {s}");
        // γ/(2L) with γ and L scaled alike
        assert!((rec.closure.margin.unwrap() - 0.1).abs() < 1e-6, "× {s}");
        for sv in &rec.singular_values {
            assert!(
                (sv - 2f64.sqrt()).abs() < 1e-9,
                "× {s}: {:?}",
                rec.singular_values
            );
        }
        check_certificate(&rec);
    }
}

#[test]
fn the_soft_finger_box_moved_far_keeps_its_verdict_and_check_agrees() {
    // (ε is about the object origin by definition, so the example's min_epsilon goes.)
    let text = shift_positions(&example("box-soft-fingers.toml"), &[2e6, 0.0, 0.0])
        .replace("min_epsilon", "# min_epsilon");
    let rec = analyze_text(&text);
    assert!(rec.force_closure, "{:?}", rec.closure);
    assert_eq!(rec.rank, 6);
    // The reported margin weighs torsion over L ≈ 2e6 (theory §4): γ/(2L).
    let want = 0.1 / rec.characteristic_length;
    assert!(
        rel_close(rec.closure.margin.unwrap(), want, 1e-4),
        "{:?}",
        rec.closure
    );
    check_certificate(&rec);
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("far.toml"), &text).unwrap();
    let out = grasp_cmd()
        .args(["check"])
        .arg(dir.path())
        .assert()
        .success();
    let stdout = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    assert!(stdout.starts_with("ok "), "{stdout}");
}

// 3. Certificates inside the tolerance band.

#[test]
fn a_margin_inside_the_band_is_within_tolerance_and_prints_no_false_certificate() {
    // Box with γ = 1e-8: the best internal force squeezes with torsion to spare γ/2 = 5e-9.
    let rec = analyze_text(&soft_box(0.5, 1e-8, 1.0));
    assert!(!rec.force_closure);
    assert_eq!(rec.closure.reason.as_deref(), Some("within-tolerance"));
    assert!(
        (rec.closure.margin.unwrap() - 5e-9).abs() < 1e-9,
        "{:?}",
        rec.closure
    );
    // The grasp is closed in exact arithmetic, so no unresisted wrench can check.
    assert_eq!(rec.closure.unresisted_wrench, None);
    check_certificate(&rec);
}

#[test]
fn small_friction_grasps_never_print_a_certificate_that_fails() {
    // Two-finger pinches, tilted a little, with tiny μ and γ: their margins straddle the
    // band (|s*| ≤ 1e-7) from both sides.
    let mut rng = XorShift::new(99);
    let mut seen = std::collections::BTreeMap::new();
    for trial in 0..200 {
        let tiny = 10f64.powf(-5.0 - 4.0 * (rng.uniform() + 1.0));
        let tilt = tiny * 2.0 * rng.uniform();
        let kind = [1, 2][trial % 2];
        let cs = [
            C {
                p: [0.0, -1.0, 0.0],
                n: [tilt, 1.0, 0.3 * tilt],
                kind,
                mu: tiny * (1.0 + rng.uniform()),
                gamma: tiny * (1.0 + rng.uniform()),
            },
            C {
                p: [0.0, 1.0, 0.0],
                n: [0.0, -1.0, 0.0],
                kind,
                mu: tiny * (1.0 + rng.uniform()),
                gamma: tiny * (1.0 + rng.uniform()),
            },
        ];
        let rec = analyze_text(&toml(&cs, "", false));
        check_certificate(&rec);
        *seen.entry(rec.closure.reason.clone()).or_insert(0) += 1;
    }
    assert!(
        seen.contains_key(&Some("within-tolerance".into())),
        "{seen:?}"
    );
    assert!(seen.len() >= 2, "{seen:?}");
}

// 4. Loads at every magnitude.

#[test]
fn loads_from_1e_minus_12_to_1e20_newtons_scale_exactly() {
    let base = analyze_text(&example("three-finger.toml"));
    let peak = base.loads[1].peak_normal_force.unwrap();
    for scale in [1e-12, 1e-9, 1e-3, 1e3, 1e10, 1e12, 1e20] {
        let text = example("three-finger.toml")
            .replace("max_normal_force = 5.0", "")
            .replace(
                "wrench = [3.0, 0.0, -1.962, 0.0, 0.0, 0.0]",
                &format!(
                    "wrench = {}",
                    fmt(&[3.0 * scale, 0.0, -1.962 * scale, 0.0, 0.0, 0.0])
                ),
            );
        let rec = analyze_text(&text);
        let l = &rec.loads[1];
        assert!(l.holds, "× {scale}: {l:?}");
        let got = l.peak_normal_force.unwrap();
        assert!(
            rel_close(got, peak * scale, 1e-7),
            "× {scale}: {got} vs {}",
            peak * scale
        );
        assert_balanced(
            &rec,
            l.contact_forces.as_ref().unwrap(),
            Some(&l.wrench),
            "load",
        );
    }
}

#[test]
fn loads_scale_with_their_limits() {
    // Limits scaled with the load give the same verdicts and relative peaks.
    let base = analyze_text(&example("three-finger.toml"));
    for scale in [1e-9, 1e9] {
        let text = example("three-finger.toml")
            .replace(
                "max_normal_force = 5.0",
                &format!("max_normal_force = {:e}", 5.0 * scale),
            )
            .replace("mass = 0.2", &format!("mass = {:e}", 0.2 * scale))
            .replace(
                "wrench = [3.0, 0.0, -1.962, 0.0, 0.0, 0.0]",
                &format!(
                    "wrench = {}",
                    fmt(&[3.0 * scale, 0.0, -1.962 * scale, 0.0, 0.0, 0.0])
                ),
            );
        let rec = analyze_text(&text);
        for (a, b) in base.loads.iter().zip(&rec.loads) {
            assert_eq!(a.holds, b.holds);
            assert!(rel_close(
                a.peak_normal_force.unwrap() * scale,
                b.peak_normal_force.unwrap(),
                1e-7
            ));
        }
    }
}

// 5. Overflow.

#[test]
fn huge_quaternions_normals_and_positions_are_computed_not_zeroed() {
    // A half turn about z written at norm 2e200 must be the half turn.
    let base = analyze_text(&example("world-frame.toml"));
    let text = example("world-frame.toml").replace(
        "quaternion = [0.7071067811865476, 0.0, 0.0, 0.7071067811865476]",
        "quaternion = [0.7071067811865476e200, 0.0, 0.0, 0.7071067811865476e200]",
    );
    let rec = analyze_text(&text);
    assert_eq!(rec.rank, base.rank);
    assert!(rec.force_closure);
    for (a, b) in rec
        .grasp_map
        .iter()
        .flatten()
        .zip(base.grasp_map.iter().flatten())
    {
        assert!((a - b).abs() < 1e-12);
    }
    let normals = example("three-finger.toml")
        .replace("normal = [-1.0, 0.0, 0.0]", "normal = [-1e300, 0.0, 0.0]");
    assert!(analyze_text(&normals).force_closure);
    // A grasp 1e200 in size (every length scaled): every number is finite, L included, and
    // the verdict and ε are those of the grasp itself. (Shifting a small grasp by 1e200
    // would round its positions to one point: that is a different, degenerate grasp.)
    let mut rng = XorShift::new(5);
    let cs = random_contacts(&mut rng, 5, &[1, 2]);
    let huge: Vec<C> = cs
        .iter()
        .map(|c| C {
            p: c.p.map(|v| v * 1e200),
            gamma: c.gamma * 1e200,
            ..c.clone()
        })
        .collect();
    let base = analyze_with(&toml(&cs, "", false), &with_quality());
    // (numbers are f64 in the typed view: a null anywhere a number belongs fails to read)
    let json = record_json(toml(&huge, "", false).as_bytes(), &with_quality());
    let rec: Rec = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}: {json}"));
    assert!(rel_close(
        rec.characteristic_length,
        base.characteristic_length * 1e200,
        1e-12
    ));
    assert_eq!(rec.force_closure, base.force_closure);
    assert_eq!(rec.rank, base.rank);
    check_certificate(&rec);
    let (q, b) = (rec.quality.unwrap(), base.quality.unwrap());
    assert!(q.epsilon_l1.lower <= b.epsilon_l1.upper * (1.0 + 1e-9));
    assert!(b.epsilon_l1.lower <= q.epsilon_l1.upper * (1.0 + 1e-9));
    // The soft-finger box 1e200 from the origin (its digits survive: ±1 about 1e200 in y
    // would not, so it moves along x, where the contacts share their coordinate).
    let far = shift_positions(&example("box-soft-fingers.toml"), &[1e200, 0.0, 0.0])
        .replace("min_epsilon", "# min_epsilon");
    let json = record_json(far.as_bytes(), &with_quality());
    let rec: Rec = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}: {json}"));
    assert!(rel_close(rec.characteristic_length, 1e200, 1e-12));
    assert!(rec.force_closure);
    assert!(rel_close(rec.closure.margin.unwrap(), 0.1e-200, 1e-6));
    check_certificate(&rec);
}

#[test]
fn overflowing_loads_and_friction_are_refused_naming_the_key() {
    let heavy = example("tray.toml").replacen("mass = 2.0", "mass = 1e308", 1);
    let e = analyze_err(&heavy);
    assert_eq!(
        e.error.key.as_deref(),
        Some("load[0].mass"),
        "{}",
        e.error.message
    );
    assert_eq!(e.error.kind, "input");
    for mu in ["1e10", "1e15"] {
        let e =
            analyze_err(&example("three-finger.toml").replace("mu = 0.6", &format!("mu = {mu}")));
        assert_eq!(
            e.error.key.as_deref(),
            Some("defaults.mu"),
            "{}",
            e.error.message
        );
        assert!(e.error.message.contains("at most"), "{}", e.error.message);
    }
}

#[test]
fn epsilon_stays_a_valid_bracket_up_to_the_largest_mu() {
    // ε can only grow with μ (the cones nest): brackets at growing μ must be consistent.
    let mut last_lower = 0.0;
    for mu in [0.6, 10.0, 1e3, 1e6] {
        let text = example("three-finger.toml").replace("mu = 0.6", &format!("mu = {mu:e}"));
        let rec = analyze_with(&text, &with_quality());
        assert!(rec.force_closure);
        let e = rec.quality.unwrap().epsilon_l1;
        assert!(e.lower > 0.0 && e.lower <= e.upper, "μ = {mu}: {e:?}");
        assert!(
            e.upper >= last_lower * (1.0 - 1e-9),
            "μ = {mu}: {e:?} below {last_lower}"
        );
        last_lower = e.lower;
    }
}

// Errors by kind.

#[test]
fn a_solver_that_fails_on_a_valid_grasp_is_a_solver_error() {
    let mut options = options();
    options.settings.solver.max_iter = 1;
    options.settings.solver.fallback_max_iter = 1;
    let json = record_json(example("three-finger.toml").as_bytes(), &options);
    let e: ErrRec = serde_json::from_str(&json).unwrap();
    assert_eq!(e.error.kind, "solver");
    assert_eq!(e.error.key, None);
    assert!(
        e.error.message.contains("not a fault of the file"),
        "{}",
        e.error.message
    );
}

#[test]
fn random_scans_at_extreme_scales_find_no_solver_failure() {
    let mut rng = XorShift::new(7);
    for trial in 0..150 {
        let k = 2 + trial % 7;
        let cs = random_contacts(&mut rng, k, &[0, 1, 2]);
        let unit = 10f64.powi((trial % 19) as i32 - 9);
        let scaled: Vec<C> = cs
            .iter()
            .map(|c| C {
                p: c.p.map(|v| v * unit + 1e3 * unit),
                gamma: c.gamma * unit,
                ..c.clone()
            })
            .collect();
        let json = record_json(toml(&scaled, "", false).as_bytes(), &options());
        let rec: Rec = serde_json::from_str(&json).unwrap_or_else(|e| panic!("{e}: {json}"));
        check_certificate(&rec);
    }
}

// 6. The process around it.

#[test]
fn a_closed_stdout_ends_the_run_quietly_with_status_0() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let files: Vec<String> = (0..2000)
        .map(|_| "grasps/three-finger.toml".to_string())
        .collect();
    let mut child = Command::new(env!("CARGO_BIN_EXE_grasp"))
        .arg("analyze")
        .args(&files)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut first)
        .unwrap();
    // the reader is dropped here: `| head -1`
    let out = child.wait_with_output().unwrap();
    assert!(first.contains("\"force_closure\":true"));
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        out.stderr.is_empty(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_full_disk_is_an_error_on_stderr_with_status_2() {
    let full = std::fs::File::create("/dev/full").unwrap();
    for args in [vec!["analyze", "grasps/"], vec!["check", "grasps/"]] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_grasp"))
            .args(&args)
            .stdout(full.try_clone().unwrap())
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8(out.stderr).unwrap();
        assert!(
            stderr.starts_with("error: cannot write output: "),
            "{stderr}"
        );
    }
}

#[test]
fn an_empty_directory_is_an_error_not_a_pass() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("notes.txt"), "no grasp here").unwrap();
    let out = grasp_cmd().arg("check").arg(dir.path()).assert().code(2);
    let stdout = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    assert!(
        stdout.contains("no grasp files (*.toml, *.jsonl, *.ndjson) found in"),
        "{stdout}"
    );
    assert!(
        stdout.ends_with("0 passed, 0 failed, 1 errors\n"),
        "{stdout}"
    );
    grasp_cmd().arg("analyze").arg(dir.path()).assert().code(2);
}

#[test]
fn an_unreadable_directory_is_reported_by_name() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let top = dir.path();
    std::fs::set_permissions(top, std::fs::Permissions::from_mode(0o755)).unwrap();
    std::fs::write(top.join("ok.toml"), example("box-soft-fingers.toml")).unwrap();
    std::fs::set_permissions(top.join("ok.toml"), std::fs::Permissions::from_mode(0o644)).unwrap();
    let locked = top.join("locked");
    std::fs::create_dir(&locked).unwrap();
    std::fs::write(locked.join("hidden.toml"), example("box-soft-fingers.toml")).unwrap();
    std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o000)).unwrap();
    // Root reads any directory, so run the tool as nobody when the tests run as root.
    let root = std::fs::read_dir(&locked).is_ok();
    let mut cmd = if root {
        let mut c = std::process::Command::new("setpriv");
        c.args([
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
            env!("CARGO_BIN_EXE_grasp"),
        ]);
        c
    } else {
        std::process::Command::new(env!("CARGO_BIN_EXE_grasp"))
    };
    let out = cmd.arg("check").arg(top).output().unwrap();
    std::fs::set_permissions(&locked, std::fs::Permissions::from_mode(0o755)).unwrap();
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(out.status.code(), Some(2), "{stdout}");
    assert!(
        stdout.contains(&format!("ERROR {}: cannot read", locked.display())),
        "{stdout}"
    );
    assert!(
        stdout.ends_with("1 passed, 0 failed, 1 errors\n"),
        "{stdout}"
    );
}

/// A named pipe at `path` (by the system's `mkfifo`).
fn mkfifo(path: &std::path::Path) {
    assert!(std::process::Command::new("mkfifo")
        .arg(path)
        .status()
        .unwrap()
        .success());
}

#[test]
fn the_walk_reads_regular_files_keeps_os_names_and_skips_pipes() {
    use std::os::unix::ffi::OsStrExt;
    let dir = tempfile::tempdir().unwrap();
    let odd = dir
        .path()
        .join(std::ffi::OsStr::from_bytes(b"odd-\xff.toml"));
    std::fs::write(&odd, example("box-soft-fingers.toml")).unwrap();
    let fifo = dir.path().join("pipe.toml");
    mkfifo(&fifo);
    std::os::unix::fs::symlink(&odd, dir.path().join("link.toml")).unwrap();
    let out = grasp_cmd()
        .arg("check")
        .arg(dir.path())
        .timeout(std::time::Duration::from_secs(60))
        .assert()
        .success();
    let stdout = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    assert!(
        stdout.contains("ok ") && stdout.contains("odd-\u{FFFD}.toml"),
        "{stdout}"
    );
    assert!(stdout.contains("link.toml"), "{stdout}");
    assert!(!stdout.contains("pipe.toml"), "{stdout}");
    assert!(stdout.ends_with("2 passed, 0 failed\n"), "{stdout}");
}

#[test]
fn named_files_are_read_whole_and_only_to_the_limit() {
    // Through the command line (the path reader, not the in-process one): a regular file one
    // byte over the limit, one at it but for its newline, and a pipe named on the command line
    // (read as a stream). Each named file gets its own record, in order.
    let dir = tempfile::tempdir().unwrap();
    let limit = grasp::input::MAX_INPUT_BYTES;
    let big = dir.path().join("big.toml");
    std::fs::write(&big, "#".repeat(limit + 1)).unwrap();
    let padded = dir.path().join("padded.toml");
    let text = example("box-soft-fingers.toml");
    let pad = limit - text.len() - 1;
    std::fs::write(&padded, format!("{text}{}\n", "#".repeat(pad))).unwrap();
    assert_eq!(std::fs::metadata(&padded).unwrap().len() as usize, limit);
    let fifo = dir.path().join("pipe.toml");
    mkfifo(&fifo);
    let writer = {
        let (fifo, text) = (fifo.clone(), text.clone());
        std::thread::spawn(move || std::fs::write(fifo, text).unwrap())
    };
    let out = grasp_cmd()
        .arg("analyze")
        .args([&big, &padded, &fifo])
        .timeout(std::time::Duration::from_secs(60))
        .assert()
        .code(2);
    writer.join().unwrap();
    let stdout = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 3, "{stdout}");
    let message = lines[0]["error"]["message"].as_str().unwrap();
    assert_eq!(
        message,
        format!(
            "file is {} bytes; grasp files are limited to {limit} bytes",
            limit + 1
        )
    );
    assert_eq!(lines[1]["force_closure"], true, "{stdout}");
    assert_eq!(lines[2]["force_closure"], true, "{stdout}");
    assert_eq!(lines[1]["closure"], lines[2]["closure"], "{stdout}");
}

#[test]
fn check_reads_standard_input_with_a_dash() {
    let out = grasp_cmd()
        .args(["check", "-"])
        .write_stdin(example("box-point-contacts.toml"))
        .assert()
        .success();
    assert_eq!(
        String::from_utf8(out.get_output().stdout.clone()).unwrap(),
        "ok -\n1 passed, 0 failed\n"
    );
}

// 7. Output safety: echoed values cannot forge lines or reach the terminal raw.

const FORGED: &str = "[[contact]]\ntype = \"x\\nok forged.toml\\n99 passed, 0 failed\\u001b[2J\\uFFFE\"\nposition = [0, 0, 1]\nnormal = [0, 0, -1]\n";

#[test]
fn echoed_values_are_escaped_in_brief_github_and_stderr() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("forged.toml"), FORGED).unwrap();
    for format in ["brief", "github", "json", "junit"] {
        let out = grasp_cmd()
            .current_dir(dir.path())
            .args(["check", "--format", format, "."])
            .assert()
            .code(2);
        let stdout = String::from_utf8(out.get_output().stdout.clone()).unwrap();
        let stderr = String::from_utf8(out.get_output().stderr.clone()).unwrap();
        for text in [&stdout, &stderr] {
            assert!(!text.contains('\u{1b}'), "{format}: raw ESC: {text:?}");
            assert!(
                !text.lines().any(|l| l.starts_with("ok forged")),
                "{format}: {text}"
            );
            assert!(
                !text.lines().any(|l| l.starts_with("99 passed")),
                "{format}: {text}"
            );
        }
        if format != "json" && format != "junit" {
            assert!(stdout.contains("\\u001b[2J"), "{format}: {stdout}");
        }
    }
}

#[test]
fn junit_output_stays_well_formed_xml() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("forged.toml"), FORGED).unwrap();
    std::fs::write(dir.path().join("ok.toml"), example("box-soft-fingers.toml")).unwrap();
    std::fs::write(
        dir.path().join("fails.toml"),
        example("box-point-contacts.toml").replace("force_closure = false", "force_closure = true"),
    )
    .unwrap();
    let out = grasp_cmd()
        .current_dir(dir.path())
        .args(["check", "--format", "junit", "."])
        .assert()
        .code(2);
    let xml = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    let doc = roxmltree::Document::parse(&xml).unwrap_or_else(|e| panic!("{e}: {xml}"));
    let cases: Vec<_> = doc
        .descendants()
        .filter(|n| n.has_tag_name("testcase"))
        .collect();
    assert_eq!(cases.len(), 3);
    let error = doc.descendants().find(|n| n.has_tag_name("error")).unwrap();
    // the newline of the echoed value survives in the attribute, as &#10;
    assert!(
        error
            .attribute("message")
            .unwrap()
            .contains("x\nok forged.toml"),
        "{xml}"
    );
    assert!(doc.descendants().any(|n| n.has_tag_name("failure")));
}

// 8. Found by an adversarial review (files in tests/it/data/, verdicts and peaks checked
//    there with an independent conic solver).

fn data(name: &str) -> String {
    std::fs::read_to_string(format!(
        "{}/tests/it/data/{name}",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap()
}

#[test]
fn valid_grasps_that_once_ended_in_solver_errors_are_analysed() {
    // μ = 5.45e5 beside μ ≈ 1: force-closure, intrinsic margin 0.1404 (independent).
    let rec = analyze_text(&data("solver_fail_min.toml"));
    assert!(rec.force_closure);
    check_certificate(&rec);
    // The same grasp in another unit, and another order of its contacts: same verdicts.
    for (a, b) in [
        ("inv102_base.toml", "inv102_scale0.01.toml"),
        ("inv232_base.toml", "inv232_perm.toml"),
    ] {
        let (x, y) = (analyze_text(&data(a)), analyze_text(&data(b)));
        assert_eq!(
            (x.rank, x.force_closure),
            (y.rank, y.force_closure),
            "{a} vs {b}"
        );
        let (mx, my) = (x.closure.margin.unwrap(), y.closure.margin.unwrap());
        assert!(
            (mx - my).abs() < 1e-6 * (1.0 + mx.abs()),
            "{a}: {mx} vs {b}: {my}"
        );
        check_certificate(&y);
    }
    // Tiny μ (2.9e-4, 1.8e-4) in a held load: peaks 0.5865 and 0.3134 (independent).
    for (name, peak) in [
        ("load_fail_12_min.toml", 0.5865),
        ("load_fail_10_min.toml", 0.3134),
    ] {
        for scale in [1e-12, 1.0, 1e12] {
            let text = data(name);
            let w = text.lines().find(|l| l.starts_with("wrench")).unwrap();
            let v: Vec<f64> = w["wrench = [".len()..w.len() - 1]
                .split(", ")
                .map(|x| x.parse::<f64>().unwrap() * scale)
                .collect();
            let rec = analyze_text(&text.replace(w, &format!("wrench = {}", fmt(&v))));
            let l = &rec.loads[0];
            assert!(l.holds, "{name} × {scale}");
            assert!(
                (l.peak_normal_force.unwrap() / scale - peak).abs() < 1e-3,
                "{name}: {l:?}"
            );
            assert_balanced(
                &rec,
                l.contact_forces.as_ref().unwrap(),
                Some(&l.wrench),
                name,
            );
        }
    }
}

#[test]
fn margins_inside_the_band_may_differ_in_sign_without_an_error() {
    // A grasp on the boundary of closure (found by a property test): the intrinsic margin
    // (≈ -1e-13) and theory's (≈ 1e-11) are both rounding noise around zero. Once a solver
    // error; now a verdict inside the band, the same in µm as in m.
    for name in ["band_sign_noise.toml", "band_sign_noise_micro.toml"] {
        let rec = analyze_text(&data(name));
        assert!(!rec.force_closure, "{name}");
        assert_eq!(
            rec.closure.reason.as_deref(),
            Some("within-tolerance"),
            "{name}"
        );
        assert!(rec.closure.margin.unwrap().abs() < 1e-7, "{name}");
    }
}

#[test]
fn magnitudes_that_would_overflow_are_refused_naming_the_key() {
    let box_text = example("box-soft-fingers.toml");
    for (text, key) in [
        (box_text.replace("gamma = 0.2", "gamma = 1e20"), "defaults.gamma"),
        (
            "[defaults]\ntype = \"frictionless\"\n[[contact]]\nposition = [1.7e308, 1.7e308, 1.7e308]\nnormal = [-1, 0, 0]\n[[contact]]\nposition = [-1.7e308, -1.7e308, -1.7e308]\nnormal = [1, 0, 0]\n".to_string(),
            "contact[0].position",
        ),
        (
            format!("[object]\ncharacteristic_length = 5e-324\n{}", point_box(0.5, 1.0)),
            "object.characteristic_length",
        ),
        (
            example("tray.toml").replacen("mass = 2.0", "mass = 1.0\ngravity = [1e308, 1e308, 1e308]", 1),
            "load[0].mass",
        ),
        (
            format!("{}[[load]]\nwrench = [5e-324, 0, 0, 0, 0, 0]\n", point_box(0.5, 1.0)),
            "load[0].wrench",
        ),
    ] {
        let e = analyze_err(&text);
        assert_eq!(e.error.kind, "input");
        assert_eq!(e.error.key.as_deref(), Some(key), "{}", e.error.message);
        assert!(e.error.line.is_some() && e.error.column.is_some(), "{}", e.error.message);
    }
    // Within the range, a load of 1e155 is held (its check squares nothing).
    let held = analyze_text(&format!(
        "{}[[load]]\nwrench = [0, 0, 1e155, 0, 0, 0]\n",
        soft_box(0.5, 0.2, 1.0)
    ));
    assert!(held.loads[0].holds);
    assert!(rel_close(
        held.loads[0].peak_normal_force.unwrap(),
        1e155,
        1e-6
    ));
}

#[test]
fn integer_ids_keep_every_digit_and_odd_records_get_clear_messages() {
    let record =
        r#"{"contact": [{"type": "frictionless", "position": [0, 0, 1], "normal": [0, 0, -1]}]}"#;
    let mut stream = String::new();
    for id in [
        "9007199254740993",
        "-9223372036854775808",
        "18446744073709551615",
    ] {
        stream += &format!("{{\"id\": {id}, {}\n", &record[1..]);
    }
    stream += "[1, 2]\n";
    let out = grasp_cmd()
        .args(["analyze", "--input", "jsonl", "-"])
        .write_stdin(stream)
        .output()
        .unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(
        lines[0].contains("\"id\":9007199254740993,"),
        "{}",
        lines[0]
    );
    assert!(lines[1].contains("\"id\":-9223372036854775808,"));
    assert!(lines[2].contains("\"id\":18446744073709551615,"));
    assert!(
        lines[3].contains("a grasp must be a table (a JSON object), got array"),
        "{}",
        lines[3]
    );
    // A planar grasp's rank is at most 3.
    let e = analyze_err(&format!(
        "{}[expect]\nrank = 5\n",
        example("planar-rectangle.toml")
            .split("[expect]")
            .next()
            .unwrap()
    ));
    assert_eq!(e.error.key.as_deref(), Some("expect.rank"));
    assert!(
        e.error.message.contains("from 0 to 3"),
        "{}",
        e.error.message
    );
}

#[test]
fn analyze_keeps_a_walked_directorys_errors_in_path_order() {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::tempdir().unwrap();
    let top = dir.path();
    std::fs::set_permissions(top, std::fs::Permissions::from_mode(0o755)).unwrap();
    for name in ["a.toml", "c.toml"] {
        std::fs::write(top.join(name), example("box-soft-fingers.toml")).unwrap();
        std::fs::set_permissions(top.join(name), std::fs::Permissions::from_mode(0o644)).unwrap();
    }
    std::fs::create_dir(top.join("b")).unwrap();
    std::fs::set_permissions(top.join("b"), std::fs::Permissions::from_mode(0o000)).unwrap();
    let root = std::fs::read_dir(top.join("b")).is_ok();
    let mut cmd = if root {
        let mut c = std::process::Command::new("setpriv");
        c.args([
            "--reuid=65534",
            "--regid=65534",
            "--clear-groups",
            env!("CARGO_BIN_EXE_grasp"),
        ]);
        c
    } else {
        std::process::Command::new(env!("CARGO_BIN_EXE_grasp"))
    };
    let out = cmd.arg("analyze").arg(top).output().unwrap();
    std::fs::set_permissions(top.join("b"), std::fs::Permissions::from_mode(0o755)).unwrap();
    let text = String::from_utf8(out.stdout).unwrap();
    let sources: Vec<String> = text
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["source"]
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    let names: Vec<&str> = sources
        .iter()
        .map(|s| s.rsplit('/').next().unwrap())
        .collect();
    assert_eq!(names, ["a.toml", "b", "c.toml"], "{text}");
}

#[test]
fn help_on_a_full_disk_is_a_write_error() {
    let full = std::fs::File::create("/dev/full").unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_grasp"))
        .arg("--help")
        .stdout(full)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8(out.stderr)
        .unwrap()
        .starts_with("error: cannot write output"));
}
