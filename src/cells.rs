//! Cell lists over the sliding brick, and the cell-transit times of drag-relaxed paths
//! (PHYSICS.md §3 "cell transits", §4, §11 DynamO's sheared cells).
//!
//! Owns which particles may touch which. The grid is fixed in the primary box; a cell's
//! neighbourhood is the 27 cells around it with the periodic image each is reached through
//! (unique for grids of three or more cells a side, and still complete for one or two). Across the
//! sliding y faces the image's x position moves with the shear, so there a cell takes the *whole
//! x-row* of the opposite layer (three z-rows) as neighbours and the x-image is left to the
//! predictor: the neighbourhood is then complete for every offset and needs no rebuild while the
//! offset moves. A grid of one cell a side is therefore the all-pairs-with-images reference.
//!
//! Transits: in y and z the crossing of a face is closed form, `t = -tau ln(1 - d/(tau C))`, and
//! absent when the stopping distance `tau |C|` falls short; in x the motion is not monotone when
//! drag and shear act together (`x'' = -C_x/tau`), so the first crossing is found by the safe-step
//! root finder.

use crate::boundary::SlidingBrick;
use crate::root::{Root, Sample, first_root};
use crate::trajectory::{Drag, Flow};
use crate::{Vec3, max_num};

/// End of a cell's member list.
const NIL: u32 = u32::MAX;

/// A run of neighbour cells, consecutive in flat order, all seen through one image.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Neighbour {
    /// Flat index of the first cell.
    pub first: u32,
    /// Flat index one past the last cell.
    pub end: u32,
    /// Image `(nx, ny, nz)` through which their particles are seen; `nx` is meaningless when
    /// `any_x_image` is set.
    pub image: [i32; 3],
    /// Across a sliding y face: every x-image must be considered by the predictor.
    pub any_x_image: bool,
}

/// Most runs a neighbourhood can have: nine x-rows of up to three runs each (three only when
/// the grid is one cell wide in x, where every neighbour is the cell itself through an image).
const MAX_RUNS: usize = 27;

/// The neighbourhood of a cell as runs of cells, in visiting order.
///
/// A fixed array reused from scan to scan: filling it is a handful of stores, and the scan then
/// walks the cells in one tight loop rather than a call per cell.
#[derive(Debug, Clone, Default)]
pub struct Neighbourhood {
    len: usize,
    runs: [Neighbour; MAX_RUNS],
    /// Some run is seen through an image (recorded by `collect`, not recomputed per scan).
    any_image: bool,
    /// Some run is seen through an image in y.
    any_y_image: bool,
}

impl Neighbourhood {
    /// The runs, in visiting order.
    #[inline]
    pub fn runs(&self) -> &[Neighbour] {
        &self.runs[..self.len]
    }

    /// Whether some run is seen through an image: if not, every displacement is zero and a scan
    /// can skip the per-run image arithmetic (most cells are interior).
    #[inline]
    pub fn any_image(&self) -> bool {
        self.any_image
    }

    /// Whether some run is seen through an image in y, whose x displacement is the sliding
    /// offset.
    #[inline]
    pub fn any_y_image(&self) -> bool {
        self.any_y_image
    }

    #[inline]
    fn push(&mut self, run: Neighbour) {
        self.runs[self.len] = run;
        self.len += 1;
    }

    /// [`Neighbourhood::push`] for a run that may be seen through an image.
    #[inline]
    fn push_imaged(&mut self, run: Neighbour) {
        self.any_image |= run.image != [0; 3];
        self.any_y_image |= run.image[1] != 0;
        self.push(run);
    }
}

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

/// Uniform cell grid with intrusive doubly linked member lists.
#[derive(Debug, Clone)]
pub struct Grid {
    n: [usize; 3],
    width: Vec3,
    half: Vec3,
    sliding: bool,
    head: Vec<u32>,
    next: Vec<u32>,
    prev: Vec<u32>,
    cell: Vec<u32>,
}

