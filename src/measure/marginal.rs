//! Marginal velocity distributions `f_x(C_x)`, `f_y(C_y)`, `f_z(C_z)` (the paper's (4.4) and its
//! figures 5–6; docs/physics.md §5): time averages of histograms of each peculiar-velocity
//! component, in linear bins and in logarithmic bins of its magnitude.
//!
//! The quenched state is a power law (`f_y ~ 1/|C_y|`, (4.5)) over many decades below the shear
//! velocity `gamma a`, down to the exponentially small velocities of particles that have not
//! collided for many drag times, plus exactly zero for those that never collided since starting
//! at the gas velocity. So the logarithmic bins span [`LOG_MIN`, `LOG_MAX`] and exact zeros are
//! counted apart; linear bins of a fixed width resolve the peak and the tails on the scale the
//! caller chooses.
//!
//! Densities are normalised over all sampled values, zeros included: `sum(count) = values`, and
//! a linear bin's density is `count / (values * width)`. A logarithmic bin of `|C|` in
//! `[c0, c1)` holds both signs, so its density `count / (2 values (c1 - c0))` is the mean of
//! `f(c)` and `f(-c)` over the bin.

use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

use crate::Vec3;

/// Lowest magnitude of the logarithmic bins.
pub const LOG_MIN: f64 = 1e-12;
/// Highest magnitude of the logarithmic bins.
pub const LOG_MAX: f64 = 1e4;
/// Logarithmic bins per decade.
pub const PER_DECADE: usize = 10;
/// Decades covered by the logarithmic bins.
const DECADES: usize = 16;

/// Header of [`Marginals::csv`]. Rows are `linear` and `log` bins, then per axis the counts
/// outside them: `zero` (exactly zero), `below` ([`LOG_MIN`]), `above` ([`LOG_MAX`]) and
/// `outside` (the linear bins), with an empty density.
pub const CSV_HEADER: &str = "bins,axis,lo,hi,count,density\n";

/// One component's histograms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Axis {
    /// Linear bins, bin `k` centred on `(k - half) width`.
    pub linear: Vec<u64>,
    /// Values beyond the linear bins, either sign.
    pub linear_outside: u64,
    /// Logarithmic bins of `|C|`: bin `k` is `[LOG_MIN 10^(k/PER_DECADE), LOG_MIN 10^((k+1)/PER_DECADE))`.
    pub log: Vec<u64>,
    /// Values exactly zero.
    pub zero: u64,
    /// Nonzero values below [`LOG_MIN`].
    pub below: u64,
    /// Values at or above [`LOG_MAX`].
    pub above: u64,
}

/// Time-averaged marginal distributions of the three components.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Marginals {
    /// Width of a linear bin.
    pub width: f64,
    /// Linear bins on each side of the central one.
    pub half: usize,
    /// Snapshots added.
    pub samples: u64,
    /// Values added per component (snapshots times particles).
    pub values: u64,
    /// `x`, `y`, `z`.
    pub axes: [Axis; 3],
}

/// Why two histograms cannot be added.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the histograms have different linear bins ({0} and {1} wide)")]
pub struct BinMismatch(f64, f64);

impl Marginals {
    /// Empty histograms with `2 half + 1` linear bins of `width`, the middle one centred on zero.
    ///
    /// # Panics
    /// If `width` is not positive and finite (a caller's defect: the run derives it from the
    /// scenario's scales).
    pub fn new(width: f64, half: usize) -> Self {
        assert!(width > 0.0 && width.is_finite(), "bin width {width}");
        let axis = Axis {
            linear: vec![0; 2 * half + 1],
            linear_outside: 0,
            log: vec![0; DECADES * PER_DECADE],
            zero: 0,
            below: 0,
            above: 0,
        };
        Marginals {
            width,
            half,
            samples: 0,
            values: 0,
            axes: [axis.clone(), axis.clone(), axis],
        }
    }

    /// Add one snapshot of peculiar velocities.
    pub fn add(&mut self, c: &[Vec3]) {
        let half = self.half as f64;
        let log_bins = (DECADES * PER_DECADE) as f64;
        for v in c {
            for (axis, x) in self.axes.iter_mut().zip([v.x, v.y, v.z]) {
                let k = (x / self.width).round() + half;
                if (0.0..=2.0 * half).contains(&k) {
                    axis.linear[k as usize] += 1;
                } else {
                    axis.linear_outside += 1;
                }
                let m = x.abs();
                if m == 0.0 {
                    axis.zero += 1;
                } else if m < LOG_MIN {
                    axis.below += 1;
                } else {
                    let k = ((m / LOG_MIN).log10() * PER_DECADE as f64).floor();
                    if k < log_bins {
                        axis.log[k as usize] += 1;
                    } else {
                        axis.above += 1;
                    }
                }
            }
        }
        self.samples += 1;
        self.values += c.len() as u64;
    }

