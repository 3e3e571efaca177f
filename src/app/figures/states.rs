//! Figures 7 and 8: multiple steady states. The temperature reached from rest and from a large
//! initial variance against phi (figure 7), and along a ramp of St up and back down (figure 8,
//! hysteresis), DSMC beside the composite theory's three roots — quenched, unstable, ignited —
//! with both coefficient sets (the paper's section 5; docs/physics.md §8, §9).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;
use plotters::style::RGBColor;

use super::{FigureError, MD, MD_N2, PRINTED, THEORY, Table, first_finite, pm, write_table};
use crate::io::plot::{self, Curve, Marks, Panel};
use crate::theory::{Coefficients, composite};

const UNSTABLE: RGBColor = RGBColor(120, 120, 120);

/// Figure 7 (`fig7.png`, `fig7.svg`, `fig7.md`): T against phi at the sweep's Stokes number; the
/// sweep varies `initial_temperature`, and points started at 0 are "from rest", the others "from
/// a large variance".
pub fn against_phi(sweep_dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let t = Table::read(sweep_dir)?;
    let phi = t.numbers("volume_fraction")?;
    let st = first_finite(&t.numbers("stokes")?);
    let start = t.numbers("initial_temperature")?;
    let groups = [
        ("DSMC from rest", start.iter().map(|&s| s == 0.0).collect()),
        (
            "DSMC from a large variance",
            start.iter().map(|&s| s > 0.0).collect(),
        ),
    ];
    let spec = Spec {
        x: phi,
        groups,
        x_name: "phi",
        x_label: "volume fraction phi",
        title: format!("Steady temperature, St = {st}"),
        legend: SeriesLabelPosition::MiddleRight,
    };
    draw(
        &t,
        spec,
        |x, c| composite::branches(st, x, c).ok(),
        &out.join("fig7"),
    )
}

/// Figure 8 (`fig8.png`, `fig8.svg`, `fig8.md`): T against St at the sweep's volume fraction
/// along a ramp: the points up to the largest St are the way up, the rest the way down.
pub fn against_stokes(sweep_dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let t = Table::read(sweep_dir)?;
    let st = t.numbers("stokes")?;
    let phi = first_finite(&t.numbers("volume_fraction")?);
    let turn = (0..st.len())
        .max_by(|&a, &b| st[a].total_cmp(&st[b]))
        .unwrap_or(0);
    let groups = [
        (
            "DSMC, St ramped up",
            (0..st.len()).map(|i| i <= turn).collect(),
        ),
        (
            "DSMC, St ramped down",
            (0..st.len()).map(|i| i > turn).collect(),
        ),
    ];
    let spec = Spec {
        x: st,
        groups,
        x_name: "St",
        x_label: "Stokes number St",
        title: format!("Steady temperature, phi = {phi}"),
        legend: SeriesLabelPosition::UpperLeft,
    };
    draw(
        &t,
        spec,
        |x, c| composite::branches(x, phi, c).ok(),
        &out.join("fig8"),
    )
}

type Group = (&'static str, Vec<bool>);

/// One root of the composite theory, picked from its branches.
type Pick = fn(&composite::Branches) -> Option<f64>;

/// What a temperature figure plots against, and how it looks.
struct Spec<'a> {
    /// The abscissa of each row.
    x: Vec<f64>,
    /// Named subsets of the rows, drawn as separate marks.
    groups: [Group; 2],
    /// The abscissa's name in the table.
    x_name: &'a str,
    /// The abscissa's axis label.
    x_label: &'a str,
    /// The panel's title.
    title: String,
    /// Where the legend goes.
    legend: SeriesLabelPosition,
}

