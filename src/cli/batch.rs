//! `knockopt batch INPUTS... --out DIR` and `knockopt merge DIR... --out DIR`.

use std::path::{Path, PathBuf};

use knockopt::batch::{DataJob, HEADER, Row, is_manifest, parse_manifest, row_from_json};
use knockopt::optimize::search::Costs;
use knockopt::problem::{LoopConfig, ProcessConfig, load};
use knockopt::report::plot::{Scatter, ScatterPanel, save};
use knockopt::report::{write_atomic, write_json};
use rayon::prelude::*;

/// Arguments of `batch`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Problem files (TOML), data CSVs (`t,sp,pv,op`: tuned as by `knockopt tune`),
    /// manifest CSVs (a `file` column and optional loop_type, kc, ti, action, columns, ts,
    /// cost_per_1000_reversals, variability_cost), and directories (walked for *.toml, *.csv).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Output directory: loops/<id>/{result.json, front.csv}, summary.csv, summary.md, plot.
    #[arg(long)]
    pub out: PathBuf,
    /// Evaluation budget per loop (default: each problem's [optimize] budget, else 500).
    #[arg(long)]
    pub budget: Option<usize>,
    #[command(flatten)]
    pub cost: super::optimize::CostArgs,
    /// Per loop: stop starting new optimiser batches after this many seconds.
    #[arg(long)]
    pub time_limit: Option<f64>,
    /// Refuse batches whose loops in flight would take more memory than this (MB,
    /// estimated from the budget and the thread count).
    #[arg(long, default_value_t = 4096.0)]
    pub max_memory: f64,
    /// Run only slice K of N (1-based): loop i (in sorted order) belongs to shard i mod N + 1.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
    /// Redo loops whose results are already complete.
    #[arg(long)]
    pub force: bool,
    /// Format of the comparison plot.
    #[arg(long, value_enum, default_value = "svg")]
    pub format: super::sweep::PlotFormat,
}

/// Arguments of `merge`.
#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// Batch output directories (shards) to combine.
    #[arg(required = true)]
    pub dirs: Vec<PathBuf>,
    /// Where the merged summary goes.
    #[arg(long)]
    pub out: PathBuf,
    /// Format of the comparison plot.
    #[arg(long, value_enum, default_value = "svg")]
    pub format: super::sweep::PlotFormat,
}

/// Parse `K/N`.
pub fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("--shard takes K/N with 1 <= K <= N, e.g. 2/8; got '{s}'");
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let k: usize = k.trim().parse().map_err(|_| bad())?;
    let n: usize = n.trim().parse().map_err(|_| bad())?;
    if n == 0 || k == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

/// One loop of a batch: its id, its file, and for a data CSV the tuning options.
pub type Job = (String, PathBuf, Option<DataJob>);

/// Collect the loops under `p` with their ids (the input directory's name and the relative
/// path for files found in a directory, the file stem for a file given directly): problem
/// files (*.toml), data CSVs (tuned with `knockopt tune`), and manifests (CSVs with a `file`
/// column, one loop per row).
fn collect(p: &Path, out: &mut Vec<Job>) -> Result<(), String> {
    let mut files = Vec::new();
    walk(p, &mut files)?;
    for f in files {
        let id = if p.is_dir() {
            let name = p
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
            let rel = f.strip_prefix(p).unwrap_or(&f);
            loop_id(&Path::new(&name).join(rel))
        } else {
            loop_id(Path::new(f.file_name().unwrap_or_default()))
        };
        let is_csv = f.extension().is_some_and(|x| x == "csv");
        if is_csv && p.is_dir() && is_summary(&f) {
            continue; // a batch summary found while walking (e.g. problems/batch/summary.csv)
        }
        if is_csv && is_manifest(&f) {
            for (file, job) in parse_manifest(&f)? {
                let stem = file.file_name().unwrap_or_default().to_owned();
                let id = format!("{id}.{}", loop_id(Path::new(&stem)));
                let job = file.extension().is_some_and(|x| x == "csv").then_some(job);
                out.push((id, file, job));
            }
        } else {
            out.push((id, f, is_csv.then(DataJob::default)));
        }
    }
    Ok(())
}

