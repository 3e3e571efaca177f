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
//! brick's offset `gamma Ly t` is the sum of the layers' steps `gamma wy`). While `D` lies in
//! `[k, k + 1]`, cell `b` of layer `j` reaches, within one cell width, only cells `b - 2 - k ..=
//! b + 1 - k` of layer `j + 1` and `b - 1 + k ..= b + 2 + k` of layer `j - 1`: four cells, complete
//! for every `D` in the interval. When `D` crosses an integer (a *row shift*, every
//! `wx / (|gamma| wy)`) one cell of each upper row enters the neighbourhood and one leaves; the
//! entering cells are scanned then, from the lower side of each pair of layers only, since a pair
//! of cells is one cell's upper neighbour exactly when it is the other's lower one.

use super::{Grid, Neighbourhood, wrap_index};
use crate::physics::boundary::SlidingBrick;

/// The x-row of cells seen by one neighbourhood in one `(y, z)` row: `len` consecutive cells
/// (cyclic in x) from `lo`, through the y and z image `(ny, nz)`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Row {
    /// Flat index of the row's first cell (x = 0).
    pub base: u32,
    /// First cell's x index, in `0..nx`.
    pub lo: u32,
    /// Cells taken, at most `nx`.
    pub len: u32,
    /// Image through which the row is seen.
    pub ny: i32,
    /// Image through which the row is seen.
    pub nz: i32,
}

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
    /// Row shifts carried out: the `m` with `m period <= t < (m + 1) period`, the shifts being
    /// due at the times `m period` (`m >= 1`) as rounded.
    done: i64,
}

impl Layers {
    /// The layers of a grid of `n` cells over `bx` (sheared), at time `t`.
    pub fn new(bx: &SlidingBrick, n: [usize; 3], t: f64) -> Self {
        let wy = bx.l.y / n[1] as f64;
        let wx = bx.l.x / n[0] as f64;
        let du = bx.shear * wy;
        let mut layers = Layers {
            u0: bx.shear * (-0.5 * bx.l.y + 0.5 * wy),
            du,
            lx: bx.l.x,
            wx,
            nx: n[0] as u32,
            period: wx / du.abs(),
            sign: if du > 0.0 { 1 } else { -1 },
            done: 0,
        };
        // Every shift due by `t` counts as done, as in a run that stood at `t` after processing
        // every event up to it (the calendar serves the shift after any particle event at the
        // same time): so a state restored at `t` continues exactly.
        let mut m = (t / layers.period).floor().max(0.0) as i64;
        while (m + 1) as f64 * layers.period <= t {
            m += 1;
        }
        while m > 0 && m as f64 * layers.period > t {
            m -= 1;
        }
        layers.done = m;
        layers
    }

    /// The current `k`: `D(t)` is in `[k, k + 1]` (`D` starts at 0 and moves with the shear).
    pub fn shift(&self) -> i64 {
        if self.sign > 0 {
            self.done
        } else {
            -1 - self.done
        }
    }

    /// Time of the next row shift.
    pub fn next_shift(&self) -> f64 {
        (self.done + 1) as f64 * self.period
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
        (self.velocity(j) * t).rem_euclid(self.lx)
    }

    /// The x index of the cell of layer `j` that holds `x` at time `t`.
    #[inline]
    pub fn locate(&self, j: usize, x: f64, t: f64) -> usize {
        let from = x + 0.5 * self.lx - self.offset(j, t);
        let b = (from / self.wx).floor() as i64;
        b.rem_euclid(i64::from(self.nx)) as usize
    }

    /// The lower x face at time `t` of cell `b` of layer `j`, in the period nearest `x` (for a
    /// particle at `x` in that cell, within rounding of the face).
    #[inline]
    pub fn lower_face(&self, j: usize, b: usize, x: f64, t: f64) -> f64 {
        let face = -0.5 * self.lx + self.offset(j, t) + b as f64 * self.wx;
        let d = x - face - 0.5 * self.wx;
        face + (d / self.lx).round() * self.lx
    }

    /// Cell width in x.
    #[inline]
    pub fn width(&self) -> f64 {
        self.wx
    }

    /// The x-interval `(first, len)` that cell `b` sees in the row `dy` layers above it, at
    /// shift count `k`; the whole row when the interval would wrap onto itself.
    #[inline]
    pub fn interval(&self, b: usize, dy: i64, k: i64) -> (u32, u32) {
        let (lo, len) = match dy {
            0 => (b as i64 - 1, 3),
            1 => (b as i64 - 2 - k, 4),
            _ => (b as i64 - 1 + k, 4),
        };
        if len >= self.nx {
            (0, self.nx)
        } else {
            (lo.rem_euclid(i64::from(self.nx)) as u32, len)
        }
    }

    /// Cells per row.
    #[inline]
    pub fn cells(&self) -> u32 {
        self.nx
    }
}

impl Row {
    /// Whether x index `i` is among this row's cells, in a row of `nx`.
    #[inline]
    pub fn holds(&self, i: u32, nx: u32) -> bool {
        (i + nx - self.lo) % nx < self.len
    }

    /// Whether `other` is the same row seen through the same image.
    #[inline]
    pub fn same_row(&self, other: &Row) -> bool {
        self.base == other.base && self.ny == other.ny && self.nz == other.nz
    }
}

/// `i < 2 nx` brought into `0..nx`.
#[inline]
fn wrap_once(i: u32, nx: u32) -> u32 {
    if i >= nx { i - nx } else { i }
}

