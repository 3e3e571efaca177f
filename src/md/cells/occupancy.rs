//! Which cells have members, one bit a cell (docs/performance.md, "Occupancy bits"): a scan
//! gathers the bits of its runs of cells into one word and walks the occupied cells alone, in
//! the order a walk through every cell's entry would take, without a branch per empty cell.
//! The bits are kept by [`Grid::insert`] and [`Grid::remove`].

use super::Grid;

impl Grid {
    /// Which of the `len <= 56` cells `first..first + len` have members: bit `i` for cell
    /// `first + i`. A scan then visits occupied cells alone (see [`Grid::visit_occupied`]),
    /// instead of branching on every cell's entry, a branch as often taken as not at a third
    /// of a particle a cell.
    #[inline]
    pub fn occupied(&self, first: u32, len: u32) -> u64 {
        debug_assert!(len <= 56);
        let at = (first / 8) as usize;
        let word = u64::from_le_bytes(
            self.occupied[at..at + 8]
                .try_into()
                .expect("eight bytes of padding"),
        );
        (word >> (first % 8)) & ((1 << len) - 1)
    }

    /// Visit the members of the cells whose [`Grid::occupied`] bits `occupied` holds, four a
    /// run, run `k`'s first cell being `firsts[k]`: runs in order, a run's cells in flat order
    /// and a cell's members in scanning order, as a walk through every cell's entry would.
    #[inline(always)]
    pub fn visit_occupied(&self, firsts: &[u32], mut occupied: u64, mut visit: impl FnMut(usize)) {
        while occupied != 0 {
            let bit = occupied.trailing_zeros();
            occupied &= occupied - 1;
            for p in self.members((firsts[(bit / 4) as usize] + bit % 4) as usize) {
                visit(p);
            }
        }
    }
}
