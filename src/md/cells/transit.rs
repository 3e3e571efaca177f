//! Cell-transit times of drag-relaxed paths (docs/physics.md §3 "cell transits").
//!
//! Owns when a particle next leaves its cell, and through which face. In y and z the crossing of
//! a face is closed form, `t = -tau ln(1 - d/(tau C))`, and absent when the stopping distance
//! `tau |C|` falls short; in x the motion is not monotone when drag and shear act together
//! (`x'' = -C_x/tau`), so the first crossing is found by the safe-step root finder. Without drag
//! or shear every crossing is a ratio, and the first of the three is taken without a branch on
//! which it is. Contract: no face is crossed before the time returned.

use std::hint::select_unpredictable;

use super::Grid;
use crate::md::root::{Root, Sample, first_root};
use crate::physics::trajectory::{Drag, Flow};
use crate::{Vec3, max_num, min_num};

/// Where a particle leaves its cell next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transit {
    /// Absolute time of the crossing.
    pub time: f64,
    /// Axis crossed (0 = x, 1 = y, 2 = z).
    pub axis: u8,
    /// Direction: +1 through the upper face, -1 through the lower.
    pub dir: i8,
}

/// Outcome of a transit search within a window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Exit {
    /// The particle leaves its cell.
    Transit(Transit),
    /// No exit before this time (window end, or a search left undecided).
    NotBefore(f64),
}

impl Grid {
    /// The cell on the far side of the box entered from cell `c`, on its box face
    /// `(axis, dir)`: the periodic neighbour across that face (through a sliding face, the one
    /// a box without shear would have).
    pub fn across_box_face(&self, c: usize, axis: u8, dir: i8) -> usize {
        let mut k = self.coords(c);
        let a = axis as usize;
        k[a] = if dir > 0 { 0 } else { self.n[a] - 1 };
        self.flat(k)
    }

    /// First exit from cell `c` of a particle at `(r0, c0)` at time `t0`, searched over
    /// `[t_from, t_end]` (`t_from >= t0`), the particle being in cell `c` at `t_from`. Under
    /// shear its x faces stream with its layer, and the period of the box they are taken in is
    /// the one the particle is in at `t_from`.
    #[inline]
    pub fn exit(
        &self,
        flow: &Flow,
        c: usize,
        (r0, c0, t0): (&Vec3, &Vec3, f64),
        t_from: f64,
        t_end: f64,
    ) -> Exit {
        if self.layers().is_some() {
            return self.exit_streaming(flow, c, (r0, c0, t0), t_from, t_end);
        }
        if let Some(exit) = self.free_exit(flow, c, (r0, c0, t0), t_from, t_end) {
            return exit;
        }
        let (lo, hi) = self.faces(c);
        let best = yz_exit(flow, (lo, hi), (r0, c0, t0), t_from, t_end);
        x_exit_after(flow, (r0, c0, t0), (lo.x, hi.x, 0.0), t_from, best)
    }

    /// [`Grid::exit`] of free flight (neither drag nor shear, so a grid without streaming
    /// layers); `None` for any other flow.
    #[inline(always)]
    pub fn free_exit(
        &self,
        flow: &Flow,
        c: usize,
        state: (&Vec3, &Vec3, f64),
        t_from: f64,
        t_end: f64,
    ) -> Option<Exit> {
        (flow.drag == Drag::None && flow.shear == 0.0)
            .then(|| straight_exit(self.faces(c), state, t_from, t_end))
    }

    /// [`Grid::exit`] under shear: the x faces are placed in the period of the position at
    /// `t_from` (in the frame of `r0.x`), with no stored state brought forward.
    #[inline(never)]
    fn exit_streaming(
        &self,
        flow: &Flow,
        c: usize,
        (r0, c0, t0): (&Vec3, &Vec3, f64),
        t_from: f64,
        t_end: f64,
    ) -> Exit {
        let layers = self
            .layers()
            .expect("streaming faces are for sheared grids");
        let (lo, hi) = self.faces(c);
        let best = yz_exit(flow, (lo, hi), (r0, c0, t0), t_from, t_end);
        if layers.cells() == 1 {
            // A row of one cell spans the period: no x face is ever crossed, and a particle on
            // one would find its own cell's other image, entered again at once, without end.
            return best;
        }
        // The period needs the position only to well within `Lx / 2 - wx`: the straight line
        // departs from the path by at most `max |C| dt^2 / (2 tau)` (the lab acceleration is
        // `-C / tau`), and costs no flight when that is under `Lx / 4 - wx`.
        let dt = t_from - t0;
        let line = r0.x + dt * (c0.x + flow.shear * r0.y);
        let near = match flow.drag {
            Drag::None => true,
            Drag::Linear { tau } => {
                let wobble = flow.speed_bound(c0, dt) * dt * dt / (2.0 * tau);
                wobble < 0.25 * layers.period_length() - layers.width()
            }
        };
        let x_from = if near {
            line
        } else {
            flow.advance(r0, c0, dt).0.x
        };
        let [b, j, _] = self.coords(c);
        let u = layers.velocity(j);
        let xlo = layers.lower_face(j, b, x_from, t_from) - u * (t_from - t0);
        let faces = (xlo, xlo + layers.width(), u);
        x_exit_after(flow, (r0, c0, t0), faces, t_from, best)
    }
}

