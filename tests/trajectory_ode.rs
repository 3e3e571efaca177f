//! The closed-form free flight (docs/physics.md §2) against an independent numerical integration of
//! the equations of motion it claims to solve.
//!
//! The reference is a Gragg–Bulirsch–Stoer integrator (modified midpoint plus Richardson
//! extrapolation in h^2, order 20) in double-double arithmetic, written here and applied to the ODE, never to the formula, so a
//! wrong sign, coefficient or limit in the formula cannot be shared with it. Errors are measured
//! relative to the sum of the magnitudes of the terms that make up each component (the scale on
//! which rounding acts), not relative to the component itself, which can be small by cancellation.

use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed, TestRunner};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use shearbox::Vec3;
use shearbox::physics::trajectory::{Drag, Flow, f_shear};

/// Double-double number (`hi + lo`, ~106-bit significand): in plain f64 an integrator's rounding
/// is coherent from step to step (a decaying state repeats the same relative rounding every step),
/// leaving ~3e-15 per unit of t/tau, 1e-13 by t/tau = 50; in double-double it is gone.
#[derive(Debug, Clone, Copy, Default)]
struct Dd {
    hi: f64,
    lo: f64,
}

impl Dd {
    fn new(x: f64) -> Self {
        Dd { hi: x, lo: 0.0 }
    }

    fn f64(self) -> f64 {
        self.hi + self.lo
    }

    /// Renormalize `a + b` with `|a| >= |b|`.
    fn quick(a: f64, b: f64) -> Self {
        let s = a + b;
        Dd {
            hi: s,
            lo: b - (s - a),
        }
    }
}

impl std::ops::Add for Dd {
    type Output = Dd;
    fn add(self, o: Dd) -> Dd {
        // Knuth's two-sum: exact error of hi + hi.
        let s = self.hi + o.hi;
        let v = s - self.hi;
        let e = (self.hi - (s - v)) + (o.hi - v);
        Dd::quick(s, e + self.lo + o.lo)
    }
}

impl std::ops::Neg for Dd {
    type Output = Dd;
    fn neg(self) -> Dd {
        Dd {
            hi: -self.hi,
            lo: -self.lo,
        }
    }
}

impl std::ops::Sub for Dd {
    type Output = Dd;
    fn sub(self, o: Dd) -> Dd {
        self + -o
    }
}

impl std::ops::Mul for Dd {
    type Output = Dd;
    fn mul(self, o: Dd) -> Dd {
        // The fused multiply-add gives the product's rounding error exactly.
        let p = self.hi * o.hi;
        let e = self.hi.mul_add(o.hi, -p);
        Dd::quick(p, e + (self.hi * o.lo + self.lo * o.hi))
    }
}

impl std::ops::Div for Dd {
    type Output = Dd;
    fn div(self, o: Dd) -> Dd {
        // Long division, one f64 digit at a time.
        let q1 = self.hi / o.hi;
        let r = self - o * Dd::new(q1);
        let q2 = r.hi / o.hi;
        let r = r - o * Dd::new(q2);
        let q3 = r.hi / o.hi;
        Dd::quick(q1, q2) + Dd::new(q3)
    }
}

/// `(x, y, z, Cx, Cy, Cz)`.
type State = [Dd; 6];

/// `dr/dt = C + shear y e_x`, `dC/dt = -rate C - shear C_y e_x` (rate = 1/tau, 0 without drag).
fn rhs_peculiar(shear: Dd, rate: Dd, s: &State) -> State {
    [
        s[3] + shear * s[1],
        s[4],
        s[5],
        -(rate * s[3]) - shear * s[4],
        -(rate * s[4]),
        -(rate * s[5]),
    ]
}

/// The drag law as stated physically, in lab variables `(r, v)`: `dv/dt = -rate (v - shear y e_x)`.
fn rhs_lab(shear: Dd, rate: Dd, s: &State) -> State {
    [
        s[3],
        s[4],
        s[5],
        -(rate * (s[3] - shear * s[1])),
        -(rate * s[4]),
        -(rate * s[5]),
    ]
}

fn axpy(a: Dd, x: &State, y: &State) -> State {
    std::array::from_fn(|i| y[i] + a * x[i])
}

