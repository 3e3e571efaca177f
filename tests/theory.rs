//! The moment theory against things that do not share its derivation: the numeric balance
//! solver, quadrature of the collision integral and of the drag moments, the printed formulas,
//! the paper's asymptotic forms and the reference values of docs/physics.md §10. Each test prints
//! what it measured (`cargo test --release --test theory -- --nocapture`).

use std::f64::consts::PI;

use shearbox::theory::{
    Coefficients, Coefficients::Published, Coefficients::Rederived, Stress, balance, composite,
    ignited, nonlinear, poly, quadrature, quenched,
};

const BOTH: [Coefficients; 2] = [Published, Rederived];

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

/// Log-spaced points from `a` to `b`, both included.
fn logspace(a: f64, b: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| a * (b / a).powf(k as f64 / (n - 1) as f64))
        .collect()
}

/// Largest relative balance residual of `p` under `source`, relative to the terms' size.
fn balance_residual(st: f64, p: &Stress, source: impl Fn(&Stress) -> Stress) -> f64 {
    balance::residual(st, p, &source).max_abs() / (p.max_abs() * (1.0 + 2.0 / st))
}

// --- Ignited state, linear drag (section 3) ---

#[test]
fn numeric_balance_reproduces_closed_form_theta() {
    let mut worst = (0.0_f64, 0.0, 0.0);
    for phi in [0.01, 1e-3] {
        for st in logspace(4.95, 100.0, 120) {
            let p = ignited::numeric_stress(st, phi).unwrap();
            let closed = ignited::state(st, phi, Rederived).unwrap();
            let err = (p.viscosity_ratio(phi) - closed.theta).abs();
            assert!(err < 1e-10, "St = {st}, phi = {phi}: Theta error {err:e}");
            assert!(rel(p.temperature(), closed.t) < 1e-10, "St = {st}: T");
            assert!((p.n1() - closed.n1).abs() < 1e-10, "St = {st}: N1");
            assert!((p.n2() - closed.n2).abs() < 1e-10, "St = {st}: N2");
            if err > worst.0 {
                worst = (err, st, phi);
            }
        }
    }
    println!(
        "max |Theta_numeric - Theta_closed| = {:e} (St = {}, phi = {})",
        worst.0, worst.1, worst.2
    );
}

#[test]
fn closed_forms_satisfy_the_balance_and_the_energy_identity() {
    let mut worst = 0.0_f64;
    for st in logspace(4.95, 1e3, 60) {
        let s = ignited::state(st, 0.01, Rederived).unwrap();
        let p = s.stress;
        assert!(
            rel(p.xy, -3.0 * s.t / st) < 1e-14,
            "energy identity at St = {st}"
        );
        assert!(rel(p.temperature(), s.t) < 1e-13, "trace at St = {st}");
        let r = balance_residual(st, &p, |q| ignited::collision_source(0.01, q));
        worst = worst.max(r);
        assert!(r < 1e-12, "balance residual {r:e} at St = {st}");
        assert!(
            rel(p.viscosity_ratio(0.01), s.theta) < 1e-13,
            "mu_p/mu_p* = Theta"
        );
    }
    println!("max relative balance residual of the closed forms: {worst:e}");
}

#[test]
fn reference_values_at_st_10() {
    let s = ignited::state(10.0, 0.01, Rederived).unwrap();
    println!("St = 10: Theta = {}, N1 = {}, N2 = {}", s.theta, s.n1, s.n2);
    assert!((s.theta - 0.87158).abs() < 5e-6, "Theta = {}", s.theta);
    assert!((s.n1 - 0.1932).abs() < 5e-5, "N1 = {}", s.n1);
    assert!((s.n2 - (-0.01203)).abs() < 5e-6, "N2 = {}", s.n2);
    // The printed (3.22b) lacks the factor Theta (docs/physics.md §9 item 1).
    let printed = ignited::state(10.0, 0.01, Published).unwrap();
    assert!(rel(printed.n2 * s.theta, s.n2) < 1e-14);
    assert_eq!(printed.stress, s.stress);
}

