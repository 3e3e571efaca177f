//! Exact checks of the DSMC system: determinism, the energy identity, exact decay without shear,
//! the equilibrium collision rate, and a true majorant.

use super::*;
use crate::init;
use crate::report::Moments;

fn system(phi: f64, gamma: f64, tau: Option<f64>, t0: f64, n: usize, seed: u64) -> Dsmc {
    let params = Params {
        flow: Flow {
            shear: gamma,
            drag: tau.map_or(Drag::None, |tau| Drag::Linear { tau }),
        },
        volume_fraction: phi,
        sigma: 2.0,
        restitution: 1.0,
        chi: 1.0,
        time_step: None,
    };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let c = init::velocities(n, t0, &mut rng);
    Dsmc::new(params, c, 0.0, seed).expect("automatic step").0
}

#[test]
fn same_seed_same_bits() {
    let run = || {
        let mut s = system(0.01, 1.0, Some(10.0), 2000.0, 500, 3);
        s.run_until(5.0, |_| true);
        (s.velocities(), s.close_bin())
    };
    assert_eq!(run(), run());
}

#[test]
fn energy_identity_holds_to_rounding_under_shear_and_drag() {
    let mut s = system(0.01, 1.0, Some(10.0), 2000.0, 2000, 4);
    let flow = s.params().flow;
    for b in 1..=10 {
        s.run_until(b as f64, |_| true);
        let bin = s.close_bin();
        let scale = bin.shear_work(&flow).abs() + bin.dissipation(&flow);
        assert!(bin.collisions > 1000);
        assert!(
            bin.energy_residual(&flow).abs() < 1e-12 * scale,
            "bin {b}: residual {} of {scale}",
            bin.energy_residual(&flow)
        );
    }
    assert_eq!(s.counters().majorant_violations, 0);
}

#[test]
fn without_shear_elastic_collisions_leave_the_exact_drag_decay() {
    // Elastic collisions conserve energy when there is no shear, so K(t) = K0 exp(-2 t / tau).
    let tau = 3.0;
    let mut s = system(0.05, 0.0, Some(tau), 50.0, 2000, 5);
    let k0 = 1.5 * 2000.0 * s.temperature();
    s.run_until(4.0, |_| true);
    let bin = s.close_bin();
    assert!(bin.collisions > 3000, "{}", bin.collisions);
    let expected = k0 * (-2.0 * 4.0 / tau).exp();
    assert!((bin.energy_end - expected).abs() < 1e-12 * expected);
}

#[test]
fn equilibrium_collision_rate_is_boltzmanns() {
    // No shear, no drag, Maxwellian: nu = 4 n sigma^2 sqrt(pi T) exactly for the Boltzmann
    // equation, and the velocities stay Maxwellian.
    let (phi, t0, n) = (0.01, 4.0, 20_000);
    let mut s = system(phi, 0.0, None, t0, n, 6);
    s.run_until(50.0, |_| true);
    let bin = s.close_bin();
    let flow = s.params().flow;
    let m = Moments::of(&[&bin], n, &flow);
    let expected = 4.0 * s.params().density() * 4.0 * (std::f64::consts::PI * t0).sqrt();
    let collisions = bin.collisions as f64;
    let rel = (m.collision_rate - expected) / expected;
    // One standard deviation of a Poisson count is 1/sqrt(collisions) relative (~0.2% here).
    assert!(
        rel.abs() < 4.0 / collisions.sqrt(),
        "rate {} vs {expected}",
        m.collision_rate
    );
    assert!((m.temperature() - t0).abs() < 1e-9 * t0);
    assert_eq!(s.counters().majorant_violations, 0);
}

#[test]
fn majorant_holds_while_collisions_heat_a_cold_sheared_system() {
    // Starting at rest, the shear-induced collisions raise the speeds within every step: the
    // bound must rise with them.
    let mut s = system(0.02, 1.0, Some(20.0), 0.0, 4000, 7);
    s.run_until(100.0, |_| true);
    let c = s.counters();
    assert!(c.collisions > 1000, "{c:?}");
    assert_eq!(c.majorant_violations, 0);
}
