//! Figure 11: `f_x` on the ramp down, on linear axes, against the Maxwellian of the same
//! variance, with the ratio of the peaks.

use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;

use super::{Point, Reduced, Route};
use crate::app::figures::{FigureError, SERIES, THEORY, peak};
use crate::io::plot::{self, Curve, Panel};

/// The ramp-down points figure 11 shows: the smallest phi at which every replica stayed ignited,
/// and the one nearest 1e-3 (where the paper finds `f_x` Maxwellian).
pub(super) fn fig11_points(points: &[Point]) -> Vec<usize> {
    let down: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].path == Route::Down)
        .collect();
    let all_hot = |i: &usize| {
        let p = &points[*i];
        p.ignited.as_ref().is_some_and(|r| r.runs == p.replicas)
    };
    let lowest = down
        .iter()
        .filter(|i| all_hot(i))
        .min_by(|&&a, &&b| points[a].phi.total_cmp(&points[b].phi));
    let near = down.iter().filter(|i| all_hot(i)).min_by(|&&a, &&b| {
        let d = |i: usize| (points[i].phi / 1e-3).ln().abs();
        d(a).total_cmp(&d(b))
    });
    let mut shown: Vec<usize> = lowest.into_iter().chain(near).copied().collect();
    shown.dedup();
    shown
}

/// `(peak of f_x, peak of the Maxwellian of the same variance)` of an ignited reduction.
pub(super) fn peaks(r: &Reduced) -> Option<(f64, f64)> {
    let measured = peak(&r.marginals.as_ref()?.linear_density(0));
    Some((measured, r.grad?.maxwellian_marginal(0, 0.0)))
}

pub(super) fn fig11(
    points: &[Point],
    shown: &[usize],
    st: f64,
    out: &Path,
) -> Result<Vec<PathBuf>, FigureError> {
    let mut panels = Vec::new();
    for &i in shown {
        let p = &points[i];
        let Some(r) = p.ignited.as_ref() else {
            continue;
        };
        let (Some(m), Some(grad)) = (r.marginals.as_ref(), r.grad) else {
            continue;
        };
        let spread = 4.0 * (grad.temperature + grad.anisotropy[0][0]).sqrt();
        let mut measured = m.linear_density(0);
        measured.retain(|(c, _)| c.abs() <= spread);
        let maxwell: Vec<(f64, f64)> = (0..=400)
            .map(|k| {
                let c = -spread + 2.0 * spread * k as f64 / 400.0;
                (c, grad.maxwellian_marginal(0, c))
            })
            .collect();
        let top = peak(&measured);
        let ratio = peaks(r).map_or(f64::NAN, |(a, b)| a / b);
        panels.push(Panel {
            title: format!(
                "f_x at phi = {}, St = {st} (ramp down; peak {ratio:.2} x Maxwellian)",
                p.phi
            ),
            x_label: "C_x / (gamma a)".into(),
            y_label: "f_x".into(),
            x: (-spread, spread),
            y: (0.0, 1.1 * top),
            log_x: false,
            log_y: false,
            curves: vec![
                Curve {
                    label: format!("DSMC, {} ignited runs", r.runs),
                    points: measured,
                    color: SERIES[0],
                    dashed: false,
                },
                Curve {
                    label: "Maxwellian of the same variance".to_owned(),
                    points: maxwell,
                    color: THEORY,
                    dashed: true,
                },
            ],
            marks: Vec::new(),
            legend: SeriesLabelPosition::UpperRight,
        });
    }
    if panels.is_empty() {
        return Ok(Vec::new());
    }
    Ok(plot::render(&panels, &out.join("fig11"))?)
}
