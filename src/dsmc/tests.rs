//! Exact checks of the DSMC system: determinism, the energy identity, exact decay without shear,
//! the equilibrium collision rate, true bounds on states built to break them, and agreement
//! with the single-majorant scheme the class majorant replaced.

use super::*;
use crate::measure::report::Moments;
use crate::physics::collision::{approach_speed, collide};
use crate::physics::init;
use rand::SeedableRng;
use std::f64::consts::PI;

fn params(phi: f64, gamma: f64, tau: Option<f64>) -> Params {
    Params {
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
    }
}

fn system(phi: f64, gamma: f64, tau: Option<f64>, t0: f64, n: usize, seed: u64) -> Dsmc {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let c = init::velocities(n, t0, &mut rng);
    Dsmc::new(params(phi, gamma, tau), c, 0.0, seed)
        .expect("automatic step")
        .0
}

#[test]
fn the_largest_speed_from_the_top_classes_is_the_largest_of_all() {
    for (t0, phi, gamma, until) in [
        (2000.0, 0.01, 1.0, 5.0),
        (0.0, 0.002, 1.0, 300.0),
        (0.0, 0.002, 1.0, 301.7),
        (50.0, 0.01, 0.0, 3.3),
    ] {
        let mut s = system(phi, gamma, Some(10.0), t0, 3000, 5);
        let mut looks = 0;
        while s.now() < until {
            let t = (s.now() + 0.37).min(until);
            s.run_until(t, |_| true);
            let all = s.velocities().iter().map(|c| c.norm()).fold(0.0, f64::max);
            assert_eq!(s.max_speed(), all, "t0 {t0} at t = {}", s.now());
            looks += 1;
        }
        assert!(looks > 5 && s.counters().collisions > 100);
    }
}

