//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use knockopt::problem::{LoopConfig, ProblemFile};

/// Path of a bundled problem.
pub fn problem_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("problems")
        .join(name)
}

/// Parse a bundled problem, apply `edit` to the unchecked file, validate.
pub fn load_with(name: &str, edit: impl FnOnce(&mut ProblemFile)) -> LoopConfig {
    let p = problem_path(name);
    let mut raw = ProblemFile::read(&p).expect("read problem");
    edit(&mut raw);
    raw.check(&p).expect("valid problem")
}

/// All paper cases bundled in problems/.
pub const PAPER_CASES: &[&str] = &[
    "first-order.toml",
    "third-order.toml",
    "foptd-physical.toml",
    "level-d4.toml",
    "level-d6.toml",
    "level-asymmetric.toml",
    "cstr-d4.toml",
];

/// Plant data: the bundled `problem` with text `edits` (each must occur) and `append`ed,
/// simulated knocker off by the `knockopt` binary, exported as `dir/plant.csv`
/// (`t,sp,pv,op,...`).
pub fn plant_data(
    dir: &Path,
    problem: &str,
    edits: &[(&str, &str)],
    append: &str,
) -> std::path::PathBuf {
    let src = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("problems")
        .join(problem);
    let mut text = std::fs::read_to_string(src).unwrap();
    for (a, b) in edits {
        assert!(text.contains(a), "{a}");
        text = text.replace(a, b);
    }
    text.push_str(append);
    let p = dir.join("plant.toml");
    std::fs::write(&p, text).unwrap();
    let csv = dir.join("plant.csv");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_knockopt"))
        .arg("simulate")
        .arg(&p)
        .arg("--off")
        .arg("--out")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    csv
}

/// The data embedded in a `report.html` / `summary.html` (the JSON of its
/// `<script type="application/json" id="data">`), parsed; the page must be complete.
pub fn report_data(path: &std::path::Path) -> serde_json::Value {
    let page = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(page.starts_with("<!DOCTYPE html>") && page.trim_end().ends_with("</html>"));
    let open = "<script type=\"application/json\" id=\"data\">";
    let start = page.find(open).expect("the data element") + open.len();
    let end = start + page[start..].find("</script>").expect("its end");
    serde_json::from_str(&page[start..end]).expect("the data is JSON")
}
