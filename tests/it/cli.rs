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

#[test]
fn the_help_example_is_true() {
    // The example in --help claims rank 6, force-closure and margin 0.1 for that pinch.
    let text = "[defaults]\ntype = \"soft-finger\"\nmu = 0.5\ngamma = 0.2\n[[contact]]\nposition = [0.0, -1.0, 0.0]\nnormal = [0.0, 1.0, 0.0]\n[[contact]]\nposition = [0.0, 1.0, 0.0]\nnormal = [0.0, -1.0, 0.0]\n";
    let out = grasp()
        .args(["analyze", "-"])
        .write_stdin(text)
        .assert()
        .success();
    let rec: Rec = serde_json::from_str(&lines(&out.get_output().stdout)[0]).unwrap();
    assert_eq!(rec.rank, 6);
    assert!(rec.force_closure);
    assert!((rec.closure.margin.unwrap() - 0.1).abs() < 1e-6);
}