/// Gragg's modified midpoint rule over `big_h` with `n` (even) substeps: its error expansion has
/// only even powers of the substep, which is what makes the extrapolation gain two orders a level.
fn modified_midpoint(f: &impl Fn(&State) -> State, y: &State, big_h: Dd, n: usize) -> State {
    let h = big_h / Dd::new(n as f64);
    let mut z_prev = *y;
    let mut z = axpy(h, &f(y), y);
    for _ in 1..n {
        let next = axpy(h + h, &f(&z), &z_prev);
        z_prev = z;
        z = next;
    }
    let fz = f(&z);
    let half = Dd::new(0.5);
    std::array::from_fn(|i| half * (z[i] + z_prev[i] + h * fz[i]))
}

/// Levels of extrapolation (substeps 2, 4, ..., 2 LEVELS): order 2 LEVELS = 20 per macro step.
const LEVELS: usize = 10;

/// One macro step by Richardson extrapolation (Aitken–Neville in h^2) of the midpoint results.
fn gbs_step(f: &impl Fn(&State) -> State, y: &State, big_h: Dd) -> State {
    let mut row: Vec<State> = Vec::with_capacity(LEVELS);
    for j in 0..LEVELS {
        let nj = 2 * (j + 1);
        let mut new_row = Vec::with_capacity(j + 1);
        new_row.push(modified_midpoint(f, y, big_h, nj));
        for k in 1..=j {
            let nk = 2 * (j + 1 - k);
            // (nj/nk)^2 - 1 as an exact ratio of integers.
            let ratio = Dd::new((nj * nj - nk * nk) as f64) / Dd::new((nk * nk) as f64);
            let (a, b) = (new_row[k - 1], row[k - 1]);
            new_row.push(std::array::from_fn(|i| a[i] + (a[i] - b[i]) / ratio));
        }
        row = new_row;
    }
    row[LEVELS - 1]
}

/// Integrate over `[0, t]` in `steps` equal macro steps.
fn integrate(f: impl Fn(&State) -> State, y0: &State, t: f64, steps: usize) -> State {
    let big_h = Dd::new(t) / Dd::new(steps as f64);
    let mut y = *y0;
    for _ in 0..steps {
        y = gbs_step(&f, &y, big_h);
    }
    y
}

/// Macro steps so that each spans at most half the fastest time scale (1/rate, 1/|shear|): there
/// the order-20 truncation error is far below even f64 rounding.
fn macro_steps(shear: f64, rate: f64, t: f64, refine: usize) -> usize {
    let fastest = rate.max(shear.abs());
    refine * ((2.0 * t * fastest).ceil() as usize).max(1)
}

/// `1/tau` (exactly rounded to double-double), 0 without drag.
fn rate_of(drag: Drag) -> Dd {
    match drag {
        Drag::None => Dd::new(0.0),
        Drag::Linear { tau } => Dd::new(1.0) / Dd::new(tau),
    }
}

fn dd_state(r: &Vec3, c: &Vec3) -> State {
    [r.x, r.y, r.z, c.x, c.y, c.z].map(Dd::new)
}

fn reference(flow: &Flow, r0: &Vec3, c0: &Vec3, t: f64, refine: usize) -> (Vec3, Vec3) {
    let rate = rate_of(flow.drag);
    let shear = Dd::new(flow.shear);
    let n = macro_steps(flow.shear, rate.f64(), t, refine);
    let y = integrate(|s| rhs_peculiar(shear, rate, s), &dd_state(r0, c0), t, n);
    let y = y.map(Dd::f64);
    (Vec3::new(y[0], y[1], y[2]), Vec3::new(y[3], y[4], y[5]))
}