    /// Add another run's histograms (a replica of the same scenario).
    pub fn merge(&mut self, o: &Marginals) -> Result<(), BinMismatch> {
        if o.width != self.width || o.half != self.half {
            return Err(BinMismatch(self.width, o.width));
        }
        let add = |a: &mut [u64], b: &[u64]| a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        for (a, b) in self.axes.iter_mut().zip(&o.axes) {
            add(&mut a.linear, &b.linear);
            add(&mut a.log, &b.log);
            a.linear_outside += b.linear_outside;
            a.zero += b.zero;
            a.below += b.below;
            a.above += b.above;
        }
        self.samples += o.samples;
        self.values += o.values;
        Ok(())
    }

    /// Edges `[lo, hi)` of logarithmic bin `k`.
    pub fn log_edges(k: usize) -> (f64, f64) {
        let at = |k: usize| LOG_MIN * 10f64.powf(k as f64 / PER_DECADE as f64);
        (at(k), at(k + 1))
    }

    /// The histograms as CSV rows `bins,axis,lo,hi,count,density` (see the module doc for the
    /// normalisation), linear bins first; empty bins are included so the grid is explicit.
    pub fn csv(&self) -> String {
        let mut s = String::from(CSV_HEADER);
        let values = self.values.max(1) as f64;
        for (name, axis) in ["x", "y", "z"].iter().zip(&self.axes) {
            for (k, &n) in axis.linear.iter().enumerate() {
                let mid = (k as f64 - self.half as f64) * self.width;
                let (lo, hi) = (mid - 0.5 * self.width, mid + 0.5 * self.width);
                let f = n as f64 / (values * self.width);
                let _ = writeln!(s, "linear,{name},{lo},{hi},{n},{f}");
            }
            for (k, &n) in axis.log.iter().enumerate() {
                let (lo, hi) = Self::log_edges(k);
                let f = n as f64 / (2.0 * values * (hi - lo));
                let _ = writeln!(s, "log,{name},{lo},{hi},{n},{f}");
            }
            let outside = self.width * (self.half as f64 + 0.5);
            for (bins, lo, hi, n) in [
                ("zero", 0.0, 0.0, axis.zero),
                ("below", 0.0, LOG_MIN, axis.below),
                ("above", LOG_MAX, f64::INFINITY, axis.above),
                ("outside", outside, f64::INFINITY, axis.linear_outside),
            ] {
                let _ = writeln!(s, "{bins},{name},{lo},{hi},{n},");
            }
        }
        s
    }

    /// Read back what [`Marginals::csv`] wrote (`samples` is not in the file and reads as 0).
    pub fn from_csv(text: &str) -> Result<Self, String> {
        let mut rows = Vec::new();
        for (k, line) in text.lines().enumerate().skip(1) {
            let f: Vec<&str> = line.split(',').collect();
            let bad = |what: &str| format!("line {}: {what}", k + 1);
            let axis = ["x", "y", "z"]
                .iter()
                .position(|a| f.get(1) == Some(a))
                .ok_or_else(|| bad("no axis x, y or z"))?;
            let num = |i: usize| f.get(i).and_then(|v| v.parse::<f64>().ok());
            let (lo, hi) = (num(2), num(3));
            let count = f.get(4).and_then(|v| v.parse::<u64>().ok());
            match (lo, hi, count) {
                (Some(lo), Some(hi), Some(n)) => rows.push((f[0].to_owned(), axis, lo, hi, n)),
                _ => return Err(bad("lo, hi and count must be numbers")),
            }
        }
        let linear: Vec<_> = rows
            .iter()
            .filter(|r| r.0 == "linear" && r.1 == 0)
            .collect();
        let (first, half) = match linear.first() {
            Some(r) if linear.len() % 2 == 1 => (r, linear.len() / 2),
            _ => return Err("no odd run of linear bins for x".to_owned()),
        };
        let mut m = Marginals::new(first.3 - first.2, half);
        let mut seen = [[0usize; 2]; 3];
        for (bins, axis, _, _, n) in rows {
            let a = &mut m.axes[axis];
            let slot = match bins.as_str() {
                "linear" => a
                    .linear
                    .get_mut(seen[axis][0])
                    .inspect(|_| seen[axis][0] += 1),
                "log" => a.log.get_mut(seen[axis][1]).inspect(|_| seen[axis][1] += 1),
                "zero" => Some(&mut a.zero),
                "below" => Some(&mut a.below),
                "above" => Some(&mut a.above),
                "outside" => Some(&mut a.linear_outside),
                other => return Err(format!("unknown bins {other:?}")),
            };
            *slot.ok_or_else(|| format!("more {bins} bins than this version writes"))? = n;
        }
        m.values = m.axes[0].linear.iter().sum::<u64>() + m.axes[0].linear_outside;
        Ok(m)
    }

