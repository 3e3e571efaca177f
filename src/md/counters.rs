//! What the engine counts as it runs: events by kind. Runs report them (`summary.json`), and
//! the scaling bench reads events and transits per collision from them
//! (docs/performance.md, "Scaling with N").

/// Event counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Counters {
    /// All events popped from the calendar.
    pub events: u64,
    /// Collisions executed.
    pub collisions: u64,
    /// Cell transits (box-face crossings included).
    pub transits: u64,
    /// Rechecks (horizon ends and undecided searches).
    pub rechecks: u64,
    /// Collision predictions invalidated before they fired.
    pub stale: u64,
    /// Predicted contacts found not approaching when executed (rounding), skipped.
    pub grazes: u64,
}

impl Counters {
    /// Add another run's counts (replicas of one sweep point).
    pub fn add(&mut self, other: &Counters) {
        self.events += other.events;
        self.collisions += other.collisions;
        self.transits += other.transits;
        self.rechecks += other.rechecks;
        self.stale += other.stale;
        self.grazes += other.grazes;
    }
}
