//! Contact prediction for a pair on drag-relaxed, sheared paths (docs/physics.md §3).
//!
//! Owns the answer to "when do these two spheres (or a sphere and an image of another) first
//! touch?". The separation `dr` and peculiar-velocity difference `dC` of a pair evolve by the same
//! affine flight map as a single particle ([`crate::physics::trajectory`]), so contact is the first falling
//! root of `h(t) = |dr(t)|^2 - sigma^2`:
//! - no drag: `h` is quadratic in `t` (closed form);
//! - drag without shear: `dr` is a straight line in `lambda = tau (1 - e^-t/tau)` (closed form,
//!   then `t = -tau ln(1 - lambda/tau)`);
//! - drag with shear: no closed form; safe curvature-bounded steps ([`crate::md::root`]) with the
//!   exact bound `h'' = 2|dv|^2 - (2/tau) dr.dC`, `dv = gamma dy e_x + dC`.
//!
//! All times are relative to the instant at which `dr0`, `dC0` are given.

use crate::md::root::{Root, Sample, first_root};
use crate::physics::trajectory::{Drag, Flow};
use crate::{Vec3, max_num, min_num};

/// Outcome of a contact prediction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Contact {
    /// First contact (approaching) at this time; none before it.
    At(f64),
    /// No contact within the window.
    None,
    /// No contact before this time; after it the search was undecided (recheck then).
    Recheck(f64),
}

impl Contact {
    /// The event time this outcome asks for, if any.
    #[inline]
    pub fn time(&self) -> Option<f64> {
        match *self {
            Contact::At(t) | Contact::Recheck(t) => Some(t),
            Contact::None => None,
        }
    }
}

/// Bounds on the relative motion over a window, from docs/physics.md §3.
#[derive(Debug, Clone, Copy)]
struct Bounds {
    /// `>= |dC(u)|` on the window.
    speed: f64,
    /// `>= |d(dr)/du| = |gamma dy(u) e_x + dC(u)|` on the window.
    velocity: f64,
}

#[inline]
fn bounds(flow: &Flow, dr: &Vec3, dc: &Vec3, window: f64) -> Bounds {
    let speed = flow.speed_bound(dc, window);
    let dy = dr.y.abs() + flow.reach_bound(dc.y, window);
    Bounds {
        speed,
        velocity: flow.shear.abs() * dy + speed,
    }
}

