//! The test of record for the neighbour search (docs/physics.md §4): at every collision of the
//! celled, sheared engine, an independent all-pairs-with-images scan from the same state must find
//! the same next collision (pair and time). Comparing step by step from a common state, rather than
//! two free runs, keeps chaos from amplifying rounding into a different history. Under shear the
//! cells stream with their layers: the sheared cases run through many row shifts (one every
//! `1/|gamma|` in a cube) with both signs of the shear, on grids from 4 to 16 cells a side:
//! adjacent rows of four cells (cells about a diameter wide) and of three (cells over 2.2
//! diameters wide, shifting at half-integer offsets), rows short enough that every x-image is
//! searched and rows of seven or more where only the nearest is; they count collisions across
//! the sliding faces. One case has inelastic collisions. Where a brute-force pair search is
//! left undecided, brute force vouches only for the time before it.

use rand::SeedableRng;
use rand_xoshiro::Xoshiro256PlusPlus;
use shearbox::Vec3;
use shearbox::md::cells::Grid;
use shearbox::md::predict::{Contact, contact};
use shearbox::md::{Record, Setup, Simulation};
use shearbox::physics::boundary::SlidingBrick;
use shearbox::physics::init;
use shearbox::physics::trajectory::{Drag, Flow};

fn system(n: usize, phi: f64, flow: Flow, temperature: f64, seed: u64) -> Simulation {
    let side = (n as f64 * 4.0 / 3.0 * std::f64::consts::PI / phi).cbrt();
    let spacing = side / (n as f64).cbrt();
    system_with_cells(n, phi, flow, temperature, seed, spacing, 1.0)
}

/// [`system`] with cells at least `width` wide and restitution `e`.
fn system_with_cells(
    n: usize,
    phi: f64,
    flow: Flow,
    temperature: f64,
    seed: u64,
    width: f64,
    e: f64,
) -> Simulation {
    let sigma = 2.0;
    let side = (n as f64 * 4.0 / 3.0 * std::f64::consts::PI / phi).cbrt();
    let bx = SlidingBrick::cube(side, flow.shear);
    let k = Grid::cells_for(side, sigma, width);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let r = init::positions(n, sigma, &bx, &mut rng).unwrap();
    let c = init::velocities(n, temperature, &mut rng);
    let setup = Setup {
        flow,
        bx,
        sigma,
        restitution: e,
        cells: [k; 3],
    };
    Simulation::new(setup, r.into_iter().zip(c).collect(), 0.0)
}

/// Earliest contact over all pairs and all images within `window` of now, by brute force, and
/// how far from now that answer holds: the window, or less where a pair's search was left
/// undecided (`Contact::Recheck`), after which brute force knows nothing.
fn brute_force_next(sim: &Simulation, window: f64) -> (Option<(f64, usize, usize)>, f64) {
    let s = *sim.setup();
    let t = sim.now();
    let n = sim.len();
    let states: Vec<(Vec3, Vec3)> = (0..n).map(|p| sim.state_at(p, t)).collect();
    let mut best: Option<(f64, usize, usize)> = None;
    let mut known = window;
    let reach_x = if s.flow.shear != 0.0 { 4 } else { 1 };
    for i in 0..n {
        for j in (i + 1)..n {
            let dc = states[i].1 - states[j].1;
            for ny in -1..=1 {
                for nz in -1..=1 {
                    let nx_range = if ny == 0 { -1..=1 } else { -reach_x..=reach_x };
                    for nx in nx_range {
                        let dr0 = states[i].0 - states[j].0 - s.bx.image([nx, ny, nz], t);
                        let end = best.map_or(known, |b| (b.0 - t).min(known));
                        match contact(&s.flow, &dr0, &dc, s.sigma, end) {
                            Contact::At(u) => best = Some((t + u, i, j)),
                            Contact::Recheck(u) => known = known.min(u),
                            Contact::None => {}
                        }
                    }
                }
            }
        }
    }
    (best.filter(|b| b.0 - t <= known), known)
}

