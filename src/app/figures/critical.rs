//! Figure 9: the `St_c`–`phi_c` diagram. Critical points located by [`crate::app::ignition`]'s
//! first-passage protocol, one series per particle number and observation time, beside the
//! composite theory's two critical curves (5.13)–(5.21) with both coefficient sets, and the
//! paper's quoted simulation result `St_c^3 phi_c = 1.5`.
//!
//! Reads `critical.csv` and `ensembles.csv` of a `shearbox critical` output folder; writes
//! `fig9.png`, `fig9.svg` and `fig9.md` (the critical points with their brackets, and every
//! ensemble's passage-time quartiles).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;
use plotters::style::RGBColor;

use super::{FigureError, PRINTED, SERIES, Table, write_table};
use crate::app::ignition::spec::{Figure, Spec};
use crate::io::plot::{self, Curve, Marks, Panel};
use crate::theory::{Coefficients, composite};

/// The paper's simulated upper critical point, `St_c^3 phi_c ≈ 1.5` (its section 5).
pub const PAPER_ST3_PHI: f64 = 1.5;

const THEORY: RGBColor = RGBColor(0, 0, 0);

/// One located critical point.
struct Point {
    case: String,
    particles: String,
    observation_time: String,
    st: f64,
    phi: f64,
    bracket: (f64, f64),
}

/// Draw the figure the protocol of the `shearbox critical` output in `dir` asks for (its
/// `figure` field, echoed in `critical.json`) into `out`.
pub fn draw(dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let path = dir.join("critical.json");
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(&path).map_err(|e| FigureError::Unreadable {
        path: shown.clone(),
        reason: e.to_string(),
    })?;
    let malformed = |problem: String| FigureError::Malformed {
        path: shown.clone(),
        problem,
    };
    let meta: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| malformed(e.to_string()))?;
    let protocol = meta["protocol"]
        .as_str()
        .ok_or_else(|| malformed("no `protocol` text".into()))?;
    let spec = Spec::from_ron_str(protocol, &shown)
        .map_err(|e| malformed(format!("its protocol: {e}")))?;
    match spec.figure {
        Figure::Diagram => diagram(dir, out),
        Figure::Limit => super::limit::draw(dir, out),
    }
}

