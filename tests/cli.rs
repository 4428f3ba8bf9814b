//! The `knockopt` binary end to end.

mod common;

use std::process::Command;

use common::problem_path;

fn knockopt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knockopt"))
}

#[test]
fn check_describes_a_valid_loop() {
    let out = knockopt()
        .arg("check")
        .arg(problem_path("level-d4.toml"))
        .output()
        .unwrap();
    assert!(out.status.success());
    let s = String::from_utf8(out.stdout).unwrap();
    assert!(s.contains("one-parameter stiction (eq 1), d = 4%"), "{s}");
    assert!(
        s.contains("tau = 2 samples (1 s), hk = 5 samples (2.5 s)"),
        "{s}"
    );
    assert!(s.contains("is valid"));
}

#[test]
fn check_rejects_a_bad_file_with_field_and_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.toml");
    let text = std::fs::read_to_string(problem_path("level-d4.toml"))
        .unwrap()
        .replace("hk = 2.5", "hk = 1.0");
    std::fs::write(&p, text).unwrap();
    let out = knockopt().arg("check").arg(&p).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let e = String::from_utf8(out.stderr).unwrap();
    assert!(e.contains("bad.toml"), "{e}");
    assert!(e.contains("knocker.tau"), "{e}");
    assert!(e.contains("tau < hk"), "{e}");
}

#[test]
fn simulate_writes_series_and_json() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("ts.csv");
    let json = dir.path().join("sum.json");
    let out = knockopt()
        .args(["simulate"])
        .arg(problem_path("level-d4.toml"))
        .arg("--heuristic")
        .arg("--out")
        .arg(&csv)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = String::from_utf8(out.stdout).unwrap();
    assert!(s.contains("ISE reduction ratio"), "{s}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "t,sp,pv,op,u_compensated,stem,pv_true"
    );
    assert_eq!(lines.count(), 3600);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["setting"]["a"], 2.0);
    assert_eq!(v["setting"]["hk"], 5);
    let red = v["ise_reduction"].as_f64().unwrap();
    assert!(red > 3.0, "{red}");
    assert_eq!(v["knocker"]["pulses"], 340);
    // No temporary files left behind.
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
}

#[test]
fn simulate_knocker_option_is_in_time_units_and_checked() {
    let out = knockopt()
        .arg("simulate")
        .arg(problem_path("level-d4.toml"))
        .args(["--knocker", "2.5,1,2.5"])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(
        String::from_utf8(out.stdout)
            .unwrap()
            .contains("a = 2.5%, tau = 2 samples")
    );
    for (arg, words) in [
        ("2,1.2,2.5", "whole multiple"),
        ("2,2.5,2.5", "tau < hk"),
        ("2,1", "three comma-separated"),
        ("x,1,2.5", "not a finite number"),
        ("-1,1,2.5", "in [0, 100]"),
    ] {
        let out = knockopt()
            .arg("simulate")
            .arg(problem_path("level-d4.toml"))
            .args(["--knocker", arg])
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(1), "{arg}");
        let e = String::from_utf8(out.stderr).unwrap();
        assert!(e.contains(words), "{arg}: {e}");
    }
}

#[test]
fn simulate_off_and_seed() {
    let run = |extra: &[&str]| {
        let out = knockopt()
            .arg("simulate")
            .arg(problem_path("third-order.toml"))
            .args(extra)
            .output()
            .unwrap();
        assert!(out.status.success());
        String::from_utf8(out.stdout).unwrap()
    };
    let off = run(&["--off"]);
    assert!(off.contains("knocker: off"));
    assert!(off.contains("ISE_PI/ISE_knocker = 1.0000"));
    assert_eq!(run(&["--seed", "3"]), run(&["--seed", "3"]));
    assert_ne!(run(&["--seed", "3"]), run(&["--seed", "4"]));
}