#[test]
fn printed_shear_stress_violates_the_energy_identity() {
    // The printed form is St^2 Theta T / (12 + 2 St^2 Theta); over -3T/St it grows like St/6.
    for (st, lo, hi) in [(5.0, 0.47, 0.49), (10.0, 1.55, 1.57), (100.0, 16.6, 16.7)] {
        let s = ignited::state(st, 0.01, Rederived).unwrap();
        let ratio = ignited::shear_stress_printed(st, 0.01).unwrap() / s.stress.xy;
        println!("St = {st}: printed (3.18) / (-3T/St) = {ratio}");
        assert!(ratio > lo && ratio < hi, "ratio {ratio} at St = {st}");
    }
}

#[test]
fn ignited_state_exists_from_sqrt_171_over_7() {
    let st_min = ignited::st_min();
    assert!((st_min - 4.9425).abs() < 1e-4);
    assert!(ignited::theta(st_min * (1.0 - 1e-9)).is_err());
    let stable = ignited::theta(st_min * (1.0 + 1e-12)).unwrap();
    let unstable = ignited::theta_unstable(st_min * (1.0 + 1e-12)).unwrap();
    assert!((stable - unstable).abs() < 1e-5, "{stable} vs {unstable}");
    assert!(ignited::state(4.9, 0.01, Rederived).is_err());
}

#[test]
fn burnett_limit_of_the_normal_stress_differences() {
    let mut previous = (f64::INFINITY, f64::INFINITY);
    for st in [10.0, 100.0, 1e3, 1e4] {
        for c in BOTH {
            let s = ignited::state(st, 0.01, c).unwrap();
            let e1 = (s.n1 * st * st - 18.0).abs();
            let e2 = (s.n2 * st * st + 9.0 / 7.0).abs();
            if c == Rederived {
                println!("St = {st}: |N1 St^2 - 18| = {e1:e}, |N2 St^2 + 9/7| = {e2:e}");
                assert!(
                    e1 < previous.0 && e2 < previous.1,
                    "not shrinking at St = {st}"
                );
                previous = (e1, e2);
            }
            if st == 1e4 {
                assert!(e1 < 1e-5 && e2 < 1e-5, "{c:?}: {e1:e}, {e2:e}");
            }
        }
    }
}

// --- Quenched state (section 4) ---

#[test]
fn quadrature_reproduces_the_rederived_sources() {
    let phi = 1.0;
    let exact = quenched::sources(phi, Rederived);
    let printed = quenched::sources(phi, Published);
    let q = quenched::sources_by_quadrature(phi, 24);
    let mut worst = 0.0_f64;
    for (got, want, half) in [
        (q.xx, exact.xx, printed.xx),
        (q.yy, exact.yy, printed.yy),
        (q.zz, exact.zz, printed.zz),
        (q.xy, exact.xy, printed.xy),
    ] {
        worst = worst.max(rel(got, want));
        assert!(rel(got, want) < 1e-12, "{got} vs {want}");
        assert!(
            rel(got / half, 2.0) < 1e-12,
            "printed value is not half: {half}"
        );
    }
    println!("max relative error of the quadrature sources: {worst:e}");
    for (i, j) in [(0, 2), (1, 2)] {
        assert!(quenched::source_by_quadrature(phi, i, j, 24).abs() < 1e-15);
    }
    // A coarse rule is visibly worse, so the agreement above is not an accident of the rule.
    assert!(rel(quenched::sources_by_quadrature(phi, 2).xy, exact.xy) > 1e-6);
}

#[test]
fn quenched_collision_rate_and_time() {
    let phi = 1e-3;
    let rate = quenched::collision_rate_by_quadrature(phi, 24);
    assert!(rel(rate, 8.0 * phi / PI) < 1e-13, "rate {rate}");
    // N over the system's rate: N/2 collisions for every per-particle collision counted.
    let tau = 1.0 / (rate / 2.0);
    assert!(rel(quenched::collision_time(phi, Rederived), tau) < 1e-13);
    assert!(rel(quenched::collision_time(phi, Published), 2.0 * tau) < 1e-13);
}