/// The first exit through the y and z faces `(lo, hi)` over `[t_from, t_end]` (y and z
/// motion is monotone, and faces there do not move).
#[inline(always)]
fn yz_exit(
    flow: &Flow,
    (lo, hi): (Vec3, Vec3),
    (r0, c0, t0): (&Vec3, &Vec3, f64),
    t_from: f64,
    t_end: f64,
) -> Exit {
    let mut best = Exit::NotBefore(t_end);
    for axis in [1u8, 2] {
        let a = axis as usize;
        let v = c0[a];
        if v == 0.0 {
            continue;
        }
        let (face, dir) = if v > 0.0 { (hi[a], 1) } else { (lo[a], -1) };
        if let Some(dt) = monotone_crossing(flow.drag, face - r0[a], v) {
            keep_earlier(&mut best, max_num(t0 + dt, t_from), axis, dir);
        }
    }
    best
}

/// [`yz_exit`] and then [`x_exit_after`] on straight paths between fixed faces, the same
/// outcome to the bit (the earliest crossing over `[t_from, t_end]`, ties to y, then z, then x),
/// with the face crossed first found by minima and selects instead of branches: which one it is
/// is as random as the direction of flight, and each branch on it missed about one time in two.
/// Needs `t_from <= t_end`, under which [`x_exit`]'s own window check is implied.
#[inline(always)]
fn straight_exit(
    (lo, hi): (Vec3, Vec3),
    (r0, c0, t0): (&Vec3, &Vec3, f64),
    t_from: f64,
    t_end: f64,
) -> Exit {
    debug_assert!(t_from <= t_end);
    // NaN where the velocity along the axis is zero, so that the minimum passes over it. One
    // clamp for all three axes: `x_exit`'s `max(0.0)` differs from it only at `-0.0`, which
    // `t0 +` turns into the same sum.
    let crossing = |i: usize| {
        let v = c0[i];
        let face = if v > 0.0 { hi[i] } else { lo[i] };
        let ratio = (face - r0[i]) / v;
        let at = max_num(t0 + if ratio <= 0.0 { 0.0 } else { ratio }, t_from);
        if v != 0.0 { at } else { f64::NAN }
    };
    let (ty, tz, tx) = (crossing(1), crossing(2), crossing(0));
    let time = ty.min(tz).min(tx);
    if time <= t_end {
        // The direction by the same selects as the axis, not by a load of the velocity the
        // axis picks, which would wait on them.
        let sign = |i: usize| select_unpredictable(c0[i] > 0.0, 1, -1);
        let (y, z) = (ty == time, tz == time);
        let axis = select_unpredictable(y, 1, select_unpredictable(z, 2, 0));
        let dir = select_unpredictable(y, sign(1), select_unpredictable(z, sign(2), sign(0)));
        Exit::Transit(Transit { time, axis, dir })
    } else {
        Exit::NotBefore(t_end)
    }
}

/// `best` improved by the first crossing of the x faces `(lo, hi)` moving at `u` (see
/// [`x_exit`]).
#[inline(always)]
fn x_exit_after(
    flow: &Flow,
    state: (&Vec3, &Vec3, f64),
    faces: (f64, f64, f64),
    t_from: f64,
    mut best: Exit,
) -> Exit {
    match x_exit(flow, state, faces, t_from, best.time()) {
        Exit::Transit(t) => keep_earlier(&mut best, max_num(t.time, t_from), 0, t.dir),
        Exit::NotBefore(t) => {
            if t < best.time() {
                best = Exit::NotBefore(t);
            }
        }
    }
    best
}