/// Whether a CSV is a batch summary: its header is [`HEADER`], or that of an older
/// version's summary (`id,file,status,...`; older summaries lack later columns), so a
/// directory holding one is not read as a manifest.
fn is_summary(p: &Path) -> bool {
    use std::io::BufRead;
    std::fs::File::open(p)
        .ok()
        .and_then(|f| std::io::BufReader::new(f).lines().next()?.ok())
        .is_some_and(|h| {
            let h = h.trim_end();
            h == HEADER || h.starts_with("id,file,status,process,valve,")
        })
}

/// Hash of a loop's inputs (file text and tuning options): a finished result counts only
/// for the same inputs.
fn input_hash(file: &Path, job: Option<&DataJob>) -> Option<String> {
    let mut text = std::fs::read(file).ok()?;
    if let Some(j) = job {
        text.extend_from_slice(format!("{j:?}").as_bytes());
    }
    Some(format!("{:016x}", fnv(&text)))
}

fn walk(p: &Path, out: &mut Vec<PathBuf>) -> Result<(), String> {
    if p.is_dir() {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(p)
            .map_err(|e| format!("{}: cannot read directory: {e}", p.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .collect();
        entries.sort();
        for e in entries {
            if e.is_dir() || e.extension().is_some_and(|x| x == "toml" || x == "csv") {
                walk(&e, out)?;
            }
        }
        Ok(())
    } else if p.exists() {
        out.push(p.to_path_buf());
        Ok(())
    } else {
        Err(format!("{}: no such file or directory", p.display()))
    }
}

/// Loop id from the path: the path with separators replaced, safe as a directory name.
fn loop_id(p: &Path) -> String {
    let s = p.to_string_lossy();
    let s = s
        .trim_start_matches("./")
        .trim_end_matches(".toml")
        .trim_end_matches(".csv");
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn fnv(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf29ce484222325u64, |h, b| {
        (h ^ *b as u64).wrapping_mul(0x100000001b3)
    })
}

fn opt<T: ToString>(v: &Option<T>) -> String {
    v.as_ref().map_or(String::new(), |x| x.to_string())
}

fn csv_cell(s: &str) -> String {
    if s.contains(',') || s.contains('"') || s.contains('\n') {
        format!("\"{}\"", s.replace('"', "\"\"").replace('\n', " "))
    } else {
        s.to_string()
    }
}

fn to_csv(rows: &[Row]) -> String {
    let mut s = format!("{HEADER}\n");
    for r in rows {
        s += &[
            csv_cell(&r.id),
            csv_cell(&r.file),
            csv_cell(&r.status),
            csv_cell(&r.process),
            csv_cell(&r.valve),
            opt(&r.d),
            opt(&r.a),
            opt(&r.tau),
            opt(&r.hk),
            opt(&r.ise_ratio),
            opt(&r.reversals_per_hour),
            opt(&r.cost_per_hour),
            opt(&r.off_reversals_per_hour),
            opt(&r.heuristic_ise_ratio),
            opt(&r.heuristic_reversals_per_hour),
            csv_cell(&r.basis),
        ]
        .join(",");
        s.push('\n');
    }
    s
}

fn to_md(rows: &[Row]) -> String {
    let mut s = String::from(
        "| loop | process | valve / verdict | d (%) | recommended a (%), tau, hk (samples) | ISE ratio | reversals/h | cost/h | knocker off reversals/h | heuristic ISE ratio, reversals/h | basis | status |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let f = |v: Option<f64>, p: usize| v.map_or("-".to_string(), |x| format!("{x:.p$}"));
    for r in rows {
        let rec = match (r.a, r.tau, r.hk) {
            (Some(a), Some(t), Some(h)) => format!("{a:.4}, {t}, {h}"),
            _ if r.status == "ok" => "no knocker".into(),
            _ => "-".into(),
        };
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {}, {} | {} | {} |\n",
            r.id,
            r.process,
            r.valve,
            f(r.d, 3),
            rec,
            f(r.ise_ratio, 4),
            f(r.reversals_per_hour, 0),
            f(r.cost_per_hour, 3),
            f(r.off_reversals_per_hour, 0),
            f(r.heuristic_ise_ratio, 4),
            f(r.heuristic_reversals_per_hour, 0),
            r.basis.replace('|', "/"),
            r.status.replace('|', "/").replace('\n', " ")
        );
    }
    s
}

fn process_kind(cfg: &LoopConfig) -> String {
    match &cfg.process {
        ProcessConfig::Lti(l) => {
            let mut s = format!("LTI order {}", l.n);
            if l.integrators > 0 {
                s += ", integrating";
            }
            if l.dead_time > 0.0 {
                s += ", dead time";
            }
            s
        }
        ProcessConfig::Cstr(_) => "CSTR".into(),
    }
}

fn run_loop(
    id: &str,
    file: &Path,
    job: Option<&DataJob>,
    dir: &Path,
    a: &Args,
    costs: &Costs,
) -> Row {
    let row = match job {
        Some(j) => run_data_loop(id, file, j, dir, a),
        None => run_loop_inner(id, file, dir, a, costs),
    };
    if row.status != "ok" {
        // Error rows are recorded too (for merge), but never count as complete.
        let _ = std::fs::create_dir_all(dir).and_then(|_| {
            let _ = std::fs::remove_file(dir.join("result.json"));
            write_json(&dir.join("error.json"), &row).map_err(std::io::Error::other)
        });
    } else {
        let _ = std::fs::remove_file(dir.join("error.json"));
    }
    row
}

fn run_loop_inner(id: &str, file: &Path, dir: &Path, a: &Args, costs: &Costs) -> Row {
    let mut row = empty_row(id, file);
    let cfg = match load(file) {
        Ok(c) => c,
        Err(e) => {
            row.status = format!("error: {e}");
            return row;
        }
    };
    row.process = process_kind(&cfg);
    row.valve = cfg.valve.describe();
    row.d = Some(cfg.knocker.d_estimate);
    let settings = knockopt::optimize::run::OptimizeSettings {
        overrides: knockopt::optimize::RawOptimize {
            budget: a.budget,
            ..Default::default()
        },
        costs: *costs,
        time_limit: a.time_limit,
        source: file.display().to_string(),
        ..Default::default()
    };
    let run = match isolated(id, "optimising", || {
        knockopt::optimize::run::run(&cfg, &settings)
            .map_err(|e| super::optimize::flag_error(file, e))
    }) {
        Ok(x) => x,
        Err(status) => {
            row.status = status;
            return row;
        }
    };
    let v = &run.validation;
    row.off_reversals_per_hour = Some(v.baseline_reversals_per_hour);
    if let Some(i) = v.heuristic {
        let f = run.reported(i);
        row.heuristic_ise_ratio = Some(f.ise_ratio.mean);
        row.heuristic_reversals_per_hour = Some(f.reversals_per_hour.mean);
    }
    // One rule (the library's): the cost-weighted pick when a quality value is given,
    // else the knee; validated figures.
    if let Some(k) = run.recommended() {
        let c = &v.candidates[k];
        row.a = Some(c.setting.a);
        row.tau = Some(c.setting.tau);
        row.hk = Some(c.setting.hk);
        let f = run.reported(k);
        row.ise_ratio = Some(f.ise_ratio.mean);
        row.reversals_per_hour = Some(f.reversals_per_hour.mean);
        row.cost_per_hour = Some(run.hourly_cost(k));
    }
    row.basis = super::tune::run_basis(&run);
    let oc = &run.optimizer;
    #[derive(serde::Serialize)]
    struct Out<'a> {
        complete: bool,
        problem_hash: String,
        software: String,
        row: &'a Row,
        optimizer: &'a knockopt::optimize::OptimizeConfig,
        scenarios: usize,
        validation_scenarios: usize,
        front: Vec<&'a knockopt::optimize::validate::Candidate>,
        hypervolume: f64,
        validation_hypervolume: f64,
    }
    let front: Vec<_> = v.front.iter().map(|&k| &v.candidates[k]).collect();
    row.status = "ok".into();
    let res = std::fs::create_dir_all(dir)
        .map_err(|e| format!("{}: cannot create: {e}", dir.display()))
        .and_then(|_| {
            // The run's own files (the same layout as `optimize` and as a data loop's
            // `tune/`): front.csv, evaluations.csv, result.json, front plot.
            run.write_dir(&dir.join("optimize"), a.format.into())
                .map(|_| ())
                .map_err(|e| e.to_string())
        })
        .and_then(|_| {
            write_atomic(&dir.join("front.csv"), run.front_csv().as_bytes())
                .map_err(|e| e.to_string())
        })
        .and_then(|_| {
            // result.json last: its presence marks the loop complete.
            write_json(
                &dir.join("result.json"),
                &Out {
                    complete: true,
                    problem_hash: input_hash(file, None).unwrap_or_default(),
                    software: format!("knockopt {}", env!("CARGO_PKG_VERSION")),
                    row: &row,
                    optimizer: oc,
                    scenarios: run.training.len(),
                    validation_scenarios: v.scenarios.len(),
                    front,
                    hypervolume: run.search.hypervolume,
                    validation_hypervolume: v.hypervolume,
                },
            )
            .map_err(|e| e.to_string())
        });
    if let Err(e) = res {
        row.status = format!("error: {e}");
    }
    row
}

/// Tune one data CSV (`knockopt tune` into `dir/tune/`) and record its row; the
/// completion marker `dir/result.json` is written last.
fn run_data_loop(id: &str, file: &Path, job: &DataJob, dir: &Path, a: &Args) -> Row {
    let mut row = empty_row(id, file);
    let mut cost = a.cost.clone();
    if let Some(c) = job.cost_per_1000_reversals {
        cost.cost_per_1000_reversals = c;
    }
    if let Some(v) = job.variability_cost {
        cost.variability_cost = Some(v);
    }
    let loop_type = job.loop_type.as_deref().unwrap_or("other");
    let ta = super::tune::Args {
        data: super::estimate::DataArgs {
            file: file.to_path_buf(),
            loop_type: <knockopt::estimate::shape::LoopType as clap::ValueEnum>::from_str(
                loop_type, true,
            )
            .unwrap_or(knockopt::estimate::shape::LoopType::Other),
            columns: job.columns.clone().unwrap_or_else(|| "t,sp,pv,op".into()),
            ts: job.ts,
            from: None,
            to: None,
            missing: knockopt::estimate::data::Missing::Reject,
            cutoff: 0.5,
            max_samples: 200_000,
            max_memory: 4096.0,
            quick: false,
        },
        kc: job.kc,
        ti: job.ti,
        action: job.action.as_deref().map(|x| {
            if x == "direct" {
                super::tune::ActionArg::Direct
            } else {
                super::tune::ActionArg::Reverse
            }
        }),
        budget: a.budget.unwrap_or(300),
        seeds: "0..3".into(),
        cost: cost.clone(),
        out: dir.join("tune"),
        format: super::sweep::PlotFormat::Svg,
    };
    row.process = format!("data ({loop_type})");
    let t = match isolated(id, "tuning", || super::tune::tune(&ta, false)) {
        Ok(t) => t,
        Err(status) => {
            row.status = status;
            return row;
        }
    };
    row.valve = t.verdict.clone();
    row.d = t.d;
    if let Some(p) = &t.process {
        row.process = format!("data ({loop_type}): {p}");
    }
    row.off_reversals_per_hour = t.off_reversals;
    if let Some(h) = &t.heuristic {
        row.heuristic_ise_ratio = Some(h.ise_ratio).filter(|x| x.is_finite());
        row.heuristic_reversals_per_hour = Some(h.reversals_per_hour).filter(|x| x.is_finite());
    }
    row.basis = t.basis.clone();
    if t.pick.is_none()
        && t.basis.starts_with("heuristic only")
        && let Some(h) = &t.heuristic
    {
        row.a = Some(h.a);
        row.tau = Some(h.tau_samples);
        row.hk = Some(h.hk_samples);
    }
    if let Some(p) = &t.pick {
        row.a = Some(p.a);
        row.tau = Some(p.tau_samples);
        row.hk = Some(p.hk_samples);
        row.ise_ratio = Some(p.ise_ratio);
        row.reversals_per_hour = Some(p.reversals_per_hour);
        row.cost_per_hour =
            Some(super::optimize::costs(&cost).hourly(p.reversals_per_hour, p.ise_ratio));
    }
    row.status = "ok".into();
    #[derive(serde::Serialize)]
    struct Out<'a> {
        complete: bool,
        problem_hash: String,
        software: String,
        row: &'a Row,
    }
    let res = write_json(
        &dir.join("result.json"),
        &Out {
            complete: true,
            problem_hash: input_hash(file, Some(job)).unwrap_or_default(),
            software: format!("knockopt {}", env!("CARGO_PKG_VERSION")),
            row: &row,
        },
    );
    if let Err(e) = res {
        row.status = format!("error: {e}");
    }
    row
}

