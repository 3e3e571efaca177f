//! Cell layers that stream with the mean flow (docs/physics.md §4 "co-moving layers", §11).
//!
//! Owns where the cells of each y-layer are at a given time and which cells of the adjacent
//! layers are neighbours. Layer `j` (one y index, every x and z) moves in x at the gas velocity
//! of its centre, `u_j = gamma y_j`: its cell `b` covers `[-Lx/2 + b wx + s_j(t), +wx)` modulo
//! `Lx`, with `s_j(t) = u_j t mod Lx`. A sphere's x-transits then come from its motion relative to
//! its layer, `C_x + gamma (y - y_j)`, which does not grow with the box, instead of from the mean
//! flow `gamma y`, which does.
//!
//! Adjacent layers slide past each other by `D(t) = gamma wy t / wx` cells, the same for every
//! pair of adjacent layers and for the top layer and the image of the bottom one (the sliding
//! brick's offset `gamma Ly t` is the sum of the layers' steps `gamma wy`). Cell `b` must see
//! every cell of the adjacent rows that comes within `s = sigma / wx` cells of it. While `D`
//! stays in an interval of one cell, that is the cells overlapping an x-range `2 + 2s + 1` cells
//! long, and the interval's placement decides how many: with `s` below a half (with a margin),
//! `D` in `[k - 1/2, k + 1/2]` leaves exactly three, `b - 1 - k ..= b + 1 - k` above and
//! `b - 1 + k ..= b + 1 + k` below, as many as without shear, each at least `1/2 - s` cells from
//! reach; otherwise `D` in `[k, k + 1]` leaves four, `b - 2 - k ..= b + 1 - k` above and
//! `b - 1 + k ..= b + 2 + k` below. When `D` leaves its interval (a *row shift*, every
//! `wx / (|gamma| wy)`) one cell of each upper row enters the neighbourhood and one leaves; the
//! entering cells are scanned then, from the lower side of each pair of layers only, since a pair
//! of cells is one cell's upper neighbour exactly when it is the other's lower one.

use super::{Grid, Neighbourhood, wrap_index};
use crate::physics::boundary::SlidingBrick;

/// The streaming layers of a sheared grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Layers {
    /// Velocity of layer 0 and the step between layers, `gamma wy`.
    u0: f64,
    du: f64,
    lx: f64,
    wx: f64,
    nx: u32,
    /// Time between row shifts.
    period: f64,
    /// `+1` or `-1`: the direction `D` moves in.
    sign: i64,
    /// Cells each adjacent row holds, 3 or 4 (see the module doc).
    len: u32,
    /// Where the shifts fall within a period: `1/2` for rows of three, `0` for rows of four.
    phase: f64,
    /// Row shifts carried out: the `m` with `t_m <= t < t_(m+1)`, the shifts being due at the
    /// times `t_m = (m - phase) period` (`m >= 1`) as rounded.
    done: i64,
}

impl Layers {
    /// The layers of a grid of `n` cells over `bx` (sheared) for spheres of diameter `sigma`
    /// (at most a cell wide), at time `t`.
    pub fn new(bx: &SlidingBrick, n: [usize; 3], sigma: f64, t: f64) -> Self {
        let wy = bx.l.y / n[1] as f64;
        let wx = bx.l.x / n[0] as f64;
        let du = bx.shear * wy;
        // Rows of three leave at least 0.05 cells between the reach and the cells left out, far
        // above the rounding of positions and faces.
        let narrow = sigma / wx <= 0.45;
        let mut layers = Layers {
            u0: bx.shear * (-0.5 * bx.l.y + 0.5 * wy),
            du,
            lx: bx.l.x,
            wx,
            nx: n[0] as u32,
            period: wx / du.abs(),
            sign: if du > 0.0 { 1 } else { -1 },
            len: if narrow { 3 } else { 4 },
            phase: if narrow { 0.5 } else { 0.0 },
            done: 0,
        };
        // Every shift due by `t` counts as done, as in a run that stands at `t` between events:
        // the engine serves a shift before any particle event at or after its time, so a state
        // at `t` has carried out exactly these, and a state restored at `t` continues exactly.
        let mut m = (t / layers.period).floor().max(0.0) as i64;
        while layers.due(m + 1) <= t {
            m += 1;
        }
        while m > 0 && layers.due(m) > t {
            m -= 1;
        }
        layers.done = m;
        layers
    }