impl Exit {
    /// The time this outcome asks to be woken at.
    #[inline]
    pub fn time(&self) -> f64 {
        match *self {
            Exit::Transit(t) => t.time,
            Exit::NotBefore(t) => t,
        }
    }
}

#[inline]
fn keep_earlier(best: &mut Exit, time: f64, axis: u8, dir: i8) {
    let earlier = match *best {
        Exit::Transit(t) => time < t.time,
        Exit::NotBefore(t) => time <= t,
    };
    if earlier {
        *best = Exit::Transit(Transit { time, axis, dir });
    }
}

/// Time for a monotone coordinate with peculiar velocity `v` (no shear advection) to travel
/// `d` (same sign as `v`, or slightly opposite by rounding), if it ever does.
#[inline]
fn monotone_crossing(drag: Drag, d: f64, v: f64) -> Option<f64> {
    let ratio = d / v;
    if ratio <= 0.0 {
        return Some(0.0);
    }
    match drag {
        Drag::None => Some(ratio),
        Drag::Linear { tau } => {
            let q = ratio / tau;
            (q < 1.0).then(|| tau * neg_ln_1m(q))
        }
    }
}

/// `-ln(1 - q)` for `0 < q < 1`. Below `1/16`, where most transits fall (a cell is a small part
/// of the stopping distance `tau |C|`), by the series `q + q^2/2 + ... + q^13/13`, whose rest is
/// below `2^-55` of the sum, inline and at about half the cost of the library call.
#[inline]
fn neg_ln_1m(q: f64) -> f64 {
    if q >= 0.0625 {
        return -(-q).ln_1p();
    }
    let mut sum = 1.0 / 13.0;
    for k in (1..13).rev() {
        sum = 1.0 / f64::from(k) + q * sum;
    }
    q * sum
}

/// First crossing of `x = lo + u (t - t0)` or `x = hi + u (t - t0)` over `[t_from, t_end]`:
/// faces at `lo` and `hi` at `t0` that move at `u` (a streaming layer's; 0 for fixed cells).
/// Inlined into both kinds of [`Grid::exit`], as it was into the one.
#[inline(always)]
fn x_exit(
    flow: &Flow,
    (r0, c0, t0): (&Vec3, &Vec3, f64),
    (lo, hi, u): (f64, f64, f64),
    t_from: f64,
    t_end: f64,
) -> Exit {
    // Velocity relative to the faces.
    let vx = c0.x + flow.shear * r0.y - u;
    let tau = match flow.drag {
        Drag::None => {
            // Straight line: constant lab velocity.
            return if vx > 0.0 {
                transit_or(t0 + ((hi - r0.x) / vx).max(0.0), 1, t_end)
            } else if vx < 0.0 {
                transit_or(t0 + ((lo - r0.x) / vx).max(0.0), -1, t_end)
            } else {
                Exit::NotBefore(t_end)
            };
        }
        Drag::Linear { tau } => tau,
    };
    if flow.shear == 0.0 {
        let (face, dir) = if c0.x > 0.0 { (hi, 1) } else { (lo, -1) };
        return match (c0.x != 0.0)
            .then(|| monotone_crossing(flow.drag, face - r0.x, c0.x))
            .flatten()
        {
            Some(dt) => transit_or(t0 + dt, dir, t_end),
            None => Exit::NotBefore(t_end),
        };
    }
    // x'' = -C_x / tau; |C_x| is bounded on the rest of the window by the §3 bound.
    let accel = flow.speed_bound(c0, t_end - t0) / tau;
    let span = t_end - t0;
    let mut earliest = Exit::NotBefore(t_end);
    let (shear, cap) = (flow.shear.abs(), tau * std::f64::consts::E.recip());
    for (dir, sign, face) in [(1i8, 1.0, hi), (-1i8, -1.0, lo)] {
        // The gap to a face, `sign (face - x)`, is at least the concave `g0 - sign vx s -
        // accel s^2 / 2` on the window, so it cannot close if that stays positive at both ends:
        // the face behind a particle needs no search unless it can turn round in time.
        let gap = sign * (face - r0.x);
        if gap - sign * vx * span - 0.5 * accel * span * span > 0.0 {
            continue;
        }
        let end = earliest.time();
        let root = first_root(
            |t| {
                let s = t - t0;
                let k = flow.coefficients(s);
                let r = k.position(r0, c0);
                let c = k.velocity(c0);
                Sample {
                    value: sign * (face + u * s - r.x),
                    slope: -sign * (c.x + flow.shear * r.y - u),
                    curvature_floor: move |span: f64| {
                        // The gap's curvature is sign C_x / tau. On the span |C_x| stays below
                        // |C_x| + |gamma| min(span, tau/e) |C_y| (as in `Flow::speed_bound`), and
                        // its rate of change, (C_x / tau + gamma C_y) / tau, below that over tau
                        // plus |gamma C_y|, over tau (|C_y| only decays).
                        let swing = shear * min_num(span, cap) * c.y.abs();
                        let cx = c.x.abs() + swing;
                        let jerk = (cx / tau + shear * c.y.abs()) / tau;
                        max_num(sign * c.x / tau - jerk * span, -cx / tau)
                    },
                }
            },
            t_from,
            end,
        );
        match root {
            Root::At(t) => {
                earliest = Exit::Transit(Transit {
                    time: t,
                    axis: 0,
                    dir,
                })
            }
            Root::Undecided(t) => earliest = Exit::NotBefore(t),
            Root::None => {}
        }
    }
    earliest
}

