//! A run's result files: the folder that takes them, locked for the run, and the set written
//! into it at the end (docs/reference.md says what the folder holds after each kind of stop).

use std::path::{Path, PathBuf};

use super::{Outcome, RunError};
use crate::io::output::Folder;

/// The result files a run writes into its folder; a commit removes those of an earlier run
/// that this one does not write.
pub const RESULT_FILES: [&str; 3] = ["summary.json", "timeseries.csv", "distribution.csv"];

/// Open (create and lock) the folder that will take a run's result files, before any work is
/// done, and check that no folder stands in the place of one of them.
pub fn prepare_output(dir: &Path) -> Result<Folder, RunError> {
    let folder = Folder::open(dir)?;
    folder.clear_for(&RESULT_FILES)?;
    Ok(folder)
}

/// Write an outcome's files into `folder` as one set: `summary.json`, `timeseries.csv` and,
/// where velocities were sampled, `distribution.csv`; the folder then holds no other
/// [`RESULT_FILES`].
///
/// # Example
///
/// Run a scenario, write its results, and read `summary.json` back:
///
/// ```
/// use shearbox::app::run::{self, Control};
/// use shearbox::scenario::Scenario;
///
/// let text = "(method: DSMC, particles: 500, volume_fraction: 0.01, shear_rate: 1.0,
///              drag_time: Some(10.0), initial_temperature: 100.0, seed: 1,
///              warmup: 5.0, measure: 20.0)";
/// let sc = Scenario::from_ron_str(text, "example").unwrap();
/// let dir = std::env::temp_dir().join(format!("shearbox-doc-out-{}", std::process::id()));
/// let mut folder = run::prepare_output(&dir).unwrap();
/// let outcome = run::execute(&sc, &Control::default()).unwrap();
/// run::write_outcome(&mut folder, &outcome).unwrap();
///
/// let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
/// let summary: serde_json::Value = serde_json::from_str(&text).unwrap();
/// let (t, t_err) = (&summary["temperature"], &summary["temperature_stderr"]);
/// assert!(t.as_f64().unwrap() > 0.0 && t_err.as_f64().unwrap() > 0.0);
/// assert_eq!(summary["seed"], 1);
/// # drop(folder);
/// # std::fs::remove_dir_all(&dir).unwrap();
/// ```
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
