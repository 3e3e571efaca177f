//! Figures 5 and 6: the quenched state's marginal velocity distributions. Figure 5 is `f_x(C_x)`
//! on linear bins against a logarithmic density (log–linear), figure 6 `f_x` and `f_y` against
//! `|C|` on logarithmic bins (log–log), with power laws fitted over stated ranges beside the
//! paper's exponents (`f_x ~ C_x^-0.91`, `f_y ~ C_y^-1.03`) and the `1/|C_y|` of its (4.5).
//!
//! Each sweep point's `distribution.csv` holds the samples of its runs that stayed quenched
//! (a run ended by its ignition is left out; see [`crate::app::run::Control::stop_on_ignition`]).
//! Writes `fig5.{png,svg}`, `fig6.{png,svg}` and `fig5-6.md`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;

use super::{FigureError, SERIES, Table, write_table};
use crate::io::plot::{self, Curve, Marks, Panel};
use crate::measure::marginal::Marginals;

/// Fit ranges `(axis, lo, hi, what)` in units of `gamma a`: just below the shear velocity, where
/// the paper's exponents were read, and deep below it, where a particle's velocity decays
/// exponentially after its last collision and (4.5) gives exactly `-1`.
pub const FITS: [(usize, f64, f64, &str); 4] = [
    (0, 1e-2, 1.0, "x, near the shear velocity"),
    (1, 1e-2, 0.3, "y, near the shear velocity"),
    (0, 1e-6, 1e-2, "x, far below it"),
    (1, 1e-6, 1e-2, "y, far below it"),
];

/// The paper's exponents for `f_x` and `f_y` (its section 4).
pub const PAPER: [f64; 2] = [-0.91, -1.03];

/// One point's histograms, read back from its `distribution.csv`, and its replicas' own.
struct Read {
    phi: f64,
    m: Marginals,
    /// Each replica that stayed quenched.
    replicas: Vec<Marginals>,
    /// Replicas run.
    runs: usize,
}

/// A fit with its jackknife standard error over replicas.
struct Fitted {
    exponent: f64,
    stderr: Option<f64>,
    bins: usize,
}

impl Read {
    /// `(bin centre, density)` of the nonempty linear bins of `axis`.
    fn linear(&self, axis: usize) -> Vec<(f64, f64)> {
        let mut bins = self.m.linear_density(axis);
        bins.retain(|(_, density)| *density > 0.0);
        bins
    }

    /// `(geometric bin centre, density)` of the nonempty logarithmic bins of `axis`.
    fn log(&self, axis: usize) -> Vec<(f64, f64)> {
        let values = self.m.values.max(1) as f64;
        self.m.axes[axis]
            .log
            .iter()
            .enumerate()
            .filter(|(_, n)| **n > 0)
            .map(|(k, &n)| {
                let (lo, hi) = Marginals::log_edges(k);
                ((lo * hi).sqrt(), n as f64 / (2.0 * values * (hi - lo)))
            })
            .collect()
    }
}

impl Read {
    /// The power law over `[lo, hi]` of `axis` on all replicas, with the jackknife error over
    /// the replicas (each left out in turn: samples within a run are correlated, runs are not).
    fn fit(&self, axis: usize, lo: f64, hi: f64) -> Option<Fitted> {
        let all = self.m.power_law(axis, lo, hi)?;
        let n = self.replicas.len();
        let stderr = (n >= 2)
            .then(|| {
                let partial: Option<Vec<f64>> = (0..n)
                    .map(|k| {
                        let mut rest = Marginals::new(self.m.width, self.m.half);
                        for (j, r) in self.replicas.iter().enumerate() {
                            if j != k {
                                rest.merge(r).ok()?;
                            }
                        }
                        rest.power_law(axis, lo, hi).map(|f| f.exponent)
                    })
                    .collect();
                let partial = partial?;
                let mean = partial.iter().sum::<f64>() / n as f64;
                let var = partial.iter().map(|p| (p - mean).powi(2)).sum::<f64>();
                Some((var * (n - 1) as f64 / n as f64).sqrt())
            })
            .flatten();
        Some(Fitted {
            exponent: all.exponent,
            stderr,
            bins: all.bins,
        })
    }
}

fn read_point(point_dir: &Path, phi: f64) -> Result<Read, FigureError> {
    let path = point_dir.join("distribution.csv");
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(&path).map_err(|e| FigureError::Unreadable {
        path: shown.clone(),
        reason: format!("{e} (figures 5-6 need DSMC points, which write it)"),
    })?;
    let m = Marginals::from_csv(&text).map_err(|problem| FigureError::Malformed {
        path: shown,
        problem,
    })?;
    let measured = crate::app::sweep::exec::replica_measurements(point_dir);
    let runs = measured.len();
    let replicas = measured
        .into_iter()
        .filter(|r| r.ignited_at.is_none())
        .filter_map(|r| r.marginals)
        .collect();
    Ok(Read {
        phi,
        m,
        replicas,
        runs,
    })
}

