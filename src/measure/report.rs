//! Results of a run: time-averaged observables with error bars, and writing them safely
//! (docs/physics.md §5).
//!
//! Owns the reduction of observation bins to the numbers a user reads: stresses per unit mass
//! density (paper units when `shear_rate = 1`), temperature, compressibility factor, collision
//! rate, `mu_p / mu_p*`, normal stress differences, the energy balance and the residual of the
//! exact energy identity. Standard errors come from the time series of each observable's
//! jackknife pseudo-values, analysed for their autocorrelation by [`stats`], so ratios such as
//! `N1` get the right first-order error and correlated bins do not shrink it. Files are written to a temporary name and renamed, so a result file is
//! either complete or absent.

use crate::measure::observe::{Bin, Sym, XX, XY, XZ, YY, YZ, ZZ};
use crate::measure::stats;
use crate::physics::trajectory::Flow;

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
        let mut sums = Sums::default();
        for b in bins {
            sums.add(&Sums::of(b, flow), 1.0);
        }
        sums.moments(n)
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

/// The additive content of bins, from which every observable is a smooth function: what the
/// error analysis removes one bin at a time.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Sums {
    kinetic: Sym,
    collisional: Sym,
    time: f64,
    collisions: f64,
    loss: f64,
    work: f64,
}

impl Sums {
    fn of(b: &Bin, flow: &Flow) -> Self {
        Sums {
            kinetic: b.kinetic,
            collisional: b.collisional,
            time: b.duration(),
            collisions: b.collisions as f64,
            loss: b.dissipation(flow) + b.inelastic_loss,
            work: b.shear_work(flow),
        }
    }

    /// `self += sign * other`.
    fn add(&mut self, other: &Sums, sign: f64) {
        for a in 0..6 {
            self.kinetic[a] += sign * other.kinetic[a];
            self.collisional[a] += sign * other.collisional[a];
        }
        self.time += sign * other.time;
        self.collisions += sign * other.collisions;
        self.loss += sign * other.loss;
        self.work += sign * other.work;
    }