fn draw(
    t: &Table,
    spec: Spec,
    roots: impl Fn(f64, Coefficients) -> Option<composite::Branches>,
    stem: &Path,
) -> Result<Vec<PathBuf>, FigureError> {
    let Spec {
        x,
        groups,
        x_name,
        x_label,
        title,
        legend,
    } = spec;
    let x = &x[..];
    let temp = t.with_errors("temperature")?;
    let state = t.text("state")?;
    let finite: Vec<f64> = x.iter().copied().filter(|v| v.is_finite()).collect();
    let lo = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = finite.iter().copied().fold(0.0, f64::max);
    let (x0, x1) = if lo.is_finite() {
        (lo / 1.3, hi * 1.3)
    } else {
        (1e-4, 1e-2)
    };
    let mut curves = Vec::new();
    for (coeffs, what, colors) in [
        (
            Coefficients::Rederived,
            "re-derived",
            [THEORY, UNSTABLE, THEORY],
        ),
        (
            Coefficients::Published,
            "as printed",
            [PRINTED, PRINTED, PRINTED],
        ),
    ] {
        let branch = |pick: Pick| -> Vec<(f64, f64)> {
            (0..=400)
                .map(|k| x0 * (x1 / x0).powf(k as f64 / 400.0))
                .filter_map(|v| {
                    roots(v, coeffs)
                        .and_then(|b| pick(&b))
                        .map(|xi| (v, xi * xi))
                })
                .collect()
        };
        let named: [(&str, Pick); 3] = [
            ("quenched", |b| b.quenched),
            ("unstable", |b| b.unstable),
            ("ignited", |b| b.ignited),
        ];
        let mut labelled = false;
        for ((name, pick), color) in named.into_iter().zip(colors) {
            let points = branch(pick);
            if !points.is_empty() {
                let label = if labelled {
                    String::new()
                } else {
                    format!("composite theory, {what} (unstable root dashed)")
                };
                labelled = true;
                curves.push(Curve {
                    label,
                    points,
                    color,
                    dashed: coeffs == Coefficients::Published || name == "unstable",
                });
            }
        }
    }
    // The second group is drawn first and hollow, so that the first shows where both coincide.
    let marks: Vec<Marks> = groups
        .iter()
        .zip([MD, MD_N2])
        .enumerate()
        .rev()
        .map(|(g, ((label, member), color))| Marks {
            label: (*label).to_owned(),
            points: (0..t.len())
                .filter(|&i| member[i] && x[i].is_finite() && temp[i].0 > 0.0)
                .map(|i| (x[i], temp[i].0, temp[i].1.min(0.9 * temp[i].0)))
                .collect(),
            color,
            filled: g == 0,
        })
        .collect();
    let ys = curves
        .iter()
        .flat_map(|c| c.points.iter().map(|p| p.1))
        .chain(marks.iter().flat_map(|m| m.points.iter().map(|p| p.1)))
        .filter(|v| *v > 0.0);
    let (y0, y1) = ys.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let panel = Panel {
        title,
        x_label: x_label.into(),
        y_label: "granular temperature T / (gamma a)^2".into(),
        x: (x0, x1),
        y: if y0.is_finite() {
            (y0 / 3.0, y1 * 3.0)
        } else {
            (1e-3, 1e5)
        },
        log_x: true,
        log_y: true,
        curves,
        marks,
        legend,
    };
    let mut files = plot::render(&[panel], stem)?;
    let mut s = format!(
        "| {x_name} | start | T | state | theory roots T: quenched, unstable, ignited (re-derived) |\n|---|---|---|---|---|\n"
    );
    for i in 0..t.len() {
        let group = groups.iter().find(|g| g.1[i]).map_or("", |g| g.0);
        let r = roots(x[i], Coefficients::Rederived).map_or(String::from("–"), |b| {
            [b.quenched, b.unstable, b.ignited]
                .iter()
                .map(|r| r.map_or("–".to_owned(), |xi| format!("{:.4e}", xi * xi)))
                .collect::<Vec<_>>()
                .join(", ")
        });
        let _ = writeln!(
            s,
            "| {} | {group} | {} | {} | {r} |",
            x[i],
            pm(temp[i]),
            state[i]
        );
    }
    files.push(write_table(&stem.with_extension("md"), &s)?);
    Ok(files)
}
