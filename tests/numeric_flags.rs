//! Numeric flags that used to panic, abort or allocate without bound (issue 15) get a
//! clear error naming the flag or field, quickly.

use std::process::Command;
use std::time::{Duration, Instant};

fn optimize(args: &[&str]) -> (Option<i32>, String, Duration) {
    let dir = tempfile::tempdir().unwrap();
    let t = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_knockopt"))
        .arg("optimize")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/problems/level-d4.toml"
        ))
        .args(args)
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
        t.elapsed(),
    )
}

fn refused(args: &[&str], needles: &[&str]) {
    let (code, err, took) = optimize(args);
    assert_eq!(code, Some(1), "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: '{n}' not in: {err}");
    }
    assert!(!err.contains("panicked"), "{err}");
    // A refusal is decided before any work (generous bound for a loaded CI machine).
    assert!(took < Duration::from_secs(10), "{args:?} took {took:?}");
}

#[test]
fn huge_time_limits_are_refused() {
    refused(&["--time-limit", "1e20"], &["--time-limit", "(0, 1000000]"]);
    refused(&["--time-limit", "1e19"], &["--time-limit"]);
    refused(&["--time-limit=-1"], &["--time-limit"]);
}

#[test]
fn huge_seed_ranges_are_refused_before_allocation() {
    refused(
        &["--seeds", "0..100000000000"],
        &["--seeds", "100000000000 seeds", "at most 10000"],
    );
    refused(
        &["--validation-seeds", "0..=18446744073709551615"],
        &["--validation-seeds", "at most 10000"],
    );
    refused(&["--seeds", "5..5"], &["selects no seed"]);
}

#[test]
fn huge_boxes_and_budgets_are_refused() {
    refused(
        &["--tau-max", "50000", "--hk-max", "100000"],
        &["optimize.hk_max", "(tau, hk) pairs"],
    );
    refused(
        &["--budget", "10000000"],
        &["optimize.budget", "10 to 100000"],
    );
    refused(
        &["--min-periods=-3"],
        &["optimize.min_periods", "[0, 10000]"],
    );
}

#[test]
fn a_knocker_amplitude_beyond_the_span_is_refused() {
    let o = Command::new(env!("CARGO_BIN_EXE_knockopt"))
        .arg("simulate")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/problems/level-d4.toml"
        ))
        .args(["--knocker", "500,1,2.5"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("--knocker") && e.contains("[0, 100]"), "{e}");
}