/// First contact in `[0, window]` of a pair with separation `dr0 = r_i - r_j` (image included) and
/// peculiar-velocity difference `dc0 = C_i - C_j`, spheres of diameter `sigma`.
///
/// A pair already overlapping and approaching is reported at `0`; one overlapping and receding
/// (rounding right after a collision) is searched from when it is clear again. `window` must be
/// finite when drag and shear act together.
pub fn contact(flow: &Flow, dr0: &Vec3, dc0: &Vec3, sigma: f64, window: f64) -> Contact {
    let d0 = dr0.norm();
    if d0 > sigma {
        let b = bounds(flow, dr0, dc0, window);
        if d0 - sigma > window * b.velocity {
            return Contact::None;
        }
    }
    let sigma2 = sigma * sigma;
    match flow.drag {
        Drag::None => {
            let dv = Vec3::new(dc0.x + flow.shear * dr0.y, dc0.y, dc0.z);
            match line_contact(dr0, &dv, sigma2) {
                Some(t) if t <= window => Contact::At(t),
                _ => Contact::None,
            }
        }
        Drag::Linear { tau } if flow.shear == 0.0 => match line_contact(dr0, dc0, sigma2) {
            Some(lambda) if lambda < tau => {
                let t = -tau * (-lambda / tau).ln_1p();
                if t <= window {
                    Contact::At(t)
                } else {
                    Contact::None
                }
            }
            _ => Contact::None,
        },
        Drag::Linear { tau } => {
            let Some((t_lo, t_hi)) = nearly_ballistic_bound(flow, tau, dr0, dc0, sigma, window)
            else {
                return Contact::None;
            };
            let rate = 2.0 / tau;
            let shear = flow.shear.abs();
            let root = first_root(
                |t| {
                    let k = flow.coefficients(t);
                    let dr = k.position(dr0, dc0);
                    let dc = k.velocity(dc0);
                    let dv = Vec3::new(dc.x + flow.shear * dr.y, dc.y, dc.z);
                    let dist = dr.norm();
                    // h'' = 2 |dv|^2 + 2 dr.a with the relative acceleration a = -dC/tau.
                    let bend = 2.0 * dv.norm_squared() - rate * dr.dot(&dc);
                    Sample {
                        value: dr.norm_squared() - sigma2,
                        slope: 2.0 * dr.dot(&dv),
                        curvature_floor: move |span: f64| {
                            let b = bounds(flow, &dr, &dc, span);
                            let reach = dist + span * b.velocity;
                            // Everywhere on the span h'' >= -(2/tau) |dr| |dC| (|dv|^2 >= 0), and
                            // h'' moves from `bend` at most by span sup |h'''|, where
                            // h''' = 6 dv.a + 2 dr.a' and a' = (dC/tau + gamma dCy e_x)/tau
                            // (|dCy| only decays).
                            let jerk = (6.0 * b.velocity * b.speed
                                + 2.0 * reach * (b.speed / tau + shear * dc.y.abs()))
                                / tau;
                            max_num(bend - jerk * span, -rate * reach * b.speed)
                        },
                    }
                },
                t_lo,
                t_hi,
            );
            match root {
                Root::At(t) => Contact::At(t),
                Root::None => Contact::None,
                Root::Undecided(t) => Contact::Recheck(t),
            }
        }
    }
}

/// The first contact within `window` on straight paths (no drag), as [`contact`] finds it, but
/// without a branch: the time found and whether there is one (the time means nothing without
/// it). The operations are those of [`contact`], so the time has the same bits. Whether a pair
/// approaches and whether its paths meet are close to coin flips over a scan, which no branch
/// predictor learns.
#[inline(always)]
pub fn straight_contact_masked(
    shear: f64,
    dr0: &Vec3,
    dc0: &Vec3,
    sigma2: f64,
    window: f64,
) -> (f64, bool) {
    let dv = Vec3::new(dc0.x + shear * dr0.y, dc0.y, dc0.z);
    let b = dr0.dot(&dv);
    let h = dr0.norm_squared() - sigma2;
    let disc = b * b - dv.norm_squared() * h;
    // Overlapping (h <= 0) and approaching is a contact now; then disc >= b^2 > 0.
    let u = h.max(0.0) / (disc.max(0.0).sqrt() - b);
    (u, (b < 0.0) & (disc >= 0.0) & (u <= window))
}

/// The part `[t_lo, t_hi]` of the window in which the pair could touch, from the straight line
/// `dr0 + t dv0` (`None`: never in the window).
///
/// The relative acceleration is exactly `-dC/tau` (the drag law; the shear terms cancel), so
/// `|dr(t) - dr0 - t dv0| <= E = max|dC| window^2 / (2 tau)` on the whole window: contact needs
/// the line within `sigma + E`, which it is only between the two roots of `|dr0 + t dv0| =
/// sigma + E`. Over the short windows of a dense event stream `E` is a small fraction of
/// `sigma`, which rejects most candidate pairs without a single exponential, starts the safe
/// steps close to the root, and ends the search as soon as a near miss has passed instead of
/// stepping on to the end of the window.
#[inline]
fn nearly_ballistic_bound(
    flow: &Flow,
    tau: f64,
    dr0: &Vec3,
    dc0: &Vec3,
    sigma: f64,
    window: f64,
) -> Option<(f64, f64)> {
    let dv0 = Vec3::new(dc0.x + flow.shear * dr0.y, dc0.y, dc0.z);
    let wobble = flow.speed_bound(dc0, window) * window * window / (2.0 * tau);
    let reach = sigma + wobble;
    let c = dr0.norm_squared() - reach * reach;
    let b = dr0.dot(&dv0);
    let a = dv0.norm_squared();
    // The later root leaves the reach for good; with no relative motion the line never does.
    let leave = |disc: f64| {
        if a > 0.0 {
            min_num((disc.sqrt() - b) / a, window)
        } else {
            window
        }
    };
    if c <= 0.0 {
        return Some((0.0, leave(b * b - a * c)));
    }
    if b >= 0.0 {
        return None;
    }
    let disc = b * b - a * c;
    if disc < 0.0 {
        return None;
    }
    let t = c / (disc.sqrt() - b);
    (t <= window).then(|| (t, max_num(leave(disc), t)))
}