    /// The time shift `m` is due at, as rounded (the one formula for running and restoring).
    fn due(&self, m: i64) -> f64 {
        (m as f64 - self.phase) * self.period
    }

    /// The current `k`: `D(t)` is in `[k - phase, k + 1 - phase]` (`D` starts at 0 and moves
    /// with the shear; with rows of four it starts at the interval's upper end when falling).
    pub fn shift(&self) -> i64 {
        if self.sign > 0 {
            self.done
        } else if self.len == 3 {
            -self.done
        } else {
            -1 - self.done
        }
    }

    /// Time of the next row shift.
    pub fn next_shift(&self) -> f64 {
        self.due(self.done + 1)
    }

    /// Carry out the row shift due at [`Layers::next_shift`].
    pub fn advance(&mut self) {
        self.done += 1;
    }

    /// The `k` after the next row shift.
    pub fn following(&self) -> i64 {
        self.shift() + self.sign
    }

    /// x velocity of layer `j`.
    #[inline]
    pub fn velocity(&self, j: usize) -> f64 {
        self.u0 + j as f64 * self.du
    }

    /// Where cell 0 of layer `j` starts at time `t`, from `-Lx/2`, in `[0, Lx)`.
    #[inline]
    fn offset(&self, j: usize, t: f64) -> f64 {
        // Not `rem_euclid`, whose exact `fmod` costs tens of instructions: the result need only
        // be the same wherever it is used, in `[0, Lx)` up to rounding, since both users reduce
        // further (to a cell index, to the period nearest a position).
        let v = self.velocity(j) * t;
        let r = v - floor(v / self.lx) as f64 * self.lx;
        if r < 0.0 { r + self.lx } else { r }
    }

    /// The x index of the cell of layer `j` that holds `x` at time `t`.
    #[inline]
    pub fn locate(&self, j: usize, x: f64, t: f64) -> usize {
        let from = x + 0.5 * self.lx - self.offset(j, t);
        floor(from / self.wx).rem_euclid(i64::from(self.nx)) as usize
    }

    /// The lower x face at time `t` of cell `b` of layer `j`, in the period nearest `x` (for a
    /// particle at `x` in that cell, within rounding of the face).
    #[inline]
    pub fn lower_face(&self, j: usize, b: usize, x: f64, t: f64) -> f64 {
        let face = -0.5 * self.lx + self.offset(j, t) + b as f64 * self.wx;
        let d = x - face - 0.5 * self.wx;
        face + floor(d / self.lx + 0.5) as f64 * self.lx
    }

    /// Box length in x, the period of the rows.
    #[inline]
    pub fn period_length(&self) -> f64 {
        self.lx
    }

    /// Cell width in x.
    #[inline]
    pub fn width(&self) -> f64 {
        self.wx
    }

    /// The x-intervals `(first, len)` that cell `b` sees in the rows one layer below, level
    /// with and one layer above it (in that order), at shift count `k`; the whole row where an
    /// interval would wrap onto itself.
    #[inline]
    pub fn intervals(&self, b: usize, k: i64) -> [(u32, u32); 3] {
        let (nx, len) = (self.nx, self.len);
        let (b, km) = (b as u32, k.rem_euclid(i64::from(nx)) as u32);
        // Each first index below is in `0..3 nx`, so two conditional steps bring it into range.
        let interval = |lo: u32, len: u32| {
            if len >= nx {
                (0, nx)
            } else {
                (wrap_once(wrap_once(lo, nx), nx), len)
            }
        };
        [
            interval(b + nx - 1 + km, len),
            interval(b + nx - 1, 3),
            interval(b + 2 * nx + 2 - len - km, len),
        ]
    }

