//! The searches of a critical-point protocol as a pure function of the ensembles known so far.
//!
//! A search is one case of the protocol, one particle number and one observation time: the grid
//! scanned upwards for the first point past the critical point, then the bracket halved
//! ([`super::protocol`] states the criterion). Replayed against the known ensembles, each search
//! is either finished (its [`Critical`] point) or waits for exactly one ensemble: the next grid
//! point or bisection midpoint. The ensembles all searches wait for are the next *stage*. Every
//! stage depends only on the results of the stages before it, and every result is a function of
//! the protocol file (a run's bits are fixed by its scenario and seed), so the sequence of
//! stages is too: one process or many tasks on a cluster, working stage by stage, run the same
//! ensembles and find the same critical points.

use super::Direction;
use super::protocol::{Critical, Ensemble};
use super::spec::{Spec, watch};

/// What identifies an ensemble: where, how many particles and seeds, and how long it is watched.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Key {
    /// Ignition or quenching.
    pub dir: Direction,
    /// Stokes number.
    pub stokes: f64,
    /// Volume fraction.
    pub volume_fraction: f64,
    /// Particles.
    pub particles: usize,
    /// Runs (seeds `0..seeds` after the base seed).
    pub seeds: u64,
    /// How long a run that has not crossed is watched.
    pub watch: f64,
}

impl Key {
    /// Whether `e` is this ensemble.
    pub fn matches(&self, e: &Ensemble) -> bool {
        e.dir == self.dir
            && e.stokes == self.stokes
            && e.volume_fraction == self.volume_fraction
            && e.particles == self.particles
            && e.watched == self.watch
            && e.passages.len() as u64 == self.seeds
    }

    /// The expected cost of one of its runs, in particle-time units: `N` times the time watched
    /// (a run that crosses early costs less).
    pub fn run_cost(&self) -> f64 {
        self.particles as f64 * self.watch
    }

    /// A file-name-safe label, unique per key.
    pub fn label(&self) -> String {
        let dir = match self.dir {
            Direction::Up => "ignition",
            Direction::Down => "quenching",
        };
        format!(
            "{dir}-st{:?}-phi{:?}-n{}-w{:?}-s{}",
            self.stokes, self.volume_fraction, self.particles, self.watch, self.seeds
        )
    }
}

/// One case of the protocol: a fixed parameter, a grid of the other, and how the criterion
/// reads an ensemble.
struct Case<'a> {
    dir: Direction,
    /// St for ignition, phi for quenching.
    fixed: f64,
    /// phi for ignition, St for quenching, ascending.
    grid: &'a [f64],
    particles: &'a [usize],
    seeds: u64,
    /// Observation times, ascending.
    times: &'a [f64],
}

impl Case<'_> {
    fn key(&self, x: f64, n: usize) -> Key {
        let (stokes, volume_fraction) = match self.dir {
            Direction::Up => (self.fixed, x),
            Direction::Down => (x, self.fixed),
        };
        Key {
            dir: self.dir,
            stokes,
            volume_fraction,
            particles: n,
            seeds: self.seeds,
            watch: watch(self.times),
        }
    }

    /// Whether an ensemble lies past the critical point (upwards along the grid): at least half
    /// ignited by `t_obs`, or, going up in St from the quenching side, fewer than half quenched.
    fn past(&self, e: &Ensemble, t_obs: f64) -> bool {
        match self.dir {
            Direction::Up => e.fraction_by(t_obs) >= Some(0.5),
            Direction::Down => e.fraction_by(t_obs) < Some(0.5),
        }
    }

    /// The bisection's midpoint: geometric in phi, arithmetic in St.
    fn mid(&self, a: f64, b: f64) -> f64 {
        match self.dir {
            Direction::Up => (a * b).sqrt(),
            Direction::Down => 0.5 * (a + b),
        }
    }
}

fn cases(spec: &Spec) -> Vec<Case<'_>> {
    let upper = spec.upper.iter().map(|u| Case {
        dir: Direction::Up,
        fixed: u.stokes,
        grid: &u.volume_fractions,
        particles: &u.particles,
        seeds: u.seeds.unwrap_or(spec.seeds),
        times: spec.times(&u.observation_times),
    });
    let lower = spec.lower.iter().map(|l| Case {
        dir: Direction::Down,
        fixed: l.volume_fraction,
        grid: &l.stokes,
        particles: &l.particles,
        seeds: l.seeds.unwrap_or(spec.seeds),
        times: spec.times(&l.observation_times),
    });
    upper.chain(lower).collect()
}

/// The state of every search given the `known` ensembles.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// The finished searches' critical points, in the protocol's order (case, particle number,
    /// observation time).
    pub critical: Vec<Critical>,
    /// The ensembles the unfinished searches wait for, each once, in the order the searches
    /// first ask for them: the next stage.
    pub needed: Vec<Key>,
}

/// Replay every search against `known`.
pub fn plan(spec: &Spec, known: &[Ensemble]) -> Plan {
    let find = |k: &Key| known.iter().find(|e| k.matches(e));
    let mut out = Plan {
        critical: Vec::new(),
        needed: Vec::new(),
    };
    for case in cases(spec) {
        for &n in case.particles {
            for &t_obs in case.times {
                match search(&case, n, t_obs, spec.bisection_steps, &find) {
                    Ok(c) => out.critical.push(c),
                    Err(k) if !out.needed.contains(&k) => out.needed.push(k),
                    Err(_) => {}
                }
            }
        }
    }
    out
}

/// The critical point of one search, or the ensemble it waits for.
fn search<'e>(
    case: &Case<'_>,
    n: usize,
    t_obs: f64,
    bisection_steps: usize,
    find: &impl Fn(&Key) -> Option<&'e Ensemble>,
) -> Result<Critical, Key> {
    let make = |bracket, note| Critical {
        dir: case.dir,
        fixed: case.fixed,
        particles: n,
        observation_time: t_obs,
        bracket,
        note,
    };
    let mut first_past = None;
    for (k, &x) in case.grid.iter().enumerate() {
        let key = case.key(x, n);
        let e = find(&key).ok_or(key)?;
        if case.past(e, t_obs) {
            first_past = Some(k);
            break;
        }
    }
    let k = match first_past {
        None => return Ok(make(None, "beyond the grid's last value")),
        Some(0) => return Ok(make(None, "before the grid's first value")),
        Some(k) => k,
    };
    let (mut lo, mut hi) = (case.grid[k - 1], case.grid[k]);
    for _ in 0..bisection_steps {
        let m = case.mid(lo, hi);
        let key = case.key(m, n);
        let e = find(&key).ok_or(key)?;
        if case.past(e, t_obs) {
            hi = m;
        } else {
            lo = m;
        }
    }
    Ok(make(Some((lo, hi)), ""))
}

/// An upper bound on the runs of the whole protocol: every grid point and bisection of every
/// search.
pub fn most_runs(spec: &Spec) -> usize {
    cases(spec)
        .iter()
        .map(|c| {
            let ensembles = c.grid.len() + c.times.len() * spec.bisection_steps;
            c.particles.len() * ensembles * c.seeds as usize
        })
        .sum()
}