/// Scales on which rounding acts: sums of the magnitudes of the terms of each component.
/// Position: `|r0| + |shear| t |y0| + min(t, tau) |C0| (1 + |shear| t)` bounds every term of the
/// formula (`tau E1 <= min(t, tau)`, `tau^2 F(s) <= t min(t, tau)`); velocity:
/// `e^-s (|C0| + |shear| t |Cy0|)`.
fn scales(flow: &Flow, r0: &Vec3, c0: &Vec3, t: f64) -> (f64, f64) {
    let (reach, decay) = match flow.drag {
        Drag::None => (t, 1.0),
        Drag::Linear { tau } => (t.min(tau), (-t / tau).exp()),
    };
    let g = flow.shear.abs();
    let sr = r0.norm() + g * t * r0.y.abs() + reach * c0.norm() * (1.0 + g * t);
    let sc = decay * (c0.norm() + g * t * c0.y.abs());
    (sr, sc)
}

fn rel_error(a: &(Vec3, Vec3), b: &(Vec3, Vec3), scale: (f64, f64)) -> f64 {
    let (er, ec) = rel_errors(a, b, scale);
    er.max(ec)
}

/// Position and velocity errors separately.
fn rel_errors(a: &(Vec3, Vec3), b: &(Vec3, Vec3), scale: (f64, f64)) -> (f64, f64) {
    ((a.0 - b.0).amax() / scale.0, (a.1 - b.1).amax() / scale.1)
}

fn random_vec(rng: &mut Xoshiro256PlusPlus, half_width: f64) -> Vec3 {
    Vec3::new(
        half_width * (2.0 * rng.random::<f64>() - 1.0),
        half_width * (2.0 * rng.random::<f64>() - 1.0),
        half_width * (2.0 * rng.random::<f64>() - 1.0),
    )
}

fn log_uniform(rng: &mut Xoshiro256PlusPlus, lo: f64, hi: f64) -> f64 {
    (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp()
}

/// Shear 0, exactly 1 (St = tau), and random of either sign: 0 and 1 are the special cases the
/// engine runs most, random catches a sign error that |shear| = 1 could hide.
fn random_shear(rng: &mut Xoshiro256PlusPlus, case: usize) -> f64 {
    match case % 3 {
        0 => 0.0,
        1 => 1.0,
        _ => 6.0 * rng.random::<f64>() - 3.0,
    }
}

/// Library error must be <= this (relative to the scales above).
const TOL: f64 = 1e-10;
/// The reference must be converged far below TOL for the comparison to mean anything.
const REFERENCE_TOL: f64 = 1e-14;

#[test]
fn linear_drag_matches_ode() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0x7a00de);
    let (mut worst, mut worst_ref) = (0.0f64, 0.0f64);
    let mut worst_case = String::new();
    for case in 0..1500 {
        let shear = random_shear(&mut rng, case);
        let tau = log_uniform(&mut rng, 1e-2, 1e1);
        // t/tau log-uniform over [1e-6, 50]: series regime of F, crossover and full relaxation.
        let t = tau * log_uniform(&mut rng, 1e-6, 50.0);
        let flow = Flow {
            shear,
            drag: Drag::Linear { tau },
        };
        let r0 = random_vec(&mut rng, 5.0);
        let c0 = random_vec(&mut rng, 1.0) * log_uniform(&mut rng, 1e-2, 1e1);
        let scale = scales(&flow, &r0, &c0, t);
        let fine = reference(&flow, &r0, &c0, t, 2);
        let coarse = reference(&flow, &r0, &c0, t, 1);
        worst_ref = worst_ref.max(rel_error(&fine, &coarse, scale));
        let got = flow.advance(&r0, &c0, t);
        let e = rel_error(&got, &fine, scale);
        if e > worst {
            worst = e;
            let (er, ec) = rel_errors(&got, &fine, scale);
            let spread = rel_errors(&coarse, &fine, scale);
            worst_case = format!(
                "shear {shear} tau {tau} t {t} r0 {r0:?} c0 {c0:?} r {er:e} C {ec:e} ref {spread:?}"
            );
        }
    }
    eprintln!(
        "linear drag: max rel error {worst:.3e} ({worst_case}); reference spread {worst_ref:.3e}"
    );
    assert!(
        worst_ref <= REFERENCE_TOL,
        "reference not converged: {worst_ref:e}"
    );
    assert!(worst <= TOL, "advance vs ODE: {worst:e} at {worst_case}");
}

