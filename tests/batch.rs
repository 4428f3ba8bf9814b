//! Batch studies through the library (`knockopt::batch::{run, merge}`: failures isolated,
//! resume, shards) and through `knockopt batch` / `knockopt merge` where a process is the
//! point (signals, locks held by another process, the printed summary).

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

/// A library batch of `inp` into `out` with the defaults, `edit`ed.
fn lib_batch(
    inp: &Path,
    out: &Path,
    edit: impl FnOnce(&mut knockopt::batch::BatchSettings),
) -> Result<knockopt::batch::BatchSummary, knockopt::error::BatchError> {
    let mut s = knockopt::batch::BatchSettings::new(vec![inp.to_path_buf()], out);
    edit(&mut s);
    knockopt::batch::run(&s, &knockopt::batch::NoObserver)
}

/// Counts what a batch reports to its observer.
#[derive(Default)]
struct Counting {
    started: std::sync::atomic::AtomicUsize,
    done: std::sync::atomic::AtomicUsize,
}

impl knockopt::batch::Observer for Counting {
    fn start(&self, loops: usize) {
        self.started
            .store(loops, std::sync::atomic::Ordering::SeqCst);
    }
    fn loop_done(&self) {
        self.done.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    }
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
    let obs = Counting::default();
    let s = knockopt::batch::BatchSettings::new(vec![inp.clone()], &out);
    let r = knockopt::batch::run(&s, &obs).unwrap();
    assert_eq!((r.rows.len(), r.skipped, r.failed()), (9, 0, 1));
    assert_eq!(obs.started.into_inner(), 9);
    assert_eq!(obs.done.into_inner(), 9);
    assert_eq!(r.name, "summary");
    let broken = r.rows.iter().find(|x| x.id.contains("broken")).unwrap();
    assert!(
        broken.status.contains("error:") && broken.status.contains("timing.h"),
        "{broken:?}"
    );
    let sum = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(sum.lines().count(), 10);
    assert_eq!(sum.lines().filter(|l| l.contains(",ok,")).count(), 8);
    assert!(out.join("summary.md").exists() && out.join("summary.svg").exists());
    // summary.html: every row, the broken loop's with its error and no saving; a loop with a
    // recommendation saves its knocker-off cost less its cost.
    let page = common::report_data(&out.join("summary.html"));
    assert_eq!(page["kind"], "batch");
    let rows = page["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 9);
    for row in rows {
        let lib = r.rows.iter().find(|x| x.id == row["id"]).unwrap();
        match (lib.off_cost_per_hour, lib.cost_per_hour) {
            (Some(off), Some(c)) => assert_eq!(row["saved_per_hour"].as_f64(), Some(off - c)),
            _ => assert!(row["saved_per_hour"].is_null(), "{row}"),
        }
    }
    assert!(
        !out.join(".knockopt-batch.lock").exists(),
        "lock left behind"
    );
    // The command line prints the library's summary.
    let (ok, text, e) = batch(&inp, &d.path().join("cli"), &[]);
    assert!(ok, "{e}");
    assert!(
        text.contains("9 loop(s), 0 already complete (skipped), 1 failed"),
        "{text}"
    );
    assert_eq!(
        std::fs::read_to_string(d.path().join("cli/summary.csv")).unwrap(),
        sum
    );
}

/// The keys of a loop's completion record and the folder it names, after checking that the
/// folder holds the run's own `result.json`.
fn completion(loop_dir: &Path) -> (Vec<String>, String) {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(loop_dir.join("result.json")).unwrap())
            .unwrap();
    let files = v["files"].as_str().unwrap().to_string();
    let own: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(loop_dir.join(&files).join("result.json")).unwrap(),
    )
    .unwrap();
    // The optimisation's own record, as `optimize` writes it.
    for k in [
        "problem",
        "optimizer",
        "search",
        "validation",
        "rule",
        "accounting",
    ] {
        assert!(!own[k].is_null(), "{files}/result.json has no {k}");
    }
    let mut keys: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
    keys.sort();
    (keys, files)
}

