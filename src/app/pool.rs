//! The thread pools of the commands that run many runs at once (sweeps, critical-point searches,
//! replay's re-simulation): one worker per core unless `--threads` says otherwise.

/// How many workers `threads` asks for: one per core if `None` or 0 (as rayon takes 0).
pub fn threads(threads: Option<usize>) -> usize {
    threads
        .filter(|&n| n > 0)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// A pool of `threads` workers (default: one per core), and its size.
pub fn pool(threads: Option<usize>) -> (usize, rayon::ThreadPool) {
    let n = self::threads(threads);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .expect("a thread pool of a few threads can be built");
    (n, pool)
}
