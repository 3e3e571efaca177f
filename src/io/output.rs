//! Result folders and files: every file written whole or not at all, a run's files committed
//! together, and a lock that keeps two runs out of one folder.
//!
//! Contracts:
//! - [`write_atomic`] leaves either the complete new file or the old one (or none) at `path`,
//!   and never a temporary file, whatever fails (a full disk included).
//! - [`Folder::commit`] writes a whole set of files before it replaces any: if one cannot be
//!   written, the folder is left exactly as it was. After a commit the folder holds no file of
//!   the set's family from an earlier run (a DSMC run's `distribution.csv` is removed by a later
//!   MD run's commit).
//! - A [`Folder`] holds an advisory lock (`flock`) on `.shearbox.lock` inside it from
//!   [`Folder::open`] until it is dropped; a second process opening the same folder is refused
//!   with the first one's process id. The kernel drops the lock when its holder dies, so a
//!   killed run never leaves a folder locked.
//! - A folder that [`Folder::open`] created and that received no commit is removed again when the
//!   [`Folder`] is dropped (a refused or failed run leaves no empty folder behind).

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

/// Name of the lock file inside a locked folder.
pub const LOCK_FILE: &str = ".shearbox.lock";

/// Why a result folder cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// Creating, writing or renaming failed.
    #[error("cannot write {path}: {}; choose another output folder or free space", describe(.reason))]
    Write {
        /// File or folder.
        path: String,
        /// OS reason.
        reason: std::io::Error,
    },
    /// Another process holds the folder's lock.
    #[error(
        "{path} is being written by another shearbox run{}; wait for it to finish or choose another output folder",
        holder.as_deref().map(|p| format!(" (process {p})")).unwrap_or_default()
    )]
    Busy {
        /// Folder.
        path: String,
        /// Process id recorded by the holder, if it could be read.
        holder: Option<String>,
    },
    /// A folder stands where a result file goes (or where it is written first).
    #[error(
        "{path} is a folder, where a result file is written; move it away or choose another output folder"
    )]
    InTheWay {
        /// The folder in the way.
        path: String,
    },
    /// The output folder's name is taken by a file.
    #[error("the output folder {path} is a file; name a folder (a new one, or one of results)")]
    NotAFolder {
        /// The file.
        path: String,
    },
    /// The folder holds results it cannot be shared with (another sweep's, another split).
    #[error("{message}")]
    Claimed {
        /// What it holds and how to fix it, one line.
        message: String,
    },
}

/// An I/O error in words a user acts on: a full disk or quota is named as such.
pub fn describe(e: &std::io::Error) -> String {
    use std::io::ErrorKind;
    match (e.kind(), e.raw_os_error()) {
        (ErrorKind::StorageFull, _) | (_, Some(28)) => {
            "the disk is full (No space left on device)".into()
        }
        (ErrorKind::QuotaExceeded, _) | (_, Some(122)) => "the disk quota is exceeded".into(),
        _ => e.to_string(),
    }
}

/// The temporary name `path` is written under before it is renamed into place.
pub fn partial_path(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    path.with_file_name(name)
}

/// Write `bytes` to `path` through a temporary file in the same folder, synced and renamed over
/// `path`; on any failure the temporary file is removed and `path` is untouched. A folder in the
/// place of `path` or of its temporary name is an error that names it.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = partial_path(path);
    if let Some(folder) = folder_in_the_way(path) {
        let why = if folder == path {
            "it is a folder".to_owned()
        } else {
            format!("its temporary file {} is a folder", folder.display())
        };
        return Err(std::io::Error::new(std::io::ErrorKind::IsADirectory, why));
    }
    let written = write_synced(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// The folder, if one stands at `target` or at its temporary name, where a file is to be
/// written: renaming over it would fail after the data were written.
fn folder_in_the_way(target: &Path) -> Option<PathBuf> {
    [target.to_path_buf(), partial_path(target)]
        .into_iter()
        .find(|p| std::fs::symlink_metadata(p).is_ok_and(|m| m.is_dir()))
}

fn write_synced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = File::create(path)?;
    f.write_all(bytes)?;
    f.sync_all()
}

