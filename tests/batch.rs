//! `knockopt batch` and `knockopt merge`: failures isolated, resume, shards, locking.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn knockopt() -> Command {
    Command::new(env!("CARGO_BIN_EXE_knockopt"))
}

/// A folder of small problems (short budgets) plus one broken file.
fn study(dir: &Path) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("problems/batch");
    let inp = dir.join("in");
    std::fs::create_dir_all(&inp).unwrap();
    for e in std::fs::read_dir(&root).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let t = std::fs::read_to_string(&p)
                .unwrap()
                // Small validation and hold-out sets and the problems' own windows keep
                // these integrity tests quick (the CSTR rollouts dominate); validation
                // itself is tested in tests/validation.rs.
                .replace(
                    "budget = 200",
                    "budget = 40\nvalidation_seeds = [100, 101]\nholdout_seeds = [200, 201]\nmin_periods = 0",
                );
            std::fs::write(inp.join(p.file_name().unwrap()), t).unwrap();
        }
    }
    let good = std::fs::read_to_string(root.join("cstr-d2.toml")).unwrap();
    std::fs::write(
        inp.join("broken.toml"),
        good.replace("h = 0.01", "h = -0.01"),
    )
    .unwrap();
    inp
}

fn batch(inp: &Path, out: &Path, extra: &[&str]) -> (bool, String, String) {
    let o = knockopt()
        .arg("batch")
        .arg(inp)
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap();
    (
        o.status.success(),
        String::from_utf8(o.stdout).unwrap(),
        String::from_utf8(o.stderr).unwrap(),
    )
}

#[test]
fn broken_loop_gets_an_error_row_and_the_rest_finish() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let out = d.path().join("out");
    let (ok, s, e) = batch(&inp, &out, &[]);
    assert!(ok, "{e}");
    assert!(
        s.contains("9 loop(s), 0 already complete (skipped), 1 failed"),
        "{s}"
    );
    let sum = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(sum.lines().count(), 10);
    let broken = sum.lines().find(|l| l.contains("broken")).unwrap();
    assert!(
        broken.contains("error:") && broken.contains("timing.h"),
        "{broken}"
    );
    assert_eq!(sum.lines().filter(|l| l.contains(",ok,")).count(), 8);
    assert!(out.join("summary.md").exists() && out.join("summary.svg").exists());
    assert!(
        !out.join(".knockopt-batch.lock").exists(),
        "lock left behind"
    );
}

#[test]
fn rerun_skips_complete_loops_and_redoes_missing_ones() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let out = d.path().join("out");
    assert!(batch(&inp, &out, &[]).0);
    let first = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    // As if killed before one loop finished: its completion marker is missing and a
    // temporary file is left over.
    let loops = out.join("loops");
    let victim = std::fs::read_dir(&loops)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    std::fs::remove_file(victim.join("result.json")).unwrap();
    std::fs::write(victim.join(".result.json.tmp-1"), "{ half").unwrap();
    let (ok, s, _) = batch(&inp, &out, &[]);
    assert!(ok);
    assert!(s.contains("7 already complete (skipped)"), "{s}");
    assert!(victim.join("result.json").exists());
    assert_eq!(
        std::fs::read_to_string(out.join("summary.csv")).unwrap(),
        first
    );
    // --force redoes everything and gives the same results.
    let (ok, s, _) = batch(&inp, &out, &["--force"]);
    assert!(ok && s.contains("0 already complete"), "{s}");
    assert_eq!(
        std::fs::read_to_string(out.join("summary.csv")).unwrap(),
        first
    );
    // A changed problem file is redone.
    let f = inp.join("cstr-d2.toml");
    let t = std::fs::read_to_string(&f)
        .unwrap()
        .replace("budget = 40", "budget = 41");
    std::fs::write(&f, t).unwrap();
    let (_, s, _) = batch(&inp, &out, &[]);
    assert!(s.contains("7 already complete"), "{s}");
}