/// Whether the segment `r + s v`, `s` in `[0, window]`, comes within `reach` of the origin:
/// whether its point nearest the origin does. Written without a branch, since whether a pair
/// approaches is a coin flip over a scan.
#[inline]
pub fn line_within(r: &Vec3, v: &Vec3, reach: f64, window: f64) -> bool {
    // `max_num` maps the NaN of a pair at rest relative to each other (0 / 0) to the start.
    let s = min_num(max_num(-r.dot(v) / v.norm_squared(), 0.0), window);
    (r + s * v).norm_squared() <= reach * reach
}

/// Whether the segment `r - n lx e_x + s v`, `s` in `[0, window]`, comes within `reach` of the
/// origin for some x-image `n`: [`line_within`] for a pair across the sliding faces, whose
/// x-image is not fixed over the window.
#[inline]
pub fn line_within_any_x_image(r: &Vec3, v: &Vec3, reach: f64, window: f64, lx: f64) -> bool {
    // Only images whose x-separation comes within `reach` somewhere on the segment.
    let end = r.x + window * v.x;
    let lo = ((min_num(r.x, end) - reach) / lx).ceil() as i64;
    let hi = ((max_num(r.x, end) + reach) / lx).floor() as i64;
    (lo..=hi).any(|n| line_within(&Vec3::new(r.x - n as f64 * lx, r.y, r.z), v, reach, window))
}

/// First `s >= 0` with `|r + s v|^2 = sigma2` while approaching (`None` if it never happens).
#[inline]
fn line_contact(r: &Vec3, v: &Vec3, sigma2: f64) -> Option<f64> {
    let b = r.dot(v);
    if b >= 0.0 {
        return None;
    }
    let h = r.norm_squared() - sigma2;
    if h <= 0.0 {
        return Some(0.0);
    }
    let disc = b * b - v.norm_squared() * h;
    if disc < 0.0 {
        return None;
    }
    Some(h / (disc.sqrt() - b))
}