impl Grid {
    /// Grid of `n` cells per axis over `bx` for `particles` particles. Cells must be at least
    /// one diameter wide; the caller chooses `n` (see [`Grid::cells_for`]).
    pub fn new(bx: &SlidingBrick, n: [usize; 3], particles: usize) -> Self {
        assert!(
            u32::try_from(n[0] * n[1] * n[2]).is_ok(),
            "cell indices are stored as u32"
        );
        let width = Vec3::new(
            bx.l.x / n[0] as f64,
            bx.l.y / n[1] as f64,
            bx.l.z / n[2] as f64,
        );
        Grid {
            n,
            width,
            half: bx.l / 2.0,
            sliding: bx.shear != 0.0,
            head: vec![NIL; n[0] * n[1] * n[2]],
            next: vec![NIL; particles],
            prev: vec![NIL; particles],
            cell: vec![NIL; particles],
        }
    }

    /// Cells per side for boxes of side `l`: as many as fit with width at least
    /// `max(sigma, width)` (cells narrower than a diameter would miss contacts).
    pub fn cells_for(l: f64, sigma: f64, width: f64) -> usize {
        ((l / sigma.max(width)).floor() as usize).max(1)
    }

    /// Bytes held on the heap.
    pub fn heap_bytes(&self) -> usize {
        4 * (self.head.capacity()
            + self.next.capacity()
            + self.prev.capacity()
            + self.cell.capacity())
    }

    /// Cells per axis.
    pub fn dims(&self) -> [usize; 3] {
        self.n
    }

    /// Flat index of cell coordinates.
    #[inline]
    pub fn flat(&self, c: [usize; 3]) -> usize {
        (c[2] * self.n[1] + c[1]) * self.n[0] + c[0]
    }

    /// Coordinates of a flat cell index.
    #[inline]
    pub fn coords(&self, f: usize) -> [usize; 3] {
        // In u32, whose division is several times faster than u64's; `Grid::new` checked that
        // every flat index fits. Two divisions: the remainders follow by multiplication.
        let (f, n0, n1) = (f as u32, self.n[0] as u32, self.n[1] as u32);
        let row = f / n0;
        let z = row / n1;
        [(f - row * n0) as usize, (row - z * n1) as usize, z as usize]
    }

    /// The cell containing `r` (clamped into the grid against rounding at the faces).
    pub fn locate(&self, r: &Vec3) -> [usize; 3] {
        let idx =
            |x: f64, h: f64, w: f64, n: usize| (((x + h) / w).floor().max(0.0) as usize).min(n - 1);
        [
            idx(r.x, self.half.x, self.width.x, self.n[0]),
            idx(r.y, self.half.y, self.width.y, self.n[1]),
            idx(r.z, self.half.z, self.width.z, self.n[2]),
        ]
    }

    /// Cell of particle `p`.
    #[inline]
    pub fn cell_of(&self, p: usize) -> usize {
        self.cell[p] as usize
    }

    /// Put `p` (not in any cell) into cell `c`.
    pub fn insert(&mut self, p: usize, c: usize) {
        let h = self.head[c];
        self.next[p] = h;
        self.prev[p] = NIL;
        if h != NIL {
            self.prev[h as usize] = p as u32;
        }
        self.head[c] = p as u32;
        self.cell[p] = c as u32;
    }

    /// Take `p` out of its cell.
    pub fn remove(&mut self, p: usize) {
        let (n, pr) = (self.next[p], self.prev[p]);
        if pr == NIL {
            self.head[self.cell[p] as usize] = n;
        } else {
            self.next[pr as usize] = n;
        }
        if n != NIL {
            self.prev[n as usize] = pr;
        }
        self.cell[p] = NIL;
    }

    /// Move `p` to cell `c`.
    pub fn relocate(&mut self, p: usize, c: usize) {
        self.remove(p);
        self.insert(p, c);
    }

