//! Contact prediction (docs/physics.md §3) against dense sampling of `h(t) = |dr(t)|^2 - sigma^2`.
//!
//! The predictor's contract is "never miss a contact, never invent one, locate it to ~1e-12". A
//! root finder can satisfy its own unit tests and still skip a grazing dip or fire on a receding
//! pair, so the reference here shares nothing with it: the pair's flight is evaluated from its own
//! closed form (own `F`, own derivative, no call into the library), `h` and `h'` are sampled on a
//! fine grid, every sign change of `h'` inside a grid cell is refined to the extremum (so a dip
//! shorter than a cell is still seen), and roots are bisected to the last bit.
//!
//! Classification of the reference's dips (intervals with `h <= 0`): one deeper than
//! `DEEP sigma^2` must be reported (`At` or `Recheck`, no later than its entry); a shallower one is
//! a graze within rounding of tangency and may be reported or not, but if reported, at its entry.

use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use shearbox::Vec3;
use shearbox::md::predict::{Contact, contact, contact_any_x_image};
use shearbox::physics::trajectory::{Drag, Flow};

#[path = "predict_sampling/reference.rs"]
mod reference;
use reference::*;

/// One pair to predict: its flight, its diameter, the window and, for image pairs, the x period.
#[derive(Debug, Clone, Copy)]
struct Case {
    flow: Flow,
    motion: Motion,
    sigma: f64,
    window: f64,
    lx: Option<f64>,
}

impl Case {
    fn predict(&self) -> Contact {
        let (dr0, dc0) = (self.motion.dr0, self.motion.dc0);
        match self.lx {
            None => contact(&self.flow, &dr0, &dc0, self.sigma, self.window),
            Some(lx) => contact_any_x_image(&self.flow, &dr0, &dc0, self.sigma, self.window, lx),
        }
    }

    /// `(h, h', rounding floor of h)` of x-image `n` at `t`.
    fn eval(&self, n: i64, t: f64) -> (f64, f64, f64) {
        let shift = n as f64 * self.lx.unwrap_or(0.0);
        let (mut dr, dv) = self.motion.at(t);
        dr.x -= shift;
        let scale = self.motion.scale(t) + shift.abs();
        (
            dr.norm_squared() - self.sigma * self.sigma,
            2.0 * dr.dot(&dv),
            h_floor(self.sigma, &dr, scale),
        )
    }

    /// The x-images worth sampling: those whose x separation comes within reach of sigma.
    fn images(&self, grid: &[(f64, Vec3, Vec3)]) -> Vec<i64> {
        let Some(lx) = self.lx else { return vec![0] };
        let (lo, hi) = grid
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), g| {
                (lo.min(g.1.x), hi.max(g.1.x))
            });
        let first = ((lo - self.sigma) / lx).floor() as i64 - 1;
        let last = ((hi + self.sigma) / lx).ceil() as i64 + 1;
        (first..=last).collect()
    }

    /// Reference dips over every relevant image, merged in time order. The grid runs 5% past the
    /// window so that a dip entered just before the window's end is seen at its full depth.
    fn reference(&self) -> Reference {
        self.reference_on(GRID)
    }

    fn reference_on(&self, cells: usize) -> Reference {
        let span = 1.05 * self.window;
        let grid: Vec<(f64, Vec3, Vec3)> = (0..=cells)
            .map(|i| {
                let t = span * i as f64 / cells as f64;
                let (dr, dv) = self.motion.at(t);
                (t, dr, dv)
            })
            .collect();
        let sigma2 = self.sigma * self.sigma;
        let mut all = Vec::new();
        let mut least = f64::INFINITY;
        let images = self.images(&grid);
        for &n in &images {
            let shift = n as f64 * self.lx.unwrap_or(0.0);
            // An image whose x separation never comes within sigma cannot touch.
            if grid
                .iter()
                .all(|g| (g.1.x - shift).abs() > 1.5 * self.sigma)
            {
                continue;
            }
            let samples: Vec<Point> = grid
                .iter()
                .map(|&(t, dr, dv)| {
                    let d = Vec3::new(dr.x - shift, dr.y, dr.z);
                    Point {
                        t,
                        h: d.norm_squared() - sigma2,
                        hp: 2.0 * d.dot(&dv),
                    }
                })
                .collect();
            let (found, low) = dips(&samples, &|t| self.eval(n, t), self.window);
            least = least.min(low);
            all.extend(found.into_iter().map(|d| Dip { image: n, ..d }));
        }
        all.sort_by(|a, b| a.entry.total_cmp(&b.entry));
        Reference {
            dips: all,
            images,
            least,
        }
    }
}