    /// `<c^k>` of `axis` over the values in its linear bins, each at its bin's centre (the
    /// values beyond the bins are left out; with bins much narrower than the spread, the
    /// centring changes `<c^2>` by `width^2/12` and the flatness by less).
    pub fn linear_moment(&self, axis: usize, k: i32) -> f64 {
        let bins = &self.axes[axis].linear;
        let total: u64 = bins.iter().sum();
        let sum: f64 = bins
            .iter()
            .enumerate()
            .map(|(i, &n)| n as f64 * self.linear_centre(i).powi(k))
            .sum();
        sum / total.max(1) as f64
    }

    /// `(bin centre, density)` of every linear bin of `axis`, in order.
    pub fn linear_density(&self, axis: usize) -> Vec<(f64, f64)> {
        let values = self.values.max(1) as f64;
        self.axes[axis]
            .linear
            .iter()
            .enumerate()
            .map(|(i, &n)| (self.linear_centre(i), n as f64 / (values * self.width)))
            .collect()
    }

    /// Centre of linear bin `i`.
    fn linear_centre(&self, i: usize) -> f64 {
        (i as f64 - self.half as f64) * self.width
    }

    /// Counts outside the bins, for the summary: per axis the exact zeros, the nonzero values
    /// below [`LOG_MIN`], those at or above [`LOG_MAX`] and those beyond the linear bins, each as
    /// a fraction of all values.
    pub fn tails(&self) -> serde_json::Value {
        let values = self.values.max(1) as f64;
        let frac = |f: fn(&Axis) -> u64| self.axes.each_ref().map(|a| f(a) as f64 / values);
        serde_json::json!({
            "samples": self.samples,
            "values": self.values,
            "linear_bin_width": self.width,
            "linear_range": self.width * (self.half as f64 + 0.5),
            "zero_fraction": frac(|a| a.zero),
            "below_log_range_fraction": frac(|a| a.below),
            "above_log_range_fraction": frac(|a| a.above),
            "outside_linear_range_fraction": frac(|a| a.linear_outside),
        })
    }
}

/// A power law `f = A |C|^p` fitted to logarithmic bins.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PowerLaw {
    /// The exponent `p`.
    pub exponent: f64,
    /// Its standard error from counting alone (Poisson counts, weighted least squares); samples
    /// of one run are correlated in time, so the true error is larger.
    pub counting_stderr: f64,
    /// Bins used.
    pub bins: usize,
    /// Values in them.
    pub values: u64,
}