/// Fault injection for the reliability tests: `KNOCKOPT_FAULT_PANIC=<loop id>` makes that
/// loop's worker panic, as a bug would.
fn inject_fault(id: &str) {
    if std::env::var("KNOCKOPT_FAULT_PANIC").is_ok_and(|v| v == id) {
        panic!("injected fault in loop {id} (KNOCKOPT_FAULT_PANIC)");
    }
}

/// Run one loop's work with panics caught (and the fault-injection hook); an error or a
/// panic becomes the row's status text.
fn isolated<T>(id: &str, doing: &str, f: impl FnOnce() -> Result<T, String>) -> Result<T, String> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        inject_fault(id);
        f()
    })) {
        Ok(Ok(x)) => Ok(x),
        Ok(Err(e)) => Err(format!("error: {e}")),
        Err(_) => Err(format!(
            "error: internal panic while {doing} this loop (a bug: please report it)"
        )),
    }
}

fn empty_row(id: &str, file: &Path) -> Row {
    Row {
        id: id.to_string(),
        file: file.display().to_string(),
        status: String::new(),
        process: String::new(),
        valve: String::new(),
        d: None,
        a: None,
        tau: None,
        hk: None,
        ise_ratio: None,
        reversals_per_hour: None,
        cost_per_hour: None,
        off_reversals_per_hour: None,
        heuristic_ise_ratio: None,
        heuristic_reversals_per_hour: None,
        basis: String::new(),
    }
}

