//! Figure 14: the ignited state's marginal `f_x` beside the distribution the moment theory assumes
//! (the paper's section 7; docs/physics.md §8): for each point of the sweep (MD and DSMC at one St
//! and phi), the measured `f_x`, the Hermite (Grad) expansion built from that point's measured
//! second moments ([`crate::theory::hermite`]) and the Maxwellian of the same variance, with the
//! flatness `<C_x^4>/<C_x^2>^2` of each: measured (its error from the scatter between
//! replicas), the expansion's `(3T^2 + 6T p_xx)/(T + p_xx)^2`, and 3. Writes `fig14.{png,svg}` and
//! `fig14.md`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;

use super::{FigureError, PRINTED, SERIES, THEORY, Table, kinetic_moments, peak, pm, write_table};
use crate::app::sweep::exec::replica_measurements;
use crate::io::plot::{self, Curve, Panel};
use crate::measure::marginal::Marginals;
use crate::theory::hermite::Grad;

/// One point's measured distribution and moments.
struct Read {
    method: String,
    stokes: f64,
    phi: f64,
    particles: String,
    temperature: (f64, f64),
    grad: Grad,
    m: Marginals,
    /// The flatness of each replica's `f_x`.
    flatness: Vec<f64>,
}

fn flatness(m: &Marginals) -> f64 {
    m.linear_moment(0, 4) / m.linear_moment(0, 2).powi(2)
}

/// Mean and standard error of the mean of `v` (NaN error for fewer than two).
fn mean_stderr(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

fn read(sweep_dir: &Path) -> Result<Vec<Read>, FigureError> {
    let t = Table::read(sweep_dir)?;
    let labels = t.text("label")?;
    let stokes = t.numbers("stokes")?;
    let phi = t.numbers("volume_fraction")?;
    let temperature = t.with_errors("temperature")?;
    let mut out = Vec::new();
    for i in 0..t.len() {
        let dir = sweep_dir.join("points").join(&labels[i]);
        let summary_path = dir.join("summary.json");
        let shown = summary_path.display().to_string();
        let text = std::fs::read_to_string(&summary_path).map_err(|e| FigureError::Unreadable {
            path: shown.clone(),
            reason: e.to_string(),
        })?;
        let summary: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| FigureError::Malformed {
                path: shown.clone(),
                problem: e.to_string(),
            })?;
        let moments = kinetic_moments(&summary).ok_or_else(|| FigureError::Malformed {
            path: shown.clone(),
            problem: "no kinetic stress `stress_kinetic`".to_owned(),
        })?;
        let dist = dir.join("distribution.csv");
        let dist_shown = dist.display().to_string();
        let csv = std::fs::read_to_string(&dist).map_err(|e| FigureError::Unreadable {
            path: dist_shown.clone(),
            reason: format!(
                "{e} (figure 14 needs velocity distributions: DSMC, or MD with velocity_distribution: true)"
            ),
        })?;
        let m = Marginals::from_csv(&csv).map_err(|problem| FigureError::Malformed {
            path: dist_shown,
            problem,
        })?;
        let flatness = replica_measurements(&dir)
            .iter()
            .filter_map(|r| r.marginals.as_ref())
            .map(flatness)
            .collect();
        out.push(Read {
            method: summary["scenario"]["method"]
                .as_str()
                .unwrap_or("?")
                .to_owned(),
            stokes: stokes[i],
            phi: phi[i],
            particles: summary["scenario"]["particles"].to_string(),
            temperature: temperature[i],
            grad: Grad::from_moments(moments),
            m,
            flatness,
        });
    }
    Ok(out)
}

/// Draw figure 14 from the sweep in `sweep_dir` into `out`.
pub fn draw(sweep_dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let points = read(sweep_dir)?;
    if points.is_empty() {
        return Err(FigureError::Malformed {
            path: sweep_dir.display().to_string(),
            problem: "no finished point to draw".to_owned(),
        });
    }
    let mut panels = Vec::new();
    let mut s = String::from(
        "| method | N | St | phi | T | <C_x^2> | flatness of f_x: measured | Hermite expansion | Maxwellian | peak of f_x: measured / Hermite / Maxwellian |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for p in &points {
        let variance = p.grad.temperature + p.grad.anisotropy[0][0];
        let spread = 4.0 * variance.sqrt();
        let mut measured = p.m.linear_density(0);
        measured.retain(|(c, _)| c.abs() <= spread);
        let line = |f: &dyn Fn(f64) -> f64| -> Vec<(f64, f64)> {
            (0..=400)
                .map(|k| {
                    let c = -spread + 2.0 * spread * k as f64 / 400.0;
                    (c, f(c))
                })
                .collect()
        };
        let hermite = line(&|c| p.grad.marginal(0, c));
        let maxwell = line(&|c| p.grad.maxwellian_marginal(0, c));
        let (peak_m, peak_h, peak_g) = (peak(&measured), peak(&hermite), peak(&maxwell));
        let flat = mean_stderr(&p.flatness);
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.4} | {} | {:.4} | 3 | {:.5} / {:.5} / {:.5} |",
            p.method,
            p.particles,
            p.stokes,
            p.phi,
            pm(p.temperature),
            variance,
            pm(flat),
            p.grad.flatness(0),
            peak_m,
            peak_h,
            peak_g
        );
        panels.push(Panel {
            title: format!(
                "f_x, {}, St = {}, phi = {}: flatness {:.3}",
                p.method, p.stokes, p.phi, flat.0
            ),
            x_label: "C_x / (gamma a)".into(),
            y_label: "f_x".into(),
            x: (-spread, spread),
            y: (0.0, 1.15 * peak_m.max(peak_h).max(peak_g)),
            log_x: false,
            log_y: false,
            curves: vec![
                Curve {
                    label: format!("{}, measured", p.method),
                    points: measured,
                    color: SERIES[0],
                    dashed: false,
                },
                Curve {
                    label: format!(
                        "Hermite expansion of its second moments, flatness {:.3}",
                        p.grad.flatness(0)
                    ),
                    points: hermite,
                    color: THEORY,
                    dashed: true,
                },
                Curve {
                    label: "Maxwellian of the same variance, flatness 3".to_owned(),
                    points: maxwell,
                    color: PRINTED,
                    dashed: true,
                },
            ],
            marks: Vec::new(),
            legend: SeriesLabelPosition::UpperRight,
        });
    }
    let mut files = plot::render(&panels, &out.join("fig14"))?;
    files.push(write_table(&out.join("fig14.md"), &s)?);
    Ok(files)
}