#[test]
fn optimize_writes_front_and_reproducible_json() {
    let dir = tempfile::tempdir().unwrap();
    let run = |out: &std::path::Path| {
        let o = knockopt()
            .arg("optimize")
            .arg(problem_path("third-order.toml"))
            .args([
                "--budget",
                "80",
                "--seeds",
                "0..2",
                "--variability-cost",
                "5",
                "--cost-per-1000-reversals",
                "1",
            ])
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let a = dir.path().join("a");
    let s = run(&a);
    assert!(
        s.contains("80 evaluations on 2 training scenario(s), validated on 16"),
        "{s}"
    );
    assert!(s.contains("knocker off"));
    assert!(s.contains("cost-weighted pick"));
    for f in ["front.csv", "evaluations.csv", "result.json", "front.svg"] {
        assert!(a.join(f).exists(), "{f}");
    }
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("result.json")).unwrap()).unwrap();
    assert_eq!(v["optimizer"]["budget"], 80);
    assert_eq!(v["optimizer"]["seeds"], serde_json::json!([0, 1]));
    assert_eq!(v["training"].as_array().unwrap().len(), 2);
    assert_eq!(v["validation"]["scenarios"].as_array().unwrap().len(), 16);
    assert_eq!(
        v["optimizer"]["validation_seeds"],
        serde_json::json!((2..18).collect::<Vec<u64>>())
    );
    assert!(v["software"].as_str().unwrap().starts_with("knockopt "));
    let evals = std::fs::read_to_string(a.join("evaluations.csv")).unwrap();
    assert_eq!(evals.lines().count(), 81);
    // report.html carries the same validated candidates, front and pick.
    let page = common::report_data(&a.join("report.html"));
    assert_eq!(page["kind"], "front");
    assert_eq!(page["front"], v["validation"]["front"]);
    assert_eq!(page["pick"], v["pick"]);
    assert_eq!(
        page["candidates"].as_array().unwrap().len(),
        v["validation"]["candidates"].as_array().unwrap().len()
    );
    let traced = page["traces"]["members"].as_object().unwrap();
    for k in v["validation"]["front"].as_array().unwrap() {
        assert!(
            traced.contains_key(&k.to_string()),
            "no trace of front member {k}"
        );
    }
    // Same inputs, same front.
    let b = dir.path().join("b");
    run(&b);
    assert_eq!(
        std::fs::read_to_string(a.join("front.csv")).unwrap(),
        std::fs::read_to_string(b.join("front.csv")).unwrap()
    );
}

