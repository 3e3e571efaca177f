//! Slurm batch scripts for a sweep or a critical-point protocol (`shearbox slurm sweep|critical`,
//! docs/cluster.md): a job array whose task `K` runs share `K/N` of the work
//! ([`crate::app::sweep::shard`], [`crate::app::ignition::shard`]), and a collect job that writes
//! the results once the array has ended, however its tasks ended. A killed or failed task loses
//! only its unfinished runs: resubmitting the array runs those and nothing else.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::io::output::{OutputError, write_atomic};

/// The array script's file name under `DIR/slurm/` for a sweep.
pub const ARRAY_SCRIPT: &str = "sweep.sbatch";
/// The array script's file name under `DIR/slurm/` for a critical-point protocol.
pub const CRITICAL_SCRIPT: &str = "critical.sbatch";

/// What the scripts run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Work {
    /// `shearbox sweep`.
    Sweep,
    /// `shearbox critical`.
    Critical,
}

impl Work {
    fn command(self) -> &'static str {
        match self {
            Work::Sweep => "sweep",
            Work::Critical => "critical",
        }
    }
}
/// The collect script's file name under `DIR/slurm/`.
pub const COLLECT_SCRIPT: &str = "collect.sbatch";

/// What the scripts ask of Slurm.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// Array tasks (shares), at least 1.
    pub tasks: usize,
    /// CPUs per task; each task runs that many threads.
    pub cpus_per_task: usize,
    /// Wall-time limit per task, in Slurm's syntax (`HH:MM:SS`, `D-HH`), if any.
    pub time: Option<String>,
    /// Partition, if not the cluster's default.
    pub partition: Option<String>,
}

/// Why the scripts cannot be written or submitted.
#[derive(Debug, thiserror::Error)]
pub enum SlurmError {
    /// A request field is unusable.
    #[error("{0}")]
    Request(String),
    /// The scripts cannot be written.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// `sbatch` could not be run, or refused a script.
    #[error("sbatch {script}: {reason}")]
    Submit {
        /// The script.
        script: String,
        /// What sbatch said, on one line.
        reason: String,
    },
}

/// A path as one shell word.
fn quoted(path: &Path) -> String {
    format!("'{}'", path.display().to_string().replace('\'', r"'\''"))
}

/// `path` made absolute against the working folder, as every task must find it.
pub fn absolute(path: &Path) -> PathBuf {
    if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir()
            .map(|d| d.join(path))
            .unwrap_or_else(|_| path.to_path_buf())
    }
}