impl Grid {
    /// The nine x-rows that cell `c` sees at shift count `k`, z-row by z-row.
    fn layer_rows(&self, layers: &Layers, c: usize, k: i64) -> [Row; 9] {
        let [b, j, z] = self.coords(c);
        // The y rows and their intervals are the same in every z-row.
        let dys = [-1i64, 0, 1];
        let ys = dys.map(|dy| wrap_index(j as i64 + dy, self.n[1] as i64));
        let intervals = dys.map(|dy| layers.interval(b, dy, k));
        let mut rows = [Row::default(); 9];
        for (zi, dz) in dys.into_iter().enumerate() {
            let (jz, nz) = wrap_index(z as i64 + dz, self.n[2] as i64);
            for (yi, &(jy, ny)) in ys.iter().enumerate() {
                let (lo, len) = intervals[yi];
                rows[3 * zi + yi] = Row {
                    base: self.flat([0, jy, jz]) as u32,
                    lo,
                    len,
                    ny,
                    nz,
                };
            }
        }
        rows
    }

    /// The neighbourhood of cell `c` under shear, as for [`Grid::neighbours`].
    pub(super) fn collect_layers(&self, layers: &Layers, c: usize, out: &mut Neighbourhood) {
        out.clear();
        for row in self.layer_rows(layers, c, layers.shift()) {
            out.push_row(&row, row.lo, row.len, layers.cells());
        }
    }

    /// Under shear, the neighbours that cell `to` has and cell `from` had not, both at the
    /// current shift count: what a particle that has just moved from `from` to `to` across
    /// face `(axis, dir)` of `from` must scan. Across an x face every row gains its far cell, and
    /// across a z face the three rows of the new z-row are new; across a y face, where the x
    /// index changes too, the rows are compared cell by cell.
    pub fn gained(&self, from: usize, to: usize, axis: u8, dir: i8, out: &mut Neighbourhood) {
        let layers = self
            .layers
            .as_ref()
            .expect("gained cells are for streaming layers");
        let k = layers.shift();
        let nx = layers.cells();
        let after = self.layer_rows(layers, to, k);
        match axis {
            0 => {
                out.clear();
                for row in after.iter().filter(|r| r.len < nx) {
                    let far = if dir > 0 {
                        row.lo + row.len - 1
                    } else {
                        row.lo
                    };
                    out.push_row(row, wrap_once(far, nx), 1, nx);
                }
            }
            2 => {
                out.clear();
                let z = if dir > 0 { 6 } else { 0 };
                for row in &after[z..z + 3] {
                    out.push_row(row, row.lo, row.len, nx);
                }
            }
            _ => self.difference(layers, &after, &self.layer_rows(layers, from, k), out),
        }
    }

    /// Under shear, the neighbours that cell `c` gains at the next row shift: one cell in each
    /// upper row (see the module doc); the lower rows' are the same pairs seen from the other
    /// layer.
    pub fn shift_gained(&self, c: usize, out: &mut Neighbourhood) {
        let layers = self
            .layers
            .as_ref()
            .expect("row shifts are for streaming layers");
        let nx = layers.cells();
        let after = self.layer_rows(layers, c, layers.following());
        // `k` rising moves the upper rows' interval down by a cell, falling moves it up.
        let rising = layers.following() > layers.shift();
        out.clear();
        for row in [after[2], after[5], after[8]].iter().filter(|r| r.len < nx) {
            let new = if rising { row.lo } else { row.lo + row.len - 1 };
            out.push_row(row, wrap_once(new, nx), 1, nx);
        }
    }

    /// The cells of `after` that `before` lacks, as runs in `out`.
    fn difference(
        &self,
        layers: &Layers,
        after: &[Row; 9],
        before: &[Row; 9],
        out: &mut Neighbourhood,
    ) {
        out.clear();
        let nx = layers.cells();
        for row in after {
            let old = before.iter().find(|o| o.same_row(row));
            for m in 0..row.len {
                let i = (row.lo + m) % nx;
                if !old.is_some_and(|o| o.holds(i, nx)) {
                    out.push_row(row, i, 1, nx);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adjacent_rows_hold_every_cell_within_a_width_for_every_offset() {
        let bx = SlidingBrick::cube(10.0, 1.0);
        let layers = Layers::new(&bx, [10, 10, 10], 0.0);
        let nx = layers.cells();
        for k in -3i64..=3 {
            for step in 0..=20 {
                let d = k as f64 + f64::from(step) / 20.0;
                // A point of cell 5 and another within one cell width, in the rows above
                // (offset d cells) and below (offset -d), in units of cells.
                for (dy, offset) in [(1i64, d), (-1, -d)] {
                    let row = {
                        let (lo, len) = layers.interval(5, dy, k);
                        Row {
                            lo,
                            len,
                            ..Row::default()
                        }
                    };
                    for i in 0..=10 {
                        for j in -10..=10 {
                            let xp = 5.0 + f64::from(i) / 10.0 * 0.999;
                            let xq = xp + f64::from(j) / 10.0;
                            let b = (xq - offset).floor() as i64;
                            let b = b.rem_euclid(i64::from(nx)) as u32;
                            assert!(row.holds(b, nx), "k {k} d {d} dy {dy}: {xp} {xq} in {b}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn shifts_fall_on_whole_periods_and_a_restart_counts_them_alike() {
        let bx = SlidingBrick::cube(10.0, -0.5);
        let mut layers = Layers::new(&bx, [10, 10, 10], 0.0);
        // gamma wy / wx = -0.5: a shift every 2 time units, D falling from 0.
        assert_eq!((layers.shift(), layers.next_shift()), (-1, 2.0));
        layers.advance();
        assert_eq!((layers.shift(), layers.next_shift()), (-2, 4.0));
        assert_eq!(Layers::new(&bx, [10, 10, 10], 2.0), layers);
        assert_eq!(Layers::new(&bx, [10, 10, 10], 3.9), layers);
    }
}
