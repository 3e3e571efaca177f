//! Neighbourhoods under shear as arithmetic on flat indices, for the cells most scans start
//! from (docs/physics.md §4 "co-moving layers").
//!
//! A cell with a layer on both sides in y and a z-row on both sides in z sees no y or z image,
//! and in streaming rows of seven cells or more each pair's x-image is the nearest one (see
//! [`super::XImage::Nearest`]). Its neighbours, or the cells it gains at a transit or a row
//! shift, are then runs of consecutive cells repeated in one to three consecutive z-rows, with
//! nothing per run but two indices: the scan walks them as it walks an interior block without
//! shear. Other cells use [`super::Neighbourhood`] lists.

use super::rows::ZRows;
use super::{Grid, Layers};

/// Runs of cells `(first, end)` in flat order, repeated in `zrows` consecutive z-rows (the
/// runs given for the first, each further z-row one stride `sz` on), all seen through no y or z
/// image and with the nearest x-image.
#[derive(Debug, Clone, Copy, Default)]
pub struct Patch {
    zrows: u32,
    sz: u32,
    len: usize,
    runs: [(u32, u32); 6],
}

impl Patch {
    /// The z-rows the runs repeat in.
    #[inline]
    pub fn zrows(&self) -> u32 {
        self.zrows
    }

    /// Flat index offset of z-row `m` from the first.
    #[inline]
    pub fn offset(&self, m: u32) -> u32 {
        m * self.sz
    }

    /// The runs `(first, end)` of the first z-row.
    #[inline]
    pub fn runs(&self) -> &[(u32, u32)] {
        &self.runs[..self.len]
    }

    /// The runs of every z-row, z-row by z-row.
    #[inline]
    pub fn every_run(&self) -> impl Iterator<Item = (u32, u32)> + Clone + '_ {
        (0..self.zrows).flat_map(move |m| {
            let o = self.offset(m);
            self.runs()
                .iter()
                .map(move |&(first, end)| (first + o, end + o))
        })
    }

    /// Move the runs given for z-row `z - 1` to the first of `rows`' z-rows, and take their
    /// number.
    #[inline(always)]
    fn finish(&mut self, rows: ZRows) {
        let offset = rows.z0 as u32 * self.sz;
        for run in &mut self.runs[..self.len] {
            run.0 += offset;
            run.1 += offset;
        }
        self.zrows = rows.zrows as u32;
    }

    /// Cells `lo..lo + len` (cyclic, `lo < nx`, `len <= nx`) of the row whose cell 0 is `base`,
    /// as one run or two where they wrap round the row.
    #[inline]
    fn push(&mut self, base: u32, (lo, len): (u32, u32), nx: u32) {
        let tail = (lo + len).min(nx);
        self.runs[self.len] = (base + lo, base + tail);
        self.len += 1;
        if lo + len > tail {
            self.runs[self.len] = (base, base + lo + len - tail);
            self.len += 1;
        }
    }
}

impl Grid {
    /// The layers and the cell coordinates of `c`, if its neighbourhood is a [`Patch`].
    #[inline]
    fn patched(&self, c: usize) -> Option<(&Layers, [usize; 3])> {
        let layers = self.layers.as_ref()?;
        let k = self.coords(c);
        let inside = |a: usize| k[a] >= 1 && k[a] + 1 < self.n[a];
        (layers.cells() >= 7 && inside(1) && inside(2)).then_some((layers, k))
    }

    /// Start `out` for the cell `[_, j, z]`: the flat index of cell 0 of layer `j - 1` in
    /// z-row `z - 1`, to which a run in the layer at offset `dy - 1` adds `dy nx`.
    #[inline(always)]
    fn start(&self, [_, j, z]: [usize; 3], out: &mut Patch) -> u32 {
        out.len = 0;
        out.sz = (self.n[0] * self.n[1]) as u32;
        ((z - 1) * self.n[0] * self.n[1] + (j - 1) * self.n[0]) as u32
    }

    /// The neighbourhood of cell `c` (as [`Grid::neighbours`]) as a patch into `out`, if it is
    /// one; `false` (and `out` unspecified) if not.
    pub fn patch(&self, c: usize, out: &mut Patch) -> bool {
        let Some((layers, k)) = self.patched(c) else {
            return false;
        };
        let (first, nx) = (self.start(k, out), layers.cells());
        let rows = layers.full(k[0], |dy, iv| out.push(first + dy as u32 * nx, iv, nx));
        out.finish(rows);
        true
    }

    /// [`Grid::gained`] as a patch into `out`, if cell `to`'s neighbourhood is one; `false`
    /// (and `out` unspecified) if not.
    pub fn gained_patch(&self, from: usize, to: usize, axis: u8, dir: i8, out: &mut Patch) -> bool {
        let Some((layers, k)) = self.patched(to) else {
            return false;
        };
        let (first, nx) = (self.start(k, out), layers.cells());
        let cells = (self.coords(from)[0], k[0]);
        let rows = layers.gained(cells, (axis, dir), |dy, iv| {
            out.push(first + dy as u32 * nx, iv, nx);
        });
        out.finish(rows);
        true
    }

    /// [`Grid::shift_gained`] as a patch into `out`, if cell `c`'s neighbourhood is one;
    /// `false` (and `out` unspecified) if not.
    pub fn shift_gained_patch(&self, c: usize, out: &mut Patch) -> bool {
        let Some((layers, k)) = self.patched(c) else {
            return false;
        };
        let (first, nx) = (self.start(k, out), layers.cells());
        let rows = layers.shift_gained(k[0], |dy, iv| out.push(first + dy as u32 * nx, iv, nx));
        out.finish(rows);
        true
    }
}