/// Check `collisions` successive collisions (fewer if the system falls silent: at least `min`);
/// returns how many were across the sliding faces (with a y image), and the time reached.
fn compare(mut sim: Simulation, collisions: usize, min: usize, window: f64) -> (usize, f64) {
    let l = sim.setup().bx.l;
    let shear = sim.setup().flow.shear;
    // The brute-force x-image range must cover the relative drift within a window.
    assert!(window * shear.abs() * l.y < 3.0 * l.x);
    let mut checked = 0;
    let mut sliding = 0;
    while checked < collisions {
        let start = sim.now();
        let (expect, known) = brute_force_next(&sim, window);
        let mut events = 0u32;
        let got = loop {
            events += 1;
            assert!(events < 1_000_000, "engine stalled at t = {}", sim.now());
            match sim.step() {
                Some(Record::Collision { t, i, j, image, .. }) => {
                    sliding += usize::from(image[1] != 0);
                    break Some((t, i.min(j), i.max(j)));
                }
                Some(Record::Virtual { t }) => {
                    if let Some((te, _, _)) = expect {
                        assert!(
                            t <= te + 1e-9,
                            "engine passed the brute-force contact at {te} (now {t})"
                        );
                    }
                }
                None => break None,
            }
        };
        match (expect, got) {
            (Some((te, i, j)), Some((tg, gi, gj))) => {
                assert_eq!(
                    (i, j),
                    (gi, gj),
                    "collision {checked}: pair differs at t = {te} vs {tg}"
                );
                assert!(
                    (te - tg).abs() <= 1e-9 * te.abs().max(1.0),
                    "collision {checked}: {te} vs {tg}"
                );
            }
            (None, Some((tg, _, _))) => assert!(
                tg >= start + known - 1e-9,
                "collision {checked}: engine found a contact at {tg} that brute force missed within {known} of {start}"
            ),
            (Some(e), None) => {
                panic!("collision {checked}: engine fell silent, brute force found {e:?}")
            }
            (None, None) => break,
        }
        checked += 1;
    }
    assert!(checked >= min, "only {checked} collisions checked");
    (sliding, sim.now())
}

/// [`compare`] of a sheared system on a grid of at least `cells` a side, through at least
/// `shifts` row shifts (one every `1/|gamma|` in a cube) and some collisions across the sliding
/// faces.
fn compare_streaming(sim: Simulation, collisions: usize, cells: usize, shifts: f64) {
    let shear = sim.setup().flow.shear;
    assert!(sim.setup().cells[0] >= cells, "{:?}", sim.setup().cells);
    let (sliding, end) = compare(sim, collisions, collisions, 0.5);
    assert!(sliding > 0, "no collision across the sliding faces");
    let passed = (end * shear.abs()).floor();
    assert!(passed >= shifts, "only {passed} row shifts passed");
}

#[test]
fn sheared_drag_dilute_n64() {
    let flow = Flow {
        shear: 1.0,
        drag: Drag::Linear { tau: 10.0 },
    };
    compare(system(64, 0.01, flow, 400.0, 11), 3000, 3000, 2.0);
}

#[test]
fn sheared_drag_dense_n128() {
    let flow = Flow {
        shear: 1.0,
        drag: Drag::Linear { tau: 5.0 },
    };
    compare(system(128, 0.2, flow, 4.0, 12), 3000, 3000, 1.0);
}

#[test]
fn sheared_ballistic_n96() {
    let flow = Flow {
        shear: 1.0,
        drag: Drag::None,
    };
    compare(system(96, 0.05, flow, 25.0, 13), 3000, 3000, 1.0);
}

#[test]
fn quiescent_ballistic_n64() {
    let flow = Flow {
        shear: 0.0,
        drag: Drag::None,
    };
    compare(system(64, 0.2, flow, 1.0, 16), 2000, 2000, 1.0);
}

#[test]
fn quiescent_drag_n64() {
    let flow = Flow {
        shear: 0.0,
        drag: Drag::Linear { tau: 3.0 },
    };
    compare(system(64, 0.1, flow, 9.0, 14), 1000, 100, 1.0);
}

