//! Figures 3 and 4: the quenched state's stresses against the volume fraction (St fixed) and
//! against the Stokes number (phi fixed), DSMC beside the leading-order asymptotes (4.11) with
//! both coefficient sets (the paper's section 4; docs/physics.md §8, §9 items 3–4).
//!
//! The asymptotes are the *kinetic* stress `<C C>` (the second moment the balance (2.7) is
//! written for), so the DSMC points drawn are the kinetic stress; the collisional part, of
//! relative order `1/St`, is in the figure's table. Points of the sweep that ignited are left out
//! of the figure (their stresses are orders of magnitude larger) and marked in the table.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;
use plotters::style::RGBColor;

use super::{FigureError, PRINTED, Table, first_finite, pm, write_table};
use crate::io::plot::{self, Curve, Marks, Panel};
use crate::theory::{Coefficients, Stress, quenched};

const XX: RGBColor = RGBColor(0, 90, 181);
const XY: RGBColor = RGBColor(220, 50, 32);
const YY: RGBColor = RGBColor(26, 133, 42);
const ZZ: RGBColor = RGBColor(148, 80, 160);

/// A stress component as plotted: name, CSV column, colour, and its value in a theory stress
/// (`-P_xy`, so that every plotted value is positive).
struct Component {
    name: &'static str,
    column: &'static str,
    color: RGBColor,
    sign: f64,
    of: fn(&Stress) -> f64,
}

const COMPONENTS: [Component; 4] = [
    Component {
        name: "P_xx",
        column: "p_xx_kinetic",
        color: XX,
        sign: 1.0,
        of: |s| s.xx,
    },
    Component {
        name: "-P_xy",
        column: "p_xy_kinetic",
        color: XY,
        sign: -1.0,
        of: |s| -s.xy,
    },
    Component {
        name: "P_yy",
        column: "p_yy_kinetic",
        color: YY,
        sign: 1.0,
        of: |s| s.yy,
    },
    Component {
        name: "P_zz",
        column: "p_zz_kinetic",
        color: ZZ,
        sign: 1.0,
        of: |s| s.zz,
    },
];

/// Figure 3 (`fig3.png`, `fig3.svg`, `fig3.md`): quenched stresses against phi at the sweep's
/// Stokes number.
pub fn against_phi(sweep_dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let t = Table::read(sweep_dir)?;
    let st = first_finite(&t.numbers("stokes")?);
    draw(
        &t,
        "volume_fraction",
        "volume fraction phi",
        &format!("St = {st}"),
        |phi, c| quenched::stress(st, phi, c),
        &out.join("fig3"),
    )
}

/// Figure 4 (`fig4.png`, `fig4.svg`, `fig4.md`): quenched stresses against St at the sweep's
/// volume fraction.
pub fn against_stokes(sweep_dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let t = Table::read(sweep_dir)?;
    let phi = first_finite(&t.numbers("volume_fraction")?);
    draw(
        &t,
        "stokes",
        "Stokes number St",
        &format!("phi = {phi}"),
        |st, c| quenched::stress(st, phi, c),
        &out.join("fig4"),
    )
}