/// Time tolerance at a reference entry: relative accuracy plus the rounding floor divided by the
/// slope (the entry of a near-tangent dip is only defined to that).
fn t_tol(d: &Dip) -> f64 {
    T_REL * d.entry + d.floor / d.slope
}

#[derive(Debug, Default)]
struct Tally {
    pairs: usize,
    at: usize,
    recheck: usize,
    none: usize,
    required: usize,
    shallow: usize,
    shallow_reported: usize,
    /// Largest `|t - t_ref| / t_ref` over reported contacts with a well-conditioned entry.
    max_rel_t: f64,
    /// Largest `|t - t_ref| / t_tol` over all reported contacts (must stay <= 1).
    max_t_ratio: f64,
    /// Largest `|h(t)| / sigma^2` at reported contacts.
    max_h: f64,
    /// Largest `h'(t)` (positive means receding) at reported contacts, over `sigma |dv|`.
    max_rising: f64,
    /// Contacts reported at a tangency the reference sees as touching within rounding but not
    /// as a dip (`h` at its minimum within the rounding floor of 0).
    tangent: usize,
    /// Rechecks by `|h| / sigma^2` where the search stopped: < 1e-14, 1e-12, 1e-10, 1e-8, more.
    recheck_depths: [usize; 5],
    recheck_examples: Vec<String>,
    failures: Vec<String>,
}

impl Tally {
    fn fail(&mut self, case: &Case, got: Contact, dips: &[Dip], why: String) {
        if self.failures.len() < 20 {
            self.failures.push(format!(
                "{why}\n  got {got:?}\n  case {case:?}\n  dips {dips:?}"
            ));
        } else {
            self.failures.push(String::new());
        }
    }

    fn judge(&mut self, case: &Case, got: Contact) {
        let reference = case.reference();
        let dips = &reference.dips;
        let sigma2 = case.sigma * case.sigma;
        self.pairs += 1;
        let required = dips
            .iter()
            .find(|d| d.depth < -DEEP * sigma2 && d.entry <= case.window * (1.0 - 1e-9));
        for d in dips {
            if d.depth >= -DEEP * sigma2 && required.is_none_or(|r| d.entry < r.entry) {
                self.shallow += 1;
                if got.time().is_some_and(|t| (t - d.entry).abs() <= t_tol(d)) {
                    self.shallow_reported += 1;
                }
            }
        }
        if let Some(r) = required {
            self.required += 1;
            match got.time() {
                Some(t) if t <= r.entry + t_tol(r) => {}
                _ => self.fail(case, got, dips, format!("missed contact at {}", r.entry)),
            }
        }
        match got {
            Contact::None => self.none += 1,
            Contact::Recheck(t) => {
                self.recheck += 1;
                // Where the search gave up: h there says how near tangency it was.
                let at = reference
                    .images
                    .iter()
                    .map(|&n| case.eval(n, t).0.abs())
                    .fold(f64::INFINITY, f64::min)
                    / sigma2;
                let bin = [1e-14, 1e-12, 1e-10, 1e-8]
                    .iter()
                    .position(|&b| at < b)
                    .unwrap_or(4);
                self.recheck_depths[bin] += 1;
                if bin >= 3 && self.recheck_examples.len() < 5 {
                    self.recheck_examples.push(format!(
                        "{got:?} |h|/sigma^2 {at:e} least {:e} {case:?}",
                        reference.least
                    ));
                }
                if !(0.0..=case.window).contains(&t) {
                    self.fail(case, got, dips, "recheck outside the window".into());
                }
            }
            Contact::At(t) => {
                self.at += 1;
                self.judge_at(case, got, t, &reference);
            }
        }
    }