/// First contact over every x-image of a pair across the sliding boundary.
///
/// `dr0` is the separation to the image with x-index 0; images `dr0.x - n lx` for all `n` whose
/// x-separation can come within `sigma` during the window are tried (docs/physics.md §4: across the
/// y faces the image's x position slides with the shear, so no single image serves a whole window).
/// Returns the earliest outcome.
///
/// Only images whose x-separation comes within reach are tried, as in [`contact`]'s own bounds:
/// the path departs from the straight line `dr0 + s dv0` by at most the wobble
/// `max|dC| window^2 / (2 tau)` (nothing without drag), so an image is only worth searching if
/// the line's x-separation, over the window, comes within `sigma` plus the wobble. Over long
/// windows this is a few images where the speed bound alone allows many.
pub fn contact_any_x_image(
    flow: &Flow,
    dr0: &Vec3,
    dc0: &Vec3,
    sigma: f64,
    window: f64,
    lx: f64,
) -> Contact {
    let b = bounds(flow, dr0, dc0, window);
    let reach = sigma + window * b.velocity;
    let (mut lo, mut hi) = (dr0.x - reach, dr0.x + reach);
    let wobble = match flow.drag {
        Drag::None => 0.0,
        Drag::Linear { tau } => flow.speed_bound(dc0, window) * window * window / (2.0 * tau),
    };
    let line_end = dr0.x + window * (dc0.x + flow.shear * dr0.y);
    // Widened by a relative 1e-9 so that rounding here never drops an image that `contact`'s
    // own straight-line test, rounded differently, would keep.
    let line_reach = (sigma + wobble) * (1.0 + 1e-9);
    if line_reach.is_finite() {
        lo = lo.max(dr0.x.min(line_end) - line_reach);
        hi = hi.min(dr0.x.max(line_end) + line_reach);
    }
    let (lo, hi) = ((lo / lx).ceil() as i64, (hi / lx).floor() as i64);
    let mut best = Contact::None;
    let mut end = window;
    for n in lo..=hi {
        let dr = Vec3::new(dr0.x - n as f64 * lx, dr0.y, dr0.z);
        let c = contact(flow, &dr, dc0, sigma, end);
        if let Some(t) = c.time() {
            end = t;
            best = c;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    fn vector(rng: &mut Xoshiro256PlusPlus, scale: f64) -> Vec3 {
        Vec3::new(
            rng.random_range(-scale..scale),
            rng.random_range(-scale..scale),
            rng.random_range(-scale..scale),
        )
    }

    /// The unbranched straight contact is `contact` without drag, to the bit: the same time
    /// where it finds one and no contact where it finds none, over pairs that approach, recede,
    /// overlap, miss and touch after the window, with and without shear.
    #[test]
    fn the_unbranched_straight_contact_is_contact_without_drag() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(17);
        let (sigma, mut found, mut overlapping) = (2.0, 0, 0);
        for k in 0..200_000 {
            let shear = if k % 2 == 0 { 0.0 } else { 1.3 };
            let flow = Flow {
                shear,
                drag: Drag::None,
            };
            let dr = vector(&mut rng, 4.0);
            let dc = vector(&mut rng, 3.0);
            let window = rng.random_range(0.0..2.0);
            let (u, hit) = straight_contact_masked(shear, &dr, &dc, sigma * sigma, window);
            match contact(&flow, &dr, &dc, sigma, window) {
                Contact::At(t) => {
                    assert!(hit, "{dr:?} {dc:?} {window}: contact at {t} missed");
                    assert_eq!(u.to_bits(), t.to_bits(), "{dr:?} {dc:?} {window}");
                    found += 1;
                    overlapping += usize::from(t == 0.0);
                }
                other => assert!(!hit, "{dr:?} {dc:?} {window}: {u} against {other:?}"),
            }
        }
        // Every branch of the closed form was taken.
        assert!(
            found > 10_000 && overlapping > 1_000,
            "{found} {overlapping}"
        );
    }

    /// `line_within` against the nearest point of the segment found by ternary search on the
    /// convex `|r + s v|^2`, which shares no formula with it; pairs at rest relative to each
    /// other included.
    #[test]
    fn the_segment_test_finds_the_nearest_point() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(18);
        let (mut inside, mut outside) = (0, 0);
        for k in 0..20_000 {
            let r = vector(&mut rng, 3.0);
            let v = if k % 100 == 0 {
                Vec3::zeros()
            } else {
                vector(&mut rng, 3.0)
            };
            let (reach, window) = (rng.random_range(0.5..3.0), rng.random_range(0.0..3.0));
            let d2 = |s: f64| (r + s * v).norm_squared();
            let (mut lo, mut hi) = (0.0, window);
            for _ in 0..200 {
                let (a, b) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
                if d2(a) <= d2(b) {
                    hi = b;
                } else {
                    lo = a;
                }
            }
            let nearest = d2(0.5 * (lo + hi)).sqrt();
            let within = line_within(&r, &v, reach, window);
            if nearest < reach * (1.0 - 1e-9) {
                assert!(within, "{r:?} {v:?} {reach} {window}: nearest {nearest}");
                inside += 1;
            } else if nearest > reach * (1.0 + 1e-9) {
                assert!(!within, "{r:?} {v:?} {reach} {window}: nearest {nearest}");
                outside += 1;
            }
        }
        assert!(inside > 2_000 && outside > 2_000, "{inside} {outside}");
    }
}