    /// Cells per row.
    #[inline]
    pub fn cells(&self) -> u32 {
        self.nx
    }
}

/// `q.floor() as i64` for `|q| < 2^53`, without the library call that `floor` is on the
/// baseline x86-64 target.
#[inline]
fn floor(q: f64) -> i64 {
    let t = q as i64;
    if t as f64 > q { t - 1 } else { t }
}

/// `i < 2 nx` brought into `0..nx`.
#[inline]
pub(super) fn wrap_once(i: u32, nx: u32) -> u32 {
    if i >= nx { i - nx } else { i }
}

/// The rows one neighbourhood sees along y or z: index and image of offsets -1, 0 and +1.
type Lines = [(usize, i32); 3];

/// Cells of a neighbourhood, or of what one gains, by row: the z-rows at offsets
/// `z0 - 1 .. z0 - 1 + zrows` from the cell's, and a sink taking the x-intervals `(lo, len)`
/// (cyclic), each with the `dy` of the layer at offset `dy - 1` it is in. The sink is a
/// closure, inlined into each user: no list in between.
pub(super) struct ZRows {
    pub(super) z0: usize,
    pub(super) zrows: usize,
}

/// A list of `(dy, interval)` for the users that keep one.
#[derive(Debug, Clone, Copy, Default)]
struct Items {
    len: usize,
    items: [(usize, (u32, u32)); 5],
}

impl Items {
    fn add(&mut self, dy: usize, interval: (u32, u32)) {
        self.items[self.len] = (dy, interval);
        self.len += 1;
    }
}

/// Cells `lo..lo + len` of a row of `nx` (cyclic) that are not among `old`'s, as at most two
/// runs `(first, len)` (cyclic), each `len` 0 if absent.
#[inline]
fn difference((lo, len): (u32, u32), (olo, olen): (u32, u32), nx: u32) -> [(u32, u32); 2] {
    // Position of the new interval's start from the old one's, in `0..nx`.
    let o = wrap_once(lo + nx - olo, nx);
    if len + olen <= nx && len <= olen + 1 {
        // Neither interval can reach round the row onto the other, and the new one cannot
        // stick out of the old one at both ends: one run, from the first cell past the old
        // interval to the new one's end (or the row's end past which the old one starts).
        let from = o.max(olen);
        let to = if o < olen { o + len } else { (o + len).min(nx) };
        return [(wrap_once(olo + from, nx), to.saturating_sub(from)), (0, 0)];
    }
    let mut runs = [(0, 0); 2];
    let mut n = 0;
    for m in 0..len {
        let i = wrap_once(lo + m, nx);
        if wrap_once(i + nx - olo, nx) < olen {
            continue;
        }
        match runs[..n].last_mut() {
            Some(last) if wrap_once(last.0 + last.1, nx) == i => last.1 += 1,
            _ => {
                // An arc less another arc is at most two arcs.
                debug_assert!(n < 2, "{lo} {len} {olo} {olen} {nx}");
                runs[n] = (i, 1);
                n += 1;
            }
        }
    }
    runs
}

impl Layers {
    /// The rows of the whole neighbourhood of a cell of x index `b`, into `add`.
    #[inline(always)]
    pub(super) fn full(&self, b: usize, mut add: impl FnMut(usize, (u32, u32))) -> ZRows {
        for (dy, interval) in self.intervals(b, self.shift()).into_iter().enumerate() {
            add(dy, interval);
        }
        ZRows { z0: 0, zrows: 3 }
    }

