//! The batch runner: collect loops from the inputs (problem files, data CSVs, manifests,
//! directories), skip those complete under the same inputs and options, run the rest in
//! parallel with each loop's failure isolated to its row, and write the summary. Progress
//! and notes reach the caller through an [`Observer`].

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::{DataJob, HEADER, OUTPUT_MARKER, OutputLock, Row, is_manifest, parse_manifest};
use crate::error::{BatchError, ValueError};
use crate::estimate::shape::LoopType;
use crate::estimate::workflow::{DataSettings, parse_columns};
use crate::optimize::search::Costs;
use crate::output::plot::{Format, Scatter, ScatterPanel, save};
use crate::output::{write_atomic, write_json};
use crate::problem::{Action, LoopConfig, ProcessConfig, load};
use crate::tune::TuneSettings;

/// Default of [`BatchSettings::max_memory_mb`].
pub const DEFAULT_MAX_MEMORY_MB: f64 = 4096.0;

/// A batch study: which loops, where the results go, and the options every loop shares.
#[derive(Debug, Clone)]
pub struct BatchSettings {
    /// Problem files (TOML), data CSVs (`t,sp,pv,op`: tuned as by [`crate::tune::run()`]),
    /// manifest CSVs (a `file` column and optional per-loop options), and directories
    /// (walked for `*.toml`, `*.csv`).
    pub inputs: Vec<PathBuf>,
    /// Output directory: `loops/<id>/result.json` (the completion record) with the run's files
    /// in `loops/<id>/optimize/` or `loops/<id>/tune/`, the summary and its plot.
    pub out: PathBuf,
    /// Evaluation budget per loop (None: each problem's `[optimize]` budget, else 500; 300
    /// for data loops).
    pub budget: Option<usize>,
    /// Costs of the cost-weighted pick (a manifest row may override them for its loop).
    pub costs: Costs,
    /// Per loop: stop starting new optimiser batches after this many seconds.
    pub time_limit: Option<f64>,
    /// Refuse batches whose loops in flight would take more memory than this (MB).
    pub max_memory_mb: f64,
    /// Run only shard K of N (1-based): loop i (sorted) belongs to shard i mod N + 1.
    pub shard: Option<(usize, usize)>,
    /// Redo loops whose results are already complete.
    pub force: bool,
    /// Format of the plots.
    pub format: Format,
}

impl Default for BatchSettings {
    /// No inputs yet (`check` refuses an empty list), output `batch-out`.
    fn default() -> Self {
        BatchSettings::new(Vec::new(), "batch-out")
    }
}

impl BatchSettings {
    /// The defaults for these inputs and output directory.
    pub fn new(inputs: Vec<PathBuf>, out: impl Into<PathBuf>) -> Self {
        BatchSettings {
            inputs,
            out: out.into(),
            budget: None,
            costs: Costs::default(),
            time_limit: None,
            max_memory_mb: DEFAULT_MAX_MEMORY_MB,
            shard: None,
            force: false,
            format: Format::Svg,
        }
    }

    /// Check the options (costs, time limit, shard, memory limit) before any loop runs.
    pub fn check(&self) -> Result<(), BatchError> {
        if self.inputs.is_empty() {
            return Err(ValueError::new(
                "inputs",
                "none given (problem files, data CSVs, manifests or directories)",
            )
            .into());
        }
        crate::optimize::run::check_costs(&self.costs)?;
        if let Some(t) = self.time_limit
            && (!t.is_finite() || t <= 0.0 || t > crate::optimize::run::MAX_TIME_LIMIT)
        {
            return Err(ValueError::new(
                "time_limit",
                format!(
                    "must be a number of seconds in (0, {}], got {}",
                    crate::optimize::run::MAX_TIME_LIMIT,
                    crate::fmt::Exact(t)
                ),
            )
            .into());
        }
        if let Some((k, n)) = self.shard
            && !shard_valid(k, n)
        {
            return Err(
                ValueError::new("shard", format!("K/N needs 1 <= K <= N, got {k}/{n}")).into(),
            );
        }
        crate::output::check_memory_limit(self.max_memory_mb)?;
        Ok(())
    }
}