#[test]
fn killed_batch_leaves_no_partial_result_and_resumes() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let out = d.path().join("out");
    let mut child = knockopt()
        .arg("batch")
        .arg(&inp)
        .arg("--out")
        .arg(&out)
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(150));
    let _ = child.kill();
    let _ = child.wait();
    // Whatever finished is complete JSON; nothing else claims completion.
    if let Ok(rd) = std::fs::read_dir(out.join("loops")) {
        for e in rd {
            let p = e.unwrap().path().join("result.json");
            if p.exists() {
                let v: serde_json::Value =
                    serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
                assert_eq!(v["complete"], true);
            }
        }
    }
    // The killed run's lock names a process that is gone: the rerun removes it and resumes.
    let lock = out.join(".knockopt-batch.lock");
    let had_lock = lock.exists();
    let (ok, s, e) = batch(&inp, &out, &[]);
    assert!(ok, "{e}");
    if had_lock {
        assert!(e.contains("removing the stale lock"), "{e}");
    }
    assert!(s.contains("9 loop(s)"), "{s}");
    let sum = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(sum.lines().filter(|l| l.contains(",ok,")).count(), 8);
}

#[test]
fn shards_merged_equal_the_unsharded_run() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let all = d.path().join("all");
    assert!(batch(&inp, &all, &[]).0);
    let mut dirs = Vec::new();
    for k in 1..=3 {
        let o = d.path().join(format!("s{k}"));
        let (ok, s, e) = batch(&inp, &o, &["--shard", &format!("{k}/3")]);
        assert!(ok, "{e}");
        assert!(
            o.join(format!("summary-shard-{k}-of-3.csv")).exists(),
            "{s}"
        );
        dirs.push(o);
    }
    let merged = d.path().join("merged");
    let o = knockopt()
        .arg("merge")
        .args(&dirs)
        .arg("--out")
        .arg(&merged)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(merged.join("summary.csv")).unwrap(),
        std::fs::read_to_string(all.join("summary.csv")).unwrap()
    );
    for bad in ["0/3", "4/3", "1/0", "x"] {
        let (ok, _, e) = batch(&inp, &d.path().join("bad"), &["--shard", bad]);
        assert!(!ok && e.contains("K/N"), "{bad}: {e}");
    }
}

#[test]
fn unusable_output_directory_fails_before_any_work() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let file = d.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let (ok, _, e) = batch(&inp, &file.join("out"), &[]);
    assert!(
        !ok && e.contains("cannot create the output directory"),
        "{e}"
    );
    let (ok, _, e) = batch(&d.path().join("nope"), &d.path().join("o"), &[]);
    assert!(!ok && e.contains("no such file"), "{e}");
}

#[test]
fn data_csvs_and_a_manifest_are_tuned_and_a_broken_csv_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let inp = dir.path().join("in");
    std::fs::create_dir_all(inp.join("data")).unwrap();
    // Two hours of level-loop plant data (d = 6%), exported as by a historian.
    let csv = common::plant_data(
        dir.path(),
        "level-d6.toml",
        &[
            ("duration = 1800.0", "duration = 7200.0"),
            ("knocker_on = 900.0", "knocker_on = 7000.0"),
        ],
        "",
    );
    std::fs::copy(&csv, inp.join("data/level.csv")).unwrap();
    std::fs::write(inp.join("data/broken.csv"), "t,sp,pv,op\n0,1,2,\n1,1,2,3\n").unwrap();
    // The manifest gives this loop its type and controller.
    std::fs::write(
        inp.join("manifest.csv"),
        "file,loop_type,kc,ti,action,variability_cost\ndata/level.csv,level,0.88,72.46,direct,10\n",
    )
    .unwrap();
    let out = dir.path().join("out");
    let (ok, so, se) = batch(&inp, &out, &["--budget", "100"]);
    assert!(ok, "{so}{se}");
    assert!(
        so.contains("3 loop(s), 0 already complete (skipped), 1 failed"),
        "{so}"
    );
    let summary = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let row = |id: &str| {
        summary
            .lines()
            .find(|l| l.starts_with(id))
            .unwrap_or_else(|| panic!("{id} in {summary}"))
            .to_string()
    };
    assert!(row("in_data_broken,").contains("broken.csv:2"), "{summary}");
    for id in ["in_data_level,", "in_manifest.level,"] {
        let r = row(id);
        assert!(r.contains(",ok,") && r.contains("stiction, d = "), "{r}");
    }
    assert!(row("in_manifest.level,").contains("data (level)"));
    assert!(out.join("loops/in_manifest.level/tune/report.md").is_file());
    // A rerun redoes only the broken loop.
    let (ok, so, _) = batch(&inp, &out, &["--budget", "100"]);
    assert!(
        ok && so.contains("2 already complete (skipped), 1 failed"),
        "{so}"
    );
    // A bad manifest is refused with its line.
    std::fs::write(
        inp.join("manifest.csv"),
        "file,loop_type\ndata/level.csv,lvl\n",
    )
    .unwrap();
    let (ok, _, se) = batch(&inp, &out, &["--budget", "100"]);
    assert!(
        !ok && se.contains("manifest.csv:2") && se.contains("loop_type 'lvl'"),
        "{se}"
    );
}