/// Draw figure 9 from the `shearbox critical` output in `dir` into `out`.
fn diagram(dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let critical = Table::from_path(&dir.join("critical.csv"))?;
    let ensembles = Table::from_path(&dir.join("ensembles.csv"))?;
    let (case, particles, t_obs) = (
        critical.text("case")?,
        critical.text("particles")?,
        critical.text("observation_time")?,
    );
    let (fixed, note) = (critical.text("fixed")?, critical.text("note")?);
    let (st, phi) = (
        critical.numbers("stokes")?,
        critical.numbers("volume_fraction")?,
    );
    let (below, above) = (critical.numbers("below")?, critical.numbers("above")?);
    let mut points = Vec::new();
    let mut unbracketed = Vec::new();
    for i in 0..critical.len() {
        if [st[i], phi[i], below[i], above[i]]
            .iter()
            .all(|v| v.is_finite())
        {
            points.push(Point {
                case: case[i].clone(),
                particles: particles[i].clone(),
                observation_time: t_obs[i].clone(),
                st: st[i],
                phi: phi[i],
                bracket: (below[i], above[i]),
            });
        } else {
            unbracketed.push(format!(
                "{} at {} (N = {}, t_obs = {}): {}",
                case[i], fixed[i], particles[i], t_obs[i], note[i]
            ));
        }
    }
    let (x0, x1) = points
        .iter()
        .map(|p| p.phi)
        .fold((1e-4f64, 2e-2f64), |(a, b), v| {
            (a.min(v / 1.5), b.max(v * 1.5))
        });
    let mut curves = Vec::new();
    for (coeffs, dashed, what) in [
        (Coefficients::Rederived, false, "re-derived"),
        (Coefficients::Published, true, "as printed"),
    ] {
        let phis: Vec<f64> = (0..=120)
            .map(|k| x0 * (x1 / x0).powf(k as f64 / 120.0))
            .collect();
        let found: Vec<(f64, composite::CriticalPoints)> = phis
            .iter()
            .filter_map(|&phi| Some((phi, composite::critical_points(phi, coeffs).ok()??)))
            .collect();
        let color = if dashed { PRINTED } else { THEORY };
        curves.push(Curve {
            label: format!("composite theory St_c2 and St_c1, {what}"),
            points: found.iter().map(|(phi, c)| (*phi, c.upper.st)).collect(),
            color,
            dashed,
        });
        curves.push(Curve {
            label: String::new(),
            points: found.iter().map(|(phi, c)| (*phi, c.lower.st)).collect(),
            color,
            dashed,
        });
    }
    curves.push(Curve {
        label: format!("St^3 phi = {PAPER_ST3_PHI} (the paper's simulations)"),
        points: [x0, x1]
            .iter()
            .map(|&phi| (phi, (PAPER_ST3_PHI / phi).cbrt()))
            .collect(),
        color: RGBColor(190, 120, 60),
        dashed: true,
    });
    // Panel (a) shows the shortest and the longest observation time (hollow and filled) for each
    // particle number; panel (b) how St_c^3 phi_c moves with the observation time.
    let num = |v: &str| v.parse::<f64>().unwrap_or(f64::NAN);
    let mut sizes: Vec<f64> = points.iter().map(|p| num(&p.particles)).collect();
    sizes.sort_by(f64::total_cmp);
    sizes.dedup();
    let times: Vec<f64> = points.iter().map(|p| num(&p.observation_time)).collect();
    let (t_short, t_long) = times
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &t| (a.min(t), b.max(t)));
    let color_of = |case: &str, n: f64| {
        if case == "ignition" {
            let k = sizes.iter().position(|&s| s == n).unwrap_or(0);
            SERIES[k % SERIES.len()]
        } else {
            THEORY
        }
    };
    let mut marks = Vec::new();
    for case in ["ignition", "quenching"] {
        for &n in &sizes {
            for (t, filled) in [(t_long, true), (t_short, false)] {
                let pts: Vec<(f64, f64, f64)> = points
                    .iter()
                    .filter(|p| p.case == case && num(&p.particles) == n)
                    .filter(|p| num(&p.observation_time) == t)
                    .map(|p| (p.phi, p.st, 0.0))
                    .collect();
                if !pts.is_empty() {
                    marks.push(Marks {
                        label: if filled {
                            format!("DSMC {case}, N = {n}")
                        } else {
                            String::new()
                        },
                        points: pts,
                        color: color_of(case, n),
                        filled,
                    });
                }
            }
        }
    }
    let panel = Panel {
        title: format!("(a) Critical points; DSMC filled: t_obs = {t_long}, hollow: {t_short}"),
        x_label: "volume fraction phi".into(),
        y_label: "critical Stokes number St_c".into(),
        x: (x0, x1),
        y: (3.0, 40.0),
        log_x: true,
        log_y: true,
        curves,
        marks,
        legend: SeriesLabelPosition::UpperRight,
    };
    let mut by_time: Vec<Curve> = Vec::new();
    let mut stokes: Vec<f64> = points
        .iter()
        .filter(|p| p.case == "ignition")
        .map(|p| p.st)
        .collect();
    stokes.sort_by(f64::total_cmp);
    stokes.dedup();
    let fixed = stokes
        .iter()
        .copied()
        .find(|&s| s == 10.0)
        .or(stokes.first().copied());
    for &n in &sizes {
        let mut pts: Vec<(f64, f64)> = points
            .iter()
            .filter(|p| p.case == "ignition" && Some(p.st) == fixed && num(&p.particles) == n)
            .map(|p| (num(&p.observation_time), p.st.powi(3) * p.phi))
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        if !pts.is_empty() {
            by_time.push(Curve {
                label: format!("DSMC, N = {n}"),
                points: pts,
                color: color_of("ignition", n),
                dashed: false,
            });
        }
    }
    for (coeffs, dashed, what) in [
        (Coefficients::Rederived, false, "re-derived"),
        (Coefficients::Published, true, "as printed"),
    ] {
        let v = composite::st_c2_cubed_phi_asymptote(coeffs);
        by_time.push(Curve {
            label: format!("composite theory (5.21), {what}: {v:.3}"),
            points: vec![(t_short / 2.0, v), (t_long * 2.0, v)],
            color: if dashed { PRINTED } else { THEORY },
            dashed,
        });
    }
    by_time.push(Curve {
        label: format!("the paper's simulations: {PAPER_ST3_PHI}"),
        points: vec![
            (t_short / 2.0, PAPER_ST3_PHI),
            (t_long * 2.0, PAPER_ST3_PHI),
        ],
        color: RGBColor(190, 120, 60),
        dashed: true,
    });
    let trend = Panel {
        title: format!(
            "(b) St_c^3 phi_c at St = {} against the observation time",
            fixed.unwrap_or(f64::NAN)
        ),
        x_label: "observation time t_obs gamma".into(),
        y_label: "St_c^3 phi_c".into(),
        x: (t_short / 2.0, t_long * 2.0),
        y: (0.2, 10.0),
        log_x: true,
        log_y: true,
        curves: by_time,
        marks: Vec::new(),
        legend: SeriesLabelPosition::UpperRight,
    };
    let stem = out.join("fig9");
    let mut files = plot::render(&[panel, trend], &stem)?;
    files.push(write_table(
        &stem.with_extension("md"),
        &table(&points, &unbracketed, &ensembles)?,
    )?);
    Ok(files)
}