#[inline]
fn transit_or(time: f64, dir: i8, t_end: f64) -> Exit {
    if time <= t_end {
        Exit::Transit(Transit { time, axis: 0, dir })
    } else {
        Exit::NotBefore(t_end)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// The outcome as bits, so that the comparison tells `-0.0` from `0.0`.
    fn bits(e: Exit) -> (bool, u64, u8, i8) {
        match e {
            Exit::Transit(t) => (true, t.time.to_bits(), t.axis, t.dir),
            Exit::NotBefore(t) => (false, t.to_bits(), 3, 0),
        }
    }

    /// Straight flights from anywhere in a cell, faces included, with velocities that are now
    /// and then zero along an axis or the same along all three (so that crossings tie), stored
    /// before the search starts, and windows that end before, at or after the crossing: the
    /// branch-free exit gives what the general one does, to the bit.
    #[test]
    fn the_straight_exit_is_the_general_one_to_the_bit() {
        let flow = Flow {
            shear: 0.0,
            drag: Drag::None,
        };
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        let (lo, hi) = (Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 1.0, 1.0));
        let mut seen = [0usize; 4];
        for _ in 0..200_000 {
            let mut r0 = Vec3::zeros();
            let mut c0 = Vec3::zeros();
            let speed = [0.5, 1.0, -1.0][rng.random_range(0..3)];
            for a in 0..3 {
                r0[a] = match rng.random_range(0..4) {
                    0 => lo[a],
                    1 => hi[a],
                    2 => 0.5,
                    _ => rng.random_range(lo[a]..hi[a]),
                };
                c0[a] = match rng.random_range(0..5) {
                    0 => 0.0,
                    1 => -0.0,
                    2 => speed,
                    3 => -speed,
                    _ => rng.random_range(-2.0..2.0),
                };
            }
            let t0 = [0.0, 0.25, 1.5][rng.random_range(0..3)];
            let t_from = t0 + [0.0, 0.125, rng.random_range(0.0..1.0)][rng.random_range(0..3)];
            let t_end = match rng.random_range(0..4) {
                0 => t_from,
                1 => f64::INFINITY,
                2 => t_from + 0.5,
                _ => t_from + rng.random_range(0.0..2.0),
            };
            let state = (&r0, &c0, t0);
            let best = yz_exit(&flow, (lo, hi), state, t_from, t_end);
            let general = x_exit_after(&flow, state, (lo.x, hi.x, 0.0), t_from, best);
            let straight = straight_exit((lo, hi), state, t_from, t_end);
            assert_eq!(
                bits(straight),
                bits(general),
                "{r0:?} {c0:?} {t0} {t_from} {t_end}"
            );
            let (transit, _, axis, _) = bits(general);
            seen[if transit { axis as usize } else { 3 }] += 1;
        }
        assert!(seen.iter().all(|&n| n > 10_000), "outcomes {seen:?}");
    }

    #[test]
    fn log_series_matches_the_library_to_rounding() {
        // Across the series' range, at its edge and past it.
        for i in 1..=2000 {
            let q = 0.07 * f64::from(i) / 2000.0;
            let want = -(-q).ln_1p();
            let got = neg_ln_1m(q);
            assert!(
                (got - want).abs() <= 4.0 * f64::EPSILON * want,
                "{q}: {got} {want}"
            );
        }
    }
}