#[test]
fn sheared_drag_n256() {
    let flow = Flow {
        shear: 1.0,
        drag: Drag::Linear { tau: 10.0 },
    };
    compare(system(256, 0.01, flow, 1500.0, 15), 1000, 1000, 0.5);
}

#[test]
fn streaming_cells_drag_n100() {
    let flow = Flow {
        shear: 1.0,
        drag: Drag::Linear { tau: 10.0 },
    };
    let sim = system_with_cells(100, 0.01, flow, 3000.0, 17, 2.0, 1.0);
    compare_streaming(sim, 1500, 16, 4.0);
}

#[test]
fn streaming_cells_reversed_shear_drag_n120() {
    let flow = Flow {
        shear: -1.0,
        drag: Drag::Linear { tau: 5.0 },
    };
    let sim = system_with_cells(120, 0.02, flow, 600.0, 18, 2.0, 1.0);
    compare_streaming(sim, 1500, 12, 3.0);
}

/// [`streaming_cells_reversed_shear_drag_n120`] from two other seeds, where the straight line
/// from a state stored long ago puts a pair's nearest x-image a period off the curved path's:
/// a scan that trusted the line would search the wrong image, and the pair would overlap by
/// 0.02–0.04 radii after about 1 500 and 1 200 collisions.
#[test]
fn streaming_cells_reversed_shear_drag_n120_more_seeds() {
    let flow = Flow {
        shear: -1.0,
        drag: Drag::Linear { tau: 5.0 },
    };
    for seed in [21, 22] {
        let sim = system_with_cells(120, 0.02, flow, 600.0, seed, 2.0, 1.0);
        compare_streaming(sim, 1500, 12, 3.0);
    }
}

/// Inelastic collisions (restitution 0.8) under drag and shear, on cells about a diameter
/// wide: the collision rule changes, the neighbour search must not.
#[test]
fn streaming_cells_inelastic_drag_n64() {
    let flow = Flow {
        shear: 1.0,
        drag: Drag::Linear { tau: 10.0 },
    };
    let sim = system_with_cells(64, 0.05, flow, 100.0, 400, 2.0, 0.8);
    compare_streaming(sim, 1500, 8, 20.0);
}

#[test]
fn streaming_cells_reversed_shear_ballistic_n100() {
    let flow = Flow {
        shear: -2.0,
        drag: Drag::None,
    };
    let sim = system_with_cells(100, 0.05, flow, 100.0, 19, 2.0, 1.0);
    compare_streaming(sim, 1500, 9, 3.0);
}

#[test]
fn streaming_rows_of_three_drag_n100() {
    let flow = Flow {
        shear: 1.0,
        drag: Drag::Linear { tau: 10.0 },
    };
    // Cells 2.48 diameters wide: rows of three, seven cells a side (the fewest for which only
    // the nearest x-image is searched).
    let sim = system_with_cells(100, 0.01, flow, 3000.0, 21, 4.5, 1.0);
    assert_eq!(sim.setup().cells, [7; 3]);
    compare_streaming(sim, 1500, 7, 4.0);
}

#[test]
fn streaming_rows_of_three_reversed_shear_ballistic_n150() {
    let flow = Flow {
        shear: -1.5,
        drag: Drag::None,
    };
    let sim = system_with_cells(150, 0.01, flow, 200.0, 22, 4.5, 1.0);
    assert_eq!(sim.setup().cells, [8; 3]);
    compare_streaming(sim, 1500, 8, 3.0);
}

/// One cell a side under shear, rows of one cell that span the period in x: with and without
/// drag, against every pair through every image.
#[test]
fn one_cell_a_side_sheared_n6() {
    for drag in [Drag::None, Drag::Linear { tau: 10.0 }] {
        let flow = Flow { shear: 1.0, drag };
        // Slow enough that no pair moves by more than an image within a brute-force window.
        let sim = system_with_cells(6, 0.05, flow, 1.0, 21, 100.0, 1.0);
        assert_eq!(sim.setup().cells, [1, 1, 1]);
        compare(sim, 300, 300, 0.5);
    }
}