#[test]
fn same_seed_same_bits() {
    // Ignited, and quenched from rest, where collisions move particles across many classes.
    for (t0, phi, t) in [(2000.0, 0.01, 5.0), (0.0, 0.005, 200.0)] {
        let run = || {
            let mut s = system(phi, 1.0, Some(10.0), t0, 500, 3);
            s.run_until(t, |_| true);
            (
                s.velocities(),
                s.close_bin(),
                s.counters(),
                s.sample_velocities(),
            )
        };
        let (a, b) = (run(), run());
        assert!(a.2.collisions > 100, "{:?}", a.2);
        assert_eq!(a, b);
    }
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

/// Every particle's speed under its class bound now, which must be within the horizon.
fn assert_bounded(s: &Dsmc) {
    assert!(s.frame.holds_at(s.now));
    let k = s.frame.coefficients(s.now);
    for p in 0..s.len() {
        let c = s.frame.velocity(&k, p).norm();
        assert!(c <= k.decay * s.frame.ceiling_at(p), "particle at {p}: {c}");
    }
}

/// `steps` steps of `dt`, checking every bound after each step's collisions.
fn step_checked(s: &mut Dsmc, dt: f64, steps: usize) {
    for _ in 0..steps {
        s.fly(0.5 * dt);
        s.collide_all(dt);
        assert_bounded(s);
        s.fly(0.5 * dt);
    }
}

#[test]
fn one_fast_particle_among_slow_ones_stays_bounded() {
    // 4000 particles at rest and one at ~1000 gamma a: it sits alone in the top class, every
    // candidate it joins is bounded by its ceiling, and the slow ones it hits jump many classes.
    let mut c = vec![Vec3::zeros(); 4000];
    c[17] = Vec3::new(600.0, -700.0, 300.0);
    let mut s = Dsmc::new(params(0.01, 1.0, Some(10.0)), c, 0.0, 5)
        .unwrap()
        .0;
    step_checked(&mut s, 0.05, 400);
    let counted = s.counters();
    assert!(counted.collisions > 200, "{counted:?}");
    assert_eq!(counted.majorant_violations, 0);
    let fast = s.velocities().iter().filter(|c| c.norm() > 1.0).count();
    assert!(fast > 50, "{fast} particles were hit hard");
}

#[test]
fn a_collision_that_lifts_a_particle_across_classes_keeps_the_bounds_true() {
    // Three particles, one fast and two at rest: every collision moves a particle by many
    // classes within a step, up or down, and the step's remaining candidates are rescaled.
    let mut total = Counters::default();
    let mut lifted = 0;
    for seed in 0..20 {
        let c = vec![Vec3::new(50.0, 20.0, -10.0), Vec3::zeros(), Vec3::zeros()];
        let mut s = Dsmc::new(params(0.3, 1.0, Some(10.0)), c, 0.0, seed)
            .unwrap()
            .0;
        let floor = s.frame.ceiling_at(1);
        step_checked(&mut s, 0.02, 500);
        lifted += s
            .velocities()
            .iter()
            .filter(|c| c.norm() > 64.0 * floor)
            .count();
        total.add(&s.counters());
    }
    assert!(total.collisions > 100, "{total:?}");
    assert!(lifted > 20, "{lifted}");
    assert_eq!(total.majorant_violations, 0);
}

/// The single-majorant scheme the class majorant replaced: per step
/// `chi (N/2) n sigma^2 4 pi g_max dt` candidates, uniform pairs and directions, accepted with
/// `(g.k)^+ / g_max`, `g_max = 2 max|C| + |gamma| sigma / 2` (from the top class ceiling) raised
/// with the remaining candidates whenever a collision raises it.
struct Single {
    candidates: Xoshiro256PlusPlus,
    acceptance: Xoshiro256PlusPlus,
    carry: f64,
}

impl Single {
    fn new(seed: u64) -> Self {
        Single {
            candidates: Xoshiro256PlusPlus::seed_from_u64(seed),
            acceptance: draws::acceptance_stream(seed),
            carry: 0.0,
        }
    }

    /// [`Dsmc::run_until`] with this scheme's collisions.
    fn run_until(&mut self, s: &mut Dsmc, t: f64) {
        let span = t - s.now;
        let steps = (span / s.step_length().unwrap()).ceil().max(1.0) as usize;
        let dt = span / steps as f64;
        let start = s.now;
        for k in 0..steps {
            s.fly(0.5 * dt);
            self.collide_all(s, dt);
            let end = if k + 1 == steps {
                t
            } else {
                start + (k + 1) as f64 * dt
            };
            s.fly(end - s.now);
        }
    }

    fn collide_all(&mut self, s: &mut Dsmc, dt: f64) {
        let n = s.len();
        if !s.frame.holds_at(s.now) {
            s.rebase();
        }
        let p = s.params;
        let (gamma, sigma) = (p.flow.shear, p.sigma);
        let per_g = p.chi * 0.5 * n as f64 * p.density() * sigma * sigma * 4.0 * PI * dt;
        let k = s.frame.coefficients(s.now);
        let g_of = |s: &Dsmc| 2.0 * k.decay * s.frame.top_ceiling() + 0.5 * gamma.abs() * sigma;
        let mut g_max = g_of(s);
        let mut budget = self.carry + per_g * g_max;
        while budget >= 1.0 {
            budget -= 1.0;
            s.counters.candidates += 1;
            let i = self.candidates.random_range(0..n);
            let mut j = self.candidates.random_range(0..n - 1);
            if j >= i {
                j += 1;
            }
            let kv = draws::unit_vector(&mut self.candidates);
            let (mut ci, mut cj) = (s.frame.velocity(&k, i), s.frame.velocity(&k, j));
            let gk = approach_speed(&ci, &cj, &kv, -sigma * kv.y, gamma);
            if gk <= 0.0 {
                continue;
            }
            if gk > g_max {
                s.counters.majorant_violations += 1;
            } else if self.acceptance.random::<f64>() * g_max >= gk {
                continue;
            }
            let before = ci.norm_squared() + cj.norm_squared();
            let imp = collide(&mut ci, &mut cj, &kv, -sigma * kv.y, gamma, p.restitution);
            let after = ci.norm_squared() + cj.norm_squared();
            s.observer
                .collision(&(-sigma * kv), &imp.dp, 0.5 * (after - before));
            s.frame.set_pair(&k, i, &ci, j, &cj);
            s.counters.collisions += 1;
            let raised = g_of(s);
            if raised > g_max {
                budget *= raised / g_max;
                g_max = raised;
            }
        }
        s.frame.fold();
        self.carry = budget;
    }
}

/// Per seed, with either scheme: the collision rate, the kinetic `P_xx`, `P_xy`, `P_yy` over
/// `[0, t]`, and the fraction of particles faster than `tail` at `t`.
fn observed(start: impl Fn(u64) -> Dsmc, t: f64, tail: f64, single: bool, seed: u64) -> [f64; 5] {
    let mut s = start(seed);
    if single {
        Single::new(seed ^ 0xABCD).run_until(&mut s, t);
    } else {
        s.run_until(t, |_| true);
    }
    assert_eq!(s.counters().majorant_violations, 0);
    let bin = s.close_bin();
    let m = Moments::of(&[&bin], s.len(), &s.params().flow);
    let fast = s.velocities().iter().filter(|c| c.norm() > tail).count();
    [
        m.collision_rate,
        m.kinetic[XX],
        m.kinetic[crate::measure::observe::XY],
        m.kinetic[YY],
        fast as f64 / s.len() as f64,
    ]
}

/// Both schemes over `seeds` seeds agree on every observable within 4 combined standard
/// errors of their seed-to-seed scatter.
fn schemes_agree(start: impl Fn(u64) -> Dsmc + Copy, t: f64, tail: f64, seeds: u64) {
    let stats = |single: bool| {
        let runs: Vec<[f64; 5]> = (0..seeds)
            .map(|seed| observed(start, t, tail, single, 100 + seed))
            .collect();
        let m = seeds as f64;
        std::array::from_fn::<_, 5, _>(|q| {
            let mean = runs.iter().map(|r| r[q]).sum::<f64>() / m;
            let var = runs.iter().map(|r| (r[q] - mean).powi(2)).sum::<f64>() / (m - 1.0);
            (mean, (var / m).sqrt())
        })
    };
    let (classes, single) = (stats(false), stats(true));
    let names = ["collision rate", "P_xx", "P_xy", "P_yy", "tail"];
    for ((name, a), b) in names.iter().zip(classes).zip(single) {
        let err = (a.1 * a.1 + b.1 * b.1).sqrt();
        assert!(
            (a.0 - b.0).abs() < 4.0 * err,
            "{name}: classes {} +- {}, single {} +- {}",
            a.0,
            a.1,
            b.0,
            b.1
        );
        assert!(
            err < 0.1 * a.0.abs(),
            "{name}: too noisy to compare ({a:?}, {b:?})"
        );
    }
}

#[test]
fn class_and_single_majorants_agree_in_the_quenched_state() {
    // From rest, St = 5: the heavy-tailed state, with its fast particles counted at the end
    // (at St = 10 the ignited state also exists, and a run of 5000 particles ignites by itself
    // about once in 70 runs of 200 time units, with either scheme).
    schemes_agree(
        |seed| system(5e-4, 1.0, Some(5.0), 0.0, 5000, seed),
        200.0,
        0.3,
        10,
    );
}

#[test]
fn class_and_single_majorants_agree_in_the_ignited_state() {
    schemes_agree(
        |seed| system(0.01, 1.0, Some(10.0), 3000.0, 1000, seed),
        5.0,
        150.0,
        8,
    );
}
