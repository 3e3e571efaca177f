//! Cell lists over the sliding brick, and the cell-transit times of drag-relaxed paths
//! (docs/physics.md §3 "cell transits", §4, §11 DynamO's sheared cells).
//!
//! Owns which particles may touch which. Without shear the grid is fixed in the primary box; a
//! cell's neighbourhood is the 27 cells around it with the periodic image each is reached through
//! (unique for grids of three or more cells a side, and still complete for one or two). Under
//! shear each y-layer of cells streams with the mean flow (the `rows` submodule): a cell sees
//! three cells of its own x-row and three or four of each adjacent one, in three z-rows, and
//! chooses each pair's x-image at the scan, since its cells slide across the box's x faces; cells
//! inside the grid in y and z have their neighbourhoods as patches of flat-index runs (the
//! `patch` submodule). A grid of one cell a side is the all-pairs-with-images reference.
//! Every cell also has a bit saying whether it has members, so that a scan can walk a
//! neighbourhood's occupied cells alone (the `occupancy` submodule).
//!
//! Cell transits, the times at which a particle leaves its cell, are in the `transit` submodule.

use crate::Vec3;
use crate::md::memory;
use crate::physics::boundary::SlidingBrick;

mod occupancy;
mod patch;
mod rows;
#[cfg(test)]
mod tests;
mod transit;
mod warm;
pub use occupancy::Occupancy;
pub use patch::Patch;
pub use rows::Layers;
pub use transit::{Exit, Transit};

/// End of a cell's member list.
pub const NIL: u32 = u32::MAX;

/// Marks a cell's entry in [`Grid::heads`] whose member is its only one, so that walking it
/// reads no successor link: at a third of a particle per cell most occupied cells hold one, and
/// the link would be one more cache miss per neighbour cell in a large system.
const ONLY: u32 = 1 << 31;

/// How the x-image of a pair in a run of neighbour cells is chosen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum XImage {
    /// The run's own image.
    #[default]
    Given,
    /// The nearest in x at the scan time, after the run's y and z image: a streaming row of
    /// seven cells or more, whose cells slide across the box's x faces. Its cells lie within
    /// three cells in x of the scanning cell, so exactly one image of a particle in them does
    /// (the others are four or more cells away), and only that one is a neighbour now; another
    /// image becomes one only through a transit or a row shift, whose scan finds it then.
    Nearest,
    /// Every x-image the predictor can reach: a streaming row too short for one image to be
    /// the only neighbour.
    Every,
}

/// A run of neighbour cells, consecutive in flat order, all seen through one image.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Neighbour {
    /// Flat index of the first cell.
    pub first: u32,
    /// Flat index one past the last cell.
    pub end: u32,
    /// Image `(nx, ny, nz)` through which their particles are seen; `nx` is meaningless unless
    /// `x` is [`XImage::Given`].
    pub image: [i32; 3],
    /// How the x-image is chosen.
    pub x: XImage,
}

/// Most runs a neighbourhood can have: nine x-rows of up to three runs each (three only when
/// the grid is one cell wide in x, where every neighbour is the cell itself through an image, or
/// for the cells a streaming row gains, which may wrap round the row).
const MAX_RUNS: usize = 27;

/// The neighbourhood of a cell as runs of cells, in visiting order.
///
/// A fixed array reused from scan to scan: filling it is a handful of stores, and the scan then
/// walks the cells in one tight loop rather than a call per cell.
#[derive(Debug, Clone, Default)]
pub struct Neighbourhood {
    len: usize,
    runs: [Neighbour; MAX_RUNS],
    /// Some run is seen through an image in y (recorded by `collect`, not recomputed per scan).
    any_y_image: bool,
}

