//! `grasp check`: every format, exit statuses, directories, ordering.

use crate::common::{grasp_cmd as grasp, point_box, soft_box};
use assert_cmd::Command;
use std::fs;
use std::path::Path;

fn closed() -> String {
    soft_box(0.5, 0.2, 1.0)
}

fn pinch() -> String {
    point_box(0.5, 1.0)
}

/// A tree: a/ok.toml (closed, no [expect]), a/b/pinch.toml (not closed, expects closure),
/// a/b/c/open.toml (expects what it is), a/notes.txt (skipped), a/bad.toml (bad key).
fn tree(dir: &Path) {
    fs::create_dir_all(dir.join("a/b/c")).unwrap();
    fs::write(dir.join("a/ok.toml"), closed()).unwrap();
    fs::write(
        dir.join("a/b/pinch.toml"),
        pinch() + "[expect]\nforce_closure = true\n",
    )
    .unwrap();
    fs::write(
        dir.join("a/b/c/open.toml"),
        pinch() + "[expect]\nforce_closure = false\nrank = 5\nmin_margin = 0.2\n",
    )
    .unwrap();
    fs::write(dir.join("a/notes.txt"), "not a grasp").unwrap();
    fs::write(
        dir.join("a/bad.toml"),
        closed().replace("mu = 5e-1", "friction = 5e-1"),
    )
    .unwrap();
}

fn stdout(cmd: &mut Command, code: i32) -> String {
    let out = cmd.assert().code(code);
    String::from_utf8(out.get_output().stdout.clone()).unwrap()
}

/// `grasp check --format FORMAT PATH` run in `dir`, its stdout (exit status `code`).
fn check_format(dir: &Path, format: &str, path: &str, code: i32) -> String {
    stdout(
        grasp()
            .current_dir(dir)
            .args(["check", "--format", format, path]),
        code,
    )
}

#[test]
fn brief_format_and_exit_status() {
    let t = tempfile::tempdir().unwrap();
    tree(t.path());
    let a = t.path().join("a");
    let text = stdout(grasp().current_dir(t.path()).args(["check", "a"]), 2);
    let lines: Vec<&str> = text.lines().collect();
    // sorted path order, notes.txt skipped
    assert_eq!(lines.len(), 5, "{text}");
    assert!(lines[0].starts_with("ok a/b/c/open.toml"), "{text}");
    assert!(lines[1].starts_with("FAIL a/b/pinch.toml: expected force_closure = true, got false (rank 5 < 6; unresisted wrench [0, 0, 0, 0, "), "{text}");
    assert!(
        lines[2].starts_with("ERROR a/bad.toml:3:1: defaults.friction is not a known key"),
        "{text}"
    );
    assert_eq!(lines[3], "ok a/ok.toml");
    assert_eq!(lines[4], "2 passed, 1 failed, 1 errors");
    // without the bad file: failures only → 1
    fs::remove_file(a.join("bad.toml")).unwrap();
    let text = stdout(grasp().current_dir(t.path()).args(["check", "a"]), 1);
    assert_eq!(text.lines().last().unwrap(), "2 passed, 1 failed");
    // all passing → 0
    fs::remove_file(a.join("b/pinch.toml")).unwrap();
    let text = stdout(grasp().current_dir(t.path()).args(["check", "a"]), 0);
    assert_eq!(text.lines().last().unwrap(), "2 passed, 0 failed");
}

#[test]
fn runs_are_deterministic_whatever_the_parallelism() {
    let t = tempfile::tempdir().unwrap();
    tree(t.path());
    for i in 0..40 {
        fs::write(t.path().join(format!("a/b/extra-{i:02}.toml")), closed()).unwrap();
    }
    let one = stdout(
        grasp()
            .current_dir(t.path())
            .args(["check", "--format", "json", "--jobs", "1", "a"]),
        2,
    );
    let two = stdout(
        grasp()
            .current_dir(t.path())
            .args(["check", "--format", "json", "--jobs", "2", "a"]),
        2,
    );
    let again = check_format(t.path(), "json", "a", 2);
    assert_eq!(one, two);
    assert_eq!(one, again);
}