/// One completion layout for problem and data loops.
const COMPLETION_KEYS: &[&str] = &[
    "complete",
    "files",
    "options",
    "problem_hash",
    "row",
    "software",
];

#[test]
fn rerun_skips_complete_loops_and_redoes_missing_ones() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let out = d.path().join("out");
    lib_batch(&inp, &out, |_| {}).unwrap();
    let first = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let (keys, files) = completion(&out.join("loops/in_level-integrating-d3"));
    assert_eq!(
        (keys, files.as_str()),
        (
            COMPLETION_KEYS.iter().map(|k| k.to_string()).collect(),
            "optimize"
        )
    );
    // As if killed before one loop finished: its completion marker is missing and a
    // temporary file is left over.
    // A loop that succeeded (named, so the broken loop, which has no result, is never picked).
    let victim = out.join("loops/in_level-integrating-d3");
    assert!(first.contains("\nin_level-integrating-d3,"), "{first}");
    std::fs::remove_file(victim.join("result.json")).unwrap();
    std::fs::write(victim.join(".result.json.tmp-1"), "{ half").unwrap();
    let r = lib_batch(&inp, &out, |_| {}).unwrap();
    assert_eq!(r.skipped, 7);
    assert!(victim.join("result.json").exists());
    assert_eq!(
        std::fs::read_to_string(out.join("summary.csv")).unwrap(),
        first
    );
    // force redoes everything and gives the same results.
    let r = lib_batch(&inp, &out, |s| s.force = true).unwrap();
    assert_eq!(r.skipped, 0);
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
    assert_eq!(lib_batch(&inp, &out, |_| {}).unwrap().skipped, 7);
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
        .args(["--budget", "400"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Killed mid-batch: it holds the lock and at least one loop is complete (so the rerun
    // must resume, not just start again; the run takes seconds).
    let lock = out.join(".knockopt-batch.lock");
    let complete = || {
        std::fs::read_dir(out.join("loops"))
            .into_iter()
            .flatten()
            .filter(|e| {
                e.as_ref()
                    .is_ok_and(|e| e.path().join("result.json").is_file())
            })
            .count()
    };
    let t0 = std::time::Instant::now();
    while !(std::fs::read_to_string(&lock).is_ok_and(|t| t.contains("process ")) && complete() > 0)
    {
        assert!(
            t0.elapsed().as_secs() < 60,
            "the batch never completed a loop"
        );
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    // SIGKILL cannot clean up: the lock file stays, naming a process that is gone.
    assert!(lock.exists(), "SIGKILL left no lock file");
    // Whatever finished is complete JSON; nothing else claims completion.
    let mut done = 0;
    for e in std::fs::read_dir(out.join("loops")).into_iter().flatten() {
        let p = e.unwrap().path().join("result.json");
        if p.exists() {
            let v: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
            assert_eq!(v["complete"], true);
            done += 1;
        }
    }
    assert!(
        (1..8).contains(&done),
        "killed with {done} of 8 loops complete: the test needs some done and some not"
    );
    // The rerun takes the lock over (the kernel released it with the process) and resumes.
    let (ok, s, e) = batch(&inp, &out, &["--budget", "400"]);
    assert!(ok, "{e}");
    assert!(e.contains("taking over the stale lock"), "{e}");
    assert!(
        s.contains(&format!("9 loop(s), {done} already complete (skipped)")),
        "{done}: {s}"
    );
    let sum = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_eq!(sum.lines().filter(|l| l.contains(",ok,")).count(), 8);
    assert!(!lock.exists());
}

#[test]
fn shards_merged_equal_the_unsharded_run() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let all = d.path().join("all");
    lib_batch(&inp, &all, |_| {}).unwrap();
    let mut dirs = Vec::new();
    for k in 1..=3 {
        let o = d.path().join(format!("s{k}"));
        let r = lib_batch(&inp, &o, |s| s.shard = Some((k, 3))).unwrap();
        assert_eq!(r.name, format!("summary-shard-{k}-of-3"));
        assert!(o.join(format!("summary-shard-{k}-of-3.csv")).exists());
        dirs.push(o);
    }
    let merged = d.path().join("merged");
    let m = knockopt::batch::merge(&knockopt::batch::MergeSettings {
        dirs: dirs.clone(),
        out: merged.clone(),
        format: knockopt::output::plot::Format::Svg,
    })
    .unwrap();
    assert_eq!(m.rows.len(), 9);
    assert!(m.warnings.is_empty());
    assert_eq!(
        std::fs::read_to_string(merged.join("summary.csv")).unwrap(),
        std::fs::read_to_string(all.join("summary.csv")).unwrap()
    );
    // The command line merges the same.
    let o = knockopt()
        .arg("merge")
        .args(&dirs)
        .arg("--out")
        .arg(d.path().join("cli-merged"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(
        std::fs::read_to_string(d.path().join("cli-merged/summary.csv")).unwrap(),
        std::fs::read_to_string(all.join("summary.csv")).unwrap()
    );
    for bad in ["0/3", "4/3", "1/0", "x"] {
        let (ok, _, e) = batch(&inp, &d.path().join("bad"), &["--shard", bad]);
        assert!(
            !ok && e.contains("K/N") && e.contains("--shard"),
            "{bad}: {e}"
        );
        assert!(knockopt::batch::parse_shard(bad).is_err(), "{bad}");
    }
    // A shard set in the settings is checked too.
    let e = lib_batch(&inp, &d.path().join("bad"), |s| s.shard = Some((4, 3))).unwrap_err();
    assert!(e.to_string().starts_with("shard:"), "{e}");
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
    // An output path that is a file is named as such (it said "File exists (os error 17)").
    let (ok, _, e) = batch(&inp, &file, &[]);
    assert!(
        !ok && e.contains("a-file: exists and is not a directory"),
        "{e}"
    );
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
    let (keys, files) = completion(&out.join("loops/in_manifest.level"));
    assert_eq!(
        (keys, files.as_str()),
        (
            COMPLETION_KEYS.iter().map(|k| k.to_string()).collect(),
            "tune"
        )
    );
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
    // A live batch holds the lock (here: this test process, through the library).
    let held = knockopt::batch::OutputLock::acquire(&out).unwrap();
    let (ok, _, e) = batch(&inp, &out, &[]);
    assert!(
        !ok && e.contains("another batch")
            && e.contains(&format!("process {}", std::process::id())),
        "{e}"
    );
    assert!(
        !out.join("loops").exists(),
        "work was done despite the lock"
    );
    assert!(held.path().exists(), "the live lock was removed");
    drop(held);
    // A lock file whose holder has ended but whose PID is alive again (a restarted
    // container: PID 1, or here our own PID) is taken over.
    let lock = out.join(".knockopt-batch.lock");
    std::fs::write(
        &lock,
        format!("host old, process {}, started 0", std::process::id()),
    )
    .unwrap();
    let (ok, s, e) = batch(&inp, &out, &[]);
    assert!(ok && e.contains("taking over the stale lock"), "{s}{e}");
}

#[test]
fn two_batches_started_together_on_one_directory_one_runs_one_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let out = d.path().join("out");
    for round in 0..3 {
        let o = out.join(round.to_string());
        let spawn = || {
            knockopt()
                .arg("batch")
                .arg(&inp)
                .arg("--out")
                .arg(&o)
                .args(["--budget", "100"])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        };
        let (a, b) = (spawn(), spawn());
        let (a, b) = (a.wait_with_output().unwrap(), b.wait_with_output().unwrap());
        let refused = |o: &std::process::Output| {
            !o.status.success() && String::from_utf8_lossy(&o.stderr).contains("another batch")
        };
        // The batch takes seconds, so the two overlap: exactly one runs.
        assert!(
            (a.status.success() && refused(&b)) || (b.status.success() && refused(&a)),
            "round {round}: {a:?} {b:?}"
        );
    }
}

/// Run a batch with its default options, then return (input dir, output dir, first summary).
fn done_batch(d: &Path) -> (PathBuf, PathBuf, String) {
    let inp = study(d);
    let out = d.join("out");
    let (ok, _, e) = batch(&inp, &out, &[]);
    assert!(ok, "{e}");
    let sum = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    (inp, out, sum)
}

#[test]
fn a_rerun_with_other_options_or_another_version_redoes_the_loops() {
    let d = tempfile::tempdir().unwrap();
    let (inp, out, first) = done_batch(d.path());
    let costs = [
        "--variability-cost",
        "10",
        "--cost-per-1000-reversals",
        "0.5",
    ];
    let (ok, s, _) = batch(&inp, &out, &costs);
    assert!(ok && s.contains("0 already complete (skipped)"), "{s}");
    let costed = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    assert_ne!(costed, first, "the costs changed nothing in the summary");
    let (ok, s, _) = batch(&inp, &out, &costs);
    assert!(ok && s.contains("8 already complete (skipped)"), "{s}");
    for extra in [
        &["--budget", "41"][..],
        &["--time-limit", "100"],
        &["--format", "png"],
        &["--worst-band"],
        &["--reversal-budget", "500"],
    ] {
        let mut args = costs.to_vec();
        args.extend_from_slice(extra);
        let (_, s, _) = batch(&inp, &out, &args);
        assert!(s.contains("0 already complete (skipped)"), "{extra:?}: {s}");
    }
    // A result recorded by another version of knockopt is redone.
    let (_, s, _) = batch(&inp, &out, &[]);
    assert!(s.contains("0 already complete"), "{s}");
    let r = out.join("loops/in_cstr-d4/result.json");
    let t = std::fs::read_to_string(&r).unwrap();
    let v = format!("knockopt {}", env!("CARGO_PKG_VERSION"));
    assert!(t.contains(&v));
    std::fs::write(&r, t.replace(&v, "knockopt 0.0.0")).unwrap();
    let (_, s, _) = batch(&inp, &out, &[]);
    assert!(s.contains("7 already complete (skipped)"), "{s}");
    assert_eq!(
        std::fs::read_to_string(out.join("summary.csv")).unwrap(),
        first
    );
}

#[test]
fn an_output_directory_inside_the_inputs_is_not_read_as_input() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let out = inp.join("results");
    let (ok, s, e) = batch(&inp, &out, &[]);
    assert!(ok, "{e}");
    let first = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    // The rerun sees the same 9 loops (not front.csv, problem.toml or summaries as loops).
    let (ok, s2, e) = batch(&inp, &out, &[]);
    assert!(ok, "{e}");
    assert!(
        s.contains("9 loop(s)") && s2.contains("9 loop(s), 8 already complete"),
        "{s2}"
    );
    assert!(
        e.contains("skipping") && e.contains("batch output directory"),
        "{e}"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("summary.csv")).unwrap(),
        first
    );
    // Also under another name, as the input of another batch.
    let (ok, s3, _) = batch(&inp, &d.path().join("elsewhere"), &["--budget", "40"]);
    assert!(ok && s3.contains("9 loop(s)"), "{s3}");
}

#[test]
fn an_unreadable_result_is_kept_and_a_failed_rerun_keeps_the_old_result() {
    let d = tempfile::tempdir().unwrap();
    let (inp, out, _) = done_batch(d.path());
    // A read error that is not "missing" (here result.json is a directory: EISDIR; an NFS
    // hiccup looks the same): not redone, nothing deleted, the row says why.
    let ld = out.join("loops/in_cstr-d4");
    let kept = std::fs::read_to_string(ld.join("result.json")).unwrap();
    std::fs::rename(ld.join("result.json"), ld.join("moved.json")).unwrap();
    std::fs::create_dir(ld.join("result.json")).unwrap();
    let (ok, s, _) = batch(&inp, &out, &[]);
    assert!(
        ok && s.contains("7 already complete (skipped), 2 failed"),
        "{s}"
    );
    assert!(s.contains("cannot read the previous result"), "{s}");
    assert!(ld.join("result.json").is_dir() && ld.join("moved.json").is_file());
    std::fs::remove_dir(ld.join("result.json")).unwrap();
    std::fs::rename(ld.join("moved.json"), ld.join("result.json")).unwrap();
    // The problem changes and its rerun fails: the earlier result is moved aside, not lost.
    let f = inp.join("cstr-d4.toml");
    let t = std::fs::read_to_string(&f).unwrap();
    std::fs::write(&f, t.replace("h = 0.01", "h = -0.01")).unwrap();
    let (ok, s, _) = batch(&inp, &out, &[]);
    assert!(ok && s.contains("2 failed"), "{s}");
    assert_eq!(
        std::fs::read_to_string(ld.join("result.previous.json")).unwrap(),
        kept
    );
    assert!(ld.join("error.json").is_file() && !ld.join("result.json").exists());
    // An error that cannot be recorded (error.json is a non-empty directory) says so.
    let bd = out.join("loops/in_broken");
    std::fs::remove_file(bd.join("error.json")).unwrap();
    std::fs::create_dir_all(bd.join("error.json/x")).unwrap();
    let (_, s, _) = batch(&inp, &out, &[]);
    assert!(s.contains("could not be recorded"), "{s}");
}

#[test]
fn merge_refuses_missing_or_repeated_shards_and_reports_a_corrupt_result() {
    let d = tempfile::tempdir().unwrap();
    let inp = study(d.path());
    let mut dirs = Vec::new();
    for k in 1..=3 {
        let o = d.path().join(format!("s{k}"));
        assert!(batch(&inp, &o, &["--shard", &format!("{k}/3")]).0);
        dirs.push(o);
    }
    let merge = |ds: &[&PathBuf]| {
        let o = knockopt()
            .arg("merge")
            .args(ds)
            .arg("--out")
            .arg(d.path().join("m"))
            .output()
            .unwrap();
        (
            o.status.success(),
            String::from_utf8_lossy(&o.stdout).to_string(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let (ok, _, e) = merge(&[&dirs[0], &dirs[2]]);
    assert!(
        !ok && e.contains("incomplete shard set: 2 of 3") && e.contains("summary-shard-2-of-3.csv"),
        "{e}"
    );
    let (ok, _, e) = merge(&[&dirs[0], &dirs[1], &dirs[2], &dirs[1]]);
    assert!(!ok && e.contains("shard 2/3 is given twice"), "{e}");
    // A whole batch beside its shards repeats every loop.
    let all = d.path().join("all");
    assert!(batch(&inp, &all, &[]).0);
    let (ok, _, e) = merge(&[&dirs[0], &dirs[1], &dirs[2], &all]);
    assert!(!ok && e.contains("appears twice"), "{e}");
    // Shards run under other options are refused.
    let other = d.path().join("other2");
    assert!(batch(&inp, &other, &["--shard", "2/3", "--budget", "41"]).0);
    let (ok, _, e) = merge(&[&dirs[0], &other, &dirs[2]]);
    assert!(!ok && e.contains("different options"), "{e}");
    // A corrupt result.json is that loop's error row; the others are merged.
    let sum = std::fs::read_to_string(dirs[0].join("summary-shard-1-of-3.csv")).unwrap();
    let victim = sum
        .lines()
        .skip(1)
        .find(|l| l.contains(",ok,"))
        .unwrap()
        .split(',')
        .next()
        .unwrap()
        .to_string();
    std::fs::write(
        dirs[0].join("loops").join(&victim).join("result.json"),
        "{ \"compl",
    )
    .unwrap();
    let (ok, s, e) = merge(&[&dirs[0], &dirs[1], &dirs[2]]);
    assert!(ok, "{e}");
    assert!(
        s.contains("1 loop(s) could not be read") && s.contains(&victim),
        "{s}"
    );
    let m = std::fs::read_to_string(d.path().join("m/summary.csv")).unwrap();
    let row = m
        .lines()
        .find(|l| l.starts_with(&format!("{victim},")))
        .unwrap();
    assert!(row.contains("corrupt"), "{row}");
    assert_eq!(m.lines().count(), 10);
}