impl Neighbourhood {
    /// The runs, in visiting order.
    #[inline]
    pub fn runs(&self) -> &[Neighbour] {
        &self.runs[..self.len]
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

    fn clear(&mut self) {
        self.len = 0;
        self.any_y_image = false;
    }

    /// Cells `lo..lo + len` (cyclic, `lo < nx`, `len <= nx`) of the streaming row whose cell 0
    /// is `base`, seen through `image` (its `nx` unused), as one run or two where they wrap
    /// round the row.
    #[inline]
    fn push_row(&mut self, base: u32, image: [i32; 3], lo: u32, len: u32, nx: u32) {
        let x = if nx >= 7 {
            XImage::Nearest
        } else {
            XImage::Every
        };
        let tail = (lo + len).min(nx);
        for (from, to) in [(lo, tail), (0, lo + len - tail)] {
            if to > from {
                self.push_imaged(Neighbour {
                    first: base + from,
                    end: base + to,
                    image,
                    x,
                });
            }
        }
    }

    /// [`Neighbourhood::push`] for a run that may be seen through an image.
    #[inline]
    fn push_imaged(&mut self, run: Neighbour) {
        self.any_y_image |= run.image[1] != 0;
        self.push(run);
    }
}

/// The neighbourhood of an interior cell (one with a neighbour on both sides along every axis:
/// no image, no sliding face) as arithmetic on flat indices: `3 x inners` runs of `len`
/// consecutive cells, run `(i, j)` starting at `base + i outer + j inner`, in the order
/// [`Grid::neighbours`] lists them (`i` outer). A scan walks it with no list to fill.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Block {
    base: u32,
    len: u32,
    outer: u32,
    inner: u32,
    inners: u32,
}

impl Block {
    /// Runs along the inner stride (3 for a whole neighbourhood or an x layer, else 1); there
    /// are always 3 along the outer one.
    #[inline]
    pub fn inners(&self) -> u32 {
        self.inners
    }

    /// Flat indices `(first, end)` of run `(i, j)`, `i < 3`, `j < inners`.
    #[inline]
    pub fn run(&self, i: u32, j: u32) -> (u32, u32) {
        let first = self.base + i * self.outer + j * self.inner;
        (first, first + self.len)
    }

    /// Every run, in the order of [`Block::run`] (`i` outer).
    #[inline]
    pub fn runs(&self) -> impl Iterator<Item = (u32, u32)> + Clone + '_ {
        (0..3).flat_map(move |i| (0..self.inners).map(move |j| self.run(i, j)))
    }
}

/// Uniform cell grid with intrusive doubly linked member lists.
#[derive(Debug, Clone)]
pub struct Grid {
    n: [usize; 3],
    width: Vec3,
    half: Vec3,
    /// The streaming layers, under shear.
    layers: Option<Layers>,
    /// First member per cell, with [`ONLY`] set when it is the only one; [`NIL`] if empty.
    head: Vec<u32>,
    /// One bit per cell, set while it has members (bit `c % 8` of byte `c / 8`), with eight
    /// bytes of padding so that any cell's bits can be read as one unaligned word.
    occupied: Vec<u8>,
    next: Vec<u32>,
    prev: Vec<u32>,
    cell: Vec<u32>,
}