#[test]
fn quenched_stresses_solve_the_balance() {
    for st in [5.0, 10.0, 30.0] {
        let phi = 5e-4;
        for c in BOTH {
            let s = quenched::sources(phi, c);
            let numeric = balance::solve(st, |_| s, Stress::default()).unwrap();
            let closed = quenched::stress_from_sources(st, &s);
            for (a, b) in numeric.to_array().iter().zip(closed.to_array()) {
                assert!(rel(*a, b) < 1e-12, "{c:?} St = {st}: {a} vs {b}");
            }
            // Energy: P_xy + 3T/St = tr(S)/2 (the trace of the balance).
            let tr = s.xx + s.yy + s.zz;
            assert!(rel(closed.xy + 3.0 * closed.temperature() / st, tr / 2.0) < 1e-12);
        }
        // Re-derived = the balance with the re-derived sources, in the closed form of the docs.
        let r = quenched::stress(st, phi, Rederived);
        let c = 128.0 / (315.0 * PI);
        assert!(
            rel(
                r.xx,
                c * st.powi(3) * phi * (1.0 + 9.0 * PI / (16.0 * st) + 2.0 / (st * st))
            ) < 1e-13
        );
        assert!(rel(r.yy, 256.0 / (315.0 * PI) * st * phi) < 1e-13);
        assert!(rel(r.yy, 4.0 * r.zz) < 1e-13);
        assert!(rel(r.xy, -c * st * st * phi * (1.0 + 9.0 * PI / (16.0 * st))) < 1e-13);
        // Printed (4.11a, c) = the balance with the printed sources; (4.11b) is pi times it.
        let p = quenched::stress(st, phi, Published);
        let b = quenched::stress_from_sources(st, &quenched::sources(phi, Published));
        assert!(rel(p.xx, b.xx) < 1e-13 && rel(p.xy, b.xy) < 1e-13);
        assert!(rel(p.yy, PI * b.yy) < 1e-13 && rel(p.zz, PI * b.zz) < 1e-13);
        assert!(rel(r.xx, 2.0 * p.xx) < 1e-13 && rel(r.xy, 2.0 * p.xy) < 1e-13);
    }
}

#[test]
fn printed_effective_viscosity_is_the_printed_shear_stress() {
    let (st, phi) = (10.0_f64, 5e-4);
    let printed =
        1.0 + 2.5 * phi + (32.0 / (35.0 * PI) * st.powi(3) + 18.0 / 35.0 * st * st) * phi * phi;
    assert!(rel(quenched::effective_viscosity(st, phi, Published), printed) < 1e-14);
    let extra = |c| quenched::effective_viscosity(st, phi, c) - 1.0 - 2.5 * phi;
    // extra is ~1e-4 of 1, so the subtraction leaves ~12 digits.
    assert!(rel(extra(Rederived), 2.0 * extra(Published)) < 1e-10);
}

// --- Composite theory (section 5) ---

#[test]
fn published_quartic_is_the_printed_5_6() {
    let eta = 24.0 / (5.0 * PI.sqrt());
    let k = 576.0 / (315.0 * PI);
    for (st, phi) in [(10.0_f64, 1e-3), (5.5, 0.02), (40.0, 1e-6)] {
        let printed = [
            128.0 / (315.0 * PI) * st.powi(3) * phi + 8.0 / 35.0 * st * st * phi + k * st * phi,
            2.0 * eta * (k * st * st * phi * phi + 4.0 / 35.0 * st.powi(3) * phi * phi),
            k * eta * eta * st.powi(3) * phi.powi(3) - 6.0,
            eta * (st.powi(3) * phi - 12.0 * st * phi),
            -6.0 * eta * eta * st * st * phi * phi,
        ];
        let got = composite::quartic(st, phi, Published);
        for (g, p) in got.iter().zip(printed) {
            assert!(rel(*g, p) < 1e-13, "St = {st}, phi = {phi}: {g} vs {p}");
        }
        // Re-derived: every source term doubles; the variance terms do not change.
        let r = composite::quartic(st, phi, Rederived);
        assert!(rel(r[0], 2.0 * got[0]) < 1e-13);
        assert!(rel(r[1], 2.0 * got[1]) < 1e-13);
        // c = -6 + (source term): compare the source terms to the rounding of -6.
        assert!((r[2] + 6.0 - 2.0 * (got[2] + 6.0)).abs() < 1e-13 * (1.0 + got[2].abs()));
        assert_eq!((r[3], r[4]), (got[3], got[4]));
    }
}

