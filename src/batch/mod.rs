//! Batch studies: the manifest of data loops and the summary row of each loop, shared by
//! `knockopt batch` and `knockopt merge` (and reachable by the fuzz targets).

pub mod merge;
pub mod run;

pub use merge::{MergeSettings, MergeSummary, merge};
pub use run::{BatchSettings, BatchSummary, NoObserver, Observer, parse_shard, run};

use std::path::{Path, PathBuf};

use crate::error::BatchError;

/// A data CSV to tune, with its per-loop options (from a manifest row or the defaults).
#[derive(Debug, Clone, Default)]
pub struct DataJob {
    /// Loop type (default `other`).
    pub loop_type: Option<String>,
    /// PI gain magnitude.
    pub kc: Option<f64>,
    /// PI integral time.
    pub ti: Option<f64>,
    /// Controller action: "direct" or "reverse".
    pub action: Option<String>,
    /// Column names `t,sp,pv,op`.
    pub columns: Option<String>,
    /// Sampling time.
    pub ts: Option<f64>,
    /// Cost of 1000 reversals (overrides the batch's).
    pub cost_per_1000_reversals: Option<f64>,
    /// Hourly variability cost (overrides the batch's).
    pub variability_cost: Option<f64>,
    /// Factor applied to the OP column (100 for an OP exported as 0-1).
    pub op_scale: Option<f64>,
}

/// Columns a manifest may have besides `file`.
const MANIFEST_COLUMNS: &[&str] = &[
    "file",
    "loop_type",
    "kc",
    "ti",
    "action",
    "columns",
    "ts",
    "cost_per_1000_reversals",
    "variability_cost",
    "op_scale",
];

/// Whether a CSV is a manifest (its header has a `file` column) rather than loop data.
pub fn is_manifest(p: &Path) -> bool {
    std::fs::read_to_string(p).ok().is_some_and(|t| {
        t.lines().next().is_some_and(|h| {
            crate::estimate::data::split_quoted(h.trim_start_matches('\u{feff}'))
                .iter()
                .any(|c| c.trim() == "file")
        })
    })
}

/// Parse a manifest: one loop per row, `file` relative to the manifest's directory (a
/// problem file or a data CSV), other columns optional and empty for "default".
pub fn parse_manifest(p: &Path) -> Result<Vec<(PathBuf, DataJob)>, BatchError> {
    let text = std::fs::read_to_string(p)
        .map_err(|e| BatchError::Input(format!("{}: cannot read: {e}", p.display())))?;
    parse_manifest_text(&text, p)
}

/// [`parse_manifest`] on the text of the manifest at `p` (the files it names are checked
/// relative to `p`'s directory).
pub fn parse_manifest_text(text: &str, p: &Path) -> Result<Vec<(PathBuf, DataJob)>, BatchError> {
    manifest_rows(text, p).map_err(BatchError::Input)
}