/// The two scripts for the sweep file `file` into `out`, run by the binary `binary`.
pub fn sweep_scripts(
    binary: &Path,
    file: &Path,
    out: &Path,
    request: &Request,
) -> Result<[(&'static str, String); 2], SlurmError> {
    scripts(binary, Work::Sweep, file, out, request)
}

/// The two scripts for `work` on the file `file` into `out`, run by the binary `binary`.
pub fn scripts(
    binary: &Path,
    work: Work,
    file: &Path,
    out: &Path,
    request: &Request,
) -> Result<[(&'static str, String); 2], SlurmError> {
    if request.tasks == 0 || request.cpus_per_task == 0 {
        return Err(SlurmError::Request(
            "--tasks and --cpus-per-task must be at least 1".to_owned(),
        ));
    }
    for (flag, value) in [
        ("--time", &request.time),
        ("--partition", &request.partition),
    ] {
        if let Some(v) = value
            && (v.is_empty()
                || v.chars()
                    .any(|c| c.is_whitespace() || c == '\'' || c == '"'))
        {
            return Err(SlurmError::Request(format!(
                "{flag} {v:?} is not one Slurm word; write e.g. --time 02:00:00 or --partition short"
            )));
        }
    }
    if let Some(t) = &request.time
        && !is_slurm_time(t)
    {
        return Err(SlurmError::Request(format!(
            "--time {t:?} is not a Slurm time; write minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS"
        )));
    }
    let logs = out.join("slurm");
    let header = |name: &str, extra: &str, output: &str, cpus: usize| {
        let mut h = format!(
            "#!/bin/bash\n#SBATCH --job-name={name}\n{extra}#SBATCH --cpus-per-task={cpus}\n#SBATCH --output={}\n",
            logs.join(output).display()
        );
        if let Some(t) = &request.time {
            h += &format!("#SBATCH --time={t}\n");
        }
        if let Some(p) = &request.partition {
            h += &format!("#SBATCH --partition={p}\n");
        }
        h + "set -euo pipefail\n"
    };
    let (bin, sweep, dir) = (quoted(binary), quoted(file), quoted(out));
    let cmd = work.command();
    let array = header(
        &format!("shearbox-{cmd}"),
        &format!("#SBATCH --array=0-{}\n", request.tasks - 1),
        "task-%a.out",
        request.cpus_per_task,
    ) + &format!(
        "# Share K of {n} of the runs; a share rerun skips its finished runs.\nexec {bin} {cmd} {sweep} --out {dir} --shard \"$SLURM_ARRAY_TASK_ID/{n}\" --threads \"${{SLURM_CPUS_PER_TASK:-1}}\" --quiet\n",
        n = request.tasks
    );
    let collect = header("shearbox-collect", "", "collect.out", 1)
        + &format!(
            "# Writes the tables and the figure once every run is finished (exit 1 otherwise).\nexec {bin} {cmd} {sweep} --out {dir} --collect --quiet\n"
        );
    let name = match work {
        Work::Sweep => ARRAY_SCRIPT,
        Work::Critical => CRITICAL_SCRIPT,
    };
    Ok([(name, array), (COLLECT_SCRIPT, collect)])
}

/// Write `scripts` into `DIR/slurm/`; returns their paths.
pub fn write_scripts(out: &Path, scripts: &[(&str, String)]) -> Result<Vec<PathBuf>, SlurmError> {
    let dir = out.join("slurm");
    let fail = |path: &Path, reason| OutputError::Write {
        path: path.display().to_string(),
        reason,
    };
    std::fs::create_dir_all(&dir).map_err(|e| fail(&dir, e))?;
    let mut paths = Vec::new();
    for (name, text) in scripts {
        let path = dir.join(name);
        write_atomic(&path, text.as_bytes()).map_err(|e| fail(&path, e))?;
        paths.push(path);
    }
    Ok(paths)
}

/// Submit the array script, then the collect script to run after the array has ended however
/// its tasks ended (`afterany`); returns the two job ids.
pub fn submit(array: &Path, collect: &Path) -> Result<(String, String), SlurmError> {
    let array_id = sbatch(array, &[])?;
    let collect_id = sbatch(collect, &[format!("--dependency=afterany:{array_id}")])?;
    Ok((array_id, collect_id))
}

fn sbatch(script: &Path, extra: &[String]) -> Result<String, SlurmError> {
    let fail = |reason: String| SlurmError::Submit {
        script: script.display().to_string(),
        reason,
    };
    let output = Command::new("sbatch")
        .arg("--parsable")
        .args(extra)
        .arg(script)
        .output()
        .map_err(|e| fail(format!("cannot run sbatch ({e}); is Slurm installed here?")))?;
    if !output.status.success() {
        let said = String::from_utf8_lossy(&output.stderr);
        return Err(fail(said.split_whitespace().collect::<Vec<_>>().join(" ")));
    }
    let id = String::from_utf8_lossy(&output.stdout);
    // `--parsable` prints `id` or `id;cluster`.
    let id = id.trim().split(';').next().unwrap_or_default().to_owned();
    if id.is_empty() {
        return Err(fail("printed no job id".to_owned()));
    }
    Ok(id)
}

/// Whether `t` is a time limit in one of `sbatch --time`'s forms: `M`, `M:S`, `H:M:S`, `D-H`,
/// `D-H:M`, `D-H:M:S` (each a whole number), or `UNLIMITED`/`INFINITE`.
fn is_slurm_time(t: &str) -> bool {
    if ["UNLIMITED", "INFINITE"].contains(&t.to_ascii_uppercase().as_str()) {
        return true;
    }
    let number = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    let (days, clock) = match t.split_once('-') {
        Some((d, rest)) => (Some(d), rest),
        None => (None, t),
    };
    let parts: Vec<&str> = clock.split(':').collect();
    days.is_none_or(number) && parts.len() <= 3 && parts.iter().all(|p| number(p))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slurm_times_are_checked_in_each_form() {
        for good in [
            "90",
            "30:00",
            "02:00:00",
            "1-12",
            "1-12:30",
            "2-00:00:00",
            "unlimited",
        ] {
            assert!(is_slurm_time(good), "{good}");
        }
        for bad in [
            "banana", "", "1:2:3:4", "1-", "-5", "1h", "1-2-3", "02:00:x", "1.5",
        ] {
            assert!(!is_slurm_time(bad), "{bad}");
        }
    }

    #[test]
    fn the_scripts_run_every_share_and_then_collect() {
        let request = Request {
            tasks: 4,
            cpus_per_task: 2,
            time: Some("01:00:00".into()),
            partition: None,
        };
        let [(_, array), (_, collect)] = sweep_scripts(
            Path::new("/opt/bin/shearbox"),
            Path::new("/data/it's.ron"),
            Path::new("/data/out"),
            &request,
        )
        .unwrap();
        assert!(array.contains("#SBATCH --array=0-3\n"));
        assert!(array.contains("#SBATCH --cpus-per-task=2\n#SBATCH --output=/data/out/slurm/task-%a.out\n#SBATCH --time=01:00:00\n"));
        assert!(array.contains(r#"--shard "$SLURM_ARRAY_TASK_ID/4""#));
        assert!(array.contains(r"'/data/it'\''s.ron'"));
        assert!(!array.contains("--partition"));
        assert!(collect.contains("--collect") && !collect.contains("--array"));
        let bad = Request {
            partition: Some("a b".into()),
            ..request.clone()
        };
        assert!(sweep_scripts(Path::new("x"), Path::new("y"), Path::new("z"), &bad).is_err());
        let banana = Request {
            time: Some("banana".into()),
            ..request.clone()
        };
        assert!(sweep_scripts(Path::new("x"), Path::new("y"), Path::new("z"), &banana).is_err());
        let none = Request {
            tasks: 0,
            ..request
        };
        assert!(sweep_scripts(Path::new("x"), Path::new("y"), Path::new("z"), &none).is_err());
    }
}
