//! Scripting at scale: JSON Lines in, directories and stdin, JSON Schemas, completions and
//! the man page, and the CI polish of `grasp check`.

use crate::common::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Every example and conformance grasp file, sorted.
fn corpus() -> Vec<PathBuf> {
    let mut files = Vec::new();
    for dir in ["grasps", "tests/conformance/grasps"] {
        for e in std::fs::read_dir(root().join(dir)).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "toml") {
                files.push(p);
            }
        }
    }
    files.sort();
    files
}

/// A TOML grasp file as the JSON object a JSON Lines record holds.
fn as_json(path: &Path) -> serde_json::Value {
    toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn lines(out: &[u8]) -> Vec<serde_json::Value> {
    String::from_utf8(out.to_vec())
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect()
}

fn run(args: &[&str], stdin: &str) -> std::process::Output {
    grasp_cmd()
        .current_dir(root())
        .args(args)
        .write_stdin(stdin.to_string())
        .output()
        .unwrap()
}

#[test]
fn the_whole_corpus_as_one_stream_gives_the_files_verdicts() {
    let files = corpus();
    let mut stream = String::new();
    for (i, f) in files.iter().enumerate() {
        let mut v = as_json(f);
        v["id"] = serde_json::json!(i);
        // On stdin a mesh path is relative to the working directory: make it absolute.
        if let Some(mesh) = v["object"]["shape"]["mesh"].as_str() {
            let file = f.parent().unwrap().join(mesh);
            v["object"]["shape"]["mesh"] = serde_json::json!(file.display().to_string());
        }
        stream += &format!("{v}\n");
    }
    let from_stream = lines(&run(&["analyze", "--input", "jsonl", "-"], &stream).stdout);
    let args: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
    let from_files = lines(
        &grasp_cmd()
            .arg("analyze")
            .args(&args)
            .output()
            .unwrap()
            .stdout,
    );
    assert_eq!(from_stream.len(), files.len());
    for (i, (s, f)) in from_stream.iter().zip(&from_files).enumerate() {
        assert_eq!(s["id"], serde_json::json!(i));
        assert_eq!(s["source"], format!("-:{}", i + 1));
        for key in [
            "rank",
            "force_closure",
            "singular_values",
            "grasp_map",
            "loads",
        ] {
            assert_eq!(s[key], f[key], "{}: {key}", args[i]);
        }
        assert_eq!(s["closure"], f["closure"], "{}", args[i]);
    }
}

#[test]
fn a_bad_line_in_the_middle_is_an_error_record_and_the_stream_goes_on() {
    let good = as_json(&root().join("grasps/box-soft-fingers.toml"));
    let mut bad = good.clone();
    bad["id"] = serde_json::json!("the-bad-one");
    bad["contact"][1]["mu"] = serde_json::json!(-0.5);
    let mut first = good.clone();
    first["id"] = serde_json::json!(7);
    // CRLF line ends, blank and whitespace-only lines, a line that is not JSON
    let stream = format!("{first}\r\n\r\n{bad}\r\n   \n{{\"contact\": [}}\n{good}\n");
    let out = run(&["analyze", "--input", "jsonl", "-"], &stream);
    assert_eq!(out.status.code(), Some(2));
    let recs = lines(&out.stdout);
    assert_eq!(recs.len(), 4);
    assert_eq!(recs[0]["id"], 7);
    assert_eq!(recs[0]["source"], "-:1");
    assert_eq!(recs[0]["force_closure"], true);
    let e: ErrRec = serde_json::from_value(recs[1].clone()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(recs[1]["id"], "the-bad-one");
    assert_eq!(e.source, "-:3");
    assert_eq!(e.error.line, Some(3));
    assert_eq!(e.error.key.as_deref(), Some("contact[1].mu"));
    assert_eq!(e.error.kind, "input");
    // The same check and message as the TOML reader gives for the same value.
    let toml_err = analyze_err(
        &std::fs::read_to_string(root().join("grasps/box-soft-fingers.toml"))
            .unwrap()
            .replace(
                "[[contact]]\nname = \"right\"",
                "[[contact]]\nname = \"right\"\nmu = -0.5",
            ),
    );
    assert_eq!(e.error.message, toml_err.error.message);
    assert_eq!(recs[2]["source"], "-:5");
    assert!(recs[2]["error"]["message"]
        .as_str()
        .unwrap()
        .starts_with("invalid JSON"));
    assert_eq!(recs[2]["error"]["line"], 5);
    assert_eq!(recs[3]["source"], "-:6");
    assert!(recs[3].get("id").is_none());
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("error: -:3: contact[1].mu must be > 0, got -0.5"),
        "{stderr}"
    );
}

#[test]
fn a_stream_with_no_grasp_is_an_error_for_analyze_and_check() {
    // Empty, or blank lines only: like a directory with no grasp files, a CI gate that
    // checked nothing must not pass.
    for stream in ["", "\n  \r\n\n"] {
        let out = run(&["analyze", "--input", "jsonl", "-"], stream);
        assert_eq!(out.status.code(), Some(2), "{stream:?}");
        let recs = lines(&out.stdout);
        assert_eq!(recs.len(), 1, "{stream:?}");
        assert_eq!(recs[0]["source"], "-");
        assert_eq!(recs[0]["error"]["kind"], "input");
        assert!(recs[0]["error"]["message"]
            .as_str()
            .unwrap()
            .starts_with("holds no grasp"));
        let out = run(&["check", "--input", "jsonl", "-"], stream);
        assert_eq!(out.status.code(), Some(2), "{stream:?}");
        let text = String::from_utf8(out.stdout).unwrap();
        assert!(text.contains("ERROR -: holds no grasp"), "{text}");
    }
    // One record and blank lines: the record alone, no error.
    let good = as_json(&root().join("grasps/box-soft-fingers.toml"));
    let out = run(
        &["check", "--input", "jsonl", "-"],
        &format!("\n{good}\n\n"),
    );
    assert_eq!(out.status.code(), Some(0));
}

#[test]
fn ids_are_strings_or_integers_and_json_refuses_what_toml_refuses() {
    let good = as_json(&root().join("grasps/planar-rectangle.toml"));
    let with = |id: serde_json::Value| {
        let mut v = good.clone();
        v["id"] = id;
        format!("{v}\n")
    };
    let cases = [
        (
            with(serde_json::json!(1.5)),
            "id",
            "must be a string or an integer",
        ),
        (
            with(serde_json::json!([1])),
            "id",
            "must be a string or an integer",
        ),
        (
            format!(
                "{}\n",
                good.to_string()
                    .replace("\"mu\":0.3", "\"mu\":0.3,\"friction\":1")
            ),
            "defaults.friction",
            "did you mean `mu`?",
        ),
    ];
    for (line, key, words) in cases {
        let recs = lines(&run(&["analyze", "--input", "jsonl", "-"], &line).stdout);
        assert_eq!(recs[0]["error"]["key"], key, "{line}");
        assert!(
            recs[0]["error"]["message"]
                .as_str()
                .unwrap()
                .contains(words),
            "{}",
            recs[0]
        );
    }
    let dup = r#"{"contact": [], "contact": []}"#;
    let recs = lines(&run(&["analyze", "--input", "jsonl", "-"], dup).stdout);
    assert!(recs[0]["error"]["message"]
        .as_str()
        .unwrap()
        .contains("duplicate key `contact`"));
    // A TOML file has no `id`: it is an unknown key there.
    let e = analyze_err(&format!("id = 3\n{}", point_box(0.5, 1.0)));
    assert_eq!(e.error.key.as_deref(), Some("id"));
}

#[test]
fn jsonl_files_by_name_in_analyze_and_check() {
    let dir = tempfile::tempdir().unwrap();
    let good = as_json(&root().join("grasps/box-point-contacts.toml"));
    let mut failing = good.clone();
    failing["expect"]["force_closure"] = serde_json::json!(true);
    std::fs::write(
        dir.path().join("batch.ndjson"),
        format!("{good}\n{failing}\n"),
    )
    .unwrap();
    std::fs::write(
        dir.path().join("single.toml"),
        std::fs::read_to_string(root().join("grasps/box-point-contacts.toml")).unwrap(),
    )
    .unwrap();
    let out = grasp_cmd()
        .current_dir(dir.path())
        .args(["check", "."])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let text = String::from_utf8(out.stdout).unwrap();
    let l: Vec<&str> = text.lines().collect();
    assert_eq!(l[0], "ok ./batch.ndjson:1");
    assert!(
        l[1].starts_with("FAIL ./batch.ndjson:2: expected force_closure = true"),
        "{text}"
    );
    assert_eq!(l[2], "ok ./single.toml");
    assert_eq!(l[3], "2 passed, 1 failed");
    // analyze walks the directory too, and gives the same output whatever --jobs is
    let a = |jobs: &str| {
        grasp_cmd()
            .current_dir(dir.path())
            .args(["analyze", "--jobs", jobs, "."])
            .output()
            .unwrap()
    };
    let (one, two) = (a("1"), a("2"));
    assert_eq!(one.status.code(), Some(0));
    assert_eq!(one.stdout, two.stdout);
    let recs = lines(&one.stdout);
    assert_eq!(recs.len(), 3);
    assert_eq!(recs[1]["source"], "./batch.ndjson:2");
}

/// Peak resident memory of a child process, sampled while it runs (kB).
fn watch_memory(pid: u32, stop: std::sync::Arc<std::sync::atomic::AtomicBool>) -> u64 {
    let mut peak = 0;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        if let Ok(status) = std::fs::read_to_string(format!("/proc/{pid}/status")) {
            for l in status.lines() {
                if let Some(kb) = l.strip_prefix("VmRSS:") {
                    let kb: u64 = kb
                        .trim()
                        .trim_end_matches(" kB")
                        .trim()
                        .parse()
                        .unwrap_or(0);
                    peak = peak.max(kb);
                }
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    peak
}

#[test]
fn a_100000_line_stream_is_analysed_in_bounded_memory() {
    let record = as_json(&root().join("grasps/box-point-contacts.toml")).to_string();
    let n = 100_000;
    let mut child = Command::new(env!("CARGO_BIN_EXE_grasp"))
        .args(["analyze", "--input", "jsonl", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let watcher = {
        let (pid, stop) = (child.id(), stop.clone());
        std::thread::spawn(move || watch_memory(pid, stop))
    };
    let mut stdin = child.stdin.take().unwrap();
    let writer = std::thread::spawn(move || {
        let mut w = std::io::BufWriter::new(&mut stdin);
        for i in 0..n {
            writeln!(w, "{{\"id\": {i}, {}", &record[1..]).unwrap();
        }
    });
    let mut count = 0usize;
    let mut last = String::new();
    use std::io::BufRead;
    for line in std::io::BufReader::new(child.stdout.take().unwrap()).lines() {
        last = line.unwrap();
        count += 1;
    }
    writer.join().unwrap();
    assert!(child.wait().unwrap().success());
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let peak_kb = watcher.join().unwrap();
    assert_eq!(count, n);
    assert!(last.contains(&format!("\"id\":{}", n - 1)), "{last}");
    // All 100,000 reports (about 1.1 kB each) would take over 100 MB; a chunk at a time
    // stays far below that.
    eprintln!("100,000-line stream: peak RSS {peak_kb} kB");
    assert!(peak_kb > 0 && peak_kb < 60_000, "peak RSS {peak_kb} kB");
}

fn validator(schema: &str) -> jsonschema::Validator {
    let schema: serde_json::Value = serde_json::from_str(schema).unwrap();
    jsonschema::draft202012::new(&schema).unwrap()
}

fn assert_valid(v: &jsonschema::Validator, value: &serde_json::Value, what: &str) {
    let errors: Vec<String> = v.iter_errors(value).map(|e| e.to_string()).collect();
    assert!(errors.is_empty(), "{what}: {errors:?}\n{value}");
}

#[test]
fn every_grasp_file_matches_the_input_schema_and_bad_keys_do_not() {
    let out = run(&["schema", "input"], "");
    let v = validator(std::str::from_utf8(&out.stdout).unwrap());
    for f in corpus() {
        assert_valid(&v, &as_json(&f), &f.display().to_string());
    }
    for bad in ["unknown-key.toml", "negative-mu.toml", "soft-in-plane.toml"] {
        let value = as_json(&root().join("tests/conformance/bad").join(bad));
        assert!(!v.is_valid(&value), "{bad} should not match");
    }
}

#[test]
fn every_report_and_error_record_matches_the_report_schema() {
    let out = run(&["schema", "report"], "");
    let v = validator(std::str::from_utf8(&out.stdout).unwrap());
    let mut args = vec![
        "analyze",
        "--quality",
        "--friction-cone-edges",
        "6",
        "--friction",
        "--samples",
        "40",
    ];
    let files: Vec<String> = corpus().iter().map(|f| f.display().to_string()).collect();
    args.extend(files.iter().map(String::as_str));
    args.extend([
        "tests/conformance/bad/negative-mu.toml",
        "tests/conformance/bad/syntax-error.toml",
        "no/such/file.toml",
        "-",
    ]);
    // (stdin: a grasp with an [uncertainty] table, for the robust object)
    let noisy = std::fs::read_to_string(root().join("grasps/three-finger.toml"))
        .unwrap()
        .replace(
            "[expect]",
            "[uncertainty]\nnormal = 0.3\nmu = 0.1\n\n[expect]",
        );
    let recs = lines(&run(&args, &noisy).stdout);
    assert_eq!(recs.len(), files.len() + 4);
    assert!(recs.last().unwrap()["robust"].is_object());
    assert!(recs[0]["friction"].is_object());
    for r in &recs {
        assert_valid(&v, r, r["source"].as_str().unwrap());
    }
    // check's JSON records, and JSON Lines records with ids
    let json = run(&["check", "--format", "json", "grasps"], "");
    for r in lines(&json.stdout) {
        assert_valid(&v, &r, "check record");
    }
    let mut record = as_json(&root().join("grasps/tray.toml"));
    record["id"] = serde_json::json!("tray-1");
    for r in lines(
        &run(
            &["analyze", "--input", "jsonl", "-"],
            &format!("{record}\n{{}}\n"),
        )
        .stdout,
    ) {
        assert_valid(&v, &r, "JSON Lines record");
    }
}

#[test]
fn completions_parse_and_the_man_page_renders() {
    let bash = run(&["completions", "bash"], "");
    assert!(bash.status.success());
    let dir = tempfile::tempdir().unwrap();
    let script = dir.path().join("grasp.bash");
    std::fs::write(&script, &bash.stdout).unwrap();
    let syntax = Command::new("bash")
        .arg("-n")
        .arg(&script)
        .status()
        .unwrap();
    assert!(syntax.success(), "bash -n refused the completion script");
    assert!(String::from_utf8_lossy(&bash.stdout).contains("analyze"));
    for shell in ["zsh", "fish", "elvish", "powershell"] {
        let out = run(&["completions", shell], "");
        assert!(out.status.success() && out.stdout.len() > 100, "{shell}");
    }
    let man = String::from_utf8(run(&["man"], "").stdout).unwrap();
    assert!(
        man.starts_with(".ie") || man.contains(".TH grasp 1"),
        "{man}"
    );
    assert!(man.contains("analyze") && man.contains("check"));
}

#[test]
fn quiet_colour_and_the_github_job_summary() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("ok.toml"), soft_box(0.5, 0.2, 1.0)).unwrap();
    std::fs::write(
        dir.path().join("fails.toml"),
        point_box(0.5, 1.0) + "[expect]\nforce_closure = true\n",
    )
    .unwrap();
    let check = |args: &[&str], env: &[(&str, &str)]| {
        let mut c = grasp_cmd();
        c.current_dir(dir.path()).arg("check").args(args).arg(".");
        for (k, v) in env {
            c.env(k, v);
        }
        String::from_utf8(c.output().unwrap().stdout).unwrap()
    };
    let quiet = check(&["--quiet"], &[]);
    assert!(!quiet.contains("ok ./ok.toml"), "{quiet}");
    assert!(quiet.contains("FAIL ./fails.toml") && quiet.ends_with("1 passed, 1 failed\n"));
    let plain = check(&[], &[]);
    assert!(!plain.contains('\u{1b}'), "not a terminal: no colour");
    let coloured = check(&["--color", "always"], &[]);
    assert!(
        coloured.contains("\u{1b}[32mok\u{1b}[0m ./ok.toml"),
        "{coloured:?}"
    );
    let never = check(&["--color", "never"], &[("NO_COLOR", "1")]);
    assert!(!never.contains('\u{1b}'));
    let summary = dir.path().join("summary.md");
    let gh = check(
        &["--format", "github"],
        &[("GITHUB_STEP_SUMMARY", summary.to_str().unwrap())],
    );
    assert!(
        gh.contains("::notice title=grasp check::1 passed, 1 failed"),
        "{gh}"
    );
    let md = std::fs::read_to_string(&summary).unwrap();
    assert!(
        md.starts_with("### grasp check: 1 passed, 1 failed"),
        "{md}"
    );
    assert!(
        md.contains("| ./fails.toml | 10 | expected force_closure = true"),
        "{md}"
    );
}

#[test]
fn analyze_help_states_exit_statuses_and_points_at_the_format() {
    let help = String::from_utf8(run(&["analyze", "--help"], "").stdout).unwrap();
    assert!(help.contains("Exit status: 0"), "{help}");
    assert!(help.contains("The grasp file format"), "{help}");
    assert!(help.contains("--input"), "{help}");
}

#[test]
fn check_json_keeps_analyze_field_order() {
    let analyze = run(&["analyze", "grasps/tray.toml"], "");
    let check = run(&["check", "--format", "json", "grasps/tray.toml"], "");
    let (a, c) = (
        String::from_utf8(analyze.stdout).unwrap(),
        String::from_utf8(check.stdout).unwrap(),
    );
    let body = a.trim_end().strip_suffix('}').unwrap();
    assert!(c.starts_with(body), "{a}\n{c}");
    assert!(
        c[body.len()..].starts_with(",\"expect\":{\"passed\":true"),
        "{c}"
    );
}

#[test]
fn the_readme_pipeline_script_streams_and_reads_back_by_id() {
    let out = Command::new("python3")
        .args(["docs/stream.py", "300", env!("CARGO_BIN_EXE_grasp")])
        .current_dir(root())
        .output()
        .expect("python3 runs the README's pipeline script");
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.starts_with("300 grasps, "), "{text}");
}

/// A run of one grasp writes its record by a path of its own (straight into the output):
/// each file alone gives byte for byte the line it gives among others, with the same stderr
/// line for an error record and the same exit status, indented or not.
#[test]
fn one_grasp_alone_is_written_as_in_a_batch() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        "[[contact]]\nposition = [1, 0, 0]\nnormal = [-1, 0, 0]\n",
    )
    .unwrap();
    let big = dir.path().join("big.toml");
    // More than 48 columns: the SVD by faer.
    let contacts: String = (0..40)
        .map(|i| {
            let a = i as f64 * 2.399_963;
            let z = 1.0 - (i as f64 + 0.5) / 20.0;
            let r = (1.0 - z * z).sqrt();
            let (x, y) = (r * a.cos(), r * a.sin());
            format!(
                "[[contact]]\nposition = [{x}, {y}, {z}]\nnormal = [{}, {}, {}]\n",
                -x, -y, -z
            )
        })
        .collect();
    std::fs::write(
        &big,
        format!(
            "name = \"sphere\"\n[defaults]\ntype = \"point-with-friction\"\nmu = 0.5\n{contacts}\
             [[load]]\nmass = 2.0\n"
        ),
    )
    .unwrap();
    let files = [root().join("grasps/bottle.toml"), big, bad];
    let paths: Vec<&str> = files.iter().map(|p| p.to_str().unwrap()).collect();
    // (Alone, a map that large has its report's head written on a thread of its own, then
    // joined to the rest: the same bytes as the record written whole.)
    for (pretty, friction) in [(false, false), (true, false), (false, true), (true, true)] {
        let mut flags = vec!["analyze"];
        if pretty {
            flags.push("--pretty");
        }
        if friction {
            flags.push("--friction");
        }
        let together = grasp_cmd().args(&flags).args(&paths).output().unwrap();
        let batch = String::from_utf8(together.stdout).unwrap();
        let mut records = Vec::new();
        let mut errors = Vec::new();
        let mut worst = 0;
        for path in &paths {
            let alone = grasp_cmd().args(&flags).arg(path).output().unwrap();
            worst = worst.max(alone.status.code().unwrap());
            records.push(String::from_utf8(alone.stdout).unwrap());
            errors.push(String::from_utf8(alone.stderr).unwrap());
        }
        assert_eq!(batch, records.concat(), "pretty: {pretty}");
        assert_eq!(String::from_utf8(together.stderr).unwrap(), errors.concat());
        assert_eq!(together.status.code().unwrap(), worst);
        // (The bad file is an error record with its line on stderr, exit status 2.)
        assert!(records[2].contains("\"error\"") && errors[2].contains("bad.toml"));
        assert_eq!(worst, 2);
    }
}