#[test]
fn no_drag_matches_ode() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0xd4a6);
    let (mut worst, mut worst_ref) = (0.0f64, 0.0f64);
    let mut worst_case = String::new();
    for case in 0..1500 {
        let shear = random_shear(&mut rng, case);
        let t = log_uniform(&mut rng, 1e-6, 1e2);
        let flow = Flow {
            shear,
            drag: Drag::None,
        };
        let r0 = random_vec(&mut rng, 5.0);
        let c0 = random_vec(&mut rng, 1.0) * log_uniform(&mut rng, 1e-2, 1e1);
        let scale = scales(&flow, &r0, &c0, t);
        let fine = reference(&flow, &r0, &c0, t, 2);
        let coarse = reference(&flow, &r0, &c0, t, 1);
        worst_ref = worst_ref.max(rel_error(&fine, &coarse, scale));
        let got = flow.advance(&r0, &c0, t);
        let e = rel_error(&got, &fine, scale);
        if e > worst {
            worst = e;
            worst_case = format!("shear {shear} t {t} r0 {r0:?} c0 {c0:?}");
        }
    }
    eprintln!(
        "no drag: max rel error {worst:.3e} ({worst_case}); reference spread {worst_ref:.3e}"
    );
    assert!(
        worst_ref <= REFERENCE_TOL,
        "reference not converged: {worst_ref:e}"
    );
    assert!(worst <= TOL, "advance vs ODE: {worst:e} at {worst_case}");
}

/// The reference ODE in peculiar variables is itself derived; check it against the drag law as
/// physically stated, `dv/dt = -(v - u(r))/tau`, converting `C = v - u` in double-double so that
/// the cancellation in it costs nothing up to t/tau = 20 (beyond, `C ~ e^-s |v|` falls below even
/// double-double's resolution of `v`).
#[test]
fn peculiar_ode_is_the_drag_law() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0x1ab);
    let mut worst = 0.0f64;
    for case in 0..200 {
        let shear = random_shear(&mut rng, case);
        let tau = log_uniform(&mut rng, 1e-1, 1e1);
        let t = tau * log_uniform(&mut rng, 1e-3, 20.0);
        let flow = Flow {
            shear,
            drag: Drag::Linear { tau },
        };
        let r0 = random_vec(&mut rng, 5.0);
        let c0 = random_vec(&mut rng, 1.0);
        let peculiar = reference(&flow, &r0, &c0, t, 1);
        let g = Dd::new(shear);
        let mut y0 = dd_state(&r0, &c0);
        y0[3] = y0[3] + g * y0[1];
        let rate = rate_of(flow.drag);
        let n = macro_steps(shear, rate.f64(), t, 1);
        let y = integrate(|s| rhs_lab(g, rate, s), &y0, t, n);
        let cx = (y[3] - g * y[1]).f64();
        let y = y.map(Dd::f64);
        let lab = (Vec3::new(y[0], y[1], y[2]), Vec3::new(cx, y[4], y[5]));
        worst = worst.max(rel_error(&peculiar, &lab, scales(&flow, &r0, &c0, t)));
    }
    eprintln!("peculiar vs lab ODE: max rel difference {worst:.3e}");
    assert!(worst <= REFERENCE_TOL, "{worst:e}");
}

fn random_flow(shear_case: u8, shear: f64, tau: Option<f64>) -> Flow {
    Flow {
        shear: match shear_case {
            0 => 0.0,
            1 => 1.0,
            _ => shear,
        },
        drag: tau.map_or(Drag::None, |tau| Drag::Linear { tau }),
    }
}

