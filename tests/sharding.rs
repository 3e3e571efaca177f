//! `shearbox sweep --shard K/N` and `--collect`: shares run side by side into one folder, and the
//! collected results equal the single-machine run's byte for byte apart from wall-clock fields;
//! bad shard specs, and shares or collections into a folder of another sweep file, are refused
//! in one line with exit code 2.

mod common;
use std::path::Path;

use common::{FIG12_SMALL as PARALLEL, scratch_dir, shearbox, stderr, sweep_table as table};

/// A DSMC ramp in drag time: each replica's chain is one unit.
const RAMP: &str = "Sweep(
    base: (method: DSMC, particles: 500, volume_fraction: 0.01, shear_rate: 1.0,
           drag_time: Some(5.0), initial_temperature: 100.0, seed: 4, warmup: 5.0, measure: 20.0),
    points: [{ \"drag_time\": 5.0 }, { \"drag_time\": 8.0 }, { \"drag_time\": 12.0 }],
    mode: Ramp,
    replicas: 3,
)";

fn sweep(file: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "sweep",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    shearbox(&args)
}

fn shards_equal_one_machine(name: &str, text: &str, shares: usize) {
    let dir = scratch_dir("sharding", name);
    let file = dir.join("sweep.ron");
    std::fs::write(&file, text).unwrap();
    let single = sweep(&file, &dir.join("single"), &[]);
    assert!(single.status.success(), "{}", stderr(&single));
    let sharded = dir.join("sharded");
    for k in 0..shares {
        let o = sweep(&file, &sharded, &["--shard", &format!("{k}/{shares}")]);
        assert!(o.status.success(), "share {k}: {}", stderr(&o));
        assert!(
            !sharded.join("sweep.csv").exists(),
            "a share wrote the results"
        );
        if k + 1 < shares {
            let early = sweep(&file, &sharded, &["--collect"]);
            assert_eq!(early.status.code(), Some(1), "{}", stderr(&early));
            assert!(stderr(&early).contains("not finished yet"));
            assert!(!sharded.join("sweep.csv").exists());
        }
    }
    let collected = sweep(&file, &sharded, &["--collect"]);
    assert!(collected.status.success(), "{}", stderr(&collected));
    assert!(
        stderr(&collected).contains("(0 runs now,"),
        "{}",
        stderr(&collected)
    );
    assert_eq!(table(&dir.join("single")), table(&sharded));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn four_shares_of_a_parallel_sweep_collect_to_the_single_machine_table() {
    shards_equal_one_machine("parallel", PARALLEL, 4);
}

#[test]
fn shares_of_a_ramp_keep_each_chain_whole() {
    shards_equal_one_machine("ramp", RAMP, 2);
}

#[test]
fn a_killed_share_is_finished_by_rerunning_it() {
    let dir = scratch_dir("sharding", "rerun");
    let file = dir.join("sweep.ron");
    std::fs::write(&file, PARALLEL).unwrap();
    let out = dir.join("out");
    for k in 0..3 {
        assert!(
            sweep(&file, &out, &["--shard", &format!("{k}/3")])
                .status
                .success()
        );
    }
    // Losing a finished run's file is what a task killed before writing it leaves.
    let lost = out
        .join("points")
        .read_dir()
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    std::fs::remove_file(lost.join("replica-1.json")).unwrap();
    let collect = sweep(&file, &out, &["--collect"]);
    assert_eq!(collect.status.code(), Some(1));
    assert!(
        stderr(&collect).contains("1 of 10 runs are not finished"),
        "{}",
        stderr(&collect)
    );
    let reruns: Vec<String> = (0..3)
        .map(|k| stderr(&sweep(&file, &out, &["--shard", &format!("{k}/3")])))
        .collect();
    assert_eq!(
        reruns.iter().filter(|e| e.contains(": 1 runs now")).count(),
        1,
        "{reruns:?}"
    );
    assert!(sweep(&file, &out, &["--collect"]).status.success());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_shards_and_foreign_folders_are_refused() {
    let dir = scratch_dir("sharding", "refused");
    let file = dir.join("sweep.ron");
    std::fs::write(&file, PARALLEL).unwrap();
    let out = dir.join("out");
    // Nothing to collect yet: refused, and no folder is made.
    let o = sweep(&file, &out, &["--collect"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("holds no sweep to collect"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
    for bad in ["4/4", "-1/3", "a/b", "3", "0/0"] {
        let o = sweep(&file, &out, &["--shard", bad]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{bad}: {e}");
        assert_eq!(e.trim().lines().count(), 1, "{e}");
        assert!(e.contains(&format!("--shard {bad}:")), "{e}");
    }
    assert!(sweep(&file, &out, &["--shard", "0/4"]).status.success());
    let o = sweep(&file, &out, &["--shard", "1/3"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("split into 4 shares"), "{}", stderr(&o));
    let other = dir.join("other.ron");
    std::fs::write(&other, PARALLEL.replace("seed: 1", "seed: 2")).unwrap();
    let before = std::fs::read_dir(out.join("points")).unwrap().count();
    for extra in [&["--shard", "1/4"][..], &["--collect"]] {
        let o = sweep(&other, &out, extra);
        assert_eq!(o.status.code(), Some(2), "{extra:?}: {}", stderr(&o));
        assert!(stderr(&o).contains("another sweep file"), "{}", stderr(&o));
    }
    assert_eq!(
        std::fs::read_dir(out.join("points")).unwrap().count(),
        before
    );
    assert_eq!(
        std::fs::read_to_string(out.join("sweep.ron")).unwrap(),
        PARALLEL
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
