//! The lock that keeps a run folder to one process.
//!
//! Two processes training in one folder would write every epoch's row twice and share the
//! checkpoint's temporary file. A process that trains in a folder holds an OS advisory lock
//! (`flock` on Unix, `LockFileEx` on Windows, via [`File::try_lock`]) on `run.lock` in it, and
//! writes its pid and host into that file, so a second process is refused with an error naming
//! the holder. The OS releases the lock when the holder ends, however it ends (a SIGKILL too), so
//! a lock file left behind never blocks anything; what it holds then is only the last holder.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use super::{Error, io_error};

/// File name of the lock in a run folder.
pub const FILE_NAME: &str = "run.lock";

/// How long a lock that names this process is retried (see [`RunLock::acquire`]); a fork's
/// window before its exec is far shorter.
pub const OWN_LOCK_WAIT: std::time::Duration = std::time::Duration::from_millis(500);

/// Longest holder description read back from a lock file.
const MAX_HOLDER_BYTES: u64 = 256;

/// A held lock on a run folder; released when dropped.
#[derive(Debug)]
pub struct RunLock {
    // Held for its lock only: closing it releases the lock.
    _file: File,
}

fn open(path: &Path) -> Result<File, Error> {
    OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
        .map_err(io_error(path))
}

/// This process, as written into the lock file.
fn holder() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_owned())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "an unknown host".into());
    format!("pid {} on {host}", std::process::id())
}

/// What the holder of `file` wrote, printable characters only.
fn read_holder(file: &mut File) -> String {
    let mut bytes = Vec::new();
    let _ = file.take(MAX_HOLDER_BYTES).read_to_end(&mut bytes);
    let text: String = String::from_utf8_lossy(&bytes)
        .chars()
        .filter(|c| !c.is_control())
        .collect();
    if text.trim().is_empty() {
        "another process (it has not written its pid yet)".into()
    } else {
        text.trim().to_owned()
    }
}

impl RunLock {
    /// Locks the run folder `dir`, or fails with [`Error::Locked`] naming the holder.
    ///
    /// A lock whose file names this very process may be one it has just let go: a `flock`
    /// belongs to the open file description, which a child forked by another thread shares until
    /// it execs (and closes it, `O_CLOEXEC`). Such a lock is retried for up to [`OWN_LOCK_WAIT`]
    /// before the folder is refused. (Seen under load: a test that trains, drops the lock and
    /// resumes at once, while other tests spawn the CLI.)
    pub fn acquire(dir: &Path) -> Result<RunLock, Error> {
        let path = dir.join(FILE_NAME);
        let mut file = open(&path)?;
        let own = holder();
        let start = std::time::Instant::now();
        loop {
            match file.try_lock() {
                Ok(()) => break,
                Err(TryLockError::WouldBlock) => {
                    let held_by = read_holder(&mut file);
                    file.rewind().map_err(io_error(&path))?;
                    if held_by != own || start.elapsed() >= OWN_LOCK_WAIT {
                        return Err(Error::Locked {
                            dir: dir.to_owned(),
                            holder: held_by,
                        });
                    }
                    std::thread::sleep(std::time::Duration::from_millis(5));
                }
                Err(TryLockError::Error(e)) => return Err(io_error(&path)(e)),
            }
        }
        Self::claim(file, &path)
    }

    /// Locks a run folder this process has just created, waiting for a process that only looks
    /// into it ([`is_held`]) to let go.
    pub fn acquire_new(dir: &Path) -> Result<RunLock, Error> {
        let path = dir.join(FILE_NAME);
        let file = open(&path)?;
        file.lock().map_err(io_error(&path))?;
        Self::claim(file, &path)
    }

    fn claim(mut file: File, path: &Path) -> Result<RunLock, Error> {
        file.set_len(0).map_err(io_error(path))?;
        file.rewind().map_err(io_error(path))?;
        writeln!(file, "{}", holder()).map_err(io_error(path))?;
        Ok(RunLock { _file: file })
    }
}

/// Whether a process holds the run folder `dir` (false when it has no lock file).
pub fn is_held(dir: &Path) -> bool {
    let path: PathBuf = dir.join(FILE_NAME);
    match File::open(&path) {
        Ok(file) => matches!(file.try_lock_shared(), Err(TryLockError::WouldBlock)),
        Err(_) => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_naming_the_holder() {
        let dir = std::env::temp_dir().join(format!("appo-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        assert!(!is_held(&dir));
        let first = RunLock::acquire(&dir).unwrap();
        assert!(is_held(&dir));
        // A second open file description conflicts even within one process (flock semantics).
        let err = RunLock::acquire(&dir).unwrap_err();
        let pid = format!("pid {}", std::process::id());
        assert!(
            matches!(&err, Error::Locked { holder, .. } if holder.starts_with(&pid)),
            "{err}"
        );
        assert!(err.to_string().contains(&pid), "{err}");
        drop(first);
        assert!(!is_held(&dir));
        // A lock naming this process that is let go within the wait (a forked child's copy of
        // the file description, closed at its exec) is taken.
        let held = open(&dir.join(FILE_NAME)).unwrap();
        held.lock().unwrap();
        let release = std::thread::spawn(move || {
            std::thread::sleep(std::time::Duration::from_millis(50));
            drop(held);
        });
        let taken = RunLock::acquire(&dir).unwrap();
        release.join().unwrap();
        drop(taken);
        let again = RunLock::acquire_new(&dir).unwrap();
        assert!(is_held(&dir));
        drop(again);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