#[test]
fn optimize_rejects_bad_bounds() {
    let o = knockopt()
        .arg("optimize")
        .arg(problem_path("third-order.toml"))
        .args(["--a-min", "0.5", "--a-max", "0.1"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8(o.stderr).unwrap();
    assert!(e.contains("optimize.a_max") && e.contains("empty"), "{e}");
}

#[test]
fn optimize_phases_flag_names_what_is_allowed() {
    // A removed phase (Nelder-Mead) and an unknown one are refused before any work, with
    // the flag, the value and the phases allowed.
    for (v, extra) in [("brent,nelder-mead", "removed"), ("simplex", "")] {
        let o = knockopt()
            .arg("optimize")
            .arg(problem_path("third-order.toml"))
            .args(["--phases", v])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(1), "{v}");
        let e = String::from_utf8(o.stderr).unwrap();
        assert!(
            e.contains("--phases")
                && e.contains("allowed: brent, qp, refine, fit")
                && e.contains(extra),
            "{e}"
        );
    }
}

#[test]
fn switched_off_phases_are_said_with_what_became_of_them() {
    // Round phases give their budget to the others; the fits spend none, and the report
    // says what switching them off did instead.
    let args = |p: &'static str| ["--budget", "40", "--seeds", "0..2", "--phases", p];
    let line = |out: &str| {
        out.lines()
            .find(|l| l.starts_with("search phases:"))
            .unwrap_or_else(|| panic!("no phases line: {out}"))
            .to_string()
    };
    let fit_off = line(&optimize_ok("third-order.toml", &args("brent,qp,refine")));
    assert!(
        fit_off.contains("switched off: fit;")
            && fit_off.contains("kept their starting hyperparameters")
            && !fit_off.contains("budget"),
        "{fit_off}"
    );
    let both = line(&optimize_ok("third-order.toml", &args("qp")));
    assert!(
        both.contains("switched off: brent, refine, fit;")
            && both.contains("their budget went to the others")
            && both.contains("kept their starting hyperparameters"),
        "{both}"
    );
    let refine_off = line(&optimize_ok("third-order.toml", &args("brent,qp,fit")));
    assert!(
        refine_off.contains("switched off: refine; their budget went to the others)"),
        "{refine_off}"
    );
    // With every phase on, no such line.
    assert!(
        !optimize_ok("third-order.toml", &["--budget", "40", "--seeds", "0..2"])
            .contains("search phases:")
    );
}

#[test]
fn optimize_qp_model_flag_names_what_is_allowed() {
    let o = knockopt()
        .arg("optimize")
        .arg(problem_path("third-order.toml"))
        .args(["--qp-model", "kriging"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    let e = String::from_utf8(o.stderr).unwrap();
    assert!(
        e.contains("--qp-model")
            && e.contains("'kriging'")
            && e.contains("allowed: quadratic, gp, random"),
        "{e}"
    );
    // A model other than the default is said in the report and recorded in result.json.
    let d = tempfile::tempdir().unwrap();
    let o = knockopt()
        .arg("optimize")
        .arg(problem_path("level-d4.toml"))
        .args([
            "--budget",
            "60",
            "--seeds",
            "0..2",
            "--qp-model",
            "quadratic",
            "--out",
        ])
        .arg(d.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8(o.stdout).unwrap();
    assert!(out.contains("qp phase's steps from: quadratic"), "{out}");
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("result.json")).unwrap())
            .unwrap();
    assert_eq!(j["optimizer"]["qp_model"], "quadratic");
    assert!(
        !optimize_ok("level-d4.toml", &["--budget", "60", "--seeds", "0..2"]).contains("qp phase")
    );
}

/// `knockopt optimize problems/FILE ARGS --out (a temporary directory)`, which must
/// succeed: its standard output.
fn optimize_ok(file: &str, args: &[&str]) -> String {
    let d = tempfile::tempdir().unwrap();
    let o = knockopt()
        .arg("optimize")
        .arg(problem_path(file))
        .args(args)
        .arg("--out")
        .arg(d.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout).unwrap()
}

/// Without a value of quality or a reversal budget there is nothing to weigh wear against:
/// no pick is made, and the report says so instead of "no knocker" (with no costs every
/// setting would cost 0/h, the knocker-off loop "winning" the tie). A wear cost alone does
/// not make a pick either; the knee is the recommendation in both.
#[test]
fn without_a_quality_value_no_pick_is_made() {
    for extra in [&[][..], &["--cost-per-1000-reversals", "2"][..]] {
        let mut args = vec!["--budget", "60", "--seeds", "0..2"];
        args.extend_from_slice(extra);
        let s = optimize_ok("level-d4.toml", &args);
        assert!(
            s.contains(
                "cost-weighted pick: not made (no value of quality and no reversal budget given"
            ),
            "{s}"
        );
        assert!(!s.contains("costs more than it saves"), "{s}");
        assert!(
            s.contains("(the knee is chosen on the validation seeds"),
            "{s}"
        );
        assert!(s.contains("recommended: the knee"), "{s}");
        assert_eq!(
            s.contains("a wear cost alone has nothing to weigh against"),
            !extra.is_empty(),
            "{s}"
        );
    }
    // --worst-band judges the pick only: without one it has no effect, and the line says so.
    let s = optimize_ok(
        "level-d4.toml",
        &["--budget", "60", "--seeds", "0..2", "--worst-band"],
    );
    assert!(
        s.contains("given; worst_band, which judges the pick, has no effect)"),
        "{s}"
    );
    // With a value of quality the pick is made and the line names it.
    let s = optimize_ok(
        "level-d4.toml",
        &[
            "--budget",
            "60",
            "--seeds",
            "0..2",
            "--variability-cost",
            "10",
        ],
    );
    assert!(s.contains("cost-weighted pick: a = "), "{s}");
    assert!(s.contains("(knee and pick are chosen"), "{s}");
    assert!(s.contains("recommended: the cost-weighted pick"), "{s}");
}

/// A reversal budget that no validated setting meets gives "no knocker" with the budget and
/// the rates it was judged against (the report said the settings "cost more than they save
/// under the given costs", naming no cost); huge values print in scientific notation.
#[test]
fn a_reversal_budget_nothing_meets_says_so_with_the_rates() {
    let level = |extra: &[&str]| {
        let mut args = vec!["--budget", "60", "--seeds", "0..2"];
        args.extend_from_slice(extra);
        optimize_ok("level-d4.toml", &args)
    };
    let s = level(&["--reversal-budget", "1"]);
    assert!(
        s.contains("cost-weighted pick: no knocker (no validated front setting stays within the reversal budget of 1/h; the fewest on the front: "),
        "{s}"
    );
    assert!(
        s.contains("the knocker-off loop: ") && !s.contains("costs more than it saves"),
        "{s}"
    );
    let s = level(&["--variability-cost", "1e300", "--max-energy", "1e300"]);
    assert!(
        s.contains("(knocker off 1e300/h)") && s.contains("a·tau <= 1e300"),
        "{s}"
    );
    assert!(s.lines().all(|l| l.len() < 1000), "{s}");
}

#[test]
fn optimize_scenarios_spec() {
    let s = optimize_ok(
        "level-d4.toml",
        &[
            "--budget",
            "20",
            "--scenarios",
            "seeds=0..2;band=0.8,1.2;asymmetric",
        ],
    );
    assert!(
        s.contains("on 6 training scenario(s), validated on 48"),
        "{s}"
    );
    let o = knockopt()
        .arg("optimize")
        .arg(problem_path("level-d4.toml"))
        .args(["--scenarios", "seeds=0..2;noise=3"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(1));
    assert!(
        String::from_utf8(o.stderr)
            .unwrap()
            .contains("'noise=3' is not one of")
    );
}

#[test]
fn memory_guards_refuse_oversized_work_up_front_with_the_size() {
    // A sweep typo: 14.5 million grid points.
    let out = knockopt()
        .arg("sweep")
        .arg(problem_path("level-d4.toml"))
        .args(["--a", "0:10:100000", "--tau", "1:10:10", "--hk", "2:20:19"])
        .args([
            "--max-rollouts",
            "1000000000",
            "--out",
            "/nonexistent/never-created",
        ])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        e.contains("14500000 points") && e.contains("MB of memory") && e.contains("--max-memory"),
        "{e}"
    );
    // A batch with an absurd budget.
    let out = knockopt()
        .arg("batch")
        .arg(problem_path("first-order.toml"))
        .args([
            "--budget",
            "100000000000",
            "--out",
            "/nonexistent/never-created",
        ])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && e.contains("MB of memory"), "{e}");
    // A data file larger than the limit.
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("d.csv");
    let mut t = String::from("t,sp,pv,op\n");
    for k in 0..5000 {
        t.push_str(&format!(
            "{k},1,{},{}\n",
            (k as f64 * 0.1).sin(),
            (k as f64 * 0.1).cos()
        ));
    }
    std::fs::write(&csv, t).unwrap();
    let out = knockopt()
        .arg("estimate")
        .arg(&csv)
        .args(["--max-memory", "0.01"])
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && e.contains("d.csv (about 50") && e.contains("MB of memory"),
        "{e}"
    );
}