fn draw(
    t: &Table,
    x_column: &str,
    x_label: &str,
    fixed: &str,
    theory: impl Fn(f64, Coefficients) -> Stress,
    stem: &Path,
) -> Result<Vec<PathBuf>, FigureError> {
    let x = t.numbers(x_column)?;
    let state = t.text("state")?;
    let quenched_rows: Vec<usize> = (0..t.len())
        .filter(|&i| state[i] == "quenched" && x[i].is_finite())
        .collect();
    let values: Vec<Vec<(f64, f64)>> = COMPONENTS
        .iter()
        .map(|c| t.with_errors(c.column))
        .collect::<Result<_, _>>()?;
    let (lo, hi) = quenched_rows
        .iter()
        .map(|&i| x[i])
        .fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
    let (x0, x1) = if lo.is_finite() {
        (lo / 1.5, hi * 1.5)
    } else {
        (1e-4, 1e-2)
    };
    let line = |c: &Component, coeffs| -> Vec<(f64, f64)> {
        (0..=200)
            .map(|k| x0 * (x1 / x0).powf(k as f64 / 200.0))
            .map(|v| (v, (c.of)(&theory(v, coeffs))))
            .filter(|p| p.1 > 0.0)
            .collect()
    };
    let panel = |parts: &[usize], title: &str| {
        let mut curves = Vec::new();
        let mut marks = Vec::new();
        let mut y = (f64::INFINITY, 0.0f64);
        for &p in parts {
            let c = &COMPONENTS[p];
            for (coeffs, dashed, what) in [
                (Coefficients::Rederived, false, "re-derived"),
                (Coefficients::Published, true, "as printed"),
            ] {
                let points = line(c, coeffs);
                for q in &points {
                    y = (y.0.min(q.1), y.1.max(q.1));
                }
                curves.push(Curve {
                    label: format!("{} (4.11), {what}", c.name),
                    points,
                    color: if dashed { mix(c.color) } else { c.color },
                    dashed,
                });
            }
            let points: Vec<(f64, f64, f64)> = quenched_rows
                .iter()
                .map(|&i| {
                    let (m, e) = values[p][i];
                    let v = c.sign * m;
                    // A log axis cannot show a bar reaching zero; such a bar is cut at v / 10.
                    (x[i], v, e.min(0.9 * v.abs()))
                })
                .filter(|q| q.1 > 0.0)
                .collect();
            for q in &points {
                y = (y.0.min(q.1), y.1.max(q.1));
            }
            marks.push(Marks {
                label: format!("{}, DSMC (kinetic)", c.name),
                points,
                color: c.color,
                filled: true,
            });
        }
        Panel {
            title: format!("{title}, {fixed}"),
            x_label: x_label.into(),
            y_label: "stress / (rho_p (gamma a)^2)".into(),
            x: (x0, x1),
            y: if y.0.is_finite() {
                (y.0 / 2.0, y.1 * 2.0)
            } else {
                (1e-6, 1.0)
            },
            log_x: true,
            log_y: true,
            curves,
            marks,
            legend: SeriesLabelPosition::UpperLeft,
        }
    };
    let mut files = plot::render(
        &[
            panel(&[0, 1], "Quenched shear stresses"),
            panel(&[2, 3], "Quenched normal stresses"),
        ],
        stem,
    )?;
    files.push(write_table(
        &stem.with_extension("md"),
        &table(t, x_column, &x, &state, &theory)?,
    )?);
    Ok(files)
}

/// A lighter shade, for the printed coefficients.
fn mix(c: RGBColor) -> RGBColor {
    let m = |v: u8| ((v as u16 + 2 * PRINTED.0 as u16) / 3) as u8;
    RGBColor(m(c.0), m(c.1), m(c.2))
}

/// The figure's numbers: per point, each kinetic component against both asymptotes, and the
/// collisional part of the total stress.
fn table(
    t: &Table,
    x_column: &str,
    x: &[f64],
    state: &[String],
    theory: &impl Fn(f64, Coefficients) -> Stress,
) -> Result<String, FigureError> {
    let mut s = format!("| {x_column} | state |");
    for c in &COMPONENTS {
        let _ = write!(s, " {} DSMC | re-derived | printed |", c.name);
    }
    s.push_str(" P_yy total / kinetic |\n|---|---|");
    s.push_str(&"---|---|---|".repeat(COMPONENTS.len()));
    s.push_str("---|\n");
    let kinetic: Vec<Vec<(f64, f64)>> = COMPONENTS
        .iter()
        .map(|c| t.with_errors(c.column))
        .collect::<Result<_, _>>()?;
    let total_yy = t.numbers("p_yy")?;
    let mut order: Vec<usize> = (0..t.len()).collect();
    order.sort_by(|&a, &b| x[a].total_cmp(&x[b]));
    let ignited_at = t.text("ignited_at")?;
    let replicas = t.numbers("replicas")?;
    for i in order {
        if !ignited_at[i].is_empty() {
            let times: Vec<&str> = ignited_at[i].split(';').collect();
            let _ = writeln!(
                s,
                "| {} | {} of {} runs ignited, at t = {} (and ended there) |",
                x[i],
                times.len(),
                replicas[i],
                times.join(", ")
            );
            continue;
        }
        let _ = write!(s, "| {} | {} |", x[i], state[i]);
        let (re, printed) = (
            theory(x[i], Coefficients::Rederived),
            theory(x[i], Coefficients::Published),
        );
        for (c, k) in COMPONENTS.iter().zip(&kinetic) {
            let (m, e) = k[i];
            let _ = write!(
                s,
                " {} | {:.4e} | {:.4e} |",
                pm((c.sign * m, e)),
                (c.of)(&re),
                (c.of)(&printed)
            );
        }
        let _ = writeln!(s, " {:.3} |", total_yy[i] / kinetic[2][i].0);
    }
    Ok(s)
}