#[test]
fn sigint_mid_batch_releases_the_lock_and_the_rerun_completes_only_the_rest() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let out = d.path().join("out");
    let child = knockopt()
        .arg("batch")
        .arg(&inp)
        .arg("--out")
        .arg(&out)
        .args(["--budget", "400"])
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(200));
    // SAFETY: sending SIGINT to our own child.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGINT);
    }
    let o = child.wait_with_output().unwrap();
    let done: Vec<String> = std::fs::read_dir(out.join("loops"))
        .map(|rd| {
            rd.filter_map(|e| {
                let p = e.ok()?.path();
                let r = p.join("result.json");
                r.exists().then(|| {
                    let v: serde_json::Value =
                        serde_json::from_str(&std::fs::read_to_string(&r).unwrap()).unwrap();
                    assert_eq!(v["complete"], true, "{}", r.display());
                    p.file_name().unwrap().to_string_lossy().to_string()
                })
            })
            .collect()
        })
        .unwrap_or_default();
    // Interrupted (the run takes about 1 s) with 128 + SIGINT, and the handler removed the lock.
    assert_eq!(o.status.code(), Some(130), "{o:?}");
    assert!(!out.join(".knockopt-batch.lock").exists());
    let (ok, s, e) = batch(&inp, &out, &["--budget", "400"]);
    assert!(ok, "{e}");
    assert!(
        s.contains(&format!("{} already complete (skipped)", done.len())),
        "{} finished before the interrupt; rerun: {s}",
        done.len()
    );
    let sum = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(sum.lines().filter(|l| l.contains(",ok,")).count(), 8);
}

#[test]
fn a_panicking_worker_is_that_loops_error_and_the_others_finish() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let out = d.path().join("out");
    let o = knockopt()
        .arg("batch")
        .arg(&inp)
        .arg("--out")
        .arg(&out)
        .env("KNOCKOPT_FAULT_PANIC", "in_cstr-d2")
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{s}");
    let sum = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let row = sum.lines().find(|l| l.starts_with("in_cstr-d2,")).unwrap();
    assert!(row.contains("internal panic"), "{row}");
    // 9 loops: the broken file and the panicking one fail, 7 finish.
    assert_eq!(
        sum.lines().filter(|l| l.contains(",ok,")).count(),
        7,
        "{sum}"
    );
    assert!(out.join("loops/in_cstr-d2/error.json").is_file());
    assert!(!out.join("loops/in_cstr-d2/result.json").exists());
}

#[test]
fn a_second_batch_on_the_same_directory_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let out = d.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    // A live batch holds the lock (here: this test process's PID).
    let lock = out.join(".knockopt-batch.lock");
    std::fs::write(&lock, std::process::id().to_string()).unwrap();
    let (ok, _, e) = batch(&inp, &out, &[]);
    assert!(
        !ok && e.contains("another batch") && e.contains(&std::process::id().to_string()),
        "{e}"
    );
    assert!(
        !out.join("loops").exists(),
        "work was done despite the lock"
    );
    assert!(lock.exists(), "the live lock was removed");
}
