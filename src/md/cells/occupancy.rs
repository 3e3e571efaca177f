//! Which cells have members, one bit a cell (docs/performance.md, "Occupancy bits"): a scan
//! gathers the bits of its runs of cells into one word and walks the occupied cells alone, in
//! the order a walk through every cell's entry would take, without a branch per empty cell.
//! The bits are kept by [`Grid::insert`] and [`Grid::remove`].

use super::{Block, Grid};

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

    /// The occupancy of an interior neighbourhood or layer (see [`Grid::interior`]), for
    /// [`Grid::visit_occupied`].
    #[inline(always)]
    pub fn block_occupancy(&self, block: &Block) -> Occupancy {
        let mut o = Occupancy {
            firsts: [0; 9],
            bits: 0,
        };
        let mut gather = |i: u32, j: u32| {
            let k = 3 * i + j;
            let (first, end) = block.run(i, j);
            o.firsts[k as usize] = first;
            o.bits |= self.occupied(first, end - first) << (RUN_BITS * k);
        };
        // One branch on the block's shape, where a loop over `inners()` would end three times
        // on a count that changes with the transit's axis (three runs along the inner stride for
        // whole neighbourhoods and x layers, one for y and z layers), each end a likely miss.
        if block.inners() == 3 {
            for i in 0..3 {
                for j in 0..3 {
                    gather(i, j);
                }
            }
        } else {
            for i in 0..3 {
                gather(i, 0);
            }
        }
        o
    }

    /// Visit the members of the occupied cells of `o`: runs in order, a run's cells in flat
    /// order and a cell's members in scanning order, as a walk through every cell's entry would.
    #[inline(always)]
    pub fn visit_occupied(&self, o: &Occupancy, mut visit: impl FnMut(usize)) {
        let mut bits = o.bits;
        while bits != 0 {
            let bit = bits.trailing_zeros();
            bits &= bits - 1;
            let first = o.firsts[(bit / RUN_BITS) as usize];
            for p in self.members((first + bit % RUN_BITS) as usize) {
                visit(p);
            }
        }
    }
}

/// Bits a run of cells takes in an [`Occupancy`]: an interior block's runs hold one or three.
const RUN_BITS: u32 = 4;

/// Which cells of up to nine runs have members: run `k` starts at cell `firsts[k]` and its
/// cells' bits start at bit `RUN_BITS k` of `bits`.
#[derive(Debug, Clone, Copy)]
pub struct Occupancy {
    firsts: [u32; 9],
    bits: u64,
}