#[test]
fn quartic_roots_are_steady_states_of_the_composite_balance() {
    let mut worst = 0.0_f64;
    for c in BOTH {
        for (st, phi) in [
            (10.0, 1e-4),
            (10.0, 1e-3),
            (20.0, 1e-4),
            (6.0, 1e-3),
            (10.0, 0.05),
        ] {
            let roots = composite::positive_roots(st, phi, c);
            assert!(!roots.is_empty());
            for xi in roots {
                let p = composite::stress(st, phi, xi, c);
                let source = |q: &Stress| composite::collision_source(phi, c, q);
                assert!(
                    rel(p.temperature(), xi * xi) < 1e-10,
                    "(5.3) trace at xi = {xi}"
                );
                let r = balance_residual(st, &p, source);
                assert!(
                    r < 1e-10,
                    "{c:?} St = {st} phi = {phi} xi = {xi}: residual {r:e}"
                );
                // Newton from a perturbed start lands on the same state.
                let solved = balance::solve(st, source, p * 1.01).unwrap();
                let e = rel(solved.temperature(), xi * xi);
                worst = worst.max(e);
                assert!(e < 1e-9, "{c:?} St = {st} phi = {phi}: T {e:e}");
            }
        }
    }
    println!("max relative T difference, quartic root vs numeric balance: {worst:e}");
}

#[test]
fn roots_approach_the_asymptotic_forms() {
    // phi << 1, St >> 1, St^3 phi << 1 along St = s, phi = s^-4 (so St^3 phi = 1/s).
    for c in BOTH {
        let mut previous = [f64::INFINITY; 3];
        for s in [10.0_f64, 20.0, 40.0, 80.0, 160.0, 320.0] {
            let phi = s.powi(-4);
            let roots = composite::positive_roots(s, phi, c);
            assert_eq!(roots.len(), 3, "{c:?} St = {s}");
            let asym = composite::asymptotic_roots(s, phi, c);
            let errs: Vec<f64> = (0..3).map(|k| rel(roots[k], asym[k])).collect();
            println!(
                "{c:?} St = {s}: relative errors (5.8) {:.2e}, (5.10) {:.2e}, (5.12) {:.2e}",
                errs[0], errs[1], errs[2]
            );
            for k in 0..3 {
                assert!(
                    errs[k] < previous[k],
                    "{c:?} root {k} not converging at St = {s}"
                );
                previous[k] = errs[k];
            }
        }
        assert!(previous.iter().all(|&e| e < 6e-3), "{previous:?}");
    }
}

