//! The paper's figures from sweep results, simulation beside theory (docs/physics.md §8, §9).
//!
//! Owns reading a sweep's `sweep.csv` back and the figures of the paper's section 3 here:
//! figure 1 (`mu_p/mu_p*` against St) and figure 2 (`N1`, `N2` against St), MD beside the
//! ignited moment theory, with ignited and quenched points split (a quenched point is drawn apart,
//! never mixed into the ignited curve), and the theory lines: the re-derived closed forms, and the
//! printed (3.22b) where it differs (`N2`). The DSMC figures of sections 4–5 are in [`quenched`]
//! (figures 3–4), [`distributions`] (figures 5–6), [`states`] (figures 7–8) and [`critical`]
//! (figure 9); section 6's nonlinear drag in [`nonlinear`] (figures 10–13), and the ignited
//! distribution beside its Hermite expansion in [`hermite`] (figure 14).

use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;
use plotters::style::RGBColor;

use crate::app::sweep::Figure;
use crate::io::output::write_atomic;
use crate::io::plot::{self, Curve, Marks, Panel, PlotError};
use crate::theory::{Coefficients, ignited};

pub mod critical;
pub mod distributions;
pub mod hermite;
pub mod limit;
pub mod nonlinear;
pub mod quenched;
pub mod states;

/// Draw `figure` from the sweep in `sweep_dir` into `out`.
pub fn draw(figure: Figure, sweep_dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    match figure {
        Figure::Rheology => rheology(sweep_dir, out),
        Figure::QuenchedPhi => quenched::against_phi(sweep_dir, out),
        Figure::QuenchedStokes => quenched::against_stokes(sweep_dir, out),
        Figure::Distributions => distributions::draw(sweep_dir, out),
        Figure::TemperaturePhi => states::against_phi(sweep_dir, out),
        Figure::TemperatureStokes => states::against_stokes(sweep_dir, out),
        Figure::Nonlinear => nonlinear::draw(sweep_dir, out),
        Figure::Hermite => hermite::draw(sweep_dir, out),
    }
}

/// A CSV file with a header (a `sweep.csv`, or a `shearbox critical` table) read by column name.
pub struct Table {
    path: String,
    header: csv::StringRecord,
    records: Vec<csv::StringRecord>,
}

impl Table {
    /// Read the sweep's CSV in `sweep_dir`.
    pub fn read(sweep_dir: &Path) -> Result<Self, FigureError> {
        Self::from_path(&sweep_dir.join("sweep.csv"))
    }

    /// Read the CSV file at `csv_path`.
    pub fn from_path(csv_path: &Path) -> Result<Self, FigureError> {
        let path = csv_path.display().to_string();
        let unreadable = |reason: String| FigureError::Unreadable {
            path: path.clone(),
            reason,
        };
        let mut reader = csv::Reader::from_path(csv_path).map_err(|e| unreadable(e.to_string()))?;
        let header = reader
            .headers()
            .map_err(|e| unreadable(e.to_string()))?
            .clone();
        let records = reader
            .records()
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| unreadable(e.to_string()))?;
        Ok(Table {
            path,
            header,
            records,
        })
    }

    /// The column names, in order.
    pub fn columns(&self) -> impl Iterator<Item = &str> {
        self.header.iter()
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.records.len()
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.records.is_empty()
    }

    fn index(&self, name: &str) -> Result<usize, FigureError> {
        self.header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| FigureError::Malformed {
                path: self.path.clone(),
                problem: format!("no column `{name}`; is this the sweep this figure needs?"),
            })
    }

    /// A column as text.
    pub fn text(&self, name: &str) -> Result<Vec<String>, FigureError> {
        let i = self.index(name)?;
        Ok(self
            .records
            .iter()
            .map(|r| r.get(i).unwrap_or("").to_owned())
            .collect())
    }

    /// A column as numbers (NaN where empty).
    pub fn numbers(&self, name: &str) -> Result<Vec<f64>, FigureError> {
        let i = self.index(name)?;
        self.records
            .iter()
            .enumerate()
            .map(|(line, r)| {
                let text = r.get(i).unwrap_or("");
                if text.is_empty() || text == "None" {
                    return Ok(f64::NAN);
                }
                text.trim_start_matches("Some(")
                    .trim_end_matches(')')
                    .parse()
                    .map_err(|_| FigureError::Malformed {
                        path: self.path.clone(),
                        problem: format!("row {}: `{name}` = {text:?} is not a number", line + 2),
                    })
            })
            .collect()
    }

    /// A value column and its `_stderr` column, as pairs.
    pub fn with_errors(&self, name: &str) -> Result<Vec<(f64, f64)>, FigureError> {
        let m = self.numbers(name)?;
        let e = self.numbers(&format!("{name}_stderr"))?;
        Ok(m.into_iter().zip(e).collect())
    }
}