/// Create `dir` if needed and check that a file can be written in it (for folders that take
/// files written one by one, such as figures).
pub fn writable(dir: &Path) -> Result<(), OutputError> {
    let fail = |reason| OutputError::Write {
        path: dir.display().to_string(),
        reason,
    };
    std::fs::create_dir_all(dir).map_err(fail)?;
    let probe = dir.join(".shearbox-write-test");
    write_synced(&probe, b"").map_err(|e| {
        let _ = std::fs::remove_file(&probe);
        fail(e)
    })?;
    std::fs::remove_file(&probe).map_err(fail)
}

impl OutputError {
    /// Always the user's to fix (another folder, free space): exit code 2.
    pub fn is_user_error(&self) -> bool {
        true
    }
}

/// A result folder, locked for as long as this value lives.
#[derive(Debug)]
pub struct Folder {
    path: PathBuf,
    lock: Option<File>,
    created: bool,
    committed: bool,
}

impl Folder {
    /// Create `path` if needed, take its lock and check that files can be written in it.
    pub fn open(path: &Path) -> Result<Self, OutputError> {
        let fail = |reason| OutputError::Write {
            path: path.display().to_string(),
            reason,
        };
        if path.exists() && !path.is_dir() {
            return Err(OutputError::NotAFolder {
                path: path.display().to_string(),
            });
        }
        let created = !path.exists();
        std::fs::create_dir_all(path).map_err(fail)?;
        let mut folder = Folder {
            path: path.to_path_buf(),
            lock: None,
            created,
            committed: false,
        };
        let lock_path = path.join(LOCK_FILE);
        let fail_lock = |reason| OutputError::Write {
            path: lock_path.display().to_string(),
            reason,
        };
        let mut lock = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&lock_path)
            .map_err(fail_lock)?;
        match lock.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = lock.read_to_string(&mut holder);
                let holder = Some(holder.trim().to_owned()).filter(|h| !h.is_empty());
                folder.created = false;
                return Err(OutputError::Busy {
                    path: path.display().to_string(),
                    holder,
                });
            }
            Err(TryLockError::Error(e)) => return Err(fail_lock(e)),
        }
        let pid = std::process::id().to_string();
        lock.set_len(0)
            .and_then(|()| lock.rewind())
            .and_then(|()| lock.write_all(pid.as_bytes()))
            .map_err(fail_lock)?;
        folder.lock = Some(lock);
        Ok(folder)
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Check that no folder stands where one of `names` would be written, or under its
    /// temporary name: a commit of those names can then rename every file into place. A run
    /// calls this before its work, so that a folder in the way costs no computing time.
    pub fn clear_for(&self, names: &[&str]) -> Result<(), OutputError> {
        match names
            .iter()
            .find_map(|name| folder_in_the_way(&self.path.join(name)))
        {
            Some(folder) => Err(OutputError::InTheWay {
                path: folder.display().to_string(),
            }),
            None => Ok(()),
        }
    }

    /// Write every `(name, bytes)` of `files` into the folder as one set: all are written under
    /// temporary names first, and only when every one is complete are they renamed into place;
    /// then the names of `family` that are not in the set are removed (stale files of an
    /// earlier run). A failed write (a full disk) or a folder in the place of one of the files
    /// leaves the folder as it was; only the renames, which write no data, come one after
    /// another. Returns the files' paths.
    pub fn commit(
        &mut self,
        files: &[(&str, &[u8])],
        family: &[&str],
    ) -> Result<Vec<PathBuf>, OutputError> {
        let names: Vec<&str> = files.iter().map(|(n, _)| *n).collect();
        self.clear_for(&names)?;
        let targets: Vec<PathBuf> = files.iter().map(|(n, _)| self.path.join(n)).collect();
        let temps: Vec<PathBuf> = targets.iter().map(|p| partial_path(p)).collect();
        let clean = |upto: usize| {
            temps[..upto]
                .iter()
                .for_each(|t| drop(std::fs::remove_file(t)))
        };
        for (k, ((_, bytes), tmp)) in files.iter().zip(&temps).enumerate() {
            if let Err(reason) = write_synced(tmp, bytes) {
                clean(k + 1);
                return Err(OutputError::Write {
                    path: tmp.display().to_string(),
                    reason,
                });
            }
        }
        for (k, (tmp, target)) in temps.iter().zip(&targets).enumerate() {
            if let Err(reason) = std::fs::rename(tmp, target) {
                clean(temps.len());
                return Err(OutputError::Write {
                    path: targets[k].display().to_string(),
                    reason,
                });
            }
        }
        self.committed = true;
        for name in family {
            if !files.iter().any(|(n, _)| n == name) {
                let _ = std::fs::remove_file(self.path.join(name));
            }
        }
        Ok(targets)
    }
}