#[test]
fn critical_points_approach_5_17_and_5_21() {
    for c in BOTH {
        let constant = composite::st_c2_cubed_phi_asymptote(c);
        let mut previous = (f64::INFINITY, f64::INFINITY);
        for phi in [1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10] {
            let cp = composite::critical_points(phi, c).unwrap().unwrap();
            let e1 = (cp.lower.st - composite::st_c1_asymptote()).abs();
            let e2 = rel(cp.upper.st.powi(3) * phi, constant);
            println!(
                "{c:?} phi = {phi:e}: St_c1 = {} (|St_c1 - sqrt 24| = {e1:.2e}), St_c2^3 phi = {} (rel. error {e2:.2e})",
                cp.lower.st,
                cp.upper.st.powi(3) * phi
            );
            // St_c1 reaches sqrt(24) to rounding already at phi = 1e-5.
            assert!(
                e1 < previous.0 || e1 < 1e-12,
                "{c:?}: St_c1 not converging at phi = {phi}"
            );
            assert!(
                e2 < previous.1,
                "{c:?}: St_c2^3 phi not converging at phi = {phi}"
            );
            previous = (e1, e2);
            // Each is a double root: g = g' = 0 relative to the size of their terms.
            for p in [cp.lower, cp.upper] {
                let g = composite::quartic(p.st, phi, c);
                let size = |q: &[f64]| -> f64 {
                    q.iter()
                        .enumerate()
                        .map(|(k, v)| (v * p.xi.powi(k as i32)).abs())
                        .sum()
                };
                let dg = poly::derivative(&g);
                assert!(poly::eval(&g, p.xi).abs() < 1e-6 * size(&g), "g at {p:?}");
                assert!(
                    poly::eval(&dg, p.xi).abs() < 1e-6 * size(&dg),
                    "g' at {p:?}"
                );
            }
            // Three roots just inside, one just outside.
            let n = |st: f64| composite::positive_roots(st, phi, c).len();
            assert_eq!((n(cp.lower.st * 0.999), n(cp.lower.st * 1.001)), (1, 3));
            assert_eq!((n(cp.upper.st * 0.999), n(cp.upper.st * 1.001)), (3, 1));
        }
        assert!(
            previous.0 < 1e-12 && previous.1 < 2e-4,
            "{c:?}: {previous:?}"
        );
    }
    let printed = (7875.0 * PI * PI / 2304.0_f64).cbrt();
    assert!(rel(composite::st_c2_cubed_phi_asymptote(Published), printed) < 1e-14);
    assert!(
        rel(
            composite::st_c2_cubed_phi_asymptote(Rederived),
            printed / 2.0_f64.cbrt()
        ) < 1e-14
    );
}

// --- Nonlinear drag (section 6) ---

/// `<(1 + 0.15 (Re |C|)^(2/3)) C_i C_j>` over the Hermite distribution (3.6) with second moment
/// `p`, by quadrature over velocity space.
fn drag_moment_by_quadrature(re: f64, p: &Stress) -> Stress {
    let t = p.temperature();
    let a = [
        [p.xx / t - 1.0, p.xy / t, 0.0],
        [p.xy / t, p.yy / t - 1.0, 0.0],
        [0.0, 0.0, p.zz / t - 1.0],
    ];
    let scale = (2.0 * t).sqrt();
    let radial: Vec<(f64, f64)> = [(0.0, 1.0), (1.0, 4.0), (4.0, 9.0)]
        .iter()
        .flat_map(|&(lo, hi)| {
            quadrature::gauss_legendre(80)
                .into_iter()
                .map(move |(x, w)| (lo + (hi - lo) * (x + 1.0) / 2.0, w * (hi - lo) / 2.0))
        })
        .collect();
    let component = |i: usize, j: usize| {
        quadrature::full_sphere_integral(
            |k| {
                let hk: f64 = (0..3)
                    .flat_map(|m| (0..3).map(move |l| (m, l)))
                    .map(|(m, l)| a[m][l] * k[m] * k[l])
                    .sum();
                radial
                    .iter()
                    .map(|&(s, w)| {
                        let c = scale * s;
                        let fm = (-s * s).exp() / (2.0 * PI * t).powf(1.5);
                        let phi = 0.5 * hk * c * c / t;
                        let fd = 1.0 + 0.15 * (re * c).powf(2.0 / 3.0);
                        w * scale * c * c * fm * (1.0 + phi) * fd * c * c * k[i] * k[j]
                    })
                    .sum::<f64>()
            },
            12,
        )
    };
    Stress {
        xx: component(0, 0),
        yy: component(1, 1),
        zz: component(2, 2),
        xy: component(0, 1),
    }
}

