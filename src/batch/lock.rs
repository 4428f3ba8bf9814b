//! The output lock: one batch per output directory, however the last one ended.

use std::path::{Path, PathBuf};

/// Name of the lock file a batch keeps in its output directory.
pub const LOCK_FILE: &str = ".knockopt-batch.lock";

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