/// A finished loop's row, if `dir/result.json` is complete and for the same problem text.
fn finished(file: &Path, job: Option<&DataJob>, dir: &Path) -> Option<Row> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("result.json")).ok()?).ok()?;
    if v["complete"] != true || v["problem_hash"] != input_hash(file, job)? {
        return None;
    }
    serde_json::from_value(v["row"].clone()).ok()
}

struct Lock(PathBuf);

/// Whether process `pid` is running (Unix: signal 0; elsewhere assumed running).
fn process_alive(pid: u32) -> bool {
    #[cfg(unix)]
    {
        // SAFETY: kill with signal 0 only checks for the process; no signal is sent.
        let r = unsafe { libc::kill(pid as libc::pid_t, 0) };
        r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
    }
    #[cfg(not(unix))]
    {
        let _ = pid;
        true
    }
}

/// Create the lock file (holding our PID). A lock whose process is gone (a batch killed by
/// SIGKILL or a crash) is stale: it is removed with a message and taken over.
fn take_lock(lock_path: &Path, out: &Path) -> Result<(), String> {
    use std::io::Write;
    for _ in 0..2 {
        match std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(lock_path)
        {
            Ok(mut f) => {
                let _ = write!(f, "{}", std::process::id());
                return Ok(());
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let pid = std::fs::read_to_string(lock_path)
                    .ok()
                    .and_then(|t| t.trim().parse::<u32>().ok());
                match pid {
                    Some(p) if !process_alive(p) => {
                        eprintln!(
                            "note: removing the stale lock {} of batch process {p}, which is not running",
                            lock_path.display()
                        );
                        let _ = std::fs::remove_file(lock_path);
                    }
                    _ => {
                        return Err(format!(
                            "{}: another batch{} is writing to this directory (lock file {}); if none is running, delete the lock file",
                            out.display(),
                            pid.map_or(String::new(), |p| format!(" (process {p})")),
                            lock_path.display()
                        ));
                    }
                }
            }
            Err(e) => {
                return Err(format!(
                    "{}: the output directory is not writable: {e}",
                    out.display()
                ));
            }
        }
    }
    Err(format!(
        "{}: could not take the lock {}",
        out.display(),
        lock_path.display()
    ))
}

