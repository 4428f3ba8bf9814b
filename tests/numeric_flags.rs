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

/// A negative number after a flag, space-separated, is that flag's value: the flag's own
/// check names it and says what is allowed (clap read `-1` as an unknown argument and
/// suggested `-- -1`, which would pass it as a file).
#[test]
fn negative_values_after_a_space_reach_the_flags_check() {
    refused(
        &["--variability-cost", "-1"],
        &["--variability-cost: must be a finite number >= 0, got -1"],
    );
    refused(
        &["--cost-per-1000-reversals", "-0.5"],
        &["--cost-per-1000-reversals: must be a finite number >= 0, got -0.5"],
    );
    refused(&["--time-limit", "-1"], &["--time-limit", "(0, 1000000]"]);
    refused(&["--reversal-budget", "-3"], &["--reversal-budget", ">= 0"]);
    refused(&["--band-scale", "-1"], &["band_scale[0]", "(0, 10]"]);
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

fn knockopt_in(dir: &std::path::Path, args: &[&str]) -> (Option<i32>, String, Duration) {
    let t = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_knockopt"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
        t.elapsed(),
    )
}

const LEVEL: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/problems/level-d4.toml");

#[test]
fn a_huge_sweep_grid_is_refused_before_it_is_built() {
    let d = tempfile::tempdir().unwrap();
    // 100,000 x 100,000 (tau, hk) combinations x the 20 default amplitudes: 99,999,000,000
    // valid settings (tau < hk), counted and never built.
    let (code, e, took) = knockopt_in(
        d.path(),
        &[
            "sweep",
            LEVEL,
            "--tau",
            "1:100000:100000",
            "--hk",
            "1:100000:100000",
            "--out",
            "o",
        ],
    );
    assert_eq!(code, Some(1), "{e}");
    assert!(
        e.contains("--max-rollouts") && e.contains("99999000000 points"),
        "{e}"
    );
    assert!(took < Duration::from_secs(10), "{took:?}");
}

#[test]
fn many_scenarios_are_refused_before_their_signals_are_built() {
    let scales: Vec<String> = (0..100)
        .map(|i| format!("{}", 0.5 + 0.01 * i as f64))
        .collect();
    refused(
        &["--seeds", "0..1000", "--band-scale", &scales.join(",")],
        &[
            "optimize.seeds",
            "scenarios",
            "MB of input signals",
            "fewer seeds",
        ],
    );
}

#[test]
fn a_very_long_simulation_is_refused_before_memory_is_taken() {
    let d = tempfile::tempdir().unwrap();
    let t = std::fs::read_to_string(LEVEL)
        .unwrap()
        .replace("duration = 1800.0", "duration = 1e8");
    assert!(t.contains("duration = 1e8"));
    std::fs::write(d.path().join("long.toml"), t).unwrap();
    let (code, e, took) = knockopt_in(d.path(), &["simulate", "long.toml", "--out", "trace.csv"]);
    assert_eq!(code, Some(1), "{e}");
    assert!(
        e.contains("200000000 samples") && e.contains("--max-memory") && e.contains("--out"),
        "{e}"
    );
    assert!(took < Duration::from_secs(10), "{took:?}");
    assert!(!d.path().join("trace.csv").exists());
}

#[test]
fn a_sweep_of_a_very_long_problem_is_refused_by_its_memory() {
    let d = tempfile::tempdir().unwrap();
    let t = std::fs::read_to_string(LEVEL)
        .unwrap()
        .replace("duration = 1800.0", "duration = 1e8");
    std::fs::write(d.path().join("long.toml"), t).unwrap();
    let (code, e, took) = knockopt_in(
        d.path(),
        &[
            "sweep",
            "long.toml",
            "--a",
            "1",
            "--tau",
            "2",
            "--hk",
            "5",
            "--out",
            "o",
        ],
    );
    assert_eq!(code, Some(1), "{e}");
    assert!(e.contains("--max-memory"), "{e}");
    assert!(took < Duration::from_secs(10), "{took:?}");
}

