//! `/collisions` in MCAP logs: each collision carries the engine's image and impulse, and a
//! replay catches a collision logged at another time, with another impulse or through another
//! image; a hot sheared system restored from its log continues bit for bit; and a log without
//! collisions has the states and frames of one with them.

use shearbox::app::run::{self, Control};
use shearbox::io::log::{self, LogError};
use shearbox::md::Record;

mod common;
use common::logs::{SHEARED, messages, quick, rewrite, spec, verify};
use common::{scenario, scratch_dir};

#[test]
fn a_collision_logged_at_another_time_is_not_in_contact() {
    let dir = scratch_dir("mcap", "contact");
    let sc = scenario(SHEARED);
    let good = dir.join("good.mcap");
    run::run_logged(&sc, &Control::default(), &spec(&good)).unwrap();
    let bad = dir.join("bad.mcap");
    // The first collision: neither particle has collided since the first state.
    rewrite(&good, &bad, |topic, k, data| {
        if topic == "/collisions" && k == 0 {
            let t = f64::from_le_bytes(data[..8].try_into().unwrap()) + 0.01;
            data[..8].copy_from_slice(&t.to_le_bytes());
        }
    });
    let err = quick(&bad).unwrap_err();
    assert!(matches!(err, LogError::Mismatch { .. }), "{err}");
    assert!(err.to_string().contains("radii from contact"), "{err}");
}

#[test]
fn a_collision_carries_the_image_hit_and_the_impulse_of_the_engine() {
    let sc = scenario(SHEARED);
    let mut sim = run::build(&sc).unwrap();
    let setup = *sim.setup();
    let bx = setup.bx;
    let (mut seen, mut through_y) = (0, 0);
    while seen < 2000 {
        let before: Vec<_> = (0..sim.len()).map(|p| sim.stored(p)).collect();
        let Some(Record::Collision { t, i, j, image, dp }) = sim.step() else {
            continue;
        };
        seen += 1;
        // At t in the primary box, as the layout has them (under shear a stored x may be past
        // an x face, which is no cell face there).
        let (ri, ci) = setup.state_after(&before[i].0, &before[i].1, t - before[i].2);
        let (rj, cj) = setup.state_after(&before[j].0, &before[j].1, t - before[j].2);
        // The image of j that i hit, as the layout documents it, touches i.
        let dr = ri - rj - bx.image(image, t);
        assert!(
            (dr.norm() - 2.0).abs() < 1e-9,
            "collision {seen}: |dr| = {}",
            dr.norm()
        );
        through_y += usize::from(image[1] != 0);
        // dp is what i received and j gave.
        let (ci_after, cj_after) = (sim.state_at(i, t).1, sim.state_at(j, t).1);
        let scale = (ci - cj).norm() + bx.shear * 2.0;
        assert!(
            (ci_after - ci - dp).norm() < 1e-12 * scale,
            "collision {seen}"
        );
        assert!(
            (cj_after - cj + dp).norm() < 1e-12 * scale,
            "collision {seen}"
        );
    }
    assert!(
        through_y > 20,
        "{through_y} of {seen} collisions through a sliding face"
    );
}

/// Replace the three f64 of a `/collisions` message's impulse.
fn set_impulse(data: &mut [u8], dp: [f64; 3]) {
    for (k, v) in dp.iter().enumerate() {
        data[16 + 8 * k..24 + 8 * k].copy_from_slice(&v.to_le_bytes());
    }
}

#[test]
fn a_collision_logged_with_another_impulse_or_image_fails_the_replay() {
    let dir = scratch_dir("mcap", "impulse");
    let sc = scenario(SHEARED);
    let good = dir.join("good.mcap");
    run::run_logged(&sc, &Control::default(), &spec(&good)).unwrap();
    let found = quick(&good).unwrap();
    assert!(found.contacts.0 > 100, "{:?}", found.contacts);
    let first = log::encode::decode_collision(&messages(&good, "/collisions")[0]).unwrap();
    type Edit = Box<dyn Fn(&mut Vec<u8>)>;
    let cases: [(&str, Edit, &str); 4] = [
        (
            "reversed",
            Box::new(move |d| set_impulse(d, (-first.dp).into())),
            "the collision rule gives",
        ),
        (
            "inelastic as if e were 0.5",
            Box::new(move |d| set_impulse(d, (first.dp * 0.75).into())),
            "the collision rule gives",
        ),
        (
            "not a number",
            Box::new(|d| set_impulse(d, [f64::NAN, 0.0, 0.0])),
            "the collision rule gives",
        ),
        (
            "another y image",
            Box::new(|d| {
                let ny = i32::from_le_bytes(d[44..48].try_into().unwrap()) + 1;
                d[44..48].copy_from_slice(&ny.to_le_bytes());
            }),
            "logged through image",
        ),
    ];
    for (name, edit, needle) in cases {
        let bad = dir.join(format!("{}.mcap", name.replace(' ', "-")));
        rewrite(&good, &bad, |topic, k, data| {
            if topic == "/collisions" && k == 0 {
                edit(data);
            }
        });
        let err = quick(&bad).unwrap_err();
        assert!(matches!(err, LogError::Mismatch { .. }), "{name}: {err}");
        assert!(err.to_string().contains(needle), "{name}: {err}");
    }
}

#[test]
fn a_hot_sheared_log_replays_bit_for_bit() {
    // A hot system under drag: horizons are set by the mean spacing over the peculiar speed, so
    // a system restored from a snapshot must know the spacing of all its particles.
    let dir = scratch_dir("mcap", "hot");
    let mut sc = scenario(SHEARED);
    sc.initial_temperature = 3000.0;
    sc.warmup = 0.0;
    sc.measure = 0.5;
    let path = dir.join("hot.mcap");
    run::run_logged(&sc, &Control::default(), &spec(&path)).unwrap();
    let found = verify(&path).unwrap();
    assert!(found.states > 5, "{}", found.states);
    let r = found.reproduced.unwrap();
    assert_eq!((r.states, r.collisions), (found.states, found.collisions));
}

/// Without `/collisions` the run goes through the stretches between states and frames without
/// showing each event to the log; with it, event by event. Both must take the same states and
/// frames, to the byte.
#[test]
fn a_log_without_collisions_has_the_states_and_frames_of_one_with_them() {
    let dir = scratch_dir("mcap", "quiet");
    let sc = scenario(SHEARED);
    let (with, without) = (dir.join("with.mcap"), dir.join("without.mcap"));
    let mut every = spec(&with);
    every.collisions = true;
    every.state_every = 37;
    every.scene_fps = 3.0;
    run::run_logged(&sc, &Control::default(), &every).unwrap();
    let quiet = log::LogSpec {
        path: without.clone(),
        collisions: false,
        ..every
    };
    run::run_logged(&sc, &Control::default(), &quiet).unwrap();
    for topic in ["/state", "/scene", "/observables"] {
        let (a, b) = (messages(&with, topic), messages(&without, topic));
        assert!(a.len() > 3, "{topic}: {} messages", a.len());
        assert!(a == b, "{topic} differs");
    }
    assert!(messages(&without, "/collisions").is_empty());
}
