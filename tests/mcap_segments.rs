//! The segmented re-simulation of `shearbox replay`: the default sample re-simulates the
//! segments it names and catches a wrong state at the end of one of them; a wrong state or
//! collision elsewhere is caught by re-simulating every segment, which says which segment; the
//! outcome does not depend on the number of threads; an error of the reading comes before the
//! segments' (which run alongside it); and a run stopped early has all its segments but the
//! stopping point re-simulated.

use std::path::{Path, PathBuf};

use shearbox::app::replay;
use shearbox::app::replay::{Replay, ReplayOptions, Resimulate, segments};
use shearbox::app::run;
use shearbox::app::run::Control;
use shearbox::io::log::{self, LogError, LogSpec};

mod common;
use common::logs::{SHEARED, messages, rewrite, stopped_log};
use common::{scenario, scratch_dir, shearbox, stderr};

/// A log of the sheared system with every collision and a state every 20 (about 30 states).
fn logged(name: &str) -> (PathBuf, PathBuf) {
    let dir = scratch_dir("segments", name);
    let path = dir.join("good.mcap");
    let spec = LogSpec {
        state_every: 20,
        collisions: true,
        ..LogSpec::new(&path)
    };
    run::run_logged(&scenario(SHEARED), &Control::default(), &spec).unwrap();
    (dir, path)
}

fn replay(path: &Path, resimulate: Resimulate, threads: Option<usize>) -> Result<Replay, LogError> {
    replay::replay(
        path,
        ReplayOptions {
            resimulate,
            threads,
        },
    )
}

/// A copy of `good` with the last bit of particle 7's x flipped in each of `states`: one ulp,
/// which no check of the log against itself can see.
fn flipped(good: &Path, dir: &Path, states: &[usize]) -> PathBuf {
    let bad = dir.join(format!("flip{states:?}.mcap"));
    rewrite(good, &bad, |topic, k, data| {
        if topic == "/state" && states.contains(&k) {
            data[64 + 48 * 7] ^= 1;
        }
    });
    replay(&bad, Resimulate::None, None).expect("the checks cannot see one ulp");
    bad
}

#[test]
fn the_default_replay_re_simulates_the_sample_and_catches_a_wrong_state_in_it() {
    let (dir, good) = logged("sampled");
    let found = replay(&good, Resimulate::Sample, None).unwrap();
    let r = found.reproduced.clone().unwrap();
    assert!(found.states > 25, "{}", found.states);
    assert_eq!(r.of, found.states - 1);
    assert_eq!(r.segments, segments::sample(r.of));
    assert_eq!(
        r.states,
        2 * r.segments.len(),
        "sampled segments do not touch"
    );
    assert!(r.collisions > 0 && r.collisions < found.collisions);
    let line = found.to_string();
    assert!(
        line.contains(&format!(
            "{} of {} segments (the first, the last and every 10th)",
            r.segments.len(),
            r.of
        )),
        "{line}"
    );
    assert!(line.contains("--resimulate all for every one"), "{line}");

    // State 11 ends sampled segment 10.
    let bad = flipped(&good, &dir, &[11]);
    let err = replay(&bad, Resimulate::Sample, None).unwrap_err();
    assert!(matches!(err, LogError::Mismatch { .. }), "{err}");
    let text = err.to_string();
    assert!(text.contains("segment 10 (t = "), "{text}");
    assert!(text.contains("state 11 at t = "), "{text}");
    assert!(text.contains("particle 7"), "{text}");
}

#[test]
fn a_wrong_state_in_an_unsampled_segment_is_caught_by_re_simulating_all() {
    let (dir, good) = logged("unsampled");
    let all = replay(&good, Resimulate::All, Some(2)).unwrap();
    let r = all.reproduced.unwrap();
    assert_eq!(r.segments, (0..all.states - 1).collect::<Vec<_>>());
    assert_eq!((r.states, r.collisions), (all.states, all.collisions));

    // State 3 ends segment 2, which the sample leaves out.
    let bad = flipped(&good, &dir, &[3]);
    assert!(!segments::sample(all.states - 1).contains(&2));
    replay(&bad, Resimulate::Sample, None).expect("the sample does not see it");
    let err = replay(&bad, Resimulate::All, None).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, LogError::Mismatch { .. }), "{text}");
    assert!(text.contains("segment 2 (t = "), "{text}");
    assert!(text.contains("state 3 at t = "), "{text}");
    assert!(text.contains("particle 7"), "{text}");

    let p = bad.to_str().unwrap();
    assert!(shearbox(&["replay", p]).status.success());
    let o = shearbox(&["replay", p, "--resimulate", "all", "--threads", "1"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("segment 2 "), "{}", stderr(&o));
}