#[cfg(unix)]
static LOCK_PATH: std::sync::OnceLock<std::ffi::CString> = std::sync::OnceLock::new();

#[cfg(unix)]
extern "C" fn on_signal(sig: libc::c_int) {
    // Only async-signal-safe calls: unlink the lock, then exit with 128 + signal. Results
    // already written are complete (atomic renames); temporary files of a write in progress
    // are ignored and overwritten by the rerun.
    if let Some(p) = LOCK_PATH.get() {
        // SAFETY: unlink and _exit are async-signal-safe; the path outlives the process.
        unsafe {
            libc::unlink(p.as_ptr());
        }
    }
    unsafe { libc::_exit(128 + sig) }
}

/// On SIGINT or SIGTERM remove the lock and exit (a rerun then resumes).
fn release_lock_on_signal(lock_path: &Path) {
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        if let Ok(c) = std::ffi::CString::new(lock_path.as_os_str().as_bytes()) {
            let _ = LOCK_PATH.set(c);
            // SAFETY: installing a handler that only calls async-signal-safe functions.
            unsafe {
                libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
                libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
            }
        }
    }
    #[cfg(not(unix))]
    let _ = lock_path;
}

impl Drop for Lock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn write_summary(
    out: &Path,
    name: &str,
    rows: &[Row],
    fmt: knockopt::report::plot::Format,
) -> Result<(), String> {
    write_atomic(&out.join(format!("{name}.csv")), to_csv(rows).as_bytes())
        .map_err(|e| e.to_string())?;
    write_atomic(&out.join(format!("{name}.md")), to_md(rows).as_bytes())
        .map_err(|e| e.to_string())?;
    // Every recommended setting, coloured by its loop's band; up to 12 loops also get a
    // labelled marker (process type and id).
    let pts: Vec<(f64, f64, f64)> = rows
        .iter()
        .filter_map(|r| Some((r.reversals_per_hour?, r.ise_ratio?.log10(), r.d?)))
        .collect();
    let marks: Vec<(f64, f64, String)> = if pts.len() <= 12 {
        rows.iter()
            .filter_map(|r| {
                Some((
                    r.reversals_per_hour?,
                    r.ise_ratio?.log10(),
                    format!("{}: {}", r.process, r.id),
                ))
            })
            .collect()
    } else {
        Vec::new()
    };
    let fig = Scatter {
        title: format!("{} loops: recommended settings by process type", rows.len()),
        c_label: "stiction band d (% of span)".into(),
        panels: vec![ScatterPanel {
            caption: "predicted quality against wear".into(),
            x_label: "stem reversals per hour".into(),
            y_label: "log10 (ISE_knocker / ISE_PI)".into(),
            background: vec![],
            points: pts,
            marks,
        }],
    };
    save(&fig, &out.join(format!("{name}.{}", fmt.ext()))).map_err(|e| e.to_string())
}