fn manifest_rows(text: &str, p: &Path) -> Result<Vec<(PathBuf, DataJob)>, String> {
    let mut lines = text.lines().enumerate();
    let (_, header) = lines
        .next()
        .ok_or_else(|| format!("{}: empty manifest", p.display()))?;
    let cols: Vec<String> =
        crate::estimate::data::split_quoted(header.trim_start_matches('\u{feff}'))
            .into_iter()
            .map(|c| c.trim().to_string())
            .collect();
    for c in &cols {
        if !MANIFEST_COLUMNS.contains(&c.as_str()) {
            return Err(format!(
                "{}:1: unknown manifest column '{c}'; allowed: {}",
                p.display(),
                MANIFEST_COLUMNS.join(", ")
            ));
        }
    }
    let base = p.parent().unwrap_or(Path::new("."));
    let mut out = Vec::new();
    let mut seen: std::collections::BTreeMap<String, usize> = std::collections::BTreeMap::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let at = |m: String| format!("{}:{}: {m}", p.display(), i + 1);
        let f = crate::estimate::data::split_quoted(line);
        if f.len() != cols.len() {
            return Err(at(format!(
                "{} fields, the header has {}",
                f.len(),
                cols.len()
            )));
        }
        let get = |name: &str| -> Option<String> {
            cols.iter()
                .position(|c| c == name)
                .map(|k| f[k].trim().to_string())
                .filter(|v| !v.is_empty())
        };
        let num = |name: &str| -> Result<Option<f64>, String> {
            get(name)
                .map(|v| {
                    v.parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite() && *x >= 0.0)
                        .ok_or_else(|| at(format!("{name}: '{v}' is not a finite number >= 0")))
                })
                .transpose()
        };
        let file = get("file").ok_or_else(|| at("empty 'file'".into()))?;
        if let Some(first) = seen.get(&file) {
            return Err(at(format!(
                "'{file}' is already named on line {first}: one row per loop (two rows of one file would share a loop id and one would be dropped)"
            )));
        }
        seen.insert(file.clone(), i + 1);
        if let Some(lt) = get("loop_type") {
            crate::estimate::shape::LoopType::parse(&lt).ok_or_else(|| {
                at(format!(
                    "loop_type '{lt}' is not one of flow, pressure, temperature, level, other"
                ))
            })?;
        }
        if let Some(act) = get("action")
            && act != "direct"
            && act != "reverse"
        {
            return Err(at(format!("action '{act}' is not direct or reverse")));
        }
        let job = DataJob {
            loop_type: get("loop_type"),
            kc: num("kc")?,
            ti: num("ti")?,
            action: get("action"),
            columns: get("columns"),
            ts: num("ts")?,
            cost_per_1000_reversals: num("cost_per_1000_reversals")?,
            variability_cost: num("variability_cost")?,
            op_scale: num("op_scale")?,
        };
        if job.op_scale == Some(0.0) {
            return Err(at(
                "op_scale: must be a factor > 0 (100 for an OP exported as 0-1)".into(),
            ));
        }
        let path = base.join(&file);
        if !path.is_file() {
            return Err(at(format!("file '{}' does not exist", path.display())));
        }
        out.push((path, job));
    }
    Ok(out)
}

/// One summary row.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct Row {
    /// Loop id.
    pub id: String,
    /// Problem file.
    pub file: String,
    /// "ok" or the error.
    pub status: String,
    /// Process description.
    pub process: String,
    /// Valve model.
    pub valve: String,
    /// Stiction band used by the heuristic (%).
    pub d: Option<f64>,
    /// Recommended setting: a (%), tau and hk (samples); none = no knocker.
    pub a: Option<f64>,
    /// Pulse width (samples).
    pub tau: Option<u32>,
    /// Period (samples).
    pub hk: Option<u32>,
    /// Predicted ISE ratio of the recommendation.
    pub ise_ratio: Option<f64>,
    /// Predicted reversals per hour.
    pub reversals_per_hour: Option<f64>,
    /// Hourly cost under the batch's costs.
    pub cost_per_hour: Option<f64>,
    /// Knocker-off reversals per hour.
    pub off_reversals_per_hour: Option<f64>,
    /// The paper's heuristic: ISE ratio.
    pub heuristic_ise_ratio: Option<f64>,
    /// The paper's heuristic: reversals per hour.
    pub heuristic_reversals_per_hour: Option<f64>,
    /// What the recommendation rests on: `validated: ...` (figures from hold-out seeds),
    /// `heuristic only: <what is missing>`, or `none: <why>`.
    #[serde(default)]
    pub basis: String,
}

/// Header of `summary.csv`.
pub const HEADER: &str = "id,file,status,process,valve,d,a,tau,hk,ise_ratio,reversals_per_hour,cost_per_hour,off_reversals_per_hour,heuristic_ise_ratio,heuristic_reversals_per_hour,basis";

