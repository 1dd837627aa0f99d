//! Kill-safe runs: one process per output folder (a lock file holding the owner's pid), and Ctrl-C
//! (SIGINT) that stops between rows.
//!
//! The lock is `OUT/.kdsample.lock`, held with `flock(2)`: the kernel releases it when its process
//! ends in any way (SIGKILL included), so a lock left by a dead process is recognised by the file still
//! naming a pid while nobody holds the lock, and taken over. Creating it is also the output folder's
//! write check, before any work.

use std::fs::File;
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Result, bail};

/// The lock file's name inside the output folder.
pub const LOCK_FILE: &str = ".kdsample.lock";

/// An output folder held by this process until dropped (the file is then emptied, not removed, so that
/// no second process can lock a removed file's inode while a third creates a new one).
pub struct OutputLock {
    file: File,
    path: PathBuf,
}

impl OutputLock {
    /// Creates `dir` if needed and locks it; fails at once, naming the holder's pid, when another
    /// process holds it, and with one clear error when the folder cannot be created or written.
    pub fn acquire(dir: &Path) -> Result<OutputLock> {
        if dir.exists() && !dir.is_dir() {
            bail!("output folder {} is not a folder (a file of that name exists)", dir.display());
        }
        std::fs::create_dir_all(dir)
            .map_err(|e| anyhow::anyhow!("cannot create output folder {}: {e}", dir.display()))?;
        let path = dir.join(LOCK_FILE);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| anyhow::anyhow!("cannot write to output folder {}: {e}", dir.display()))?;
        let mut old = String::new();
        let _ = file.read_to_string(&mut old);
        let old_pid: Option<u32> = old.split_whitespace().next().and_then(|p| p.parse().ok());
        if !try_lock(&file) {
            let who = old_pid.map_or("another process".to_string(), |p| format!("process {p}"));
            bail!(
                "output folder {} is in use by {who} (lock file {}); wait for it to finish, stop it, or use another --out",
                dir.display(),
                path.display()
            );
        }
        // Said even with --quiet: a run that died is worth knowing of.
        if let Some(p) = old_pid
            && p != std::process::id()
        {
            eprintln!(
                "kdsample: taking over the stale lock {} of process {p}, which is no longer running",
                path.display()
            );
        }
        let me = format!("{}\n", std::process::id());
        let write = file
            .set_len(0)
            .and_then(|_| file.rewind())
            .and_then(|_| file.write_all(me.as_bytes()))
            .and_then(|_| file.sync_all());
        write.map_err(|e| anyhow::anyhow!("cannot write to output folder {}: {e}", dir.display()))?;
        // The lock file proves the folder writable; a temporary file proves new files can be made too.
        let probe = dir.join(".kdsample.write-test.tmp");
        std::fs::write(&probe, b"")
            .and_then(|_| std::fs::remove_file(&probe))
            .map_err(|e| anyhow::anyhow!("cannot write to output folder {}: {e}", dir.display()))?;
        Ok(OutputLock { file, path })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        let _ = self.file.set_len(0);
    }
}

#[cfg(unix)]
fn try_lock(file: &File) -> bool {
    use std::os::unix::io::AsRawFd;
    // SAFETY: flock on a file descriptor this File owns.
    unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) == 0 }
}

#[cfg(not(unix))]
fn try_lock(_file: &File) -> bool {
    true
}

static INTERRUPTED: AtomicBool = AtomicBool::new(false);

/// Whether Ctrl-C (SIGINT) or SIGTERM arrived since [`catch_interrupts`].
pub fn interrupted() -> bool {
    INTERRUPTED.load(Ordering::SeqCst)
}

#[cfg(unix)]
extern "C" fn on_signal(sig: libc::c_int) {
    INTERRUPTED.store(true, Ordering::SeqCst);
    let msg: &[u8] = b"\nkdsample: stopping after the current row (Ctrl-C again stops at once)\n";
    // SAFETY: write(2) and signal(2) are async-signal-safe; the second signal gets the default action.
    unsafe {
        libc::write(2, msg.as_ptr().cast(), msg.len());
        libc::signal(sig, libc::SIG_DFL);
    }
}

/// Makes the first SIGINT or SIGTERM set [`interrupted`] (and the second end the process as usual).
/// A flag and libc's signal(2), already a dependency on unix, rather than a crate.
pub fn catch_interrupts() {
    #[cfg(unix)]
    // SAFETY: the handler only stores an atomic and calls async-signal-safe functions.
    unsafe {
        let h = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        libc::signal(libc::SIGINT, h);
        libc::signal(libc::SIGTERM, h);
    }
}