/// What a batch reports while it runs (implemented by the command line's progress bar).
pub trait Observer: Sync {
    /// Something the user should know (a skipped output directory, a stale lock taken over).
    fn note(&self, _message: &str) {}
    /// The loops to do are known.
    fn start(&self, _loops: usize) {}
    /// One loop is done (run, skipped or failed).
    fn loop_done(&self) {}
}

/// An observer that ignores everything.
pub struct NoObserver;

impl Observer for NoObserver {}

/// What a batch did.
#[derive(Debug, Clone)]
pub struct BatchSummary {
    /// Every loop's row, in loop-id order.
    pub rows: Vec<Row>,
    /// Loops complete from an earlier run (not redone).
    pub skipped: usize,
    /// Summary name: `summary` or `summary-shard-K-of-N`.
    pub name: String,
    /// The output directory.
    pub out: PathBuf,
}

impl BatchSummary {
    /// Loops whose row is an error.
    pub fn failed(&self) -> usize {
        self.rows.iter().filter(|r| r.status != "ok").count()
    }
}

impl std::fmt::Display for BatchSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "batch: {} loop(s), {} already complete (skipped), {} failed; wrote {name}.csv, {name}.md and the plot in {}",
            self.rows.len(),
            self.skipped,
            self.failed(),
            self.out.display(),
            name = self.name
        )?;
        for r in self.rows.iter().filter(|r| r.status != "ok") {
            writeln!(f, "  {}: {}", r.id, r.status)?;
        }
        Ok(())
    }
}

/// Whether shard K of N exists: 1 <= K <= N.
fn shard_valid(k: usize, n: usize) -> bool {
    (1..=n).contains(&k)
}