/// A loop's row from the JSON that `merge` reads: a complete `result.json` (`{"complete":
/// true, "row": ...}`) or an `error.json` (the row itself). None for anything else.
pub fn row_from_json(result: Option<&str>, error: Option<&str>) -> Option<Row> {
    let parse = |t: &str| serde_json::from_str::<serde_json::Value>(t).ok();
    match (result.and_then(parse), error.and_then(parse)) {
        (Some(v), _) if v["complete"] == true => serde_json::from_value(v["row"].clone()).ok(),
        (_, Some(v)) => serde_json::from_value(v).ok(),
        _ => None,
    }
}

/// Name of the lock file a batch keeps in its output directory.
pub const LOCK_FILE: &str = ".knockopt-batch.lock";

/// Name of the marker file that makes a directory a batch output: walking inputs skips
/// directories holding it, so an `--out` inside an input directory is never read as input.
pub const OUTPUT_MARKER: &str = ".knockopt-batch-output";

/// Exclusive ownership of a batch output directory for the life of this value.
///
/// The lock is an OS advisory lock (`flock(2)`, exclusive, non-blocking) on
/// [`LOCK_FILE`]: the kernel drops it when the process ends in any way (SIGKILL, a crash, a
/// container restart), so a lock file left behind never blocks a rerun, and whether its
/// holder is alive is never guessed from a PID (a restarted container is PID 1 again; on a
/// shared file system the PID belongs to another host). The file's text (host, PID, start
/// time) only names the holder in the refusal message. After locking, the path is checked
/// to still name the locked file, so two processes racing for a file being removed cannot
/// both win. Dropping the value removes the file and releases the lock.
///
/// Non-Unix targets fall back to exclusive creation of the file.
#[derive(Debug)]
pub struct OutputLock {
    path: PathBuf,
    _file: std::fs::File,
    /// Text of a previous holder's lock file taken over (its process had ended), if any.
    pub taken_over: Option<String>,
}

impl OutputLock {
    /// Lock `dir` (which must exist) for this process.
    pub fn acquire(dir: &Path) -> Result<Self, crate::error::LockError> {
        Self::acquire_with(dir, &|| {})
    }

    /// [`OutputLock::acquire`] with `between` run between opening and locking the file (the
    /// tests widen that race window with it).
    fn acquire_with(dir: &Path, between: &dyn Fn()) -> Result<Self, crate::error::LockError> {
        use crate::error::LockError;
        let path = dir.join(LOCK_FILE);
        let io = |e| LockError::Io {
            dir: dir.to_path_buf(),
            lock: path.clone(),
            source: e,
        };
        for _ in 0..16 {
            let file = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&path)
                .map_err(io)?;
            between();
            match try_lock(&file) {
                Ok(true) => {}
                Ok(false) => {
                    let owner = std::fs::read_to_string(&path)
                        .ok()
                        .map(|t| t.trim().to_string())
                        .filter(|t| !t.is_empty())
                        .unwrap_or_else(|| "holder unknown".into());
                    return Err(LockError::Held {
                        dir: dir.to_path_buf(),
                        lock: path,
                        owner,
                    });
                }
                Err(e) => return Err(io(e)),
            }
            // The holder before us may have removed the file between our open and our lock:
            // then we hold a lock on a file nobody else will open. Start again.
            if !same_file(&file, &path) {
                continue;
            }
            let previous = std::fs::read_to_string(&path)
                .ok()
                .map(|t| t.trim().to_string())
                .filter(|t| !t.is_empty());
            let mut file = file;
            write_owner(&mut file).map_err(io)?;
            return Ok(OutputLock {
                path,
                _file: file,
                taken_over: previous,
            });
        }
        Err(io(std::io::Error::other(
            "the lock file kept being replaced while locking it",
        )))
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Removed while still locked (the file is closed afterwards): a process that opened
        // it meanwhile finds the path gone or replaced and starts again.
        let _ = std::fs::remove_file(&self.path);
    }
}