/// Run `batch`.
pub fn run(a: Args) -> Result<(), String> {
    let costs = super::optimize::costs(&a.cost);
    knockopt::optimize::run::check_costs(&costs)
        .map_err(|e| super::optimize::flag_error(std::path::Path::new("batch"), e))?;
    if let Some(t) = a.time_limit
        && (!t.is_finite() || t <= 0.0 || t > knockopt::optimize::run::MAX_TIME_LIMIT)
    {
        return Err(format!(
            "--time-limit: must be a number of seconds in (0, {}], got {t}",
            knockopt::optimize::run::MAX_TIME_LIMIT
        ));
    }
    let shard = a.shard.as_deref().map(parse_shard).transpose()?;
    let mut files: Vec<Job> = Vec::new();
    for i in &a.inputs {
        collect(i, &mut files)?;
    }
    files.sort_by(|x, y| (&x.0, &x.1).cmp(&(&y.0, &y.1)));
    files.dedup_by(|x, y| x.0 == y.0 && x.1 == y.1);
    if files.is_empty() {
        return Err(
            "no loops among the inputs (problem files *.toml, data or manifest CSVs)".into(),
        );
    }
    for w in files.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(format!(
                "two inputs have the same loop id '{}' ({} and {}): rename one",
                w[0].0,
                w[0].1.display(),
                w[1].1.display()
            ));
        }
    }
    let files: Vec<Job> = match shard {
        Some((k, n)) => files
            .into_iter()
            .enumerate()
            .filter(|(i, _)| i % n == k - 1)
            .map(|(_, f)| f)
            .collect(),
        None => files,
    };
    if let Some(t) = a.time_limit
        && !(t.is_finite() && t > 0.0)
    {
        return Err(format!(
            "--time-limit must be a finite number of seconds > 0, got {t}"
        ));
    }
    // Loops in flight (one per thread) each hold their evaluations (budget x scenarios of
    // them, 16 scenarios assumed at most) and every loop its summary row.
    let threads = rayon::current_num_threads() as f64;
    let per_eval = std::mem::size_of::<knockopt::optimize::objective::Evaluation>() as f64;
    knockopt::report::memory_guard(
        &format!("the batch of {} loops", files.len()),
        threads * a.budget.unwrap_or(500) as f64 * 16.0 * per_eval + files.len() as f64 * 4096.0,
        a.max_memory,
    )?;
    // Fail fast: the output directory must be writable, and no other batch may use it.
    std::fs::create_dir_all(&a.out).map_err(|e| {
        format!(
            "{}: cannot create the output directory: {e}",
            a.out.display()
        )
    })?;
    let lock_path = a.out.join(".knockopt-batch.lock");
    take_lock(&lock_path, &a.out)?;
    let _lock = Lock(lock_path.clone());
    release_lock_on_signal(&lock_path);
    let pb = super::sweep::progress_bar(files.len() as u64, "loops");
    let skipped = std::sync::atomic::AtomicUsize::new(0);
    let rows: Vec<Row> = files
        .par_iter()
        .map(|(id, f, job)| {
            let dir = a.out.join("loops").join(id);
            let r = match (!a.force)
                .then(|| finished(f, job.as_ref(), &dir))
                .flatten()
            {
                Some(r) => {
                    skipped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    r
                }
                None => run_loop(id, f, job.as_ref(), &dir, &a, &costs),
            };
            pb.inc(1);
            r
        })
        .collect();
    pb.finish_and_clear();
    let name = match shard {
        Some((k, n)) => format!("summary-shard-{k}-of-{n}"),
        None => "summary".into(),
    };
    write_summary(&a.out, &name, &rows, a.format.into())?;
    let failed = rows.iter().filter(|r| r.status != "ok").count();
    println!(
        "batch: {} loop(s), {} already complete (skipped), {} failed; wrote {name}.csv, {name}.md and the plot in {}",
        rows.len(),
        skipped.into_inner(),
        failed,
        a.out.display()
    );
    for r in rows.iter().filter(|r| r.status != "ok") {
        println!("  {}: {}", r.id, r.status);
    }
    Ok(())
}