    fn moments(&self, n: usize) -> Moments {
        let norm = 1.0 / (n as f64 * self.time);
        Moments {
            kinetic: self.kinetic.map(|v| v * norm),
            collisional: self.collisional.map(|v| v * norm),
            collision_rate: 2.0 * self.collisions * norm,
            energy_balance: if self.work != 0.0 {
                self.loss / self.work
            } else {
                f64::NAN
            },
        }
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

/// A reduced observable: its value over all bins and the error analysis of its mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Value {
    /// Estimate over all bins.
    pub mean: f64,
    /// Standard error of `mean`, accounting for the correlation of successive bins.
    pub stderr: f64,
    /// The correlation analysis behind `stderr`, in bins.
    pub analysis: stats::Estimate,
}

/// Reduced observables with errors.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimates {
    /// Over all bins.
    pub all: Moments,
    /// Scalars by name (see `SCALARS`).
    pub scalars: Vec<(&'static str, Value)>,
    /// The total stress components.
    pub stress: [Value; 6],
    /// The kinetic stress components.
    pub kinetic: [Value; 6],
    /// Mean duration of a bin, converting the analyses' bins to time.
    pub bin_duration: f64,
}

/// Index of the temperature in `SCALARS` (and the outputs).
const TEMPERATURE: usize = 0;

/// Every observable with an error: the scalars, then the total and the kinetic stress.
const OUTPUTS: usize = SCALARS.len() + 12;

fn outputs(sums: &Sums, n: usize, phi: f64, shear: f64) -> [f64; OUTPUTS] {
    let m = sums.moments(n);
    let (scalars, total) = (scalars(&m, phi, shear), m.total());
    std::array::from_fn(|i| match i {
        i if i < SCALARS.len() => scalars[i],
        i if i < SCALARS.len() + 6 => total[i - SCALARS.len()],
        i => m.kinetic[i - SCALARS.len() - 6],
    })
}

/// Reduce the measurement bins of independent runs (`replicas`, each in time order) of one
/// scenario to estimates with correlation-aware errors (docs/errors.md).
///
/// Every observable `f` is a smooth function of the bins' sums `S`. Removing bin `t` gives the
/// jackknife pseudo-value `p_t = N f(S) - (N - 1) f(S - s_t)` (N bins in all), a series whose
/// fluctuations are those of `N grad f . s_t`, the bin's first-order contribution to the error
/// of `f` (ratios such as `N1` included). Independent bins would make the naive error of the
/// pseudo-values' mean the jackknife error; here the pseudo-values of each replica form a time
/// series whose error comes from [`stats::windowed`], with the replicas independent. The
/// quoted value is `f(S)` itself.
///
/// `floor` is a correlation time, in time units, known to bound the slowest relaxation from
/// below (half the drag time under linear drag: drag is the only thing that removes kinetic
/// energy, collisions conserve it and the shear heating grows with the temperature, so the
/// temperature cannot relax faster than `tau_v/2`); 0 when none is known. The window of the
/// temperature, and of any observable whose own correlation time is at least half the floor,
/// is at least four floors, and every analysis carries the floor
/// ([`stats::Estimate::with_floor`]): every observable is a function of one state and carries
/// some of the temperature's relaxation, so a run too short to show that slow decay does not
/// pass for a long one.
pub fn estimate(replicas: &[&[Bin]], n: usize, flow: &Flow, phi: f64, floor: f64) -> Estimates {
    let sums: Vec<Vec<Sums>> = replicas
        .iter()
        .map(|bins| bins.iter().map(|b| Sums::of(b, flow)).collect())
        .collect();
    let mut total = Sums::default();
    for s in sums.iter().flatten() {
        total.add(s, 1.0);
    }
    let full = outputs(&total, n, phi, flow.shear);
    let count: usize = sums.iter().map(Vec::len).sum();
    let nf = count as f64;
    let pseudo: Vec<Vec<[f64; OUTPUTS]>> = sums
        .iter()
        .map(|run| {
            run.iter()
                .map(|s| {
                    let mut rest = total;
                    rest.add(s, -1.0);
                    let f = outputs(&rest, n, phi, flow.shear);
                    std::array::from_fn(|i| nf * full[i] - (nf - 1.0) * f[i])
                })
                .collect()
        })
        .collect();
    let series: Vec<Vec<Vec<f64>>> = (0..OUTPUTS)
        .map(|i| {
            pseudo
                .iter()
                .map(|run| run.iter().map(|p| p[i]).collect())
                .collect()
        })
        .collect();
    let refs: Vec<Vec<&[f64]>> = series
        .iter()
        .map(|runs| runs.iter().map(Vec::as_slice).collect())
        .collect();
    let bin = total.time / nf;
    let floor_bins = floor / bin;
    let values: Vec<Value> = (0..OUTPUTS)
        .map(|i| {
            let own = stats::autocorrelated(&refs[i]);
            // The temperature, and what follows it as slowly (pressure, normal stresses), is
            // summed over at least four floors; a fast observable keeps its own window.
            let slow = i == TEMPERATURE || own.tau >= 0.5 * floor_bins;
            let analysis = if slow && floor_bins > 0.0 {
                stats::windowed(&refs[i], (4.0 * floor_bins).ceil() as usize)
            } else {
                own
            }
            .with_floor(floor_bins);
            Value {
                mean: full[i],
                stderr: analysis.stderr,
                analysis,
            }
        })
        .collect();
    Estimates {
        all: total.moments(n),
        scalars: SCALARS
            .iter()
            .copied()
            .zip(values.iter().copied())
            .collect(),
        stress: std::array::from_fn(|a| values[SCALARS.len() + a]),
        kinetic: std::array::from_fn(|a| values[SCALARS.len() + 6 + a]),
        bin_duration: bin,
    }
}

/// Standard errors of the scalars (by name, as in [`Estimates::scalars`]) by the jackknife over
/// `blocks` contiguous blocks of one run's bins, treated as independent: the estimator that a
/// fixed block count gives, kept as the contrast of the error calibration
/// ([`crate::app::validate::errors`]). It is too small whenever a block is not much longer than the
/// correlation time.
pub fn block_jackknife(
    bins: &[Bin],
    n: usize,
    flow: &Flow,
    phi: f64,
    blocks: usize,
) -> Vec<(&'static str, f64)> {
    let sums: Vec<Sums> = bins.iter().map(|b| Sums::of(b, flow)).collect();
    let mut total = Sums::default();
    for s in &sums {
        total.add(s, 1.0);
    }
    let b = blocks.min(bins.len());
    let replicas: Vec<[f64; OUTPUTS]> = (0..b)
        .map(|g| {
            let mut rest = total;
            for s in &sums[g * bins.len() / b..(g + 1) * bins.len() / b] {
                rest.add(s, -1.0);
            }
            outputs(&rest, n, phi, flow.shear)
        })
        .collect();
    let k = b as f64;
    SCALARS
        .iter()
        .enumerate()
        .map(|(i, name)| {
            let mean = replicas.iter().map(|r| r[i]).sum::<f64>() / k;
            let squares: f64 = replicas.iter().map(|r| (r[i] - mean).powi(2)).sum();
            let stderr = if b >= 2 {
                ((k - 1.0) / k * squares).sqrt()
            } else {
                f64::NAN
            };
            (*name, stderr)
        })
        .collect()
}

/// A symmetric tensor as a 3x3 array, for JSON.
pub fn matrix(s: &Sym) -> [[f64; 3]; 3] {
    [
        [s[XX], s[XY], s[XZ]],
        [s[XY], s[YY], s[YZ]],
        [s[XZ], s[YZ], s[ZZ]],
    ]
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