    /// The rows of what a particle gains that has just moved from a cell of x index `from` to
    /// one of x index `to` across face `(axis, dir)` of the first, at the current shift count,
    /// into `add`. Across an x face every row gains its far cell; across a z face the three
    /// rows of the new z-row are new; across a y face (inside the box: through a box face a
    /// particle is fully predicted) the layer beyond is new, and the layers at offsets `-dir`
    /// and 0 of the new cell, those at 0 and `+dir` of the old one, gain their intervals'
    /// difference.
    #[inline(always)]
    pub(super) fn gained(
        &self,
        (from, to): (usize, usize),
        (axis, dir): (u8, i8),
        mut add: impl FnMut(usize, (u32, u32)),
    ) -> ZRows {
        let (k, nx) = (self.shift(), self.nx);
        let after = self.intervals(to, k);
        match axis {
            0 => {
                for (dy, (lo, len)) in after.into_iter().enumerate() {
                    if len < nx {
                        let far = if dir > 0 { lo + len - 1 } else { lo };
                        add(dy, (wrap_once(far, nx), 1));
                    }
                }
                ZRows { z0: 0, zrows: 3 }
            }
            2 => {
                for (dy, interval) in after.into_iter().enumerate() {
                    add(dy, interval);
                }
                ZRows {
                    z0: if dir > 0 { 2 } else { 0 },
                    zrows: 1,
                }
            }
            _ => {
                let before = self.intervals(from, k);
                let (old, same, beyond) = if dir > 0 { (2, 0, 2) } else { (0, 2, 0) };
                add(beyond, after[beyond]);
                for (dy, runs) in [
                    (same, difference(after[same], before[1], nx)),
                    (1, difference(after[1], before[old], nx)),
                ] {
                    for run in runs.into_iter().filter(|r| r.1 > 0) {
                        add(dy, run);
                    }
                }
                ZRows { z0: 0, zrows: 3 }
            }
        }
    }

    /// The rows a cell of x index `b` gains at the next row shift, into `add`: one cell in
    /// each upper row (see the module doc); the lower rows' are the same pairs seen from the
    /// other layer.
    #[inline(always)]
    pub(super) fn shift_gained(&self, b: usize, mut add: impl FnMut(usize, (u32, u32))) -> ZRows {
        let (lo, len) = self.intervals(b, self.following())[2];
        if len < self.nx {
            // `k` rising moves the upper rows' interval down by a cell, falling moves it up.
            let new = if self.sign > 0 { lo } else { lo + len - 1 };
            add(2, (wrap_once(new, self.nx), 1));
        }
        ZRows { z0: 0, zrows: 3 }
    }
}

impl Grid {
    /// The y and z rows around cell coordinates `(j, z)`.
    #[inline]
    fn lines(&self, j: usize, z: usize) -> (Lines, Lines) {
        let around = |i: usize, n: usize| {
            let (i, n) = (i as i64, n as i64);
            [wrap_index(i - 1, n), (i as usize, 0), wrap_index(i + 1, n)]
        };
        (around(j, self.n[1]), around(z, self.n[2]))
    }

    /// The cells of `items` in the z-rows `z` of around cell `c`, as runs into `out` (its
    /// previous content dropped).
    fn emit(&self, c: usize, (z, items): (ZRows, Items), out: &mut Neighbourhood) {
        let [_, j, zc] = self.coords(c);
        let (ys, zs) = self.lines(j, zc);
        let nx = self.n[0] as u32;
        out.clear();
        for &(jz, nz) in &zs[z.z0..z.z0 + z.zrows] {
            for &(dy, (lo, len)) in &items.items[..items.len] {
                let (jy, ny) = ys[dy];
                let base = ((jz * self.n[1] + jy) * self.n[0]) as u32;
                out.push_row(base, [0, ny, nz], lo, len, nx);
            }
        }
    }

    fn streaming(&self) -> &Layers {
        self.layers
            .as_ref()
            .expect("streaming neighbourhoods are for sheared grids")
    }

    /// The neighbourhood of cell `c` under shear, as for [`Grid::neighbours`].
    pub(super) fn collect_layers(&self, layers: &Layers, c: usize, out: &mut Neighbourhood) {
        let b = self.coords(c)[0];
        let mut items = Items::default();
        let z = layers.full(b, |dy, iv| items.add(dy, iv));
        self.emit(c, (z, items), out);
    }