#[test]
fn drag_moment_6_4_by_velocity_quadrature() {
    let (st, density_ratio) = (10.0, 180.0);
    let re = nonlinear::reynolds(st, density_ratio);
    assert!(rel(re, 0.5) < 1e-15);
    let t = 2.0;
    let p = Stress {
        xx: t + 0.3,
        yy: t - 0.1,
        zz: t - 0.2,
        xy: -0.25,
    };
    let q = drag_moment_by_quadrature(re, &p);
    let r = nonlinear::drag_moment(st, density_ratio, Rederived, &p);
    let pubd = nonlinear::drag_moment(st, density_ratio, Published, &p);
    println!("quadrature {q:?}\nre-derived {r:?}\npublished  {pubd:?}");
    // The isotropic part checks alpha, the rest kappa = 17/15.
    assert!(
        rel(q.temperature() - t, r.temperature() - t) < 1e-9,
        "alpha"
    );
    for (a, b) in q.to_array().iter().zip(r.to_array()) {
        assert!(rel(*a, b) < 1e-9, "{a} vs {b}");
    }
    assert!(
        rel(pubd.xy, q.xy) > 0.1,
        "the printed 34/15 should not match"
    );
    assert!((nonlinear::alpha() - 0.245).abs() < 5e-4);
}

#[test]
fn nonlinear_drag_reduces_to_stokes_for_a_vanishing_gas_density() {
    for st in [5.0, 10.0, 30.0] {
        let states = nonlinear::states(st, 0.01, 1e40, Rederived).unwrap();
        let ign = states.last().unwrap();
        let lin = ignited::state(st, 0.01, Rederived).unwrap();
        assert!(
            rel(ign.t, lin.t) < 1e-9,
            "St = {st}: {} vs {}",
            ign.t,
            lin.t
        );
        let unstable = ignited::sqrt_t_of_theta(st, 0.01, ignited::theta_unstable(st).unwrap());
        assert!(rel(states[states.len() - 2].t, unstable * unstable) < 1e-9);
        for (a, b) in ign.stress.to_array().iter().zip(lin.stress.to_array()) {
            assert!(rel(*a, b) < 1e-8, "St = {st}: {a} vs {b}");
        }
    }
}

#[test]
fn nonlinear_states_solve_the_balance() {
    let (st, density_ratio) = (10.0, 1000.0);
    for c in BOTH {
        for phi in [4e-4, 1e-3, 1e-2, 0.1] {
            let states = nonlinear::states(st, phi, density_ratio, c).unwrap();
            assert_eq!(states.len(), 2, "{c:?} phi = {phi}");
            for s in &states {
                let p = s.stress;
                assert!(rel(p.temperature(), s.t) < 1e-12);
                assert!(
                    rel(p.xy, -3.0 / st * (1.0 + s.lambda) * s.t) < 1e-14,
                    "(6.5d)"
                );
                let source = |q: &Stress| nonlinear::balance_source(st, phi, density_ratio, c, q);
                let r = balance_residual(st, &p, source);
                assert!(r < 1e-10, "{c:?} phi = {phi}: residual {r:e}");
                let solved = balance::solve(st, source, p * 1.01).unwrap();
                assert!(rel(solved.temperature(), s.t) < 1e-9, "{c:?} phi = {phi}");
            }
        }
    }
    // With the re-derived kappa the ignited state is gone below phi = 3e-4 (fig 10's simulations
    // quench at 2.5e-4); with the printed one it survives, nearly flat, to phi = 1e-4.
    assert!(
        nonlinear::states(st, 2.5e-4, density_ratio, Rederived)
            .unwrap()
            .is_empty()
    );
    assert_eq!(
        nonlinear::states(st, 3.2e-4, density_ratio, Rederived)
            .unwrap()
            .len(),
        2
    );
    assert_eq!(
        nonlinear::states(st, 1e-4, density_ratio, Published)
            .unwrap()
            .len(),
        2
    );
}