/// The first finite value of a column (the fixed parameter of a one-parameter sweep).
fn first_finite(v: &[f64]) -> f64 {
    v.iter()
        .copied()
        .find(|x| x.is_finite())
        .unwrap_or(f64::NAN)
}

/// The second moments `<C_i C_j>` of a summary, its kinetic stress (`None` if it has none).
fn kinetic_moments(summary: &serde_json::Value) -> Option<[[f64; 3]; 3]> {
    let mut m = [[0.0; 3]; 3];
    for (a, row) in m.iter_mut().enumerate() {
        for (b, v) in row.iter_mut().enumerate() {
            *v = summary["stress_kinetic"][a][b].as_f64()?;
        }
    }
    Some(m)
}

/// The largest ordinate of a curve (0 for none).
fn peak(curve: &[(f64, f64)]) -> f64 {
    curve.iter().map(|p| p.1).fold(0.0, f64::max)
}

/// Write a figure's Markdown table beside it.
fn write_table(path: &Path, text: &str) -> Result<PathBuf, FigureError> {
    write_atomic(path, text.as_bytes()).map_err(|reason| PlotError::Write {
        path: path.display().to_string(),
        reason,
    })?;
    Ok(path.to_owned())
}

/// A sweep point as read from `sweep.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct Row {
    /// Stokes number.
    pub stokes: f64,
    /// Volume fraction.
    pub volume_fraction: f64,
    /// `ignited`, `quenched` or `equilibrium`.
    pub state: String,
    /// Whether the drift test found the run steady.
    pub steady: bool,
    /// `(mean, stderr)` of `mu_p/mu_p*`.
    pub viscosity_ratio: (f64, f64),
    /// `(mean, stderr)` of `N1`.
    pub n1: (f64, f64),
    /// `(mean, stderr)` of `N2`.
    pub n2: (f64, f64),
    /// `(mean, stderr)` of drag dissipation over shear work (1 in a steady state).
    pub energy_balance: (f64, f64),
}

