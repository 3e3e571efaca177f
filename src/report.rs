//! Results of a run: time-averaged observables with error bars, and writing them safely
//! (PHYSICS.md §5).
//!
//! Owns the reduction of observation bins to the numbers a user reads: stresses per unit mass
//! density (paper units when `shear_rate = 1`), temperature, compressibility factor, collision
//! rate, `mu_p / mu_p*`, normal stress differences, the energy balance and the residual of the
//! exact energy identity. Standard errors are by the jackknife over contiguous blocks of bins
//! (linear quantities reduce to plain block averaging; ratios such as `N1` get the right
//! first-order error). Files are written to a temporary name and renamed, so a result file is
//! either complete or absent.

use std::io::Write;
use std::path::Path;

use crate::observe::{Bin, Sym, XX, XY, XZ, YY, YZ, ZZ};
use crate::trajectory::Flow;

/// Observables of an aggregate of bins.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moments {
    /// Kinetic stress per unit mass density.
    pub kinetic: Sym,
    /// Collisional stress per unit mass density.
    pub collisional: Sym,
    /// Collisions per particle per unit time.
    pub collision_rate: f64,
    /// Drag dissipation (plus inelastic losses) over shear work; NaN without shear.
    pub energy_balance: f64,
}

impl Moments {
    /// Reduce bins of a system of `n` particles.
    pub fn of(bins: &[&Bin], n: usize, flow: &Flow) -> Self {
        let mut kinetic = [0.0; 6];
        let mut collisional = [0.0; 6];
        let (mut time, mut collisions, mut loss, mut work) = (0.0, 0u64, 0.0, 0.0);
        for b in bins {
            for a in 0..6 {
                kinetic[a] += b.kinetic[a];
                collisional[a] += b.collisional[a];
            }
            time += b.duration();
            collisions += b.collisions;
            loss += b.dissipation(flow) + b.inelastic_loss;
            work += b.shear_work(flow);
        }
        let norm = 1.0 / (n as f64 * time);
        Moments {
            kinetic: kinetic.map(|v| v * norm),
            collisional: collisional.map(|v| v * norm),
            collision_rate: 2.0 * collisions as f64 * norm,
            energy_balance: if work != 0.0 { loss / work } else { f64::NAN },
        }
    }

    /// Total stress.
    pub fn total(&self) -> Sym {
        std::array::from_fn(|a| self.kinetic[a] + self.collisional[a])
    }

    /// Granular temperature `<C.C>/3`.
    pub fn temperature(&self) -> f64 {
        (self.kinetic[XX] + self.kinetic[YY] + self.kinetic[ZZ]) / 3.0
    }

    /// Mean normal stress `tr(P)/3`.
    pub fn pressure(&self) -> f64 {
        let p = self.total();
        (p[XX] + p[YY] + p[ZZ]) / 3.0
    }
}

/// Every scalar reported with an error bar, as a function of [`Moments`].
const SCALARS: [&str; 8] = [
    "temperature",
    "compressibility",
    "collision_rate",
    "viscosity_ratio",
    "n1",
    "n2",
    "energy_balance",
    "pressure",
];

fn scalars(m: &Moments, phi: f64, shear: f64) -> [f64; 8] {
    let p = m.total();
    let t = m.temperature();
    let pr = m.pressure();
    let visc = if shear != 0.0 {
        -p[XY] * 48.0 * phi / (5.0 * std::f64::consts::PI.sqrt() * shear * t.sqrt())
    } else {
        f64::NAN
    };
    [
        t,
        pr / t,
        m.collision_rate,
        visc,
        (p[XX] - p[YY]) / pr,
        (p[YY] - p[ZZ]) / pr,
        m.energy_balance,
        pr,
    ]
}

/// Mean and jackknife standard error.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Value {
    /// Estimate over all bins.
    pub mean: f64,
    /// Jackknife standard error over blocks.
    pub stderr: f64,
}