    /// Members of cell `c`, most recently inserted first.
    #[inline]
    pub fn members(&self, c: usize) -> Members<'_> {
        self.chain(self.head[c])
    }

    /// The first member of each cell of `run`, in flat order ([`Grid::chain`] walks the rest):
    /// one slice, so the scan walks the run's cells without a bounds check per cell.
    #[inline]
    pub fn heads(&self, run: &Neighbour) -> &[u32] {
        &self.head[run.first as usize..run.end as usize]
    }

    /// The members of a cell from its entry in [`Grid::heads`].
    #[inline]
    pub fn chain(&self, head: u32) -> Members<'_> {
        Members {
            grid: self,
            at: head,
        }
    }

    /// Every neighbour of cell `c` (itself included), once per image, as runs of cells in
    /// visiting order, into `out` (its previous content is dropped).
    pub fn neighbours(&self, c: usize, out: &mut Neighbourhood) {
        self.collect(c, None, out);
    }

    /// The neighbours that cell `c` has and the cell it was entered from, across its face
    /// `(axis, -dir)`, does not: the layer at offset `dir` along `axis` (for x, the sliding x-rows
    /// are shared and skipped). Requires three or more cells a side. Output as for
    /// [`Grid::neighbours`].
    pub fn new_neighbours(&self, c: usize, axis: u8, dir: i8, out: &mut Neighbourhood) {
        self.collect(c, Some((axis, dir as i64)), out);
    }

    fn collect(&self, c: usize, only: Option<(u8, i64)>, out: &mut Neighbourhood) {
        out.len = 0;
        out.any_image = false;
        out.any_y_image = false;
        let k = self.coords(c);
        if (0..3).all(|a| k[a] >= 1 && k[a] + 1 < self.n[a]) {
            self.collect_interior(c as u32, only, out);
            return;
        }
        // First offset and number of offsets taken along each axis.
        let span = |axis: u8| match only {
            Some((a, d)) if a == axis => (d, 1),
            _ => (-1, 3),
        };
        let wrap = |axis: usize, o: i64| wrap_index(k[axis] as i64 + o, self.n[axis] as i64);
        // The x part is the same for every row: consecutive cells seen through the same x-image
        // share a run `(first, end, nx)`.
        let mut runs = [(0u32, 0u32, 0i32); 3];
        let mut nruns = 0;
        let (x0, xs) = span(0);
        for o in x0..x0 + xs {
            let (jx, nx) = wrap(0, o);
            let jx = jx as u32;
            if nruns > 0 && runs[nruns - 1].2 == nx && runs[nruns - 1].1 == jx {
                runs[nruns - 1].1 += 1;
            } else {
                runs[nruns] = (jx, jx + 1, nx);
                nruns += 1;
            }
        }
        let skip_sliding = only.is_some_and(|(a, _)| a == 0);
        let (z0, zs) = span(2);
        let (y0, ys) = span(1);
        for oz in z0..z0 + zs {
            let (jz, nz) = wrap(2, oz);
            for oy in y0..y0 + ys {
                let (jy, ny) = wrap(1, oy);
                let row = self.flat([0, jy, jz]) as u32;
                if ny != 0 && self.sliding {
                    if !skip_sliding {
                        out.push_imaged(Neighbour {
                            first: row,
                            end: row + self.n[0] as u32,
                            image: [0, ny, nz],
                            any_x_image: true,
                        });
                    }
                    continue;
                }
                for &(from, to, nx) in &runs[..nruns] {
                    out.push_imaged(Neighbour {
                        first: row + from,
                        end: row + to,
                        image: [nx, ny, nz],
                        any_x_image: false,
                    });
                }
            }
        }
    }

    /// [`Grid::collect`] for a cell with a neighbour on both sides along every axis: no image,
    /// no sliding face, so every run is a piece of an x-row found by flat-index arithmetic.
    /// The runs and their order are the general case's: z outer, y inner, x within a run.
    #[inline]
    fn collect_interior(&self, c: u32, only: Option<(u8, i64)>, out: &mut Neighbourhood) {
        let sy = self.n[0] as u32;
        let sz = sy * self.n[1] as u32;
        let mut push = |first: u32, end: u32| {
            out.push(Neighbour {
                first,
                end,
                image: [0; 3],
                any_x_image: false,
            })
        };
        let step = |d: i64, stride: u32| if d > 0 { c + stride } else { c - stride };
        match only {
            None => {
                for row in [c - sz, c, c + sz] {
                    for cell in [row - sy, row, row + sy] {
                        push(cell - 1, cell + 2);
                    }
                }
            }
            Some((0, d)) => {
                let layer = step(d, 1);
                for row in [layer - sz, layer, layer + sz] {
                    for cell in [row - sy, row, row + sy] {
                        push(cell, cell + 1);
                    }
                }
            }
            Some((1, d)) => {
                let layer = step(d, sy);
                for cell in [layer - sz, layer, layer + sz] {
                    push(cell - 1, cell + 2);
                }
            }
            Some((_, d)) => {
                let layer = step(d, sz);
                for cell in [layer - sy, layer, layer + sy] {
                    push(cell - 1, cell + 2);
                }
            }
        }
    }

    /// Coordinates of the cell beyond face `(axis, dir)` of cell `c`, or `None` at the box face.
    pub fn across(&self, c: usize, axis: u8, dir: i8) -> Option<usize> {
        let mut k = self.coords(c);
        let a = axis as usize;
        let j = k[a] as i64 + dir as i64;
        if j < 0 || j >= self.n[a] as i64 {
            return None;
        }
        k[a] = j as usize;
        Some(self.flat(k))
    }

    /// Lower and upper faces of cell `c`.
    pub fn faces(&self, c: usize) -> (Vec3, Vec3) {
        let k = self.coords(c);
        let lo = Vec3::new(
            -self.half.x + k[0] as f64 * self.width.x,
            -self.half.y + k[1] as f64 * self.width.y,
            -self.half.z + k[2] as f64 * self.width.z,
        );
        let mut hi = lo + self.width;
        // The last cell ends exactly at the box face, not at an accumulated sum.
        for a in 0..3 {
            if k[a] + 1 == self.n[a] {
                hi[a] = self.half[a];
            }
        }
        (lo, hi)
    }

    /// First exit from cell `c` of a particle at `(r0, c0)` at time `t0`, searched over
    /// `[t_from, t_end]` (`t_from >= t0`).
    pub fn exit(
        &self,
        flow: &Flow,
        c: usize,
        (r0, c0, t0): (&Vec3, &Vec3, f64),
        t_from: f64,
        t_end: f64,
    ) -> Exit {
        let (lo, hi) = self.faces(c);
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
        match x_exit(flow, (r0, c0, t0), lo.x, hi.x, t_from, best.time()) {
            Exit::Transit(t) => keep_earlier(&mut best, max_num(t.time, t_from), 0, t.dir),
            Exit::NotBefore(t) => {
                if t < best.time() {
                    best = Exit::NotBefore(t);
                }
            }
        }
        best
    }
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