fn table(points: &[Point], unbracketed: &[String], e: &Table) -> Result<String, FigureError> {
    let mut s = String::from(
        "| case | N | t_obs | St_c | phi_c | bracket | St_c^3 phi_c | theory St_c (re-derived) |\n|---|---|---|---|---|---|---|---|\n",
    );
    for p in points {
        let theory = composite::critical_points(p.phi, Coefficients::Rederived)
            .ok()
            .flatten()
            .map_or("–".to_owned(), |c| {
                let v = if p.case == "ignition" {
                    c.upper.st
                } else {
                    c.lower.st
                };
                format!("{v:.3}")
            });
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.4} | {:.4e} | {:.4}–{:.4} | {:.3} | {theory} |",
            p.case,
            p.particles,
            p.observation_time,
            p.st,
            p.phi,
            p.bracket.0,
            p.bracket.1,
            p.st.powi(3) * p.phi
        );
    }
    for u in unbracketed {
        let _ = writeln!(s, "\nNot bracketed: {u}.");
    }
    let by: Vec<String> = e
        .columns()
        .filter(|h| h.starts_with("crossed_by_"))
        .map(str::to_owned)
        .collect();
    s.push_str("\nPassage times of every ensemble (quartiles over seeds; –: not reached by the longest observation time):\n\n| case | St | phi | N | seeds | crossed | first quartile | median | third quartile |");
    for h in &by {
        let _ = write!(s, " fraction by {} |", h.trim_start_matches("crossed_by_"));
    }
    s.push_str("\n|---|---|---|---|---|---|---|---|---|");
    s.push_str(&"---|".repeat(by.len()));
    s.push('\n');
    let names = [
        "case",
        "stokes",
        "volume_fraction",
        "particles",
        "seeds",
        "crossed",
        "first_quartile",
        "median",
        "third_quartile",
    ];
    let columns = names
        .iter()
        .copied()
        .chain(by.iter().map(String::as_str))
        .map(|c| e.text(c))
        .collect::<Result<Vec<_>, _>>()?;
    for i in 0..e.len() {
        for c in &columns {
            let v = c[i].as_str();
            let _ = write!(s, "| {} ", if v.is_empty() { "–" } else { v });
        }
        s.push_str("|\n");
    }
    Ok(s)
}
