//! `run --resume`: a run continued from the last state of its log (cut short by a killed
//! writer, or stopped early) is bit for bit the run that was never interrupted: the same
//! states, collisions and summary.

use std::path::Path;

use shearbox::app::replay;
use shearbox::app::run;
use shearbox::app::run::{Control, RunError};
use shearbox::io::log::{LogError, LogSpec};
use shearbox::scenario::Scenario;

mod common;
use common::logs::{messages, verify};
use common::{scratch_dir, shearbox, stderr};

const SHEARED: &str = "(method: MD, particles: 200, volume_fraction: 0.05, shear_rate: 1.0,
  drag_time: Some(5.0), initial_temperature: 50.0, seed: 3, warmup: 0.5, measure: 2.0)";

/// Summary fields that measure the machine rather than the run.
const MACHINE: [&str; 6] = [
    "wall_seconds",
    "events_per_second",
    "collisions_per_second",
    "peak_memory_bytes",
    "peak_memory_per_particle",
    "state_bytes_per_particle",
];

fn scenario() -> Scenario {
    common::scenario(SHEARED)
}

fn spec(path: &Path) -> LogSpec {
    LogSpec {
        state_every: 100,
        collisions: true,
        // Frames fill several 1 MiB chunks, so a cut file keeps some of them.
        scene_fps: 200.0,
        ..LogSpec::new(path)
    }
}

fn physics(mut summary: serde_json::Value) -> serde_json::Value {
    for key in MACHINE {
        summary.as_object_mut().unwrap().remove(key);
    }
    summary
}

#[test]
fn a_run_resumed_from_a_cut_log_is_the_uninterrupted_run() {
    let dir = scratch_dir("resume", "cut");
    let sc = scenario();
    let full = dir.join("full.mcap");
    let (whole, _) = run::run_logged(&sc, &Control::default(), &spec(&full)).unwrap();
    let bytes = std::fs::read(&full).unwrap();
    let states = messages(&full, "/state");
    let collisions = messages(&full, "/collisions");
    for tenths in [3, 7] {
        let cut = dir.join(format!("cut{tenths}.mcap.partial"));
        std::fs::write(&cut, &bytes[..bytes.len() * tenths / 10]).unwrap();
        let cont = dir.join(format!("cont{tenths}.mcap"));
        let (resumed, path, cp) =
            replay::resume_run(&sc, &Control::default(), &cut, Some(&spec(&cont))).unwrap();
        assert!(cp.truncated.is_some());
        assert!(
            cp.snapshot.now > 0.0 && cp.snapshot.now < 2.5,
            "{}",
            cp.snapshot.now
        );
        assert_eq!(path.as_deref(), Some(cont.as_path()));
        assert_eq!(physics(resumed.summary), physics(whole.summary.clone()));
        assert_eq!(resumed.timeseries, whole.timeseries);
        // The continuation logs the uninterrupted run's states and collisions from where it
        // resumed, bit for bit, and verifies on its own.
        let again = messages(&cont, "/state");
        assert!(again.len() >= 2 && again.len() < states.len());
        assert_eq!(again[..], states[states.len() - again.len()..]);
        let after = messages(&cont, "/collisions");
        assert!(!after.is_empty());
        assert_eq!(after[..], collisions[collisions.len() - after.len()..]);
        let found = verify(&cont).unwrap();
        assert_eq!(found.reproduced.unwrap().states, again.len());
        assert_eq!(
            found
                .channels
                .values()
                .find(|c| c.topic == "/observables")
                .unwrap()
                .messages as usize,
            messages(&full, "/observables").len()
        );
    }
}