/// Why figures cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    /// `sweep.csv` cannot be read.
    #[error("cannot read {path}: {reason}; run `shearbox sweep` into that folder first")]
    Unreadable {
        /// File.
        path: String,
        /// Reason.
        reason: String,
    },
    /// A needed column is missing or a value is not a number.
    #[error("{path}: {problem}")]
    Malformed {
        /// File.
        path: String,
        /// What is wrong.
        problem: String,
    },
    /// No point has a Stokes number.
    #[error("{path}: no point has a Stokes number (drag and shear); nothing to plot against St")]
    NoStokes {
        /// File.
        path: String,
    },
    /// Drawing or writing failed.
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// Read the rows of a sweep's CSV.
pub fn read_rows(csv_path: &Path) -> Result<Vec<Row>, FigureError> {
    let shown = csv_path.display().to_string();
    let unreadable = |reason: String| FigureError::Unreadable {
        path: shown.clone(),
        reason,
    };
    let mut reader = csv::Reader::from_path(csv_path).map_err(|e| unreadable(e.to_string()))?;
    let header = reader
        .headers()
        .map_err(|e| unreadable(e.to_string()))?
        .clone();
    let column = |name: &str| {
        header
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| FigureError::Malformed {
                path: shown.clone(),
                problem: format!("no column `{name}`; is this a shearbox sweep.csv?"),
            })
    };
    let names = [
        "stokes",
        "state",
        "viscosity_ratio",
        "viscosity_ratio_stderr",
        "n1",
        "n1_stderr",
        "n2",
        "n2_stderr",
        "volume_fraction",
        "energy_balance",
        "energy_balance_stderr",
        "steady",
    ];
    let idx: Vec<usize> = names.iter().map(|n| column(n)).collect::<Result<_, _>>()?;
    let mut rows = Vec::new();
    for (line, record) in reader.records().enumerate() {
        let record = record.map_err(|e| unreadable(e.to_string()))?;
        let num = |k: usize| -> Result<f64, FigureError> {
            let text = record.get(idx[k]).unwrap_or("");
            if text.is_empty() {
                return Ok(f64::NAN);
            }
            text.parse().map_err(|_| FigureError::Malformed {
                path: shown.clone(),
                problem: format!(
                    "row {}: `{}` = {text:?} is not a number",
                    line + 2,
                    names[k]
                ),
            })
        };
        rows.push(Row {
            stokes: num(0)?,
            state: record.get(idx[1]).unwrap_or("").to_owned(),
            viscosity_ratio: (num(2)?, num(3)?),
            n1: (num(4)?, num(5)?),
            n2: (num(6)?, num(7)?),
            volume_fraction: num(8)?,
            energy_balance: (num(9)?, num(10)?),
            steady: record.get(idx[11]) == Some("true"),
        });
    }
    Ok(rows)
}

pub(crate) const MD: RGBColor = RGBColor(0, 90, 181);
pub(crate) const MD_N2: RGBColor = RGBColor(220, 50, 32);
pub(crate) const THEORY: RGBColor = RGBColor(30, 30, 30);
pub(crate) const PRINTED: RGBColor = RGBColor(150, 150, 150);
/// Colours of the series of one figure, in order (distinct also in grey and for colour-blind
/// readers as far as six go).
pub(crate) const SERIES: [RGBColor; 6] = [
    RGBColor(0, 90, 181),
    RGBColor(220, 50, 32),
    RGBColor(26, 133, 42),
    RGBColor(148, 80, 160),
    RGBColor(230, 140, 0),
    RGBColor(0, 160, 160),
];

/// Theory samples over `[lo, hi]`, log-spaced, where the ignited state exists.
fn theory_line(
    lo: f64,
    hi: f64,
    phi: f64,
    coeffs: Coefficients,
    f: impl Fn(&ignited::IgnitedState) -> f64,
) -> Vec<(f64, f64)> {
    let n = 400;
    (0..=n)
        .map(|k| lo * (hi / lo).powf(k as f64 / n as f64))
        .filter_map(|st| ignited::state(st, phi, coeffs).ok().map(|s| (st, f(&s))))
        .collect()
}

/// MD points of one quantity: the ignited points filled and, if any, the others hollow. On a
/// log axis (`positive`) points that are not above zero are left out.
fn md_marks(
    ignited: &[&Row],
    others: &[&Row],
    color: RGBColor,
    positive: bool,
    v: impl Fn(&Row) -> (f64, f64),
) -> Vec<Marks> {
    let marks = |rows: &[&Row], label: &str, filled: bool| Marks {
        label: label.to_owned(),
        points: rows
            .iter()
            .map(|r| {
                let (m, e) = v(r);
                (r.stokes, m, if e.is_finite() { e } else { 0.0 })
            })
            .filter(|p| p.1.is_finite() && (!positive || p.1 > 0.0))
            .collect(),
        color,
        filled,
    };
    let mut out = vec![marks(ignited, "MD, ignited", true)];
    let hollow = marks(others, "MD, quenched", false);
    if !hollow.points.is_empty() {
        out.push(hollow);
    }
    out
}