    fn judge_at(&mut self, case: &Case, got: Contact, t: f64, reference: &Reference) {
        let dips = &reference.dips;
        if !(0.0..=case.window).contains(&t) {
            return self.fail(case, got, dips, "contact outside the window".into());
        }
        let sigma2 = case.sigma * case.sigma;
        let (dr, dv) = case.motion.at(t);
        let curvature = case.motion.curvature(&dr, &dv);
        let slope_floor = 64.0 * EPS * dr.norm() * case.motion.velocity_scale(t);
        let near = dips
            .iter()
            .min_by(|a, b| (a.entry - t).abs().total_cmp(&(b.entry - t).abs()))
            .filter(|d| (t - d.entry).abs() <= t_tol(d));
        let Some(near) = near else {
            // Not a dip the reference resolved: acceptable only as a touching, approaching
            // state, i.e. a tangency that both sides see within rounding of h = 0.
            let (h, hp, floor) = reference
                .images
                .iter()
                .map(|&n| case.eval(n, t))
                .min_by(|a, b| a.0.abs().total_cmp(&b.0.abs()))
                .unwrap();
            if h.abs() <= floor && hp <= slope_floor {
                self.tangent += 1;
                self.max_h = self.max_h.max(h.abs() / sigma2);
                return;
            }
            return self.fail(
                case,
                got,
                dips,
                format!("contact at none of the reference's: h {h:e} h' {hp:e} floor {floor:e}"),
            );
        };
        let (h, hp, floor) = case.eval(near.image, t);
        let tol = t_tol(near);
        let miss = (t - near.entry).abs();
        self.max_t_ratio = self.max_t_ratio.max(miss / tol);
        if near.entry > 0.0 && near.floor / near.slope < 1e-3 * T_REL * near.entry {
            self.max_rel_t = self.max_rel_t.max(miss / near.entry);
        }
        self.max_h = self.max_h.max(h.abs() / sigma2);
        let speed = dv.norm().max(f64::MIN_POSITIVE);
        self.max_rising = self.max_rising.max(hp / (case.sigma * speed));
        // Consistent with the time tolerance: within tol of a zero of h, to first order, and
        // approaching up to what curvature can turn over within tol.
        if h.abs() > hp.abs() * tol + floor {
            return self.fail(case, got, dips, format!("h({t}) = {h:e} is no contact"));
        }
        if hp > curvature * tol + slope_floor {
            self.fail(case, got, dips, format!("h'({t}) = {hp:e}: receding"));
        }
    }

    fn report(&self, name: &str, max_recheck: f64) {
        let frac = self.recheck as f64 / self.pairs as f64;
        eprintln!(
            "{name}: {} pairs; At {} / Recheck {} ({frac:.2e}) / None {}; required {}; shallow \
             grazes {} ({} reported); max rel t error {:.2e}; max t error / tol {:.2e}; \
             max |h|/sigma^2 at At {:.2e}; max rising h'/(sigma|dv|) {:.2e}; tangent {}; \
             rechecks by |h|/sigma^2 there (<1e-14, <1e-12, <1e-10, <1e-8, more) {:?}",
            self.pairs,
            self.at,
            self.recheck,
            self.none,
            self.required,
            self.shallow,
            self.shallow_reported,
            self.max_rel_t,
            self.max_t_ratio,
            self.max_h,
            self.max_rising,
            self.tangent,
            self.recheck_depths,
        );
        for e in &self.recheck_examples {
            eprintln!("  recheck: {e}");
        }
        assert!(
            self.failures.is_empty(),
            "{name}: {} failures; first:\n{}",
            self.failures.len(),
            self.failures.join("\n")
        );
        // Rechecks are virtual events: each costs a re-prediction, so they must be rare.
        assert!(frac <= max_recheck, "{name}: Recheck fraction {frac:e}");
    }
}

fn log_uniform(rng: &mut Xoshiro256PlusPlus, lo: f64, hi: f64) -> f64 {
    (lo.ln() + (hi.ln() - lo.ln()) * rng.random::<f64>()).exp()
}

