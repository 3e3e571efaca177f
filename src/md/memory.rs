//! The engine's memory: huge pages for its large arrays, and the size from which it prefetches
//! (docs/performance.md, "Scaling with N").
//!
//! At N = 10^6 the state is some 180 MB, and every event reads it at a few random places: a
//! particle, the heads of its neighbourhood's cells, their first members, its calendar slot.
//! With 4 KiB pages such reads also miss the address-translation cache, which covers a few
//! megabytes; with 2 MiB pages it covers gigabytes. And each is a wait on memory unless it was
//! asked for ahead (`md::ahead`, the calendar's next blocks). Both are hints: they never change
//! a value, so results do not depend on them.

/// Particles (and calendar slots) from which the engine prefetches (see `md::ahead`). At about
/// 200 bytes of state each that is 10 MB, far beyond the per-core caches. Measured: prefetching
/// made N = 10^5 1.2-1.5x faster, and N = 10^4 up to 8% slower (docs/performance.md).
pub(crate) const PREFETCH_FROM: usize = 50_000;

/// Arrays at least this long (in bytes) are asked for huge pages: smaller ones fit the
/// translation cache anyway.
const HUGE_FROM: usize = 2 << 20;

/// A vector of `n` copies of `value`, on huge pages where the system grants them.
pub fn filled<T: Clone>(n: usize, value: T) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    advise_huge(&v);
    v.resize(n, value);
    v
}

/// The `n` items of `items` collected into a vector on huge pages where the system grants them.
pub fn collected<T>(n: usize, items: impl IntoIterator<Item = T>) -> Vec<T> {
    let mut v = Vec::with_capacity(n);
    advise_huge(&v);
    v.extend(items);
    v
}

/// An empty vector with room for `n` items, on huge pages where the system grants them.
pub fn with_room<T>(n: usize) -> Vec<T> {
    let v = Vec::with_capacity(n);
    advise_huge(&v);
    v
}

/// Push `item` onto `v`; when `v` is full it moves to a buffer twice as large, itself on huge
/// pages where the system grants them (a plain push would grow onto ordinary pages).
#[inline]
pub fn push<T>(v: &mut Vec<T>, item: T) {
    if v.len() == v.capacity() {
        let mut grown = with_room((2 * v.capacity()).max(64));
        grown.append(v);
        *v = grown;
    }
    v.push(item);
}

/// Ask for huge pages under `v`'s capacity before it is first written (when the pages are
/// still unmapped, so they can be huge from the start).
fn advise_huge<T>(v: &Vec<T>) {
    let bytes = v.capacity() * std::mem::size_of::<T>();
    if bytes < HUGE_FROM {
        return;
    }
    #[cfg(target_os = "linux")]
    {
        const PAGE: usize = 4096;
        let start = (v.as_ptr() as usize).next_multiple_of(PAGE);
        let end = (v.as_ptr() as usize + bytes) & !(PAGE - 1);
        // SAFETY: the range lies inside `v`'s allocation, and MADV_HUGEPAGE changes how its
        // pages are backed, never their contents. A kernel without transparent huge pages
        // refuses, which changes nothing.
        unsafe {
            libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
        }
    }
}