/// Flights compose: the engine updates particles lazily, in legs of arbitrary length, so
/// splitting a flight must not change where it ends (beyond rounding). Property-based, with a
/// fixed seed and no persistence file so that every run and machine draws the same cases.
#[test]
fn flights_compose() {
    let config = Config {
        cases: 4000,
        rng_seed: RngSeed::Fixed(0x5e319f),
        failure_persistence: None,
        ..Config::default()
    };
    let strategy = (
        0u8..3,
        -3.0f64..3.0,
        prop::option::weighted(0.8, 1e-2f64..1e1),
        // log10 of the duration (in units of tau with drag): the series regime of F to t/tau = 60.
        -6.0f64..1.78,
        0.0f64..1.0,
        prop::array::uniform3(-5.0f64..5.0),
        prop::array::uniform3(-2.0f64..2.0),
    );
    let worst = std::cell::Cell::new(0.0f64);
    let mut runner = TestRunner::new(config);
    let result = runner.run(
        &strategy,
        |(shear_case, shear, tau, log_t, split, r0, c0)| {
            let flow = random_flow(shear_case, shear, tau);
            let (r0, c0) = (Vec3::from(r0), Vec3::from(c0));
            let t_total = 10f64.powf(log_t) * tau.unwrap_or(1.0);
            let t1 = t_total * split;
            let t2 = t_total - t1;
            let whole = flow.advance(&r0, &c0, t1 + t2);
            let (r1, c1) = flow.advance(&r0, &c0, t1);
            let legs = flow.advance(&r1, &c1, t2);
            // Rounding of the first leg's end is carried through the second: add both scales.
            let (a, b) = scales(&flow, &r0, &c0, t1 + t2);
            let (c, d) = scales(&flow, &r1, &c1, t2);
            let e = rel_error(&whole, &legs, (a + c, b + d));
            worst.set(worst.get().max(e));
            prop_assert!(e <= 1e-12, "t1 {} t2 {}: {:e}", t1, t2, e);
            Ok(())
        },
    );
    eprintln!("composition: max rel difference {:.3e}", worst.get());
    if let Err(e) = result {
        panic!("{e}");
    }
}

/// `F(s)` summed from its Taylor series to convergence (s <= 1, where the terms fall at least
/// like 1/k! and the sum is within a factor 2 of its first term), or its closed form (s > 1,
/// where cancellation costs at most ~40 ulp).
fn f_reference(s: f64) -> f64 {
    if s <= 1.0 {
        // F = sum_{k>=3} (-1)^(k+1) (k - 2) s^k / k!; sum smallest terms first.
        let mut terms = Vec::new();
        let mut power = s * s / 2.0; // s^k / k! at k = 2
        for k in 3..60 {
            power *= s / k as f64;
            let sign = if k % 2 == 1 { 1.0 } else { -1.0 };
            terms.push(sign * (k as f64 - 2.0) * power);
        }
        terms.iter().rev().sum()
    } else {
        let em1 = (-s).exp_m1();
        s * (2.0 + em1) + 2.0 * em1
    }
}

/// Tolerance on `F`: the switch point balances series truncation against cancellation in the
/// closed form; both leave ~1e-12 there, far inside what the 1e-10 flight tolerance needs.
const F_TOL: f64 = 5e-12;

#[test]
fn f_shear_switch_is_continuous() {
    // The reference is only trusted where its two halves agree.
    let (below, above) = (f_reference(1.0), {
        let em1 = (-1.0f64).exp_m1();
        2.0 + em1 + 2.0 * em1
    });
    assert!(((below - above) / below).abs() < 1e-14, "{below} {above}");

    let switch = 0.05f64;
    let mut points: Vec<f64> = (0..=2000)
        .map(|i| 1e-8 * (50.0f64 / 1e-8).powf(i as f64 / 2000.0))
        .collect();
    for k in 0..=400 {
        let d = k as f64 * 2.5e-5;
        points.push(switch * (1.0 - d));
        points.push(switch * (1.0 + d));
    }
    points.extend([switch.next_down(), switch, switch.next_up()]);
    let mut worst = (0.0f64, 0.0f64);
    for &s in &points {
        let e = ((f_shear(s) - f_reference(s)) / f_reference(s)).abs();
        if e > worst.0 {
            worst = (e, s);
        }
    }
    // The jump across the switch, on the scale of F itself (F is smooth: its true change across
    // two ulp of s is ~1e-16 relative).
    let jump = ((f_shear(switch.next_up()) - f_shear(switch.next_down())) / f_shear(switch)).abs();
    eprintln!(
        "F(s): max rel error {:.3e} at s = {}; jump across s = 0.05: {jump:.3e}",
        worst.0, worst.1
    );
    assert!(worst.0 <= F_TOL, "F({}) rel error {:e}", worst.1, worst.0);
    assert!(jump <= F_TOL, "jump {jump:e}");
}