/// Reduced observables with errors.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimates {
    /// Over all bins.
    pub all: Moments,
    /// Scalars by name (see `SCALARS`).
    pub scalars: Vec<(&'static str, Value)>,
    /// Standard errors of the total stress components.
    pub stress_stderr: Sym,
    /// Standard errors of the kinetic stress components.
    pub kinetic_stderr: Sym,
    /// Blocks used.
    pub blocks: usize,
}

/// Scalars, total and kinetic stress of one jackknife replica (all blocks but one).
type Replica = ([f64; 8], Sym, Sym);

/// Reduce measurement bins to estimates with jackknife errors over `blocks` contiguous blocks.
pub fn estimate(bins: &[Bin], n: usize, flow: &Flow, phi: f64, blocks: usize) -> Estimates {
    let refs: Vec<&Bin> = bins.iter().collect();
    let all = Moments::of(&refs, n, flow);
    let full = scalars(&all, phi, flow.shear);
    let b = blocks.min(bins.len()).max(1);
    let mut reps: Vec<Replica> = Vec::with_capacity(b);
    if b >= 2 {
        for g in 0..b {
            let (lo, hi) = (g * bins.len() / b, (g + 1) * bins.len() / b);
            let rest: Vec<&Bin> = bins[..lo].iter().chain(&bins[hi..]).collect();
            let m = Moments::of(&rest, n, flow);
            reps.push((scalars(&m, phi, flow.shear), m.total(), m.kinetic));
        }
    }
    let jack = |f: &dyn Fn(&Replica) -> f64| -> f64 {
        if reps.len() < 2 {
            return f64::NAN;
        }
        let k = reps.len() as f64;
        let mean = reps.iter().map(f).sum::<f64>() / k;
        ((k - 1.0) / k * reps.iter().map(|r| (f(r) - mean).powi(2)).sum::<f64>()).sqrt()
    };
    let scalars = SCALARS
        .iter()
        .enumerate()
        .map(|(i, name)| {
            (
                *name,
                Value {
                    mean: full[i],
                    stderr: jack(&|r| r.0[i]),
                },
            )
        })
        .collect();
    let stress_stderr = std::array::from_fn(|a| jack(&|r| r.1[a]));
    let kinetic_stderr = std::array::from_fn(|a| jack(&|r| r.2[a]));
    Estimates {
        all,
        scalars,
        stress_stderr,
        kinetic_stderr,
        blocks: reps.len(),
    }
}

/// A symmetric tensor as a 3x3 array, for JSON.
pub fn matrix(s: &Sym) -> [[f64; 3]; 3] {
    [
        [s[XX], s[XY], s[XZ]],
        [s[XY], s[YY], s[YZ]],
        [s[XZ], s[YZ], s[ZZ]],
    ]
}

/// Write `bytes` to `path` atomically: a temporary sibling, flushed, then renamed over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let tmp = path.with_extension(format!(
        "{}.partial",
        path.extension().and_then(|e| e.to_str()).unwrap_or("out")
    ));
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(bytes)?;
    f.sync_all()?;
    std::fs::rename(&tmp, path)
}

/// One CSV line of per-bin observables (header: [`TIMESERIES_HEADER`]).
pub fn timeseries_row(phase: &str, bin: &Bin, n: usize, flow: &Flow) -> String {
    let m = Moments::of(&[bin], n, flow);
    let p = m.total();
    format!(
        "{phase},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
        bin.t0,
        bin.t1,
        m.temperature(),
        p[XX],
        p[YY],
        p[ZZ],
        p[XY],
        p[XZ],
        p[YZ],
        m.kinetic[XY],
        m.collisional[XY],
        m.collision_rate,
        bin.energy_end,
        bin.energy_residual(flow),
    )
}

/// Header of the time-series CSV.
pub const TIMESERIES_HEADER: &str = "phase,t0,t1,temperature,p_xx,p_yy,p_zz,p_xy,p_xz,p_yz,p_xy_kinetic,p_xy_collisional,collision_rate,kinetic_energy,energy_residual\n";
