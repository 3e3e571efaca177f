//! A run's result files: the folder that takes them, locked for the run, and the set written
//! into it at the end (docs/reference.md says what the folder holds after each kind of stop).

use std::path::{Path, PathBuf};

use super::{Outcome, RunError};
use crate::io::output::Folder;

/// The result files a run writes into its folder; a commit removes those of an earlier run
/// that this one does not write.
pub const RESULT_FILES: [&str; 3] = ["summary.json", "timeseries.csv", "distribution.csv"];

/// Open (create and lock) the folder that will take a run's result files, before any work is
/// done.
pub fn prepare_output(dir: &Path) -> Result<Folder, RunError> {
    Ok(Folder::open(dir)?)
}

/// Write an outcome's files into `folder` as one set: `summary.json`, `timeseries.csv` and,
/// where velocities were sampled, `distribution.csv`; the folder then holds no other
/// [`RESULT_FILES`].
pub fn write_outcome(folder: &mut Folder, out: &Outcome) -> Result<Vec<PathBuf>, RunError> {
    let text = serde_json::to_string_pretty(&out.summary).expect("summary is plain JSON");
    let mut files = vec![
        (RESULT_FILES[0], text.as_bytes()),
        (RESULT_FILES[1], out.timeseries.as_bytes()),
    ];
    if let Some(csv) = &out.distribution {
        files.push((RESULT_FILES[2], csv.as_bytes()));
    }
    Ok(folder.commit(&files, &RESULT_FILES)?)
}