    /// Under shear, the neighbours that cell `to` has and cell `from` had not, both at the
    /// current shift count: what a particle that has just moved from `from` to `to` across
    /// face `(axis, dir)` of `from` must scan (the streaming layers' `gained`, for the rows).
    pub fn gained(&self, from: usize, to: usize, axis: u8, dir: i8, out: &mut Neighbourhood) {
        let (b0, b1) = (self.coords(from)[0], self.coords(to)[0]);
        let layers = self.streaming();
        let mut items = Items::default();
        let z = layers.gained((b0, b1), (axis, dir), |dy, iv| items.add(dy, iv));
        self.emit(to, (z, items), out);
    }

    /// Under shear, the neighbours that cell `c` gains at the next row shift.
    pub fn shift_gained(&self, c: usize, out: &mut Neighbourhood) {
        let b = self.coords(c)[0];
        let layers = self.streaming();
        let mut items = Items::default();
        let z = layers.shift_gained(b, |dy, iv| items.add(dy, iv));
        self.emit(c, (z, items), out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adjacent_rows_hold_every_cell_within_reach_for_every_offset() {
        let bx = SlidingBrick::cube(10.0, 1.0);
        // Cells one unit wide: spheres of 0.45 take rows of three, of 1 rows of four.
        for (sigma, len) in [(0.45, 3), (0.46, 4), (1.0, 4)] {
            let layers = Layers::new(&bx, [10, 10, 10], sigma, 0.0);
            assert_eq!(layers.len, len);
            let nx = layers.cells();
            for k in -3i64..=3 {
                for step in 0..=20 {
                    let d = k as f64 - layers.phase + f64::from(step) / 20.0;
                    // A point of cell 5 and another within reach, in the rows above (offset d
                    // cells) and below (offset -d), in units of cells.
                    for (dy, offset) in [(1i64, d), (-1, -d)] {
                        let (lo, len) = layers.intervals(5, k)[(dy + 1) as usize];
                        let holds = |i: u32| (i + nx - lo) % nx < len;
                        for i in 0..=10 {
                            for j in -10..=10 {
                                let xp = 5.0 + f64::from(i) / 10.0 * 0.999;
                                let xq = xp + f64::from(j) / 10.0 * sigma;
                                let b = (xq - offset).floor() as i64;
                                let b = b.rem_euclid(i64::from(nx)) as u32;
                                assert!(
                                    holds(b),
                                    "sigma {sigma} k {k} d {d} dy {dy}: {xp} {xq} in {b}"
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn shifts_fall_on_whole_periods_and_a_restart_counts_them_alike() {
        let bx = SlidingBrick::cube(10.0, -0.5);
        let mut layers = Layers::new(&bx, [10, 10, 10], 1.0, 0.0);
        // gamma wy / wx = -0.5: a shift every 2 time units, D falling from 0.
        assert_eq!((layers.shift(), layers.next_shift()), (-1, 2.0));
        layers.advance();
        assert_eq!((layers.shift(), layers.next_shift()), (-2, 4.0));
        assert_eq!(Layers::new(&bx, [10, 10, 10], 1.0, 2.0), layers);
        assert_eq!(Layers::new(&bx, [10, 10, 10], 1.0, 3.9), layers);
        // Rows of three shift half a period earlier, when D is half-way between integers.
        let mut layers = Layers::new(&bx, [10, 10, 10], 0.4, 0.0);
        assert_eq!((layers.shift(), layers.next_shift()), (0, 1.0));
        layers.advance();
        assert_eq!((layers.shift(), layers.next_shift()), (-1, 3.0));
        assert_eq!(Layers::new(&bx, [10, 10, 10], 0.4, 1.0), layers);
        assert_eq!(Layers::new(&bx, [10, 10, 10], 0.4, 2.9), layers);
    }
}