/// Draw figures 5 and 6 from the sweep in `sweep_dir` into `out`.
pub fn draw(sweep_dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let t = Table::read(sweep_dir)?;
    let labels = t.text("label")?;
    let phis = t.numbers("volume_fraction")?;
    let st = super::first_finite(&t.numbers("stokes")?);
    let points = labels
        .iter()
        .zip(&phis)
        .map(|(l, &phi)| read_point(&sweep_dir.join("points").join(l), phi))
        .collect::<Result<Vec<_>, _>>()?;
    let span = |curves: &[Curve]| {
        curves
            .iter()
            .flat_map(|c| c.points.iter().map(|p| p.1))
            .filter(|v| *v > 0.0)
            .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)))
    };
    // Figure 5: f_x on linear bins, as points (the far tails have isolated single counts,
    // which a line would join across empty bins).
    let fig5: Vec<Marks> = points
        .iter()
        .zip(SERIES)
        .map(|(p, color)| Marks {
            label: format!("phi = {}", p.phi),
            points: p.linear(0).into_iter().map(|(c, f)| (c, f, 0.0)).collect(),
            color,
            filled: true,
        })
        .collect();
    let reach = fig5
        .iter()
        .flat_map(|m| m.points.iter().map(|p| p.0.abs()))
        .fold(1.0f64, f64::max);
    let (y0, y1) = fig5
        .iter()
        .flat_map(|m| m.points.iter().map(|p| p.1))
        .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let panel5 = Panel {
        title: format!("Marginal distribution f_x, quenched, St = {st}"),
        x_label: "C_x / (gamma a)".into(),
        y_label: "f_x".into(),
        x: (-reach * 1.05, reach * 1.05),
        y: (y0.min(1.0) / 2.0, y1.max(1e-6) * 2.0),
        log_x: false,
        log_y: true,
        curves: Vec::new(),
        marks: fig5,
        legend: SeriesLabelPosition::UpperRight,
    };
    // Figure 6: f_x (dashed) and f_y (solid) on log bins.
    let mut fig6 = Vec::new();
    for (p, color) in points.iter().zip(SERIES) {
        for (axis, name) in [(1, "f_y"), (0, "f_x")] {
            fig6.push(Curve {
                label: format!("{name}, phi = {}", p.phi),
                points: p.log(axis),
                color,
                dashed: axis == 0,
            });
        }
    }
    let (y0, y1) = span(&fig6);
    let c_lo = fig6
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.0))
        .fold(f64::INFINITY, f64::min);
    let panel6 = Panel {
        title: format!("f_x (dashed) and f_y (solid), quenched, St = {st}"),
        x_label: "|C| / (gamma a)".into(),
        y_label: "f".into(),
        x: (c_lo.max(1e-12), reach * 2.0),
        y: (y0 / 2.0, y1 * 2.0),
        log_x: true,
        log_y: true,
        curves: fig6,
        marks: Vec::new(),
        legend: SeriesLabelPosition::UpperRight,
    };
    let mut files = plot::render(&[panel5], &out.join("fig5"))?;
    files.extend(plot::render(&[panel6], &out.join("fig6"))?);
    files.push(write_table(&out.join("fig5-6.md"), &table(&points))?);
    Ok(files)
}

fn table(points: &[Read]) -> String {
    let mut s = String::from(
        "| phi | runs that stayed quenched | fit | range of abs(C) / (gamma a) | exponent | jackknife error | bins | paper |\n|---|---|---|---|---|---|---|---|\n",
    );
    for p in points {
        for &(axis, lo, hi, what) in &FITS {
            let paper = if lo < 1e-3 {
                "-1 (4.5, for f_y)".to_owned()
            } else {
                format!("{}", PAPER[axis])
            };
            let fit = p.fit(axis, lo, hi);
            let _ = writeln!(
                s,
                "| {} | {} of {} | f_{what} | {lo:e}–{hi:e} | {} | {} | {} | {paper} |",
                p.phi,
                p.replicas.len(),
                p.runs,
                fit.as_ref()
                    .map_or("–".into(), |f| format!("{:.3}", f.exponent)),
                fit.as_ref()
                    .and_then(|f| f.stderr)
                    .map_or("–".into(), |e| format!("{e:.3}")),
                fit.as_ref().map_or(0, |f| f.bins),
            );
        }
    }
    s
}
