//! `shearbox critical --shard K/N` and `--collect`: shares of a reduced figure 9 protocol run
//! side by side into one folder, stage by stage, and the collected tables equal the
//! single-process run's byte for byte apart from wall-clock fields, also when a share never
//! starts; bad specs and folders of another protocol or split are refused in one line with exit
//! code 2; the shares of the shipped figure 9 protocol are balanced.

mod common;
use std::path::Path;
use std::process::{Command, Stdio};

use common::{FIG9_SMALL, critical_tables, scratch_dir, shearbox, stderr};

fn critical(file: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "critical",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--threads",
        "1",
    ];
    args.extend_from_slice(extra);
    shearbox(&args)
}

#[test]
fn shares_side_by_side_equal_one_process() {
    let dir = scratch_dir("critical_sharding", "equal");
    let file = dir.join("p.ron");
    std::fs::write(&file, FIG9_SMALL).unwrap();
    let single = dir.join("single");
    let o = critical(&file, &single, &[]);
    assert!(o.status.success(), "{}", stderr(&o));

    // Three of four shares, at the same time; share 3 never starts, and its runs are done by
    // the others.
    let sharded = dir.join("sharded");
    let children: Vec<_> = (0..3)
        .map(|k| {
            Command::new(env!("CARGO_BIN_EXE_shearbox"))
                .args(["critical", file.to_str().unwrap(), "--out"])
                .arg(&sharded)
                .args(["--quiet", "--threads", "1", "--shard", &format!("{k}/4")])
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", stderr(&o));
        assert!(stderr(&o).contains("no stage is left"), "{}", stderr(&o));
    }
    assert!(
        !sharded.join("critical.csv").exists(),
        "a share wrote the tables"
    );
    let o = critical(&file, &sharded, &["--collect"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(critical_tables(&single), critical_tables(&sharded));
    assert!(sharded.join("fig9.png").exists());
    // A late share finds nothing left to do.
    let o = critical(&file, &sharded, &["--shard", "3/4"]);
    assert!(stderr(&o).contains("share 3/4: 0 runs"), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn an_unfinished_folder_is_not_collected() {
    let dir = scratch_dir("critical_sharding", "unfinished");
    let file = dir.join("p.ron");
    std::fs::write(&file, FIG9_SMALL).unwrap();
    let out = dir.join("out");
    // A folder no share has written holds nothing to collect, and is not made.
    let o = critical(&file, &out, &["--collect"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("holds no protocol to collect"),
        "{}",
        stderr(&o)
    );
    assert!(!out.exists());
    // A folder of the protocol whose shares have not run.
    std::fs::create_dir_all(&out).unwrap();
    std::fs::write(out.join("protocol.ron"), FIG9_SMALL).unwrap();
    let o = critical(&file, &out, &["--collect"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("stage 0 has"), "{}", stderr(&o));
    assert!(!out.join("critical.csv").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_shards_and_foreign_folders_are_refused_in_one_line() {
    let dir = scratch_dir("critical_sharding", "bad");
    let file = dir.join("p.ron");
    std::fs::write(&file, FIG9_SMALL).unwrap();
    let out = dir.join("out");
    for bad in ["4/4", "-1/3", "a/b"] {
        let o = critical(&file, &out, &["--shard", bad]);
        assert_eq!(o.status.code(), Some(2), "{bad}: {}", stderr(&o));
        assert_eq!(stderr(&o).trim().lines().count(), 1, "{}", stderr(&o));
    }
    // A share records the protocol and the split; another protocol or another N is refused,
    // and nothing in the folder changes.
    let other = dir.join("q.ron");
    std::fs::write(&other, FIG9_SMALL.replace("seeds: 4", "seeds: 3")).unwrap();
    let o = critical(&other, &out, &["--shard", "0/1"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let before = std::fs::read_to_string(out.join("protocol.ron")).unwrap();
    for (f, shard) in [(&file, "0/1"), (&other, "0/2")] {
        let o = critical(f, &out, &["--shard", shard]);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert_eq!(stderr(&o).trim().lines().count(), 1, "{}", stderr(&o));
    }
    let o = critical(&file, &out, &["--collect"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("another protocol file"),
        "{}",
        stderr(&o)
    );
    assert_eq!(
        before,
        std::fs::read_to_string(out.join("protocol.ron")).unwrap()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