impl Marginals {
    /// Fit `ln f = ln A + p ln |C|` on the logarithmic bins of `axis` (0 = x, 1 = y, 2 = z) that
    /// lie wholly inside `[lo, hi]` and hold at least one value, each weighted by its count (the
    /// inverse variance of `ln f` for Poisson counts), at the bins' geometric centres. `None`
    /// with fewer than three such bins.
    pub fn power_law(&self, axis: usize, lo: f64, hi: f64) -> Option<PowerLaw> {
        let a = &self.axes[axis];
        let points: Vec<(f64, f64, f64)> = (0..a.log.len())
            .filter_map(|k| {
                let (c0, c1) = Self::log_edges(k);
                let n = a.log[k];
                (c0 >= lo * (1.0 - 1e-12) && c1 <= hi * (1.0 + 1e-12) && n > 0).then(|| {
                    let f = n as f64 / (2.0 * self.values as f64 * (c1 - c0));
                    ((c0 * c1).sqrt().ln(), f.ln(), n as f64)
                })
            })
            .collect();
        if points.len() < 3 {
            return None;
        }
        let w: f64 = points.iter().map(|p| p.2).sum();
        let mx = points.iter().map(|p| p.2 * p.0).sum::<f64>() / w;
        let my = points.iter().map(|p| p.2 * p.1).sum::<f64>() / w;
        let sxx: f64 = points.iter().map(|p| p.2 * (p.0 - mx).powi(2)).sum();
        let sxy: f64 = points.iter().map(|p| p.2 * (p.0 - mx) * (p.1 - my)).sum();
        Some(PowerLaw {
            exponent: sxy / sxx,
            counting_stderr: sxx.sqrt().recip(),
            bins: points.len(),
            values: points.iter().map(|p| p.2 as u64).sum(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// Integrating the CSV's densities over their bins, plus the values outside the bins, gives
    /// one for each kind of bin and each axis.
    #[test]
    fn densities_are_normalised() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let mut m = Marginals::new(0.1, 50);
        for _ in 0..20 {
            let c: Vec<Vec3> = (0..500)
                .map(|_| {
                    let u: f64 = rng.random_range(-1.0..1.0);
                    Vec3::new(u * 8.0, u.powi(9), if u > 0.9 { 0.0 } else { u })
                })
                .collect();
            m.add(&c);
        }
        let mut integral = std::collections::HashMap::new();
        for row in m.csv().lines().skip(1) {
            let f: Vec<&str> = row.split(',').collect();
            if f[0] != "linear" && f[0] != "log" {
                continue;
            }
            let (lo, hi, density): (f64, f64, f64) = (
                f[2].parse().unwrap(),
                f[3].parse().unwrap(),
                f[5].parse().unwrap(),
            );
            let sides = if f[0] == "log" { 2.0 } else { 1.0 };
            *integral
                .entry((f[0].to_owned(), f[1].to_owned()))
                .or_insert(0.0) += sides * density * (hi - lo);
        }
        let values = m.values as f64;
        for (a, (name, axis)) in ["x", "y", "z"].iter().zip(&m.axes).enumerate() {
            let linear = integral[&("linear".to_owned(), name.to_string())];
            let outside = axis.linear_outside as f64 / values;
            assert!(
                (linear + outside - 1.0).abs() < 1e-9,
                "axis {a}: {linear} + {outside}"
            );
            let log = integral[&("log".to_owned(), name.to_string())];
            let rest = (axis.zero + axis.below + axis.above) as f64 / values;
            assert!((log + rest - 1.0).abs() < 1e-9, "axis {a}: {log} + {rest}");
        }
        assert!(m.axes[0].linear_outside > 0, "x reaches beyond +-5.05");
        assert!(m.axes[1].below > 0, "u^9 falls below 1e-12");
        assert!(m.axes[2].zero > 0, "z has exact zeros");
        let mut back = Marginals::from_csv(&m.csv()).unwrap();
        back.samples = m.samples;
        // The width comes back from printed edges, so to rounding.
        assert!((back.width / m.width - 1.0).abs() < 1e-12);
        back.width = m.width;
        assert_eq!(back, m);
    }

    /// A log-uniform magnitude has `f(|C|) ~ 1/|C|`: every logarithmic bin holds the same share.
    #[test]
    fn log_bins_see_a_power_law() {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
        let mut m = Marginals::new(1.0, 1);
        let c: Vec<Vec3> = (0..200_000)
            .map(|_| {
                let e: f64 = rng.random_range(-6.0..-2.0);
                Vec3::new(10f64.powf(e), -(10f64.powf(e)), 0.0)
            })
            .collect();
        m.add(&c);
        let per_bin = 200_000.0 / (4 * PER_DECADE) as f64;
        let lo = 6 * PER_DECADE;
        for k in lo..lo + 4 * PER_DECADE {
            for a in 0..2 {
                let n = m.axes[a].log[k] as f64;
                assert!((n - per_bin).abs() < 5.0 * per_bin.sqrt(), "bin {k}: {n}");
            }
        }
        let fit = m.power_law(0, 1e-6, 1e-2).expect("forty bins");
        assert_eq!(fit.bins, 4 * PER_DECADE);
        assert!(
            (fit.exponent + 1.0).abs() < 4.0 * fit.counting_stderr,
            "{fit:?}"
        );
        assert!(fit.counting_stderr < 0.01, "{fit:?}");
        assert_eq!(m.axes[0].log[lo - 1], 0);
        assert_eq!(m.axes[0].log[lo + 4 * PER_DECADE], 0);
        // u^2 for uniform u has density 1/(2 sqrt(c)): exponent -1/2.
        let mut m = Marginals::new(1.0, 1);
        let c: Vec<Vec3> = (0..200_000)
            .map(|_| Vec3::new(rng.random_range(0.0f64..1.0).powi(2), 0.0, 0.0))
            .collect();
        m.add(&c);
        let fit = m.power_law(0, 1e-4, 1e-1).expect("thirty bins");
        assert!(
            (fit.exponent + 0.5).abs() < 4.0 * fit.counting_stderr,
            "{fit:?}"
        );
    }

    #[test]
    fn merging_adds_and_refuses_other_bins() {
        let c = [Vec3::new(0.3, -0.3, 2.0)];
        let mut a = Marginals::new(0.5, 4);
        a.add(&c);
        let mut b = a.clone();
        b.merge(&a).unwrap();
        assert_eq!(b.values, 2);
        assert_eq!(b.axes[0].linear[5], 2);
        assert_eq!(b.axes[1].linear[3], 2);
        assert!(b.merge(&Marginals::new(0.25, 4)).is_err());
    }
}
