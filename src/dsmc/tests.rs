//! Exact checks of the DSMC system: determinism, the energy identity, exact decay without shear,
//! the equilibrium collision rate, and a true majorant.

use super::*;
use crate::measure::report::Moments;
use crate::physics::init;
use rand::SeedableRng;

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
        nonlinear_drag: None,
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

/// `dC/dt = -f_D(|C|) C / tau - gamma C_y e_x` by classical RK4 with `steps` steps.
fn rk4(gamma: f64, tau: f64, ratio: f64, c: Vec3, h: f64, steps: usize) -> Vec3 {
    let rhs = |c: &Vec3| {
        let f = nonlinear_drag_factor(tau, ratio, c.norm());
        -f / tau * c - Vec3::new(gamma * c.y, 0.0, 0.0)
    };
    let dt = h / steps as f64;
    let mut c = c;
    for _ in 0..steps {
        let k1 = rhs(&c);
        let k2 = rhs(&(c + 0.5 * dt * k1));
        let k3 = rhs(&(c + 0.5 * dt * k2));
        let k4 = rhs(&(c + dt * k3));
        c += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    c
}

#[test]
fn nonlinear_flight_is_second_order_and_exact_for_constant_drag() {
    let (gamma, tau, ratio) = (1.0, 10.0, 1000.0);
    let c0 = Vec3::new(30.0, -20.0, 10.0);
    let errors: Vec<f64> = [0.4, 0.2, 0.1]
        .iter()
        .map(|&h| {
            let reference = rk4(gamma, tau, ratio, c0, h, 4000);
            (nonlinear_flight(gamma, tau, ratio, &c0, h).0 - reference).norm() / c0.norm()
        })
        .collect();
    // One step's error falls as h^3: the rule is second order over a fixed time.
    for w in errors.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!((2.7..3.5).contains(&order), "order {order} from {errors:?}");
    }
    assert!(errors[2] < 1e-6, "{errors:?}");
    // Without a Reynolds number the factor is 1 and the flight is the exact linear one.
    let linear = Flow {
        shear: gamma,
        drag: Drag::Linear { tau },
    };
    let (c1, integral, loss) = nonlinear_flight(gamma, tau, 1e300, &c0, 0.7);
    assert!((c1 - linear.advance(&Vec3::zeros(), &c0, 0.7).1).norm() < 1e-14 * c0.norm());
    let exact = flight_integral(&linear, &c0, 0.7);
    assert!((loss - (exact[XX] + exact[YY] + exact[ZZ]) / tau).abs() < 1e-12 * loss);
    assert_eq!(integral, exact);
}

#[test]
fn energy_identity_holds_under_nonlinear_drag() {
    let mut s = system(0.01, 1.0, Some(10.0), 1000.0, 2000, 8);
    s.params.nonlinear_drag = Some(1000.0);
    let flow = s.params().flow;
    for b in 1..=5 {
        s.run_until(b as f64, |_| true);
        let bin = s.close_bin();
        let linear = flow.drag_rate() * (bin.kinetic[XX] + bin.kinetic[YY] + bin.kinetic[ZZ]);
        let scale = bin.shear_work(&flow).abs() + bin.dissipation(&flow);
        assert!(bin.energy_residual(&flow).abs() < 1e-12 * scale);
        // At T ~ 1000, Re_p ~ 5 and f_D ~ 1.4: the dissipation is not the linear one.
        assert!(bin.dissipation(&flow) > 1.2 * linear, "bin {b}");
    }
}