/// Render figures 1 and 2 of the sweep whose `sweep.csv` is in `sweep_dir` into `out`
/// (`fig1.png`, `fig1.svg`, `fig2.png`, `fig2.svg`) with their numbers as a Markdown table
/// (`fig1-2.md`); the theory is at the first point's volume fraction.
pub fn rheology(sweep_dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let csv_path = sweep_dir.join("sweep.csv");
    let rows = read_rows(&csv_path)?;
    let with_st: Vec<&Row> = rows.iter().filter(|r| r.stokes.is_finite()).collect();
    if with_st.is_empty() {
        return Err(FigureError::NoStokes {
            path: csv_path.display().to_string(),
        });
    }
    let phi = with_st[0].volume_fraction;
    let ignited_rows: Vec<&Row> = with_st
        .iter()
        .copied()
        .filter(|r| r.state == "ignited")
        .collect();
    let quenched_rows: Vec<&Row> = with_st
        .iter()
        .copied()
        .filter(|r| r.state != "ignited")
        .collect();
    let st_min = ignited::st_min();
    let lo = with_st
        .iter()
        .map(|r| r.stokes)
        .fold(f64::INFINITY, f64::min)
        .min(st_min);
    let hi = with_st
        .iter()
        .map(|r| r.stokes)
        .fold(0.0, f64::max)
        .max(10.0);
    let (x0, x1) = (0.9 * lo, 1.1 * hi);
    let line =
        |coeffs, f: fn(&ignited::IgnitedState) -> f64| theory_line(st_min, x1, phi, coeffs, f);

    let fig1 = Panel {
        title: format!("Particle viscosity, phi = {phi}"),
        x_label: "Stokes number St".into(),
        y_label: "mu_p / mu_p*".into(),
        x: (x0, x1),
        y: (0.0, 1.3),
        log_x: true,
        log_y: false,
        curves: vec![Curve {
            label: "moment theory, Theta(St)".into(),
            points: line(Coefficients::Rederived, |s| s.theta),
            color: THEORY,
            dashed: false,
        }],
        marks: md_marks(&ignited_rows, &quenched_rows, MD, false, |r| {
            r.viscosity_ratio
        }),
        legend: SeriesLabelPosition::LowerRight,
    };
    let mut files = plot::render(&[fig1], &out.join("fig1"))?;

    let n1_lo = with_st
        .iter()
        .map(|r| r.n1.0)
        .filter(|v| *v > 0.0)
        .fold(1e-2, f64::min)
        * 0.5;
    let n1 = Panel {
        title: "First normal stress difference".into(),
        x_label: "Stokes number St".into(),
        y_label: "N1 = (P_xx - P_yy) / p".into(),
        x: (x0, x1),
        y: (n1_lo, 1.5),
        log_x: true,
        log_y: true,
        curves: vec![Curve {
            label: "moment theory, 18 / (St^2 Theta + 6)".into(),
            points: line(Coefficients::Rederived, |s| s.n1),
            color: THEORY,
            dashed: false,
        }],
        marks: md_marks(&ignited_rows, &quenched_rows, MD, true, |r| r.n1),
        legend: SeriesLabelPosition::UpperRight,
    };
    let n2_values = with_st
        .iter()
        .map(|r| r.n2.0 - r.n2.1)
        .filter(|v| v.is_finite());
    let n2_lo = n2_values.fold(-0.06, f64::min) * 1.1;
    let n2 = Panel {
        title: "Second normal stress difference".into(),
        x_label: "Stokes number St".into(),
        y_label: "N2 = (P_yy - P_zz) / p".into(),
        x: (x0, x1),
        y: (n2_lo, 0.02),
        log_x: true,
        log_y: false,
        curves: vec![
            Curve {
                label: "theory, re-derived: -(9/7) Theta / (St^2 Theta + 6)".into(),
                points: line(Coefficients::Rederived, |s| s.n2),
                color: THEORY,
                dashed: false,
            },
            Curve {
                label: "theory as printed (3.22b): -(9/7) / (St^2 Theta + 6)".into(),
                points: line(Coefficients::Published, |s| s.n2),
                color: PRINTED,
                dashed: true,
            },
        ],
        marks: md_marks(&ignited_rows, &quenched_rows, MD_N2, false, |r| r.n2),
        legend: SeriesLabelPosition::LowerRight,
    };
    files.extend(plot::render(&[n1, n2], &out.join("fig2"))?);
    files.push(write_table(
        &out.join("fig1-2.md"),
        &markdown_table(&with_st, phi),
    )?);
    Ok(files)
}