fn unit(rng: &mut Xoshiro256PlusPlus) -> Vec3 {
    loop {
        let v = Vec3::new(
            2.0 * rng.random::<f64>() - 1.0,
            2.0 * rng.random::<f64>() - 1.0,
            2.0 * rng.random::<f64>() - 1.0,
        );
        let n = v.norm();
        if n > 0.1 && n <= 1.0 {
            return v / n;
        }
    }
}

/// The four flows of docs/physics.md §1 in turn (ballistic, ballistic sheared, drag, drag + shear)
/// and the time unit of their motion (tau with drag, so speeds ~ sigma/tau give stopping distances
/// ~ sigma and contacts happen).
fn flow(kind: usize, rng: &mut Xoshiro256PlusPlus) -> (Flow, f64) {
    let sign = if rng.random::<bool>() { 1.0 } else { -1.0 };
    let shear = if rng.random::<f64>() < 0.3 {
        1.0
    } else {
        sign * log_uniform(rng, 0.2, 3.0)
    };
    let tau = log_uniform(rng, 0.1, 10.0);
    match kind % 4 {
        0 => (
            Flow {
                shear: 0.0,
                drag: Drag::None,
            },
            1.0,
        ),
        1 => (
            Flow {
                shear,
                drag: Drag::None,
            },
            1.0,
        ),
        2 => (
            Flow {
                shear: 0.0,
                drag: Drag::Linear { tau },
            },
            tau,
        ),
        _ => (
            Flow {
                shear,
                drag: Drag::Linear { tau },
            },
            tau,
        ),
    }
}

fn tau_of(flow: &Flow) -> Option<f64> {
    match flow.drag {
        Drag::None => None,
        Drag::Linear { tau } => Some(tau),
    }
}

fn case(flow: Flow, sigma: f64, window: f64, dr0: Vec3, dc0: Vec3, lx: Option<f64>) -> Case {
    Case {
        flow,
        motion: Motion {
            shear: flow.shear,
            tau: tau_of(&flow),
            dr0,
            dc0,
        },
        sigma,
        window,
        lx,
    }
}

/// (a) Generic pairs: gaps from 1e-8 sigma (contacts within ~1e-8 of the start, where relative
/// accuracy is hardest) to several sigma, velocities biased towards approach half the time.
fn generic(rng: &mut Xoshiro256PlusPlus, i: usize) -> Case {
    let (flow, unit_t) = flow(i, rng);
    let sigma = log_uniform(rng, 0.5, 2.0);
    let window = unit_t * log_uniform(rng, 0.1, 20.0);
    let n = unit(rng);
    let dr0 = n * sigma * (1.0 + log_uniform(rng, 1e-8, 4.0));
    let speed = sigma / unit_t * log_uniform(rng, 0.1, 3.0);
    let dc0 = if rng.random::<bool>() {
        (unit(rng) * 0.7 - n) * speed
    } else {
        unit(rng) * speed
    };
    case(flow, sigma, window, dr0, dc0, None)
}

/// (b) Grazing pairs: built backwards from a moment `t_m` at which `h` has a minimum of
/// `delta sigma^2`, `|delta| <= 1e-8`, on both sides of tangency.
fn grazing(rng: &mut Xoshiro256PlusPlus, i: usize) -> Case {
    loop {
        let (flow, unit_t) = flow(i, rng);
        let sigma = log_uniform(rng, 0.5, 2.0);
        let window = unit_t * log_uniform(rng, 0.1, 20.0);
        // Backwards through drag velocities grow like e^(t/tau): beyond a few tau the start would
        // carry speeds whose rounding swamps a 1e-8 graze.
        let t_m = (window * (0.05 + 0.9 * rng.random::<f64>())).min(3.0 * unit_t);
        let delta = match rng.random_range(0..5u32) {
            0 => 0.0,
            k => {
                let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                sign * log_uniform(rng, 1e-16, 1e-8)
            }
        };
        let n = unit(rng);
        let dr_m = n * sigma * (1.0 + delta).sqrt();
        let speed = sigma / unit_t * log_uniform(rng, 0.1, 3.0);
        let w = unit(rng);
        let dv_m = (w - n * n.dot(&w)).normalize() * speed;
        let shear = flow.shear;
        let dc_m = Vec3::new(dv_m.x - shear * dr_m.y, dv_m.y, dv_m.z);
        let motion = Motion::ending_at(shear, tau_of(&flow), dr_m, dc_m, t_m);
        // A minimum, not a maximum, of h, and a start clear of contact.
        let rate = tau_of(&flow).map_or(0.0, |tau| 2.0 / tau);
        let h2 = 2.0 * dv_m.norm_squared() - rate * dr_m.dot(&dc_m);
        if h2 > 0.0 && motion.dr0.norm() > sigma * (1.0 + 1e-6) {
            return case(flow, sigma, window, motion.dr0, motion.dc0, None);
        }
    }
}