impl Drop for Folder {
    fn drop(&mut self) {
        if self.lock.take().is_some() && self.created && !self.committed {
            let _ = std::fs::remove_file(self.path.join(LOCK_FILE));
            let _ = std::fs::remove_dir(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("shearbox-output-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn second_holder_is_refused_until_the_first_drops() {
        let dir = scratch("lock");
        let first = Folder::open(&dir).unwrap();
        let err = Folder::open(&dir).unwrap_err();
        assert!(
            matches!(&err, OutputError::Busy { holder: Some(p), .. } if *p == std::process::id().to_string()),
            "{err}"
        );
        drop(first);
        assert!(!dir.exists(), "an uncommitted new folder is removed");
        let mut again = Folder::open(&dir).unwrap();
        again.commit(&[("a.txt", b"1")], &[]).unwrap();
        drop(again);
        assert!(dir.join("a.txt").exists(), "a committed folder stays");
        Folder::open(&dir).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn commit_replaces_the_set_and_removes_stale_members() {
        let dir = scratch("stale");
        let mut f = Folder::open(&dir).unwrap();
        f.commit(&[("a", b"old"), ("b", b"old")], &["a", "b"])
            .unwrap();
        f.commit(&[("a", b"new")], &["a", "b"]).unwrap();
        assert_eq!(std::fs::read(dir.join("a")).unwrap(), b"new");
        assert!(!dir.join("b").exists());
        drop(f);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_failed_commit_changes_nothing() {
        let dir = scratch("fail");
        let mut f = Folder::open(&dir).unwrap();
        f.commit(&[("a", b"old")], &["a"]).unwrap();
        // A folder in the place of the second file's temporary name makes its write fail.
        std::fs::create_dir(dir.join("b.partial")).unwrap();
        std::fs::write(dir.join("b.partial").join("x"), b"").unwrap();
        assert!(
            f.commit(&[("a", b"new"), ("b", b"new")], &["a", "b"])
                .is_err()
        );
        assert_eq!(std::fs::read(dir.join("a")).unwrap(), b"old");
        let left: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n.ends_with(".partial") && n != "b.partial")
            .collect();
        assert!(left.is_empty(), "{left:?}");
        assert!(!dir.join("b").exists());
        drop(f);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_folder_in_the_place_of_a_file_is_refused_before_any_rename() {
        let dir = scratch("in-the-way");
        let mut f = Folder::open(&dir).unwrap();
        f.commit(&[("a", b"old")], &["a", "b"]).unwrap();
        std::fs::create_dir_all(dir.join("b").join("x")).unwrap();
        let err = f
            .commit(&[("a", b"new"), ("b", b"new")], &["a", "b"])
            .unwrap_err();
        assert!(
            matches!(&err, OutputError::InTheWay { path } if path.ends_with("b")),
            "{err}"
        );
        assert_eq!(std::fs::read(dir.join("a")).unwrap(), b"old");
        assert!(f.clear_for(&["a"]).is_ok());
        drop(f);
        let file = dir.join("a");
        let err = Folder::open(&file).unwrap_err();
        assert!(matches!(err, OutputError::NotAFolder { .. }), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn write_atomic_names_a_folder_in_the_way() {
        let dir = scratch("atomic");
        std::fs::create_dir_all(dir.join("a").join("x")).unwrap();
        let e = write_atomic(&dir.join("a"), b"1").unwrap_err();
        assert_eq!(e.to_string(), "it is a folder");
        std::fs::create_dir_all(dir.join("b.partial").join("x")).unwrap();
        let e = write_atomic(&dir.join("b"), b"1").unwrap_err();
        assert!(e.to_string().contains("b.partial is a folder"), "{e}");
        assert!(!dir.join("b").exists());
        write_atomic(&dir.join("c"), b"1").unwrap();
        assert_eq!(std::fs::read(dir.join("c")).unwrap(), b"1");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn disk_full_is_named() {
        let e = std::io::Error::from_raw_os_error(28);
        assert!(describe(&e).contains("disk is full"));
    }
}
