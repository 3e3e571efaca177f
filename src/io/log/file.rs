//! The log file under the MCAP writer: synced in the background as it grows, and its write
//! errors, a full disk named as such.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::path::Path;
use std::sync::mpsc::{SyncSender, sync_channel};
use std::thread::JoinHandle;

use super::LogError;

/// Bytes written between requests to sync the file so far.
const FLUSH_EVERY: u64 = 32 << 20;

/// The log file, asking a background thread to sync it to disk every [`FLUSH_EVERY`] bytes:
/// the log's finish must sync the whole file before renaming it, and a run that wrote half a
/// gigabyte would otherwise wait for all of it at its end. The background syncs' errors are
/// not lost: the finish's own sync reports the file's.
pub(super) struct Flushing {
    pub(super) file: File,
    since: u64,
    flusher: SyncSender<()>,
}

impl Flushing {
    /// Wrap `file`, starting the thread that syncs it.
    pub(super) fn start(file: File) -> io::Result<(Self, JoinHandle<()>)> {
        let other = file.try_clone()?;
        // One request waiting is enough: a sync covers every byte written before it starts.
        let (flusher, requests) = sync_channel::<()>(1);
        let thread = std::thread::Builder::new()
            .name("mcap-sync".into())
            .spawn(move || {
                for () in requests {
                    let _ = other.sync_data();
                }
            })?;
        Ok((
            Flushing {
                file,
                since: 0,
                flusher,
            },
            thread,
        ))
    }
}

impl Write for Flushing {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.file.write(buf)?;
        self.since += n as u64;
        if self.since >= FLUSH_EVERY {
            self.since = 0;
            // A sync already waiting will cover these bytes too.
            let _ = self.flusher.try_send(());
        }
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file.flush()
    }
}

impl Seek for Flushing {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.file.seek(pos)
    }
}

pub(super) fn write_error(path: &Path) -> impl Fn(mcap::McapError) -> LogError + use<> {
    let path = path.to_path_buf();
    move |e| match e {
        // Its own text only says that some I/O failed.
        mcap::McapError::Io(e) => fail_io(&path, &e),
        e => LogError::Write {
            path: path.display().to_string(),
            reason: e.to_string(),
        },
    }
}

/// `ENOSPC` and `EDQUOT` (Linux), for systems whose error kinds do not tell.
const NO_SPACE: i32 = 28;
const QUOTA: i32 = 122;

pub(super) fn fail_io(path: &Path, e: &io::Error) -> LogError {
    let path = path.display().to_string();
    match (e.kind(), e.raw_os_error()) {
        (_, Some(QUOTA)) => LogError::DiskFull {
            path,
            reason: "Disk quota exceeded".into(),
        },
        (io::ErrorKind::StorageFull, _) | (_, Some(NO_SPACE)) => LogError::DiskFull {
            path,
            reason: "No space left on device".into(),
        },
        _ => LogError::Write {
            path,
            reason: e.to_string(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_disk_or_quota_is_named_in_one_line_and_other_failures_keep_their_words() {
        let path = Path::new("out/run.mcap");
        let full = "the disk is full (No space left on device) while writing out/run.mcap; free space or choose another --mcap";
        for e in [
            io::Error::from_raw_os_error(NO_SPACE),
            io::Error::from(io::ErrorKind::StorageFull),
        ] {
            assert_eq!(fail_io(path, &e).to_string(), full);
            assert_eq!(write_error(path)(mcap::McapError::Io(e)).to_string(), full);
        }
        let quota = fail_io(path, &io::Error::from_raw_os_error(QUOTA)).to_string();
        assert!(
            quota.starts_with("the disk is full (Disk quota exceeded)"),
            "{quota}"
        );
        let denied = io::Error::from_raw_os_error(13);
        let text = write_error(path)(mcap::McapError::Io(denied)).to_string();
        assert!(text.contains("Permission denied"), "{text}");
        assert!(!text.contains('\n'));
    }
}