/// (c) Image pairs across the sliding y faces: one particle near each face, the image of the
/// second displaced by `±(delta, Ly, 0)` with an arbitrary Lees–Edwards offset `delta`; `C` is
/// continuous across the faces, so `dC` needs no shift. All x-images are searched.
fn image(rng: &mut Xoshiro256PlusPlus, i: usize) -> Case {
    let (flow, unit_t) = flow(i, rng);
    let sigma = log_uniform(rng, 0.5, 2.0);
    let window = unit_t * log_uniform(rng, 0.1, 20.0);
    let lx = sigma * log_uniform(rng, 2.5, 8.0);
    let ly = lx * log_uniform(rng, 0.8, 1.25);
    let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
    let yi = side * (0.5 * ly - 1.5 * sigma * rng.random::<f64>());
    let yj = -side * (0.5 * ly - 1.5 * sigma * rng.random::<f64>());
    let xi = lx * (rng.random::<f64>() - 0.5);
    let xj = lx * (rng.random::<f64>() - 0.5);
    let offset = lx * rng.random::<f64>();
    let dz = 2.0 * sigma * (2.0 * rng.random::<f64>() - 1.0);
    // The raw separation has dy ~ ±Ly; the image across the face brings it within a few sigma.
    let dr0 = Vec3::new(xi - xj - side * offset, yi - yj - side * ly, dz);
    let dc0 = unit(rng) * sigma / unit_t * log_uniform(rng, 0.1, 3.0);
    // Start clear of every x-image (nearest: x wrapped into [-lx/2, lx/2]).
    let wrapped = dr0.x - lx * (dr0.x / lx).round();
    if Vec3::new(wrapped, dr0.y, dr0.z).norm() <= sigma * (1.0 + 1e-6) {
        return image(rng, i);
    }
    case(flow, sigma, window, dr0, dc0, Some(lx))
}

/// (e) Pairs at contact and separating (the state right after a collision), some nearly tangent
/// so that drag and shear can curve them back into a genuine re-contact.
fn receding(rng: &mut Xoshiro256PlusPlus, i: usize) -> Case {
    let (flow, unit_t) = flow(i, rng);
    let sigma = log_uniform(rng, 0.5, 2.0);
    let window = unit_t * log_uniform(rng, 0.1, 20.0);
    let n = unit(rng);
    let dr0 = n * sigma;
    let speed = sigma / unit_t * log_uniform(rng, 0.1, 3.0);
    let w = unit(rng);
    let tangent = (w - n * n.dot(&w)).normalize();
    // Normal fraction down to 1e-6: below that the separation never exceeds rounding before the
    // pair turns back, and "receding" is no longer decidable.
    let normal = if rng.random::<bool>() {
        log_uniform(rng, 1e-6, 1e-1)
    } else {
        rng.random::<f64>()
    };
    let dv0 = (tangent * (1.0 - normal * normal).sqrt() + n * normal) * speed;
    let dc0 = Vec3::new(dv0.x - flow.shear * dr0.y, dv0.y, dv0.z);
    case(flow, sigma, window, dr0, dc0, None)
}

fn run(
    name: &str,
    seed: u64,
    count: usize,
    max_recheck: f64,
    make: fn(&mut Xoshiro256PlusPlus, usize) -> Case,
) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut tally = Tally::default();
    let mut at_zero = 0;
    for i in 0..count {
        let c = make(&mut rng, i);
        let got = c.predict();
        if name == "receding" && got == Contact::At(0.0) {
            at_zero += 1;
        }
        tally.judge(&c, got);
    }
    tally.report(name, max_recheck);
    assert_eq!(at_zero, 0, "receding pairs reported at t = 0");
}