#[test]
fn a_collision_one_ulp_late_in_an_unsampled_segment_is_caught_by_re_simulating_all() {
    let (dir, good) = logged("collision");
    // The first collision of segment 5: the first after the count of state 5.
    let state5 = log::encode::decode_state(&messages(&good, "/state")[5]).unwrap();
    let m = usize::try_from(state5.collisions).unwrap();
    let bad = dir.join("late.mcap");
    rewrite(&good, &bad, |topic, k, data| {
        if topic == "/collisions" && k == m {
            let t = f64::from_le_bytes(data[..8].try_into().unwrap());
            data[..8].copy_from_slice(&t.next_up().to_le_bytes());
        }
    });
    replay(&bad, Resimulate::None, None).expect("the contact check's tolerance covers an ulp");
    replay(&bad, Resimulate::Sample, None).expect("segment 5 is not sampled");
    let err = replay(&bad, Resimulate::All, None).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, LogError::Mismatch { .. }), "{text}");
    assert!(text.contains("segment 5 (t = "), "{text}");
    assert!(
        text.contains(&format!("collision {} of the run", m + 1)),
        "{text}"
    );
}

#[test]
fn the_outcome_does_not_depend_on_the_threads() {
    let (dir, good) = logged("threads");
    let one = replay(&good, Resimulate::All, Some(1)).unwrap();
    let three = replay(&good, Resimulate::All, Some(3)).unwrap();
    let (a, b) = (one.reproduced.unwrap(), three.reproduced.unwrap());
    assert_eq!((a.threads, b.threads), (1, 3));
    assert_eq!(
        (a.segments, a.states, a.collisions),
        (b.segments, b.states, b.collisions)
    );
    // Two wrong states: the first in log order is reported, however the segments were shared.
    let bad = flipped(&good, &dir, &[4, 20]);
    for threads in [1, 2, 3] {
        let err = replay(&bad, Resimulate::All, Some(threads)).unwrap_err();
        assert!(
            err.to_string().contains("segment 3 (t = "),
            "{threads}: {err}"
        );
    }
}

#[test]
fn an_error_of_the_reading_comes_before_any_segment_whatever_the_threads() {
    let (dir, good) = logged("reading");
    let states = messages(&good, "/state");
    // The first collision of a segment near the end names its particle i twice.
    let late = log::encode::decode_state(&states[states.len() - 3]).unwrap();
    let m = usize::try_from(late.collisions).unwrap();
    let bad = dir.join("both.mcap");
    rewrite(&good, &bad, |topic, k, data| {
        if topic == "/state" && k == 3 {
            data[64 + 48 * 7] ^= 1;
        }
        if topic == "/collisions" && k == m {
            let i: [u8; 4] = data[8..12].try_into().unwrap();
            data[12..16].copy_from_slice(&i);
        }
    });
    // Segment 2 fails long before the reading gets there; the reading's error is reported.
    for threads in [1, 2] {
        let err = replay(&bad, Resimulate::All, Some(threads)).unwrap_err();
        let text = err.to_string();
        assert!(matches!(err, LogError::Mismatch { .. }), "{text}");
        assert!(
            text.contains("is impossible after the state"),
            "{threads}: {text}"
        );
        assert!(!text.contains("segment 2 "), "{threads}: {text}");
    }
}

#[test]
fn a_stopped_run_re_simulates_its_segments_but_the_stopping_point() {
    let path = scratch_dir("segments", "stopped").join("stopped.mcap");
    stopped_log(&path, 20);
    for (resimulate, threads) in [(Resimulate::Sample, 1), (Resimulate::All, 2)] {
        let found = replay(&path, resimulate, Some(threads)).unwrap();
        assert_eq!(found.end.as_ref().unwrap()["partial"], "true");
        assert!(found.states > 25, "{}", found.states);
        let r = found.reproduced.unwrap();
        assert_eq!(r.of, found.states - 2, "{resimulate:?}");
        // The segments the report lists are those that ran, the last one included.
        let expected = match resimulate {
            Resimulate::Sample => segments::sample(r.of),
            _ => (0..r.of).collect(),
        };
        assert_eq!(r.segments, expected, "{resimulate:?}");
        assert_eq!(r.segments.last(), Some(&(r.of - 1)));
    }
}

#[test]
fn the_cli_takes_quick_as_resimulate_none_and_refuses_both() {
    let (_, good) = logged("cli");
    let p = good.to_str().unwrap();
    for args in [
        &["replay", p, "--quick"][..],
        &["replay", p, "--resimulate", "none"],
    ] {
        let o = shearbox(args);
        assert!(o.status.success(), "{}", stderr(&o));
        let out = String::from_utf8_lossy(&o.stdout);
        assert!(out.contains("re-simulation: skipped"), "{out}");
    }
    let o = shearbox(&["replay", p, "--resimulate", "all"]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("re-simulation: all "), "{out}");
    for args in [
        &["replay", p, "--quick", "--resimulate", "all"][..],
        &["replay", p, "--threads", "0"],
    ] {
        let o = shearbox(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    }
}
