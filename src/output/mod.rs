//! Writers: atomic file writes, the time-series CSV and JSON summaries, plots.

pub(crate) mod html;
pub mod plot;

use std::io::Write;
use std::path::Path;

use crate::error::OutputError;

/// Refuse an output directory that exists as a file ([`OutputError::NotADirectory`]), before
/// any work is done; a missing directory passes (it is created when written).
pub fn check_dir(dir: &Path) -> Result<(), OutputError> {
    if dir.exists() && !dir.is_dir() {
        return Err(OutputError::NotADirectory {
            path: dir.to_path_buf(),
        });
    }
    Ok(())
}

/// Create the output directory `dir` (and its parents); a path that exists as a file is
/// refused by name ([`OutputError::NotADirectory`]), not with the OS's "File exists".
pub fn create_dir(dir: &Path) -> Result<(), OutputError> {
    check_dir(dir)?;
    std::fs::create_dir_all(dir).map_err(|e| OutputError::Io {
        path: dir.to_path_buf(),
        source: e,
    })
}

/// Write `bytes` to `path` atomically: a temporary file in the same directory, flushed and
/// synced, then renamed over the target and the directory synced, so an interrupted run
/// (or a power cut) never leaves a half-written result or loses a finished one. The
/// temporary name holds the PID and a per-process counter, so concurrent writers of one
/// target never share a temporary file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let err = |e| OutputError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    static SERIAL: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let serial = SERIAL.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = dir.join(format!(".{name}.tmp-{}-{serial}", std::process::id()));
    let res = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        sync_dir(&dir)
    })();
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res.map_err(err)
}

/// Flush a directory's entries (the rename above) to disk, so that a crash after the write
/// returns cannot lose the new name. Unix only; file systems that cannot sync a directory
/// (`EINVAL`) are accepted.
pub(crate) fn sync_dir(dir: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    match std::fs::File::open(dir).and_then(|d| d.sync_all()) {
        Err(e) if e.raw_os_error() == Some(libc::EINVAL) => Ok(()),
        r => r,
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
        Ok(())
    }
}

/// Serialise `value` as pretty JSON and write it atomically.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), OutputError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| OutputError::Serialize {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    write_atomic(path, (text + "\n").as_bytes())
}

/// A finite float, or `None` for JSON (JSON has no infinity).
pub fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

/// Check a memory limit setting (`max_memory`, MB): finite and > 0.
pub fn check_memory_limit(limit_mb: f64) -> Result<(), crate::error::ValueError> {
    if limit_mb.is_finite() && limit_mb > 0.0 {
        Ok(())
    } else {
        Err(crate::error::ValueError::new(
            "max_memory",
            format!(
                "must be a finite number of MB > 0, got {}",
                crate::fmt::Exact(limit_mb)
            ),
        ))
    }
}

/// Refuse work whose estimated memory exceeds `limit_mb`: `what` names the work and
/// `bytes` is the estimate (stated in the message, with the option that raises the limit).
pub fn memory_guard(
    what: &str,
    bytes: f64,
    limit_mb: f64,
) -> Result<(), crate::error::MemoryError> {
    let mb = bytes / (1024.0 * 1024.0);
    if mb > limit_mb {
        Err(crate::error::MemoryError {
            what: what.to_string(),
            mb,
            limit_mb,
        })
    } else {
        Ok(())
    }
}