#[test]
fn generic_pairs() {
    run("generic", 0xa119e4e, 40_000, 1e-3, generic);
}

#[test]
fn grazing_pairs() {
    // Adversarial by construction: every pair passes within 1e-8 sigma^2 of tangency, where the
    // safe steps of drag + shear shrink geometrically, so the cap is reached far more often than
    // for any natural encounter (0 of 40 000 generic pairs).
    run("grazing", 0x64a2e, 32_000, 2e-2, grazing);
}

#[test]
fn image_pairs_across_sliding_faces() {
    run("image", 0x1ee5ed6e, 16_000, 1e-3, image);
}

#[test]
fn receding_pairs_do_not_collide_now() {
    // Half of these leave contact nearly tangentially (normal fraction down to 1e-6): they dwell
    // near h = 0 like a graze.
    run("receding", 0x4ecede, 16_000, 2e-3, receding);
}

/// The reference flight must be the same map as the engine's (else agreement below would prove
/// nothing); `tests/trajectory_ode.rs` pins the engine's map to the ODE itself.
#[test]
fn reference_flight_is_the_flight_map() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0xf119e7);
    let mut worst = 0.0f64;
    for i in 0..4000 {
        let (flow, unit_t) = flow(i, &mut rng);
        let m = Motion {
            shear: flow.shear,
            tau: tau_of(&flow),
            dr0: unit(&mut rng) * 3.0,
            dc0: unit(&mut rng) / unit_t,
        };
        let t = unit_t * log_uniform(&mut rng, 1e-6, 20.0);
        let t_back = t.min(3.0 * unit_t);
        let (dr, dv) = m.at(t);
        let (r, c) = flow.advance(&m.dr0, &m.dc0, t);
        let v = flow.lab_velocity(&r, &c);
        let scale = m.scale(t);
        worst = worst.max((dr - r).amax() / scale);
        worst = worst.max((dv - v).amax() / (m.dc0.norm() + flow.shear.abs() * scale));
        // The backward map must invert the forward one (it builds the grazing pairs).
        let (dr_b, dv_b) = m.at(t_back);
        let back = Motion::ending_at(flow.shear, m.tau, dr_b, m.peculiar(&dr_b, &dv_b), t_back);
        worst = worst.max((back.dr0 - m.dr0).amax() / m.scale(t_back));
        worst = worst.max((back.dc0 - m.dc0).amax() / m.velocity_scale(t_back));
    }
    eprintln!("reference flight vs library: max rel difference {worst:.2e}");
    assert!(worst <= 1e-12, "{worst:e}");
}

/// The reference itself must not miss dips for want of resolution: on a grid 8 times finer it
/// must find the same dips deeper than `DEEP`, at the same entries.
#[test]
fn reference_is_resolved() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0x4e501);
    let makers: [fn(&mut Xoshiro256PlusPlus, usize) -> Case; 4] =
        [generic, grazing, image, receding];
    let mut compared = 0;
    for i in 0..800 {
        let c = makers[i % 4](&mut rng, i / 4);
        let sigma2 = c.sigma * c.sigma;
        let deep = |r: Reference| -> Vec<Dip> {
            r.dips
                .into_iter()
                .filter(|d| d.depth < -DEEP * sigma2 && d.entry <= c.window)
                .collect()
        };
        let (coarse, fine) = (deep(c.reference()), deep(c.reference_on(8 * GRID)));
        assert_eq!(coarse.len(), fine.len(), "{c:?}\n{coarse:?}\n{fine:?}");
        for (a, b) in coarse.iter().zip(&fine) {
            assert!((a.entry - b.entry).abs() <= t_tol(b), "{c:?}\n{a:?}\n{b:?}");
        }
        compared += coarse.len();
    }
    eprintln!(
        "reference resolution: {compared} deep dips agree on grids of {GRID} and {} cells",
        8 * GRID
    );
}