#[test]
fn json_format_adds_expect() {
    let t = tempfile::tempdir().unwrap();
    tree(t.path());
    let text = check_format(t.path(), "json", "a", 2);
    let recs: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(recs.len(), 4);
    assert_eq!(recs[0]["source"], "a/b/c/open.toml");
    assert_eq!(recs[0]["expect"]["passed"], true);
    assert_eq!(recs[0]["expect"]["checked"]["rank"], 5);
    assert_eq!(recs[1]["expect"]["passed"], false);
    assert!(recs[1]["expect"]["failures"][0]
        .as_str()
        .unwrap()
        .starts_with("expected force_closure = true"));
    assert_eq!(recs[2]["error"]["key"], "defaults.friction");
    // no [expect]: force closure is what is checked
    assert_eq!(recs[3]["expect"]["checked"]["force_closure"], true);
    assert_eq!(recs[3]["rank"], 6);
}

#[test]
fn junit_format() {
    let t = tempfile::tempdir().unwrap();
    tree(t.path());
    let text = check_format(t.path(), "junit", "a", 2);
    assert!(text.starts_with("<?xml"));
    assert!(
        text.contains("<testsuites name=\"grasp check\" tests=\"4\" failures=\"1\" errors=\"1\">"),
        "{text}"
    );
    assert_eq!(text.matches("<testcase ").count(), 4);
    assert!(text.contains("name=\"a/b/pinch.toml\" file=\"a/b/pinch.toml\">\n      <failure message=\"expected force_closure = true"));
    assert!(text.contains("<error message=\"defaults.friction is not a known key"));
    assert!(text.trim_end().ends_with("</testsuites>"));
}

#[test]
fn github_format() {
    let t = tempfile::tempdir().unwrap();
    tree(t.path());
    let text = check_format(t.path(), "github", "a", 2);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3, "{text}");
    // failures point at the [expect] table (line 10 of pinch.toml), errors at the bad key
    assert!(
        lines[0].starts_with("::error file=a/b/pinch.toml,line=10,title=grasp check%3A expectation not met::expected force_closure = true"),
        "{text}"
    );
    assert!(
        lines[1].starts_with("::error file=a/bad.toml,line=3,col=1,title=grasp check%3A input error::defaults.friction"),
        "{text}"
    );
    assert_eq!(
        lines[2],
        "::notice title=grasp check::2 passed, 1 failed, 1 errors"
    );
}

#[test]
fn json_lines_cases_point_at_their_file_and_line() {
    // A passing record, a blank line, a failing record with and without `expect`, and a
    // line that is not JSON: annotations name the file (not FILE:LINE, which no CI can
    // open) and each record's own line.
    let json = |toml: String| -> serde_json::Value { toml::from_str(&toml).unwrap() };
    let mut expects = json(pinch());
    expects["expect"] = serde_json::json!({"force_closure": true});
    let stream = format!(
        "{}\n\n{}\n{}\n{{\"contact\": [}}\n",
        json(closed()),
        expects,
        json(pinch())
    );
    let t = tempfile::tempdir().unwrap();
    fs::write(t.path().join("s.jsonl"), stream).unwrap();
    let text = check_format(t.path(), "github", "s.jsonl", 2);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 4, "{text}");
    for (l, n) in lines.iter().zip([3, 4, 5]) {
        assert!(
            l.starts_with(&format!("::error file=s.jsonl,line={n},")),
            "{text}"
        );
    }
    assert!(lines[2].contains(",col=14,title=grasp check%3A input error::invalid JSON"));
    let text = check_format(t.path(), "junit", "s.jsonl", 2);
    for n in [1, 3, 4, 5] {
        assert!(
            text.contains(&format!("name=\"s.jsonl:{n}\" file=\"s.jsonl\">")),
            "{text}"
        );
    }
}

