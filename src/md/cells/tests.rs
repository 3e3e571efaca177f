//! The member lists and the occupancy bits against a plain model of which particle is in which
//! cell, through inserts, moves, removals and relabellings.

use super::*;
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Every cell's members as the grid walks them, with each entry's marker checked against the
/// count it claims, and the occupancy bits of every run of up to four cells against the members.
fn walked(grid: &Grid, cells: usize) -> Vec<Vec<usize>> {
    let members: Vec<Vec<usize>> = (0..cells)
        .map(|c| {
            let members: Vec<usize> = grid.members(c).collect();
            let h = grid.heads(c as u32, c as u32 + 1)[0];
            assert_eq!(
                h != NIL && h & ONLY != 0,
                members.len() == 1,
                "cell {c} with {} members has entry {h:#x}",
                members.len()
            );
            members
        })
        .collect();
    for first in 0..cells {
        for len in 1..=4.min(cells - first) {
            let want = (0..len)
                .filter(|&i| !members[first + i].is_empty())
                .fold(0u64, |bits, i| bits | 1 << i);
            assert_eq!(
                grid.occupied(first as u32, len as u32),
                want,
                "occupancy of cells {first}..{}",
                first + len
            );
        }
    }
    members
}

#[test]
fn member_lists_follow_every_insert_move_removal_and_relabelling() {
    let bx = SlidingBrick::cube(12.0, 0.0);
    let n = 40;
    let mut grid = Grid::new(&bx, [3, 3, 3], 2.0, n, 0.0);
    let cells = 27;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let mut model: Vec<Option<usize>> = vec![None; n];
    for _ in 0..20_000 {
        let p = rng.random_range(0..n);
        match (model[p], rng.random_range(0..3)) {
            (None, _) => {
                // Few cells for many particles, so cells pass through 0, 1 and several members.
                let c = rng.random_range(0..cells);
                grid.insert(p, c);
                model[p] = Some(c);
            }
            (Some(_), 0) => {
                grid.remove(p);
                model[p] = None;
            }
            (Some(_), _) => {
                let c = rng.random_range(0..cells);
                grid.relocate(p, c);
                model[p] = Some(c);
            }
        }
        if rng.random_range(0..200) == 0 {
            // The relabelling keeps only listed particles meaningful: list them all first.
            for (q, m) in model.iter_mut().enumerate() {
                if m.is_none() {
                    let c = rng.random_range(0..cells);
                    grid.insert(q, c);
                    *m = Some(c);
                }
            }
            let mut old_of: Vec<u32> = (0..n as u32).collect();
            for k in (1..n).rev() {
                old_of.swap(k, rng.random_range(0..=k));
            }
            let mut new_of = vec![0u32; n];
            for (k, &o) in old_of.iter().enumerate() {
                new_of[o as usize] = k as u32;
            }
            let before = walked(&grid, cells);
            grid.relabel(&old_of, &new_of);
            let after = walked(&grid, cells);
            for (b, a) in before.iter().zip(&after) {
                let mapped: Vec<usize> = b.iter().map(|&p| new_of[p] as usize).collect();
                assert_eq!(
                    &mapped, a,
                    "a relabelling changed a cell's members or their order"
                );
            }
            model = (0..n).map(|k| model[old_of[k] as usize]).collect();
        }
        let lists = walked(&grid, cells);
        for (c, members) in lists.iter().enumerate() {
            let mut listed = members.clone();
            listed.sort_unstable();
            let expected: Vec<usize> = (0..n).filter(|&q| model[q] == Some(c)).collect();
            assert_eq!(listed, expected, "cell {c}");
        }
        for (q, m) in model.iter().enumerate() {
            if let Some(c) = m {
                assert_eq!(grid.cell_of(q), *c);
            }
        }
    }
}
