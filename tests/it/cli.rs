//! The `grasp` command: exit statuses, JSON Lines, stdin, and help.

use crate::common::{grasp_cmd as grasp, ErrRec, Rec};

fn lines(out: &[u8]) -> Vec<String> {
    String::from_utf8(out.to_vec())
        .unwrap()
        .lines()
        .map(String::from)
        .collect()
}

const BOX: &str = "grasps/box-soft-fingers.toml";
const PINCH: &str = "grasps/box-point-contacts.toml";

#[test]
fn analyze_prints_one_json_line_per_file_in_order() {
    let out = grasp()
        .args(["analyze", PINCH, BOX, PINCH])
        .assert()
        .success();
    let out = out.get_output();
    let l = lines(&out.stdout);
    assert_eq!(l.len(), 3);
    let recs: Vec<Rec> = l.iter().map(|x| serde_json::from_str(x).unwrap()).collect();
    assert_eq!(recs[0].source, PINCH);
    assert_eq!(recs[1].source, BOX);
    assert!(recs[1].force_closure && !recs[0].force_closure);
    assert_eq!(recs[1].schema_version, 2);
    assert!(out.stderr.is_empty(), "nothing on stderr for good files");
}

#[test]
fn a_bad_file_is_reported_and_the_batch_goes_on() {
    let out = grasp()
        .args([
            "analyze",
            "tests/conformance/bad/negative-mu.toml",
            BOX,
            "no/such/file.toml",
        ])
        .assert()
        .code(2);
    let out = out.get_output();
    let l = lines(&out.stdout);
    assert_eq!(l.len(), 3);
    let e: ErrRec = serde_json::from_str(&l[0]).unwrap();
    assert_eq!(e.source, "tests/conformance/bad/negative-mu.toml");
    assert_eq!(e.error.key.as_deref(), Some("contact[0].mu"));
    assert_eq!((e.error.line, e.error.column), (Some(5), Some(6)));
    let ok: Rec = serde_json::from_str(&l[1]).unwrap();
    assert!(ok.force_closure);
    let missing: ErrRec = serde_json::from_str(&l[2]).unwrap();
    assert!(missing.error.message.contains("cannot read"));
    let stderr = String::from_utf8(out.stderr.clone()).unwrap();
    assert!(
        stderr.contains("error: tests/conformance/bad/negative-mu.toml:5:6: contact[0].mu must be > 0, got -0.5"),
        "{stderr}"
    );
}

#[test]
fn stdin_is_read_with_a_dash() {
    let text = std::fs::read_to_string(BOX).unwrap();
    let out = grasp()
        .args(["analyze", "-"])
        .write_stdin(text)
        .assert()
        .success();
    let l = lines(&out.get_output().stdout);
    let rec: Rec = serde_json::from_str(&l[0]).unwrap();
    assert_eq!(rec.source, "-");
    assert!(rec.force_closure);
}

#[test]
fn pretty_indents_but_stays_json() {
    let out = grasp()
        .args(["analyze", "--pretty", BOX])
        .assert()
        .success();
    let text = String::from_utf8(out.get_output().stdout.clone()).unwrap();
    assert!(text.lines().count() > 10);
    let rec: Rec = serde_json::from_str(&text).unwrap();
    assert_eq!(rec.rank, 6);
}

#[test]
fn every_example_analyses() {
    let files: Vec<String> = std::fs::read_dir("grasps")
        .unwrap()
        .map(|e| e.unwrap().path().display().to_string())
        .filter(|p| p.ends_with(".toml"))
        .collect();
    assert!(files.len() >= 6);
    let out = grasp().arg("analyze").args(&files).assert().success();
    assert_eq!(lines(&out.get_output().stdout).len(), files.len());
}

#[test]
fn usage_errors_exit_2() {
    grasp().assert().code(2);
    grasp().arg("analyze").assert().code(2);
    grasp()
        .args(["analyze", "--no-such-flag", BOX])
        .assert()
        .code(2);
    grasp()
        .args(["analyze", "-", "-"])
        .write_stdin("")
        .assert()
        .code(2);
}