/// Parse a shard `K/N` (1 <= K <= N).
pub fn parse_shard(s: &str) -> Result<(usize, usize), ValueError> {
    let bad = || {
        ValueError::new(
            "shard",
            format!("takes K/N with 1 <= K <= N, e.g. 2/8; got '{s}'"),
        )
    };
    let (k, n) = s.split_once('/').ok_or_else(bad)?;
    let k: usize = k.trim().parse().map_err(|_| bad())?;
    let n: usize = n.trim().parse().map_err(|_| bad())?;
    if !shard_valid(k, n) {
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
fn collect(
    p: &Path,
    skip: Option<&Path>,
    out: &mut Vec<Job>,
    obs: &dyn Observer,
) -> Result<(), BatchError> {
    let mut files = Vec::new();
    walk(p, skip, &mut files, obs)?;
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
/// (`skip`) and any directory holding [`crate::batch::OUTPUT_MARKER`].
fn walk(
    p: &Path,
    skip: Option<&Path>,
    out: &mut Vec<PathBuf>,
    obs: &dyn Observer,
) -> Result<(), BatchError> {
    if p.is_dir() {
        let is_out = skip.is_some_and(|o| std::fs::canonicalize(p).is_ok_and(|c| c == o));
        if is_out || p.join(OUTPUT_MARKER).exists() {
            obs.note(&format!(
                "skipping {}: it is a batch output directory, not input",
                p.display()
            ));
            return Ok(());
        }
        let mut entries = Vec::new();
        for e in std::fs::read_dir(p).map_err(|e| {
            BatchError::Input(format!("{}: cannot read directory: {e}", p.display()))
        })? {
            entries.push(
                e.map_err(|e| {
                    BatchError::Input(format!("{}: cannot read directory: {e}", p.display()))
                })?
                .path(),
            );
        }
        entries.sort();
        for e in entries {
            if e.is_dir() || e.extension().is_some_and(|x| x == "toml" || x == "csv") {
                walk(&e, skip, out, obs)?;
            }
        }
        Ok(())
    } else if p.exists() {
        out.push(p.to_path_buf());
        Ok(())
    } else {
        Err(BatchError::Input(format!(
            "{}: no such file or directory",
            p.display()
        )))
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

/// `summary.html`: the loops in a table sortable by any column (by default by the hourly
/// cost the recommendation saves against the knocker-off loop), see [`crate::output::html`].
fn write_html(path: &Path, rows: &[Row]) -> Result<(), BatchError> {
    #[derive(serde::Serialize)]
    struct HtmlRow<'a> {
        #[serde(flatten)]
        row: &'a Row,
        saved_per_hour: Option<f64>,
    }
    #[derive(serde::Serialize)]
    struct Page<'a> {
        kind: &'static str,
        software: String,
        rows: Vec<HtmlRow<'a>>,
    }
    let page = Page {
        kind: "batch",
        software: format!("knockopt {}", env!("CARGO_PKG_VERSION")),
        rows: rows
            .iter()
            .map(|r| HtmlRow {
                row: r,
                saved_per_hour: match (r.off_cost_per_hour, r.cost_per_hour) {
                    (Some(off), Some(c)) => crate::output::finite(off - c),
                    _ => None,
                },
            })
            .collect(),
    };
    crate::output::html::write_page(path, "knockopt batch summary", &page)?;
    Ok(())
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

fn run_loop(id: &str, file: &Path, job: Option<&DataJob>, dir: &Path, s: &BatchSettings) -> Row {
    let mut row = match job {
        Some(j) => run_data_loop(id, file, j, dir, s),
        None => run_loop_inner(id, file, dir, s),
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

fn run_loop_inner(id: &str, file: &Path, dir: &Path, a: &BatchSettings) -> Row {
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
    let settings = crate::optimize::run::OptimizeSettings {
        overrides: crate::optimize::RawOptimize {
            budget: a.budget,
            ..Default::default()
        },
        costs: a.costs,
        time_limit: a.time_limit,
        source: file.display().to_string(),
        ..Default::default()
    };
    let run = match isolated(id, "optimising", || {
        crate::optimize::run::run(&cfg, &settings).map_err(|e| format!("{}: {e}", file.display()))
    }) {
        Ok(x) => x,
        Err(status) => {
            row.status = status;
            return row;
        }
    };
    let v = &run.validation;
    row.off_reversals_per_hour = Some(v.baseline_reversals_per_hour);
    row.off_cost_per_hour = Some(a.costs.hourly(v.baseline_reversals_per_hour, 1.0));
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
    row.basis = run.basis();
    row.status = "ok".into();
    let options = options_key(a);
    let res = std::fs::create_dir_all(dir)
        .map_err(|e| format!("{}: cannot create: {e}", dir.display()))
        .and_then(|_| {
            // The run's own files, the same layout as `optimize` writes (a data loop's are
            // in `tune/`): front.csv, evaluations.csv, result.json, front plot.
            run.write_dir(&dir.join(PROBLEM_RUN_DIR), a.format)
                .map(|_| ())
                .map_err(|e| e.to_string())
        })
        .and_then(|_| {
            // The completion record last: its presence marks the loop complete.
            write_completion(dir, file, None, &options, &row, PROBLEM_RUN_DIR)
        });
    if let Err(e) = res {
        row.status = format!("error: {e}");
    }
    row
}

/// Tune one data CSV (`knockopt tune` into `dir/tune/`) and record its row; the
/// completion marker `dir/result.json` is written last.
fn run_data_loop(id: &str, file: &Path, job: &DataJob, dir: &Path, a: &BatchSettings) -> Row {
    let mut row = empty_row(id, file);
    let mut cost = a.costs;
    if let Some(c) = job.cost_per_1000_reversals {
        cost.per_1000_reversals = c;
    }
    if let Some(v) = job.variability_cost {
        cost.variability_per_hour = Some(v);
    }
    let loop_type = job.loop_type.as_deref().unwrap_or("other");
    row.process = format!("data ({loop_type})");
    let t = match isolated(id, "tuning", || {
        let columns = parse_columns(job.columns.as_deref().unwrap_or("t,sp,pv,op"))
            .map_err(|e| e.to_string())?;
        let ts = TuneSettings {
            data: DataSettings {
                loop_type: LoopType::parse(loop_type).unwrap_or(LoopType::Other),
                columns,
                ts: job.ts,
                op_scale: job.op_scale.unwrap_or(1.0),
                ..DataSettings::new(file)
            },
            kc: job.kc,
            ti: job.ti,
            action: job.action.as_deref().map(|x| {
                if x == "direct" {
                    Action::Direct
                } else {
                    Action::Reverse
                }
            }),
            budget: a.budget.unwrap_or(crate::tune::run::DEFAULT_BUDGET),
            costs: cost,
            out: dir.join("tune"),
            format: Format::Svg,
            ..TuneSettings::new(file)
        };
        crate::tune::run(&ts).map_err(|e| e.to_string())
    }) {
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
    row.off_cost_per_hour = t.off_reversals.map(|r| cost.hourly(r, 1.0));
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
        row.cost_per_hour = Some(cost.hourly(p.reversals_per_hour, p.ise_ratio));
    }
    row.status = "ok".into();
    let options = options_key(a);
    let res = write_completion(dir, file, Some(job), &options, &row, DATA_RUN_DIR);
    if let Err(e) = res {
        row.status = format!("error: {e}");
    }
    row
}

/// Where a problem loop's run writes its files, under `loops/<id>/`.
const PROBLEM_RUN_DIR: &str = "optimize";
/// Where a data loop's tuning writes its files, under `loops/<id>/`.
const DATA_RUN_DIR: &str = "tune";

/// `loops/<id>/result.json`, one layout for problem and data loops: the completion marker
/// (`complete`, the input hash and options key it was made under, the software), the
/// summary row, and `files`, the folder holding the run's own result (`optimize/` or
/// `tune/`, the layout `optimize` and `tune` write). The optimisation itself is recorded
/// once, in that folder's `result.json`.
fn write_completion(
    dir: &Path,
    file: &Path,
    job: Option<&DataJob>,
    options: &str,
    row: &Row,
    files: &str,
) -> Result<(), String> {
    #[derive(serde::Serialize)]
    struct Completion<'a> {
        complete: bool,
        problem_hash: String,
        options: &'a str,
        software: String,
        row: &'a Row,
        files: &'a str,
    }
    write_json(
        &dir.join("result.json"),
        &Completion {
            complete: true,
            problem_hash: input_hash(file, job, options).unwrap_or_default(),
            options,
            software: format!("knockopt {}", env!("CARGO_PKG_VERSION")),
            row,
            files,
        },
    )
    .map_err(|e| e.to_string())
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

pub(crate) fn empty_row(id: &str, file: &Path) -> Row {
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
        off_cost_per_hour: None,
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
                "error: {}: cannot read the previous result ({e}); left as it is and not redone: rerun when it is readable, or force (--force)",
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
fn options_key(a: &BatchSettings) -> String {
    format!(
        "knockopt {}; budget {:?}; variability cost {:?}; cost per 1000 reversals {:?}; reversal budget {:?}; worst band {}; time limit {:?}; plot format {:?}",
        env!("CARGO_PKG_VERSION"),
        a.budget,
        a.costs.variability_per_hour,
        a.costs.per_1000_reversals,
        a.costs.max_reversals_per_hour,
        a.costs.worst_band,
        a.time_limit,
        a.format
    )
}

/// Mark `out` as a batch output (see [`crate::batch::OUTPUT_MARKER`]).
pub(crate) fn mark_output(out: &Path) -> Result<(), BatchError> {
    write_atomic(
        &out.join(crate::batch::OUTPUT_MARKER),
        b"knockopt batch output: directories holding this file are skipped when batch walks its inputs\n",
    )?;
    Ok(())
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

pub(crate) fn write_summary(
    out: &Path,
    name: &str,
    rows: &[Row],
    fmt: Format,
) -> Result<(), BatchError> {
    write_atomic(&out.join(format!("{name}.csv")), to_csv(rows).as_bytes())?;
    write_atomic(&out.join(format!("{name}.md")), to_md(rows).as_bytes())?;
    write_html(&out.join(format!("{name}.html")), rows)?;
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
    save(&fig, &out.join(format!("{name}.{}", fmt.ext())))?;
    Ok(())
}

/// Run a batch: check the settings, collect and shard the loops, lock the output
/// directory, run every loop not already complete (in parallel; a loop's error or panic
/// becomes its row), and write the summary.
pub fn run(a: &BatchSettings, obs: &dyn Observer) -> Result<BatchSummary, BatchError> {
    a.check()?;
    let shard = a.shard;
    let mut files: Vec<Job> = Vec::new();
    let out_dir = std::fs::canonicalize(&a.out).ok();
    for i in &a.inputs {
        collect(i, out_dir.as_deref(), &mut files, obs)?;
    }
    files.sort_by(|x, y| (&x.0, &x.1).cmp(&(&y.0, &y.1)));
    files.dedup_by(|x, y| x.0 == y.0 && x.1 == y.1);
    if files.is_empty() {
        return Err(BatchError::Input(
            "no loops among the inputs (problem files *.toml, data or manifest CSVs)".into(),
        ));
    }
    for w in files.windows(2) {
        if w[0].0 == w[1].0 {
            return Err(BatchError::Input(format!(
                "two inputs have the same loop id '{}' ({} and {}): rename one",
                w[0].0,
                w[0].1.display(),
                w[1].1.display()
            )));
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
    let per_eval = std::mem::size_of::<crate::optimize::objective::Evaluation>() as f64;
    crate::output::memory_guard(
        &format!("the batch of {} loops", files.len()),
        threads * a.budget.unwrap_or(500) as f64 * 16.0 * per_eval + files.len() as f64 * 4096.0,
        a.max_memory_mb,
    )?;
    // Fail fast: the output directory must be writable, and no other batch may use it.
    crate::output::create_dir(&a.out)
        .map_err(|e| BatchError::Input(format!("cannot create the output directory: {e}")))?;
    let lock = OutputLock::acquire(&a.out)?;
    if let Some(prev) = &lock.taken_over {
        obs.note(&format!(
            "taking over the stale lock {} ({prev}): that batch is no longer running",
            lock.path().display()
        ));
    }
    release_lock_on_signal(lock.path());
    mark_output(&a.out)?;
    let options = options_key(a);
    obs.start(files.len());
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
                Previous::Redo => run_loop(id, f, job.as_ref(), &dir, a),
            };
            obs.loop_done();
            r
        })
        .collect();
    let name = match shard {
        Some((k, n)) => format!("summary-shard-{k}-of-{n}"),
        None => "summary".into(),
    };
    write_summary(&a.out, &name, &rows, a.format)?;
    drop(lock);
    Ok(BatchSummary {
        rows,
        skipped: skipped.into_inner(),
        name,
        out: a.out.clone(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Loop ids are safe directory names: separators and odd characters become `_`, the
    /// extension and a leading `./` are dropped.
    #[test]
    fn loop_ids_are_safe_directory_names() {
        assert_eq!(
            loop_id(Path::new("./plant/unit 3/FC101.csv")),
            "plant_unit_3_FC101"
        );
        assert_eq!(loop_id(Path::new("batch/cstr-d2.toml")), "batch_cstr-d2");
        assert_eq!(loop_id(Path::new("a.b_c-d")), "a.b_c-d");
    }

    /// Summary cells with commas, quotes or newlines are quoted as CSV requires.
    #[test]
    fn summary_cells_are_quoted_when_needed() {
        assert_eq!(csv_cell("ok"), "ok");
        assert_eq!(csv_cell("a, b"), "\"a, b\"");
        assert_eq!(csv_cell("say \"hi\""), "\"say \"\"hi\"\"\"");
        assert_eq!(csv_cell("two\nlines"), "\"two lines\"");
    }

    /// The resume key names every option that changes a result, and the version.
    #[test]
    fn the_options_key_changes_with_every_result_option() {
        let base = BatchSettings::new(vec![], "out");
        let k = options_key(&base);
        assert!(k.starts_with(&format!("knockopt {}", env!("CARGO_PKG_VERSION"))));
        let mut s = base.clone();
        s.budget = Some(41);
        assert_ne!(options_key(&s), k);
        let mut s = base.clone();
        s.costs.variability_per_hour = Some(10.0);
        assert_ne!(options_key(&s), k);
        let mut s = base.clone();
        s.format = Format::Png;
        assert_ne!(options_key(&s), k);
        // Which loops run is not part of it.
        let mut s = base.clone();
        s.shard = Some((1, 2));
        s.force = true;
        assert_eq!(options_key(&s), k);
    }
}