fn read_rows(p: &Path) -> Result<Vec<Row>, String> {
    // Rows are re-read from the per-loop JSON files (result.json, or error.json for a loop
    // that failed) named by the summary's first column, so merging does not parse CSV cells.
    let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
    let mut lines = text.lines();
    if lines.next() != Some(HEADER) {
        return Err(format!(
            "{}:1: not a knockopt batch summary (unexpected header)",
            p.display()
        ));
    }
    let dir = p.parent().unwrap_or(Path::new("."));
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let id = l.split(',').next().unwrap_or("");
        let ld = dir.join("loops").join(id);
        let read = |f: &str| std::fs::read_to_string(ld.join(f)).ok();
        let row = row_from_json(
            read("result.json").as_deref(),
            read("error.json").as_deref(),
        );
        rows.push(row.ok_or_else(|| {
            format!(
                "{}:{}: loop '{id}' has neither a complete result.json nor an error.json in {}",
                p.display(),
                i + 2,
                ld.display()
            )
        })?);
    }
    Ok(rows)
}

/// Run `merge`.
pub fn merge(a: MergeArgs) -> Result<(), String> {
    let mut rows = Vec::new();
    for d in &a.dirs {
        let mut found = false;
        let mut entries: Vec<PathBuf> = std::fs::read_dir(d)
            .map_err(|e| format!("{}: cannot read: {e}", d.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .is_some_and(|n| n.starts_with("summary") && n.ends_with(".csv"))
            })
            .collect();
        entries.sort();
        for p in entries {
            found = true;
            rows.extend(read_rows(&p)?);
        }
        if !found {
            return Err(format!(
                "{}: no summary*.csv (is it a batch output directory?)",
                d.display()
            ));
        }
    }
    rows.sort_by(|x, y| x.id.cmp(&y.id).then(x.file.cmp(&y.file)));
    rows.dedup_by(|x, y| x.id == y.id);
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    write_summary(&a.out, "summary", &rows, a.format.into())?;
    println!(
        "merged {} loop(s) into {}",
        rows.len(),
        a.out.join("summary.csv").display()
    );
    Ok(())
}