/// `--worst-band` on a problem with one band scenario says it changes nothing; with band
/// scenarios it says what it did, and the pick's line is followed by its figures per band.
#[test]
fn optimize_worst_band_says_whether_it_applies() {
    let run = |extra: &[&str]| {
        let mut args = vec![
            "--budget",
            "30",
            "--variability-cost",
            "10",
            "--cost-per-1000-reversals",
            "0.5",
            "--worst-band",
        ];
        args.extend_from_slice(extra);
        optimize_ok("level-d4.toml", &args)
    };
    let one = run(&[]);
    assert!(
        one.contains("worst_band has no effect here: the scenarios hold one band"),
        "{one}"
    );
    assert!(!one.contains("by band scenario"), "{one}");
    let three = run(&["--band-scale", "0.8,1,1.2"]);
    assert!(
        three.contains("(each setting judged at its costliest band scenario)")
            && three.contains("by band scenario, same seeds")
            && three.contains("band x1.2: "),
        "{three}"
    );
}

/// An output path that exists as a file is refused by name by every command that writes
/// a directory (it said "cannot write: File exists (os error 17)").
#[test]
fn an_output_path_that_is_a_file_is_named_as_such() {
    let d = tempfile::tempdir().unwrap();
    let file = d.path().join("afile");
    std::fs::write(&file, "x").unwrap();
    let f = file.to_str().unwrap();
    let level = problem_path("level-d4.toml");
    let level = level.to_str().unwrap();
    let plant = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/problems/plant-data/level-pilot-plant.csv"
    );
    // optimize and tune refuse it before their work (they ran the search or the estimate
    // first, then failed to write).
    for args in [
        &["demo", "--out", f][..],
        &["optimize", level, "--budget", "20", "--out", f][..],
        &[
            "sweep", level, "--a", "1", "--tau", "1", "--hk", "2", "--out", f,
        ][..],
        &["reproduce", "--quick", "--out", f][..],
        &["tune", plant, "--loop-type", "level", "--out", f][..],
    ] {
        let o = knockopt().args(args).output().unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {e}");
        assert!(
            e.contains("afile: exists and is not a directory"),
            "{args:?}: {e}"
        );
    }
}