/// Iterator over a cell's members.
pub struct Members<'a> {
    grid: &'a Grid,
    at: u32,
}

impl Iterator for Members<'_> {
    type Item = usize;
    #[inline]
    fn next(&mut self) -> Option<usize> {
        if self.at == NIL {
            return None;
        }
        let p = self.at as usize;
        self.at = self.grid.next[p];
        Some(p)
    }
}

/// Index `i` in `[-1, n]` wrapped into `[0, n)`, and the image it wrapped through.
#[inline]
fn wrap_index(i: i64, n: i64) -> (usize, i32) {
    if i < 0 {
        ((i + n) as usize, -1)
    } else if i >= n {
        ((i - n) as usize, 1)
    } else {
        (i as usize, 0)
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
            (q < 1.0).then(|| -tau * (-q).ln_1p())
        }
    }
}

/// First crossing of `x = lo` or `x = hi` over `[t_from, t_end]`.
fn x_exit(
    flow: &Flow,
    (r0, c0, t0): (&Vec3, &Vec3, f64),
    lo: f64,
    hi: f64,
    t_from: f64,
    t_end: f64,
) -> Exit {
    let vx = c0.x + flow.shear * r0.y;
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
                let k = flow.coefficients(t - t0);
                let r = k.position(r0, c0);
                let c = k.velocity(c0);
                Sample {
                    value: sign * (face - r.x),
                    slope: -sign * (c.x + flow.shear * r.y),
                    curvature: move |span: f64| flow.speed_bound(&c, span) / tau,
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
