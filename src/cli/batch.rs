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
    /// cost_per_1000_reversals, variability_cost, op_scale), and directories (walked for *.toml, *.csv).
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
fn collect(p: &Path, skip: Option<&Path>, out: &mut Vec<Job>) -> Result<(), String> {
    let mut files = Vec::new();
    walk(p, skip, &mut files)?;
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

/// Hash of a loop's inputs (file text, tuning options and the batch's [`options_key`]): a
/// finished result counts only for the same inputs.
fn input_hash(file: &Path, job: Option<&DataJob>, options: &str) -> Option<String> {
    let mut text = std::fs::read(file).ok()?;
    if let Some(j) = job {
        text.extend_from_slice(format!("{j:?}").as_bytes());
    }
    text.extend_from_slice(options.as_bytes());
    Some(format!("{:016x}", fnv(&text)))
}

/// Files under `p` (sorted), skipping batch output directories: the `--out` of this run
/// (`skip`) and any directory holding [`knockopt::batch::OUTPUT_MARKER`].
fn walk(p: &Path, skip: Option<&Path>, out: &mut Vec<PathBuf>) -> Result<(), String> {
    if p.is_dir() {
        let is_out = skip.is_some_and(|o| std::fs::canonicalize(p).is_ok_and(|c| c == o));
        if is_out || p.join(knockopt::batch::OUTPUT_MARKER).exists() {
            eprintln!(
                "note: skipping {}: it is a batch output directory, not input",
                p.display()
            );
            return Ok(());
        }
        let mut entries = Vec::new();
        for e in std::fs::read_dir(p)
            .map_err(|e| format!("{}: cannot read directory: {e}", p.display()))?
        {
            entries.push(
                e.map_err(|e| format!("{}: cannot read directory: {e}", p.display()))?
                    .path(),
            );
        }
        entries.sort();
        for e in entries {
            if e.is_dir() || e.extension().is_some_and(|x| x == "toml" || x == "csv") {
                walk(&e, skip, out)?;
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
    let mut row = match job {
        Some(j) => run_data_loop(id, file, j, dir, a),
        None => run_loop_inner(id, file, dir, a, costs),
    };
    if row.status != "ok" {
        // Error rows are recorded too (for merge), but never count as complete. A result
        // of an earlier run is kept as result.previous.json, never deleted.
        let res = std::fs::create_dir_all(dir)
            .map_err(|e| format!("{}: {e}", dir.display()))
            .and_then(|_| {
                let r = dir.join("result.json");
                match std::fs::rename(&r, dir.join("result.previous.json")) {
                    Ok(()) => Ok(()),
                    Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
                    Err(e) => Err(format!("{}: cannot move aside: {e}", r.display())),
                }
            })
            .and_then(|_| write_json(&dir.join("error.json"), &row).map_err(|e| e.to_string()));
        if let Err(e) = res {
            row.status = format!("{}; and this error could not be recorded: {e}", row.status);
        }
    } else if let Err(e) = std::fs::remove_file(dir.join("error.json"))
        && e.kind() != std::io::ErrorKind::NotFound
    {
        row.status = format!(
            "error: {}: an error of an earlier run could not be removed: {e}",
            dir.join("error.json").display()
        );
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
        options: &'a str,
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
    let options = options_key(a);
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
                    problem_hash: input_hash(file, None, &options).unwrap_or_default(),
                    options: &options,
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
            cutoff: knockopt::problem::DEFAULT_CUTOFF,
            max_samples: 200_000,
            max_memory: 4096.0,
            quick: false,
            op_scale: job.op_scale.unwrap_or(1.0),
            duplicate_times: Default::default(),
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
        options: &'a str,
        software: String,
        row: &'a Row,
    }
    let options = options_key(a);
    let res = write_json(
        &dir.join("result.json"),
        &Out {
            complete: true,
            problem_hash: input_hash(file, Some(job), &options).unwrap_or_default(),
            options: &options,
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

/// What an earlier run left for a loop.
enum Previous {
    /// A complete result for the same inputs and options.
    Complete(Box<Row>),
    /// Nothing usable (missing, incomplete, corrupt, or made from other inputs or options):
    /// the loop is run.
    Redo,
    /// `result.json` exists but could not be read (a transient I/O error, permissions): the
    /// loop is neither run nor its result touched; the row says so.
    Unreadable(String),
}

/// What `dir/result.json` holds for this loop under `options` (see [`options_key`]).
fn previous(file: &Path, job: Option<&DataJob>, dir: &Path, options: &str) -> Previous {
    let p = dir.join("result.json");
    let text = match std::fs::read_to_string(&p) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Previous::Redo,
        Err(e) => {
            return Previous::Unreadable(format!(
                "error: {}: cannot read the previous result ({e}); left as it is and not redone: rerun when it is readable, or use --force",
                p.display()
            ));
        }
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return Previous::Redo;
    };
    let same = v["complete"] == true
        && v["options"] == options
        && input_hash(file, job, options).is_some_and(|h| v["problem_hash"] == h);
    match serde_json::from_value(v["row"].clone()) {
        Ok(r) if same => Previous::Complete(Box::new(r)),
        _ => Previous::Redo,
    }
}

/// Every option that changes a loop's result or files, and the software version: a
/// result counts as complete only when made under the same key (stored in result.json).
/// `--shard`, `--force`, `--out` and `--max-memory` change which loops run, not their
/// results, and are left out.
fn options_key(a: &Args) -> String {
    format!(
        "knockopt {}; budget {:?}; variability cost {:?}; cost per 1000 reversals {:?}; time limit {:?}; plot format {:?}",
        env!("CARGO_PKG_VERSION"),
        a.budget,
        a.cost.variability_cost,
        a.cost.cost_per_1000_reversals,
        a.time_limit,
        a.format
    )
}

/// Mark `out` as a batch output (see [`knockopt::batch::OUTPUT_MARKER`]).
fn mark_output(out: &Path) -> Result<(), String> {
    write_atomic(
        &out.join(knockopt::batch::OUTPUT_MARKER),
        b"knockopt batch output: directories holding this file are skipped when batch walks its inputs\n",
    )
    .map_err(|e| e.to_string())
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
    let out_dir = std::fs::canonicalize(&a.out).ok();
    for i in &a.inputs {
        collect(i, out_dir.as_deref(), &mut files)?;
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
    let lock = knockopt::batch::OutputLock::acquire(&a.out).map_err(|e| e.to_string())?;
    if let Some(prev) = &lock.taken_over {
        eprintln!(
            "note: taking over the stale lock {} ({prev}): that batch is no longer running",
            lock.path().display()
        );
    }
    release_lock_on_signal(lock.path());
    mark_output(&a.out)?;
    let options = options_key(&a);
    let pb = super::sweep::progress_bar(files.len() as u64, "loops");
    let skipped = std::sync::atomic::AtomicUsize::new(0);
    let rows: Vec<Row> = files
        .par_iter()
        .map(|(id, f, job)| {
            let dir = a.out.join("loops").join(id);
            let prev = if a.force {
                Previous::Redo
            } else {
                previous(f, job.as_ref(), &dir, &options)
            };
            let r = match prev {
                Previous::Complete(r) => {
                    skipped.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    *r
                }
                Previous::Unreadable(status) => Row {
                    status,
                    ..empty_row(id, f)
                },
                Previous::Redo => run_loop(id, f, job.as_ref(), &dir, &a, &costs),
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

/// One loop's row as merge reads it, with where it came from and the options it was made
/// under (None for error rows and results of versions that did not record them).
struct Merged {
    row: Row,
    source: PathBuf,
    options: Option<String>,
}

fn read_rows(p: &Path, warnings: &mut Vec<String>) -> Result<Vec<Merged>, String> {
    // Rows are re-read from the per-loop JSON files (result.json, or error.json for a loop
    // that failed) named by the summary's first column, so merging does not parse CSV cells.
    let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
    let mut lines = text.lines();
    if lines.next() != Some(HEADER) {
        return Err(format!(
            "{}:1: not a knockopt batch summary of this version (unexpected header)",
            p.display()
        ));
    }
    let dir = p.parent().unwrap_or(Path::new("."));
    let mut rows = Vec::new();
    for (i, l) in lines.enumerate() {
        let cells = knockopt::estimate::data::split_quoted(l);
        let id = cells.first().map(|c| c.trim()).unwrap_or("");
        let file = cells.get(1).map(|c| c.trim()).unwrap_or("");
        if id.is_empty() || id.contains('/') || id.contains('\\') || id.starts_with('.') {
            return Err(format!(
                "{}:{}: '{id}' is not a loop id",
                p.display(),
                i + 2
            ));
        }
        let ld = dir.join("loops").join(id);
        let read = |f: &str| std::fs::read_to_string(ld.join(f)).ok();
        let result = read("result.json");
        let options = result
            .as_deref()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(t).ok())
            .and_then(|v| v["options"].as_str().map(str::to_string));
        let row = match row_from_json(result.as_deref(), read("error.json").as_deref()) {
            Some(r) if r.id == id => r,
            found => {
                let what = if found.is_some() {
                    "holds another loop's result".to_string()
                } else if result.is_some() {
                    "has a corrupt or incomplete result.json and no error.json".to_string()
                } else {
                    "has neither a complete result.json nor an error.json".to_string()
                };
                let status = format!(
                    "error: merge: {} {what}: rerun this loop's batch (or shard)",
                    ld.display()
                );
                warnings.push(format!("{}:{}: loop '{id}': {status}", p.display(), i + 2));
                Row {
                    status,
                    ..empty_row(id, Path::new(file))
                }
            }
        };
        rows.push(Merged {
            row,
            source: p.to_path_buf(),
            options,
        });
    }
    Ok(rows)
}

/// The shard a summary file holds: `summary.csv` is a whole batch (None),
/// `summary-shard-K-of-N.csv` shard K of N. Other names are not summaries.
fn summary_kind(name: &str) -> Option<Option<(usize, usize)>> {
    if name == "summary.csv" {
        return Some(None);
    }
    let kn = name.strip_prefix("summary-shard-")?.strip_suffix(".csv")?;
    let (k, n) = kn.split_once("-of-")?;
    Some(Some((k.parse().ok()?, n.parse().ok()?)))
}

/// Run `merge`.
pub fn merge(a: MergeArgs) -> Result<(), String> {
    let mut rows: Vec<Merged> = Vec::new();
    let mut warnings = Vec::new();
    // Shards seen: (K, N) -> the summary holding it.
    let mut shards: std::collections::BTreeMap<(usize, usize), PathBuf> = Default::default();
    for d in &a.dirs {
        let mut entries = Vec::new();
        for e in std::fs::read_dir(d).map_err(|e| format!("{}: cannot read: {e}", d.display()))? {
            let p = e
                .map_err(|e| format!("{}: cannot read: {e}", d.display()))?
                .path();
            let kind = p
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(summary_kind);
            if let Some(kind) = kind {
                entries.push((p, kind));
            }
        }
        if entries.is_empty() {
            return Err(format!(
                "{}: no summary.csv or summary-shard-K-of-N.csv (is it a batch output directory?)",
                d.display()
            ));
        }
        entries.sort();
        for (p, kind) in entries {
            if let Some(kn) = kind {
                if let Some(first) = shards.insert(kn, p.clone()) {
                    return Err(format!(
                        "shard {}/{} is given twice: {} and {}",
                        kn.0,
                        kn.1,
                        first.display(),
                        p.display()
                    ));
                }
            }
            rows.extend(read_rows(&p, &mut warnings)?);
        }
    }
    // A sharded batch is merged only whole: one N, every K from 1 to N.
    let ns: std::collections::BTreeSet<usize> = shards.keys().map(|k| k.1).collect();
    if ns.len() > 1 {
        return Err(format!(
            "the shards come from different splits (N = {}): merge the shards of one batch",
            ns.iter()
                .map(|n| n.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    if let Some(&n) = ns.first() {
        let missing: Vec<String> = (1..=n)
            .filter(|k| !shards.contains_key(&(*k, n)))
            .map(|k| format!("summary-shard-{k}-of-{n}.csv"))
            .collect();
        if !missing.is_empty() {
            return Err(format!(
                "incomplete shard set: {} of {n} shards given; missing {}",
                n - missing.len(),
                missing.join(", ")
            ));
        }
    }
    rows.sort_by(|x, y| x.row.id.cmp(&y.row.id));
    for w in rows.windows(2) {
        if w[0].row.id == w[1].row.id {
            return Err(format!(
                "loop '{}' appears twice: in {} and in {}; merge each loop once",
                w[0].row.id,
                w[0].source.display(),
                w[1].source.display()
            ));
        }
    }
    // Results made under other options (budget, costs, version) do not belong in one table.
    let mut keys: Vec<(&str, &Merged)> = rows
        .iter()
        .filter_map(|m| Some((m.options.as_deref()?, m)))
        .collect();
    keys.sort_by(|x, y| x.0.cmp(y.0));
    keys.dedup_by(|x, y| x.0 == y.0);
    if keys.len() > 1 {
        return Err(format!(
            "the loops were run under different options; merge results of one batch:\n{}",
            keys.iter()
                .map(|(k, m)| format!("  {k} (e.g. loop '{}' in {})", m.row.id, m.source.display()))
                .collect::<Vec<_>>()
                .join("\n")
        ));
    }
    let rows: Vec<Row> = rows.into_iter().map(|m| m.row).collect();
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    mark_output(&a.out)?;
    write_summary(&a.out, "summary", &rows, a.format.into())?;
    println!(
        "merged {} loop(s) into {}",
        rows.len(),
        a.out.join("summary.csv").display()
    );
    if !warnings.is_empty() {
        println!(
            "{} loop(s) could not be read and are error rows:",
            warnings.len()
        );
        for w in &warnings {
            println!("  {w}");
        }
    }
    Ok(())
}