#[test]
fn expectations_on_margin_epsilon_and_loads() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    fs::write(
        d.join("margin.toml"),
        closed() + "[expect]\nmin_margin = 0.2\n",
    )
    .unwrap();
    fs::write(
        d.join("eps-ok.toml"),
        closed() + "[expect]\nmin_epsilon = 0.19\n",
    )
    .unwrap();
    fs::write(
        d.join("eps-bad.toml"),
        closed() + "[expect]\nmin_epsilon = 0.25\n",
    )
    .unwrap();
    let heavy = closed() + "max_normal_force = 5.0\n[[load]]\nname = \"brick\"\nmass = 1.0\n";
    fs::write(
        d.join("holds.toml"),
        heavy.replace("max_normal_force = 5.0\n", "") + "[expect]\nholds = true\n",
    )
    .unwrap();
    fs::write(
        d.join("drops.toml"),
        heavy.clone() + "[expect]\nholds = true\n",
    )
    .unwrap();
    fs::write(
        d.join("no-load.toml"),
        closed() + "[expect]\nholds = true\n",
    )
    .unwrap();
    fs::write(
        d.join("typo.toml"),
        closed() + "[expect]\nforce_closed = true\n",
    )
    .unwrap();
    let text = stdout(grasp().current_dir(d).args(["check", "."]), 2);
    let line = |name: &str| {
        text.lines()
            .find(|l| l.contains(name))
            .unwrap_or_else(|| panic!("{name}: {text}"))
            .to_string()
    };
    // box margin is γ/2 = 0.1 (theory §4)
    assert!(
        line("margin.toml").starts_with("FAIL ./margin.toml: expected margin ≥ 0.2, got 0.1"),
        "{text}"
    );
    // box ε_L1 is γ/L = 0.2 (theory §5)
    assert!(line("eps-ok.toml").starts_with("ok "), "{text}");
    assert!(
        line("eps-bad.toml").contains("expected epsilon_l1 ≥ 0.25, got lower bound 0.2"),
        "{text}"
    );
    assert!(line("holds.toml").starts_with("ok "), "{text}");
    // the weight needs 9.81 N per finger (mg / 2μ) > 5 N
    assert!(
        line("drops.toml").contains("expected holds = true, got false (\"brick\" not held)"),
        "{text}"
    );
    assert!(
        line("no-load.toml").starts_with("ERROR")
            && line("no-load.toml").contains("needs at least one [[load]]"),
        "{text}"
    );
    assert!(
        line("typo.toml")
            .contains("expect.force_closed is not a known key; did you mean `force_closure`?"),
        "{text}"
    );
}

/// The JSON report carries the whole `quality` object, ε_L∞ included; the other formats
/// show only ε_L1 (for `min_epsilon`), so ε_L∞ is not computed for them.
#[test]
fn json_reports_keep_epsilon_linf() {
    let t = tempfile::tempdir().unwrap();
    fs::write(
        t.path().join("eps.toml"),
        closed() + "[expect]\nmin_epsilon = 0.19\n",
    )
    .unwrap();
    let text = stdout(
        grasp()
            .current_dir(t.path())
            .args(["check", "--format", "json", "."]),
        0,
    );
    let rec: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    let q = &rec["quality"];
    for key in ["epsilon_l1", "epsilon_linf"] {
        let (lo, hi) = (q[key]["lower"].as_f64(), q[key]["upper"].as_f64());
        assert!(lo.unwrap() > 0.0 && lo <= hi, "{key}: {text}");
    }
    let brief = stdout(grasp().current_dir(t.path()).args(["check", "."]), 0);
    assert!(brief.starts_with("ok ./eps.toml"), "{brief}");
}

#[test]
fn missing_paths_and_explicit_files() {
    let t = tempfile::tempdir().unwrap();
    fs::write(t.path().join("grasp.txt"), closed()).unwrap();
    // an explicitly named file is checked whatever its extension
    let text = stdout(
        grasp()
            .current_dir(t.path())
            .args(["check", "grasp.txt", "nowhere"]),
        2,
    );
    assert!(text.contains("ERROR nowhere: cannot read"), "{text}");
    assert!(text.contains("ok grasp.txt"), "{text}");
    grasp().args(["check"]).assert().code(2);
    grasp()
        .args(["check", "--format", "xml", "."])
        .assert()
        .code(2);
}

#[test]
fn the_example_grasps_pass() {
    let text = stdout(grasp().args(["check", "grasps"]), 0);
    assert!(
        text.lines().last().unwrap().ends_with(" passed, 0 failed"),
        "{text}"
    );
}