/// `mean ± stderr` with the stderr to two significant digits and the mean to match.
pub fn pm((mean, err): (f64, f64)) -> String {
    if !mean.is_finite() {
        return "–".to_owned();
    }
    if !(err.is_finite() && err > 0.0) {
        return format!("{mean:.4}");
    }
    let digits = (1 - err.log10().floor() as i32).max(0) as usize;
    format!("{mean:.digits$} ± {err:.digits$}")
}

/// The README's table: St | MD `mu_p/mu_p*` | theory | MD `N1` | theory | MD `N2` | theory
/// (re-derived) | state (marked when the drift test failed) | energy balance, one row per point
/// in St order.
pub fn markdown_table(rows: &[&Row], phi: f64) -> String {
    let mut sorted = rows.to_vec();
    sorted.sort_by(|a, b| a.stokes.total_cmp(&b.stokes));
    let mut s = String::from(
        "| St | MD mu_p/mu_p* | theory | MD N1 | theory | MD N2 | theory | state | energy balance |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in sorted {
        let theory = ignited::state(r.stokes, phi, Coefficients::Rederived).ok();
        let th = |f: fn(&ignited::IgnitedState) -> f64| {
            theory
                .as_ref()
                .map_or("–".to_owned(), |t| format!("{:.4}", f(t)))
        };
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.stokes,
            pm(r.viscosity_ratio),
            th(|t| t.theta),
            pm(r.n1),
            th(|t| t.n1),
            pm(r.n2),
            th(|t| t.n2),
            if r.steady {
                r.state.clone()
            } else {
                format!("{} (not steady)", r.state)
            },
            pm(r.energy_balance)
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_carry_two_significant_digits_of_their_error() {
        assert_eq!(pm((0.88712, 0.00312)), "0.8871 ± 0.0031");
        assert_eq!(pm((0.18303, 0.0021)), "0.1830 ± 0.0021");
        assert_eq!(pm((12.5, 0.37)), "12.50 ± 0.37");
        assert_eq!(pm((f64::NAN, 0.1)), "–");
    }

    #[test]
    fn the_table_puts_theory_beside_each_point_in_st_order() {
        let row = |stokes: f64, state: &str| Row {
            stokes,
            volume_fraction: 0.01,
            state: state.to_owned(),
            steady: state == "ignited",
            viscosity_ratio: (0.9, 0.01),
            n1: (0.2, 0.01),
            n2: (-0.01, 0.005),
            energy_balance: (1.001, 0.002),
        };
        let (a, b) = (row(10.0, "ignited"), row(4.0, "quenched"));
        let t = markdown_table(&[&a, &b], 0.01);
        let lines: Vec<&str> = t.lines().collect();
        assert_eq!(lines.len(), 4);
        assert!(
            lines[2].starts_with("| 4 |") && lines[2].contains("| – |"),
            "{t}"
        );
        // docs/physics.md §8 at St = 10: Theta = 0.87158, N1 = 0.1932, N2 = -0.01203.
        assert!(
            lines[3].contains("| 0.8716 |") && lines[3].contains("| 0.1932 |"),
            "{t}"
        );
        assert!(
            lines[3].contains("| -0.0120 |") && lines[3].contains("| ignited |"),
            "{t}"
        );
        assert!(lines[3].ends_with("| 1.0010 ± 0.0020 |"), "{t}");
    }

    #[test]
    fn a_csv_without_the_columns_is_refused_by_name() {
        let dir = std::env::temp_dir().join(format!("shearbox-fig-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("sweep.csv");
        std::fs::write(&path, "label,stokes\na,5\n").unwrap();
        let e = read_rows(&path).unwrap_err().to_string();
        assert!(e.contains("state") && e.contains("sweep.csv"), "{e}");
    }
}