impl Grid {
    /// Grid of `n` cells per axis over `bx` for `particles` spheres of diameter `sigma`, at
    /// time `t`. Cells must be at least one diameter wide; the caller chooses `n` (see
    /// [`Grid::cells_for`]).
    pub fn new(bx: &SlidingBrick, n: [usize; 3], sigma: f64, particles: usize, t: f64) -> Self {
        assert!(
            u32::try_from(n[0] * n[1] * n[2]).is_ok(),
            "cell indices are stored as u32"
        );
        assert!(
            particles < ONLY as usize,
            "particle indices must leave the top bit of u32 free"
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
            layers: (bx.shear != 0.0).then(|| Layers::new(bx, n, sigma, t)),
            head: memory::filled(n[0] * n[1] * n[2], NIL),
            occupied: vec![0; (n[0] * n[1] * n[2]).div_ceil(8) + 8],
            next: memory::filled(particles, NIL),
            prev: memory::filled(particles, NIL),
            cell: memory::filled(particles, NIL),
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
            + self.occupied.capacity()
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

    /// The cell containing `r` at time `t` (clamped into the grid against rounding at the faces).
    pub fn locate(&self, r: &Vec3, t: f64) -> [usize; 3] {
        let idx =
            |x: f64, h: f64, w: f64, n: usize| (((x + h) / w).floor().max(0.0) as usize).min(n - 1);
        let y = idx(r.y, self.half.y, self.width.y, self.n[1]);
        let x = match &self.layers {
            Some(layers) => layers.locate(y, r.x, t),
            None => idx(r.x, self.half.x, self.width.x, self.n[0]),
        };
        [x, y, idx(r.z, self.half.z, self.width.z, self.n[2])]
    }

    /// The streaming layers, under shear.
    #[inline]
    pub fn layers(&self) -> Option<&Layers> {
        self.layers.as_ref()
    }

    /// Carry out the row shift now due (see [`Layers::next_shift`]).
    pub fn advance_shift(&mut self) {
        if let Some(layers) = &mut self.layers {
            layers.advance();
        }
    }

    /// Cell of particle `p`.
    #[inline]
    pub fn cell_of(&self, p: usize) -> usize {
        self.cell[p] as usize
    }

    /// Every particle's cell, by particle.
    pub fn cells(&self) -> &[u32] {
        &self.cell
    }

    /// The member after each particle in its cell's scanning order ([`NIL`] after the last):
    /// with [`Grid::cells`], every cell's member list.
    pub fn successors(&self) -> &[u32] {
        &self.next
    }

    /// Relabel the particles: `old_of[k]` becomes `k`, and `new_of` is its inverse. Every
    /// cell keeps its members in their order.
    pub fn relabel(&mut self, old_of: &[u32], new_of: &[u32]) {
        let map = |p: u32| if p == NIL { NIL } else { new_of[p as usize] };
        for h in &mut self.head {
            if *h != NIL {
                *h = map(*h & !ONLY) | (*h & ONLY);
            }
        }
        let n = old_of.len();
        let moved = |v: &[u32]| memory::collected(n, old_of.iter().map(|&p| map(v[p as usize])));
        self.next = moved(&self.next);
        self.prev = moved(&self.prev);
        self.cell = memory::collected(n, old_of.iter().map(|&p| self.cell[p as usize]));
    }

    /// Put `p` (not in any cell) into cell `c`.
    pub fn insert(&mut self, p: usize, c: usize) {
        let h = self.head[c];
        self.prev[p] = NIL;
        if h == NIL {
            self.next[p] = NIL;
            self.head[c] = p as u32 | ONLY;
            self.occupied[c / 8] |= 1 << (c % 8);
        } else {
            let first = h & !ONLY;
            self.next[p] = first;
            self.prev[first as usize] = p as u32;
            self.head[c] = p as u32;
        }
        self.cell[p] = c as u32;
    }

    /// Take `p` out of its cell.
    pub fn remove(&mut self, p: usize) {
        let (n, pr) = (self.next[p], self.prev[p]);
        let c = self.cell[p] as usize;
        let first = if pr == NIL {
            n
        } else {
            self.next[pr as usize] = n;
            self.head[c] & !ONLY
        };
        if n != NIL {
            self.prev[n as usize] = pr;
        }
        self.head[c] = if first == NIL || self.next[first as usize] != NIL {
            first
        } else {
            first | ONLY
        };
        if first == NIL {
            self.occupied[c / 8] &= !(1 << (c % 8));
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

    /// The entry of each cell `first..end`, in flat order, from which [`Grid::chain`] walks
    /// its members: one slice, so the scan walks a run's cells without a bounds check per cell.
    #[inline]
    pub fn heads(&self, first: u32, end: u32) -> &[u32] {
        &self.head[first as usize..end as usize]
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
    #[inline]
    pub fn neighbours(&self, c: usize, out: &mut Neighbourhood) {
        match &self.layers {
            Some(layers) => self.collect_layers(layers, c, out),
            None => self.collect(c, None, out),
        }
    }

    /// The neighbours that cell `c` has and the cell it was entered from, across its face
    /// `(axis, -dir)`, does not: the layer at offset `dir` along `axis`. Requires three or more
    /// cells a side, and no shear (see [`Grid::gained`]). Output as for [`Grid::neighbours`].
    #[inline]
    pub fn new_neighbours(&self, c: usize, axis: u8, dir: i8, out: &mut Neighbourhood) {
        self.collect(c, Some((axis, dir)), out);
    }

    /// For an interior cell `c`, its neighbourhood (`only: None`, as [`Grid::neighbours`]) or
    /// the layer `only = (axis, dir)` of [`Grid::new_neighbours`], as a [`Block`]; `None` for
    /// any other cell.
    #[inline]
    pub fn interior(&self, c: usize, only: Option<(u8, i8)>) -> Option<Block> {
        if self.layers.is_some() {
            return None;
        }
        let k = self.coords(c);
        if !(0..3).all(|a| k[a] >= 1 && k[a] + 1 < self.n[a]) {
            return None;
        }
        let c = c as u32;
        let sy = self.n[0] as u32;
        let sz = sy * self.n[1] as u32;
        let step = |d: i8, stride: u32| if d > 0 { c + stride } else { c - stride };
        let block = |base, len, outer, inner, inners| Block {
            base,
            len,
            outer,
            inner,
            inners,
        };
        Some(match only {
            None => block(c - sz - sy - 1, 3, sz, sy, 3),
            Some((0, d)) => block(step(d, 1) - sz - sy, 1, sz, sy, 3),
            Some((1, d)) => block(step(d, sy) - sz - 1, 3, sz, 0, 1),
            Some((_, d)) => block(step(d, sz) - sy - 1, 3, sy, 0, 1),
        })
    }

    /// Without shear, the neighbourhood of cell `c` (`only: None`) or the layer `only` of
    /// [`Grid::new_neighbours`], into `out`.
    #[inline(always)]
    pub fn collect(&self, c: usize, only: Option<(u8, i8)>, out: &mut Neighbourhood) {
        out.len = 0;
        out.any_y_image = false;
        if let Some(block) = self.interior(c, only) {
            for i in 0..3 {
                for j in 0..block.inners() {
                    let (first, end) = block.run(i, j);
                    out.push(Neighbour {
                        first,
                        end,
                        image: [0; 3],
                        x: XImage::Given,
                    });
                }
            }
            return;
        }
        let k = self.coords(c);
        // First offset and number of offsets taken along each axis.
        let span = |axis: u8| match only {
            Some((a, d)) if a == axis => (d as i64, 1),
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
        let (z0, zs) = span(2);
        let (y0, ys) = span(1);
        for oz in z0..z0 + zs {
            let (jz, nz) = wrap(2, oz);
            for oy in y0..y0 + ys {
                let (jy, ny) = wrap(1, oy);
                let row = self.flat([0, jy, jz]) as u32;
                for &(from, to, nx) in &runs[..nruns] {
                    out.push_imaged(Neighbour {
                        first: row + from,
                        end: row + to,
                        image: [nx, ny, nz],
                        x: XImage::Given,
                    });
                }
            }
        }
    }

    /// The cell beyond face `(axis, dir)` of cell `c` of a grid without shear, or `None` at
    /// the box face.
    #[inline]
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

    /// [`Grid::across`] under shear, for a particle at `x` at time `t`: a streaming x-row has
    /// no box face (its cells slide across the box's x faces), and the cell entered through a
    /// y face is the one of the next layer that holds `x`. Out of line, so that the grid
    /// without shear keeps its small inlined step.
    #[inline(never)]
    pub fn across_streaming(&self, c: usize, axis: u8, dir: i8, x: f64, t: f64) -> Option<usize> {
        let layers = self.layers.as_ref()?;
        let mut k = self.coords(c);
        let a = axis as usize;
        let j = k[a] as i64 + dir as i64;
        if axis == 0 {
            k[0] = j.rem_euclid(self.n[0] as i64) as usize;
            return Some(self.flat(k));
        }
        if j < 0 || j >= self.n[a] as i64 {
            return None;
        }
        k[a] = j as usize;
        if axis == 1 {
            k[0] = layers.locate(k[1], x, t);
        }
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
        let p = (self.at & !ONLY) as usize;
        self.at = if self.at & ONLY != 0 {
            NIL
        } else {
            self.grid.next[p]
        };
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