#[test]
fn help_shows_a_worked_example_and_version_works() {
    for args in [vec!["--help"], vec!["analyze", "--help"]] {
        let out = grasp().args(&args).assert().success();
        let text = String::from_utf8(out.get_output().stdout.clone()).unwrap();
        assert!(
            text.contains("Example") && text.contains("grasp analyze"),
            "{text}"
        );
    }
    let out = grasp().arg("--version").assert().success();
    assert!(String::from_utf8(out.get_output().stdout.clone())
        .unwrap()
        .starts_with("grasp "));
}

/// `$ command` then what it printed, shown in `--help` or the README, is what the tool prints
/// now, to the last digit (a solver change moves the margins' last digits). Numbers as f64:
/// jq prints 0.0 as 0.
fn shown_output_after(text: &str, command: &str) -> serde_json::Value {
    let mut lines = text.lines().skip_while(|l| l.trim() != command);
    assert!(lines.next().is_some(), "`{command}` is shown");
    as_f64(serde_json::from_str(lines.next().expect("its output follows").trim()).unwrap())
}

/// The first report line of `grasp ARGS` given `stdin`, as JSON.
fn first_report(args: &[&str], stdin: &str) -> serde_json::Value {
    let out = grasp().args(args).write_stdin(stdin).assert().success();
    serde_json::from_str(&lines(&out.get_output().stdout)[0]).unwrap()
}

fn as_f64(v: serde_json::Value) -> serde_json::Value {
    use serde_json::Value;
    match v {
        Value::Number(n) => serde_json::json!(n.as_f64().unwrap()),
        Value::Array(a) => Value::Array(a.into_iter().map(as_f64).collect()),
        Value::Object(o) => Value::Object(o.into_iter().map(|(k, v)| (k, as_f64(v))).collect()),
        other => other,
    }
}

#[test]
fn the_help_example_is_true() {
    let help = grasp().arg("--help").assert().success();
    let help = String::from_utf8(help.get_output().stdout.clone()).unwrap();
    // The file shown by `$ cat pinch.toml`, up to the blank line.
    let file: String = help
        .lines()
        .skip_while(|l| l.trim() != "$ cat pinch.toml")
        .skip(1)
        .take_while(|l| !l.trim().is_empty())
        .map(|l| format!("{}\n", l.trim()))
        .collect();
    assert!(file.contains("[[contact]]"), "{help}");
    let rec = first_report(&["analyze", "-"], &file);
    let now = as_f64(serde_json::json!({
        "rank": rec["rank"],
        "force_closure": rec["force_closure"],
        "margin": rec["closure"]["margin"],
    }));
    let shown = shown_output_after(
        &help,
        "$ grasp analyze pinch.toml | jq -c '{rank, force_closure, margin: .closure.margin}'",
    );
    assert_eq!(shown, now, "the --help example (src/main.rs) is stale");
    // And what it claims: rank 6, force closure, margin γ/(2L) = 0.1 (theory §4, L = 1).
    assert_eq!(now["rank"], 6.0);
    assert_eq!(now["force_closure"], true);
    assert!((now["margin"].as_f64().unwrap() - 0.1).abs() < 1e-6);
}

#[test]
fn the_readme_first_example_is_true() {
    let readme = std::fs::read_to_string("README.md").unwrap();
    let rec = first_report(&["analyze", "grasps/box-point-contacts.toml"], "");
    let now = as_f64(serde_json::json!({
        "rank": rec["rank"],
        "force_closure": rec["force_closure"],
        "closure": rec["closure"],
    }));
    let shown = shown_output_after(
        &readme,
        "$ grasp analyze grasps/box-point-contacts.toml | jq -c '{rank, force_closure, closure}'",
    );
    assert_eq!(
        shown, now,
        "the README's first example (\"A first look\") is stale"
    );
}