/// Huge and tiny values are echoed in scientific notation, in refusals and in reports
/// (`{}` printed 1e300 as 301 digits).
#[test]
fn huge_and_tiny_values_are_echoed_readably() {
    refused(
        &["--time-limit", "1e300"],
        &["--time-limit: must be a number of seconds in (0, 1000000], got 1e300"],
    );
    // A hypervolume reference so large that the hypervolume overflowed to "inf".
    refused(
        &["--reference", "1e300,1,1"],
        &["optimize.reference", "at most 1e100", "got [1e300, 1, 1]"],
    );
    let d = tempfile::tempdir().unwrap();
    let (code, e, _) = knockopt_in(d.path(), &["heuristic", "--d", "1e300", "--h", "1"]);
    assert_eq!(code, Some(1), "{e}");
    assert!(e.contains("got 1e300") && e.len() < 200, "{e}");
    let o = Command::new(env!("CARGO_BIN_EXE_knockopt"))
        .args(["heuristic", "--d", "2", "--h", "1e-300"])
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}");
    // A cutoff is a band: above 100 % of span nothing could ever be compensated (1e300 was
    // accepted and printed "stiction ... below the cutoff 1e300").
    let plant = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/problems/plant-data/level-pilot-plant.csv"
    );
    for args in [
        &[
            "estimate",
            plant,
            "--loop-type",
            "level",
            "--cutoff",
            "1e300",
        ][..],
        &["heuristic", "--d", "2", "--h", "1", "--cutoff", "101"][..],
    ] {
        let (code, e, _) = knockopt_in(d.path(), args);
        assert_eq!(code, Some(1), "{args:?}: {e}");
        assert!(
            e.contains("cutoff") && e.contains("[0, 100]"),
            "{args:?}: {e}"
        );
    }
    assert!(
        out.contains("tau = 2h = 2e-300 s (2 samples)") && out.len() < 600,
        "{out}"
    );
}

/// NaN and infinite limits and costs that some commands accepted without a word: a NaN
/// memory limit is no limit (`simulate`, `sweep`), and `tune` took a NaN or negative cost
/// when its window had no finding (the optimiser, which checks costs, never ran).
#[test]
fn nan_limits_and_costs_are_refused_by_every_command_that_takes_them() {
    let d = tempfile::tempdir().unwrap();
    let temp = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/problems/plant-data/temperature-loop.csv"
    );
    let cases: [(&[&str], &str); 7] = [
        (
            &["simulate", LEVEL, "--off", "--max-memory", "nan"],
            "--max-memory: must be a finite number of MB > 0, got NaN",
        ),
        (
            &["simulate", LEVEL, "--off", "--max-memory", "inf"],
            "--max-memory: must be a finite number of MB > 0, got inf",
        ),
        (
            &["sweep", LEVEL, "--max-memory", "nan", "--out", "o"],
            "--max-memory: must be a finite number of MB > 0, got NaN",
        ),
        (
            &[
                "tune",
                temp,
                "--loop-type",
                "temperature",
                "--cost-per-1000-reversals",
                "nan",
            ],
            "--cost-per-1000-reversals: must be a finite number >= 0, got NaN",
        ),
        (
            &[
                "tune",
                temp,
                "--loop-type",
                "temperature",
                "--variability-cost",
                "-1",
            ],
            "--variability-cost: must be a finite number >= 0, got -1",
        ),
        (
            &[
                "tune",
                temp,
                "--loop-type",
                "temperature",
                "--reversal-budget",
                "inf",
            ],
            "--reversal-budget: must be a finite number >= 0, got inf",
        ),
        (
            &[
                "estimate",
                temp,
                "--loop-type",
                "temperature",
                "--from",
                "nan",
            ],
            "from (--from) is NaN",
        ),
    ];
    for (args, needle) in cases {
        let (code, e, took) = knockopt_in(d.path(), args);
        assert_eq!(code, Some(1), "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: '{needle}' not in: {e}");
        assert!(!e.contains("panicked"), "{e}");
        assert!(took < Duration::from_secs(10), "{args:?} took {took:?}");
    }
    assert!(!d.path().join("o").exists() && !d.path().join("tune-out").exists());
}
