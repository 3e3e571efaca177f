//! A sweep and a critical-point protocol on a real Slurm cluster (docs/cluster.md):
//! `shearbox slurm sweep|critical --submit` as a 4-task job array plus its collect job gives the
//! single-machine tables, byte for byte apart from wall-clock fields. A cancelled sweep task
//! leaves the collect job refusing, and resubmitting finishes the sweep with the same table; a
//! cancelled protocol task delays nothing (the other tasks do its runs), and resubmitting it
//! runs nothing. `.ci/run` starts a one-node cluster
//! (`tests/slurm/cluster.sh`); without a reachable Slurm the test says so and passes.

mod common;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use common::{
    FIG9_SMALL, FIG12_SMALL as SWEEP, critical_tables, scratch_dir, shearbox, stderr, sweep_table,
};

fn slurm_reachable() -> bool {
    Command::new("sinfo")
        .args(["-h", "-o", "%t"])
        .output()
        .is_ok_and(|o| o.status.success() && !o.stdout.is_empty())
}

fn run(cmd: &str, args: &[&str]) -> String {
    let o = Command::new(cmd)
        .args(args)
        .output()
        .expect("a Slurm command runs");
    assert!(o.status.success(), "{cmd} {args:?}: {}", stderr(&o));
    String::from_utf8_lossy(&o.stdout).trim().to_owned()
}

/// Wait until none of `jobs` is queued or running.
fn wait_for(jobs: &[&str]) {
    let started = Instant::now();
    loop {
        let queued = run("squeue", &["-h", "-o", "%i", "-j", &jobs.join(",")]);
        if queued.is_empty() {
            return;
        }
        assert!(
            started.elapsed() < Duration::from_secs(300),
            "jobs {jobs:?} still queued after 300 s: {queued}"
        );
        std::thread::sleep(Duration::from_millis(500));
    }
}

fn submit(file: &Path, out: &Path) -> (String, String) {
    submit_work("sweep", file, out)
}

fn submit_work(work: &str, file: &Path, out: &Path) -> (String, String) {
    let o = shearbox(&[
        "slurm",
        work,
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--tasks",
        "4",
        "--submit",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let ids = String::from_utf8_lossy(&o.stdout).to_string();
    let mut ids = ids.split_whitespace().map(str::to_owned);
    (
        ids.next().expect("array id"),
        ids.next().expect("collect id"),
    )
}

/// `shearbox slurm WORK` scripts for 4 tasks into `out`, the array submitted held with task
/// `task` cancelled before it starts, then released, and the collect job after it; returns the
/// scripts' folder once both jobs have ended.
fn cancelled_task(work: &str, file: &Path, out: &Path, task: usize) -> std::path::PathBuf {
    let o = shearbox(&[
        "slurm",
        work,
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--tasks",
        "4",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let scripts = out.join("slurm");
    let script = |name: &str| scripts.join(name).to_str().unwrap().to_owned();
    let id = |s: String| s.split(';').next().unwrap().to_owned();
    let held = id(run(
        "sbatch",
        &["--parsable", "--hold", &script(&format!("{work}.sbatch"))],
    ));
    run("scancel", &[&format!("{held}_{task}")]);
    run("scontrol", &["release", &held]);
    let after = id(run(
        "sbatch",
        &[
            "--parsable",
            &format!("--dependency=afterany:{held}"),
            &script("collect.sbatch"),
        ],
    ));
    wait_for(&[&held, &after]);
    scripts
}

#[test]
fn a_sweep_as_a_job_array_equals_the_single_machine_run() {
    if !slurm_reachable() {
        eprintln!("skipped: no Slurm cluster reachable (sinfo fails); .ci/run starts one");
        return;
    }
    let dir = scratch_dir("slurm", "sweep");
    let file = dir.join("sweep.ron");
    std::fs::write(&file, SWEEP).unwrap();
    let single = dir.join("single");
    let o = shearbox(&[
        "sweep",
        file.to_str().unwrap(),
        "--out",
        single.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));

    let cluster = dir.join("cluster");
    let (array, collect) = submit(&file, &cluster);
    wait_for(&[&array, &collect]);
    assert_eq!(sweep_table(&single), sweep_table(&cluster));
    for k in 0..4 {
        assert!(cluster.join(format!("shards/{k}-of-4/shard.json")).exists());
    }

    // One task cancelled before it runs: the collect job finds its runs missing and writes
    // nothing; resubmitting runs only them.
    let cancelled = dir.join("cancelled");
    let scripts = cancelled_task("sweep", &file, &cancelled, 2);
    let said = std::fs::read_to_string(scripts.join("collect.out")).unwrap_or_default();
    assert!(said.contains("not finished yet"), "collect said: {said}");
    assert!(!cancelled.join("sweep.csv").exists());
    assert!(!cancelled.join("shards/2-of-4").exists());
    let (array, collect) = submit(&file, &cancelled);
    wait_for(&[&array, &collect]);
    assert_eq!(sweep_table(&single), sweep_table(&cancelled));
    let rerun = std::fs::read_to_string(cancelled.join("shards/0-of-4/shard.json")).unwrap();
    assert!(rerun.contains("\"ran\": 0"), "share 0 ran again: {rerun}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_protocol_as_a_job_array_equals_the_single_machine_run() {
    if !slurm_reachable() {
        eprintln!("skipped: no Slurm cluster reachable (sinfo fails); .ci/run starts one");
        return;
    }
    let dir = scratch_dir("slurm", "critical");
    let file = dir.join("p.ron");
    std::fs::write(&file, FIG9_SMALL).unwrap();
    let single = dir.join("single");
    let o = shearbox(&[
        "critical",
        file.to_str().unwrap(),
        "--out",
        single.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));

    // Task 1 is cancelled before it starts; the others do its runs, and the collect job
    // finds every stage finished.
    let cluster = dir.join("cluster");
    let scripts = cancelled_task("critical", &file, &cluster, 1);
    assert_eq!(critical_tables(&single), critical_tables(&cluster));

    // Resubmitted, the whole array finds nothing left to run.
    let (array, collect) = submit_work("critical", &file, &cluster);
    wait_for(&[&array, &collect]);
    for k in 0..4 {
        let said = std::fs::read_to_string(scripts.join(format!("task-{k}.out"))).unwrap();
        assert!(
            said.contains(&format!("share {k}/4: 0 runs")),
            "task {k}: {said}"
        );
    }
    assert_eq!(critical_tables(&single), critical_tables(&cluster));
    std::fs::remove_dir_all(&dir).unwrap();
}
