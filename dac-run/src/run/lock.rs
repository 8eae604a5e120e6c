//! The run-directory lock: one writer per run directory.
//!
//! Every command that writes a run directory (`train`, `resume`, each cell
//! of a `sweep`) holds an exclusive advisory `flock` on `<dir>/.lock` for as
//! long as it writes. The kernel releases the lock when the process ends,
//! however it ends (SIGKILL included), so a dead run never leaves a stale
//! lock behind; the PID written into the file only names the holder in the
//! refusal a second writer gets.

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

/// Name of the lock file inside a run directory.
pub(crate) const LOCK_FILE: &str = ".lock";

/// An exclusive lock on a run directory, released when dropped (or when the
/// process dies).
#[derive(Debug)]
pub struct RunLock {
    file: File,
    path: PathBuf,
}

impl RunLock {
    /// Takes the lock of the existing directory `dir`, or refuses with the
    /// holder's PID. Once held, removes the temporary files (`.*.tmp`) a
    /// failed write of an earlier writer left behind: no one else can be
    /// writing them now.
    pub fn acquire(dir: &Path) -> Result<Self> {
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("opening the lock file {}", path.display()))?;
        // SAFETY: flock on a file descriptor this function owns; no memory
        // is passed to the kernel.
        let r = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        if r != 0 {
            let err = std::io::Error::last_os_error();
            if err.raw_os_error() == Some(libc::EWOULDBLOCK) {
                let mut text = String::new();
                let _ = file.read_to_string(&mut text);
                let holder = match text.trim().parse::<u32>() {
                    Ok(pid) => format!("PID {pid}"),
                    Err(_) => "a process that is still starting".to_string(),
                };
                bail!(
                    "{} is in use by another dac process ({holder}); wait for it to finish \
                     or stop it before writing this run directory",
                    dir.display()
                );
            }
            return Err(err).with_context(|| format!("locking {}", path.display()));
        }
        // The PID only names the holder in messages; the flock is the lock.
        // Where it cannot be written (a full disk) the lock still holds, and
        // the caller's first real write reports the disk with its path.
        let _ = (|| {
            file.set_len(0)?;
            file.seek(SeekFrom::Start(0))?;
            writeln!(file, "{}", std::process::id())?;
            file.flush()
        })();
        remove_stale_temporaries(dir)?;
        Ok(Self { file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Whether a live process holds the lock of `dir` (without taking it, and
/// without creating a lock file where there is none). `dac sweep status`
/// tells a running cell from an interrupted one with it; like the lock
/// itself, it sees holders on other machines only where the shared file
/// system passes `flock` locks between clients (Linux NFS clients; Lustre
/// mounted with `-o flock`).
pub fn is_held(dir: &Path) -> bool {
    let Ok(file) = File::open(dir.join(LOCK_FILE)) else {
        return false;
    };
    // SAFETY: flock on a file descriptor this function owns; no memory is
    // passed to the kernel. A shared lock conflicts only with a writer's
    // exclusive one, and is released when `file` closes.
    let r = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) };
    r != 0 && std::io::Error::last_os_error().raw_os_error() == Some(libc::EWOULDBLOCK)
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Clear the PID so that a reader never names a process that has
        // finished; the kernel drops the flock when the file closes.
        let _ = self.file.set_len(0);
    }
}

/// Deletes the `.<name>.tmp` files of [`crate::run::checkpoint::write_atomic`]
/// (and its unique-suffixed variants) in `dir`.
fn remove_stale_temporaries(dir: &Path) -> Result<()> {
    for entry in fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let entry = entry?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if name.starts_with('.') && name.ends_with(".tmp") && entry.file_type()?.is_file() {
            fs::remove_file(entry.path())
                .with_context(|| format!("removing the stale {}", entry.path().display()))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_naming_the_pid_and_freed_on_drop() {
        let dir = std::env::temp_dir().join(format!("dac-lock-test-{}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        fs::write(dir.join(".checkpoint.safetensors.tmp"), b"half").unwrap();
        let held = RunLock::acquire(&dir).unwrap();
        assert!(
            !dir.join(".checkpoint.safetensors.tmp").exists(),
            "a stale temporary survives"
        );
        // flock locks belong to the open file description: a second open in
        // the same process conflicts like another process would.
        let e = RunLock::acquire(&dir).unwrap_err().to_string();
        assert!(e.contains(&format!("PID {}", std::process::id())), "{e}");
        assert!(is_held(&dir), "a held lock reads as free");
        drop(held);
        assert!(!is_held(&dir), "a released lock reads as held");
        RunLock::acquire(&dir).unwrap();
        fs::remove_dir_all(&dir).unwrap();
    }
}