#[test]
fn a_stopped_run_resumed_from_the_cli_is_the_uninterrupted_run() {
    let dir = scratch_dir("resume", "cli");
    let file = dir.join("s.ron");
    std::fs::write(&file, SHEARED).unwrap();
    let file = file.to_str().unwrap();
    let path = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let summary = |out: &str| -> serde_json::Value {
        let text = std::fs::read_to_string(Path::new(out).join("summary.json")).unwrap();
        physics(serde_json::from_str(&text).unwrap())
    };
    // Bins long enough for the run to poll its event limit (every 4096 events) inside one.
    let longer = [
        "--set",
        "measure=20.0",
        "--set",
        "sample_interval=Some(5.0)",
    ];
    let run = |extra: &[&str]| shearbox(&[&["run", file, "--quiet"], &longer[..], extra].concat());
    let whole = run(&["--out", &path("whole")]);
    assert!(whole.status.success(), "{whole:?}");
    let (log1, log2) = (path("first.mcap"), path("second.mcap"));
    let stopped = run(&[
        "--set",
        "max_events=Some(20000)",
        "--out",
        &path("first"),
        "--mcap",
        &log1,
    ]);
    assert!(stopped.status.success(), "{stopped:?}");
    assert_eq!(summary(&path("first"))["partial"], true);
    let resumed = run(&["--resume", &log1, "--out", &path("second"), "--mcap", &log2]);
    assert!(resumed.status.success(), "{resumed:?}");
    assert!(stderr(&resumed).contains("resumed at t = "));
    let mut expected = summary(&path("whole"));
    assert_eq!(expected["partial"], false);
    assert_eq!(summary(&path("second")), expected);
    // The stopped run's own summary is a different (shorter) run.
    expected["partial"] = true.into();
    assert_ne!(summary(&path("first")), expected);
    assert!(shearbox(&["replay", &log2]).status.success());
}

#[test]
fn resuming_with_another_scenario_or_no_log_is_refused() {
    let dir = scratch_dir("resume", "refused");
    let sc = scenario();
    let path = dir.join("a.mcap");
    run::run_logged(&sc, &Control::default(), &spec(&path)).unwrap();
    let mut other = sc.clone();
    other.drag_time = Some(6.0);
    let err = replay::resume_run(&other, &Control::default(), &path, None).unwrap_err();
    assert!(
        matches!(err, RunError::Log(LogError::Resume { .. })),
        "{err}"
    );
    assert!(err.is_user_error());
    let drag = format!(
        "drag_time is 6.0 here and {:?} in the log",
        sc.drag_time.unwrap()
    );
    assert!(err.to_string().contains(&drag), "{err}");
    assert_eq!(err.to_string().matches(" here and ").count(), 1, "{err}");
    // The log cannot give back the histograms of the part before the resume.
    let sampled = Scenario {
        velocity_distribution: true,
        ..sc.clone()
    };
    let err = replay::resume_run(&sampled, &Control::default(), &path, None).unwrap_err();
    assert!(
        matches!(err, RunError::Log(LogError::Resume { .. })),
        "{err}"
    );
    assert!(err.to_string().contains("velocity_distribution"), "{err}");
    assert!(!err.to_string().contains('\n'), "{err}");
    let missing = dir.join("missing.mcap");
    let err = replay::resume_run(&sc, &Control::default(), &missing, None).unwrap_err();
    assert!(matches!(err, RunError::Log(LogError::Read { .. })), "{err}");
    // A log of a finished run resumes to the same finished run.
    let (done, _, _) = replay::resume_run(&sc, &Control::default(), &path, None).unwrap();
    assert_eq!(done.summary["partial"], false);
}

/// A state taken between two particle events at a row-shift time (docs/physics.md §4), where
/// every particle's first horizon falls in this box, continues bit for bit once restored.
#[test]
fn a_state_taken_at_a_row_shift_time_continues_bit_for_bit() {
    use rand::SeedableRng;
    use shearbox::md::{Setup, Simulation};
    use shearbox::physics::boundary::SlidingBrick;
    use shearbox::physics::init;
    use shearbox::physics::trajectory::{Drag, Flow};
    // Cells of 2 in a cube of 16 at unit shear: a row shift every time unit, at half-integer
    // times for spheres under 0.9 cells; the horizon is half an image cycle, 0.5.
    let flow = Flow {
        shear: 1.0,
        drag: Drag::None,
    };
    let bx = SlidingBrick::cube(16.0, flow.shear);
    let setup = Setup {
        flow,
        bx,
        sigma: 0.8,
        restitution: 0.9,
        cells: [8; 3],
    };
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
    let r = init::positions(300, setup.sigma, &bx, &mut rng).unwrap();
    let c = init::velocities(300, 1.0, &mut rng);
    let mut sim = Simulation::new(setup, r.into_iter().zip(c).collect(), 0.0);
    let shift = 0.5;
    while sim.now() < shift {
        sim.step();
    }
    // One more event at the shift time: a particle's horizon.
    sim.step();
    assert_eq!(sim.now(), shift);
    let mut resumed = Simulation::restore(setup, sim.snapshot()).unwrap();
    assert_eq!(resumed.snapshot(), sim.snapshot());
    for s in [&mut sim, &mut resumed] {
        assert!(s.run_until(4.0, |_| true));
    }
    assert!(sim.counters().collisions > 100, "{:?}", sim.counters());
    assert_eq!(resumed.snapshot(), sim.snapshot());
}