fn write_owner(f: &mut std::fs::File) -> std::io::Result<()> {
    use std::io::{Seek, Write};
    let started = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    f.set_len(0)?;
    f.seek(std::io::SeekFrom::Start(0))?;
    write!(
        f,
        "host {}, process {}, started {started} (Unix time)",
        host_name(),
        std::process::id()
    )?;
    f.sync_all()
}

fn host_name() -> String {
    #[cfg(unix)]
    {
        let mut buf = [0u8; 256];
        // SAFETY: the buffer is valid for its length; gethostname NUL-terminates on success
        // when the name fits (a truncated name is cut at the first NUL or the buffer end).
        let r = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
        if r == 0 {
            let n = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
            return String::from_utf8_lossy(&buf[..n]).into_owned();
        }
    }
    "unknown".into()
}

#[cfg(unix)]
fn try_lock(f: &std::fs::File) -> std::io::Result<bool> {
    use std::os::unix::io::AsRawFd;
    // SAFETY: flock on a file descriptor we own.
    let r = unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if r == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e)
    }
}

#[cfg(unix)]
fn same_file(f: &std::fs::File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (f.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn try_lock(_f: &std::fs::File) -> std::io::Result<bool> {
    Ok(true)
}

#[cfg(not(unix))]
fn same_file(_f: &std::fs::File, _path: &Path) -> bool {
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn racing_threads_get_the_lock_once() {
        let d = tempfile::tempdir().unwrap();
        for _round in 0..20 {
            let barrier = std::sync::Barrier::new(8);
            let wins = std::sync::atomic::AtomicUsize::new(0);
            let held = std::sync::Mutex::new(Vec::new());
            std::thread::scope(|s| {
                for _ in 0..8 {
                    s.spawn(|| {
                        barrier.wait();
                        if let Ok(l) = OutputLock::acquire(d.path()) {
                            wins.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                            held.lock().unwrap().push(l);
                        }
                    });
                }
            });
            assert_eq!(wins.into_inner(), 1);
            drop(held);
            assert!(!d.path().join(LOCK_FILE).exists());
        }
    }

    #[test]
    fn a_lock_file_of_an_ended_process_is_taken_over_even_with_our_pid() {
        // A restarted container: the file names this very PID, but nobody holds the lock.
        let d = tempfile::tempdir().unwrap();
        let text = format!("host x, process {}, started 0", std::process::id());
        std::fs::write(d.path().join(LOCK_FILE), &text).unwrap();
        let l = OutputLock::acquire(d.path()).unwrap();
        assert_eq!(l.taken_over.as_deref(), Some(text.as_str()));
        let t = std::fs::read_to_string(l.path()).unwrap();
        assert!(
            t.contains(&format!("process {}", std::process::id())),
            "{t}"
        );
        // Held: a second acquire is refused and names the holder.
        let e = OutputLock::acquire(d.path()).unwrap_err().to_string();
        assert!(e.contains("another batch") && e.contains("host "), "{e}");
    }

    #[test]
    fn lock_and_remove_churn_never_admits_two_holders() {
        // Holders take the lock, check nobody else is inside, and leave (removing the file)
        // while others are opening it: the replaced-file check keeps this exclusive.
        let d = tempfile::tempdir().unwrap();
        let inside = std::sync::atomic::AtomicUsize::new(0);
        let entered = std::sync::atomic::AtomicUsize::new(0);
        std::thread::scope(|s| {
            for _ in 0..4 {
                s.spawn(|| {
                    for _ in 0..200 {
                        // A pause between open and lock lets a holder remove the file in
                        // that window: without the replaced-file check two would win.
                        let pause = || std::thread::sleep(std::time::Duration::from_micros(200));
                        if let Ok(l) = OutputLock::acquire_with(d.path(), &pause) {
                            let n = inside.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                            assert_eq!(n, 0, "two holders at once");
                            entered.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                            std::thread::sleep(std::time::Duration::from_micros(100));
                            inside.fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
                            drop(l);
                        }
                    }
                });
            }
        });
        assert!(entered.into_inner() > 0);
    }
}
