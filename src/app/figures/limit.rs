//! The upper critical point towards the Boltzmann limit (docs/physics.md §13): `St_c^3 phi_c`
//! against the particle number `N` and the observation time `t_obs`, its scaling form fitted,
//! the quenched state's fastest particles against `N`, and the growth rate of a hot minority in
//! the quenched state of an infinite system ([`crate::theory::growth`]).
//!
//! Reads `critical.csv` and `runs.csv` of a `shearbox critical` output folder whose protocol
//! says `figure: Limit`; writes `critical-limit.png`, `.svg` and `.md`.
//!
//! The scaling form: if the quenched state of `N` particles ignites at a rate `N r(x)` per unit
//! time, `x = St^3 phi`, and `r` is a power `x^p`, the criterion (half the runs ignited by
//! `t_obs`) gives `x_c = A (N t_obs)^(-1/p)`: a straight line in `ln x_c` against
//! `ln (N t_obs)` at each St, fitted by least squares ([`crate::measure::fit::line`]).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;
use plotters::style::RGBColor;

use super::critical::PAPER_ST3_PHI;
use super::{FigureError, PRINTED, SERIES, Table, write_table};
use crate::io::plot::{self, Curve, Marks, Panel};
use crate::measure::fit::{self, Line};
use crate::theory::{Coefficients, composite, growth};

/// The shortest observation time in the fits: shorter ones mostly measure the ignition time's
/// floor (a run from rest takes 50–100 time units to form its quenched state and run away, even
/// far past the critical point), not the waiting time the scaling form describes.
pub const FIT_FROM: f64 = 300.0;

/// Stokes numbers of the growth-rate panel.
const GROWTH_STOKES: [f64; 10] = [4.0, 5.0, 5.5, 6.0, 7.0, 8.0, 10.0, 12.0, 15.0, 20.0];

/// A located upper critical point.
struct Point {
    st: f64,
    particles: f64,
    t_obs: f64,
    /// `St^3 phi` at the bracket's ends.
    bracket: (f64, f64),
}

impl Point {
    fn x(&self) -> f64 {
        (self.bracket.0 * self.bracket.1).sqrt()
    }
}

/// The settled quenched state of the runs at one `(St, phi, N)`.
struct Settled {
    st: f64,
    phi: f64,
    particles: f64,
    runs: usize,
    temperature: f64,
    max_speed: f64,
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[(v.len() - 1) / 2]
}

/// Draw the figure from the `shearbox critical` output in `dir` into `out`.
pub fn draw(dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let points = critical_points(&Table::from_path(&dir.join("critical.csv"))?)?;
    if points.is_empty() {
        return Err(FigureError::Malformed {
            path: dir.join("critical.csv").display().to_string(),
            problem: "no upper critical point was bracketed; nothing to draw against N".into(),
        });
    }
    let settled = settled(&Table::from_path(&dir.join("runs.csv"))?)?;
    let stokes = sorted(points.iter().map(|p| p.st).collect());
    let fits: Vec<(f64, Option<Line>)> = stokes
        .iter()
        .map(|&st| {
            let pts: Vec<(f64, f64)> = points
                .iter()
                .filter(|p| p.st == st && p.t_obs >= FIT_FROM)
                .map(|p| ((p.particles * p.t_obs).ln(), p.x().ln()))
                .collect();
            (st, fit::line(&pts))
        })
        .collect();
    let rates: Vec<(f64, growth::Estimate)> = GROWTH_STOKES
        .iter()
        .map(|&st| (st, growth::rate(st, 1e-3)))
        .collect();
    let panels = [
        against_particles(&points),
        collapse(&points, &fits),
        growth_panel(&rates),
    ];
    let stem = out.join("critical-limit");
    let mut files = plot::render(&panels, &stem)?;
    files.push(write_table(
        &stem.with_extension("md"),
        &tables(&points, &fits, &settled, &rates),
    )?);
    Ok(files)
}

fn critical_points(t: &Table) -> Result<Vec<Point>, FigureError> {
    let case = t.text("case")?;
    let (fixed, n, t_obs) = (
        t.numbers("fixed")?,
        t.numbers("particles")?,
        t.numbers("observation_time")?,
    );
    let (below, above) = (t.numbers("below")?, t.numbers("above")?);
    Ok((0..t.len())
        .filter(|&i| case[i] == "ignition" && below[i].is_finite() && above[i].is_finite())
        .map(|i| {
            let cube = fixed[i].powi(3);
            Point {
                st: fixed[i],
                particles: n[i],
                t_obs: t_obs[i],
                bracket: (cube * below[i], cube * above[i]),
            }
        })
        .collect())
}

/// Per `(St, N)`, the settled state at the lowest volume fraction that `N` was run at (the
/// first grid value of its case).
fn settled(t: &Table) -> Result<Vec<Settled>, FigureError> {
    let case = t.text("case")?;
    let (st, phi, n) = (
        t.numbers("stokes")?,
        t.numbers("volume_fraction")?,
        t.numbers("particles")?,
    );
    let (temp, speed) = (
        t.numbers("settled_temperature")?,
        t.numbers("settled_max_speed")?,
    );
    let rows: Vec<usize> = (0..t.len()).filter(|&i| case[i] == "ignition").collect();
    let mut out = Vec::new();
    for s in sorted(rows.iter().map(|&i| st[i]).collect()) {
        for size in sorted(
            rows.iter()
                .filter(|&&i| st[i] == s)
                .map(|&i| n[i])
                .collect(),
        ) {
            let at = |i: &&usize| st[**i] == s && n[**i] == size;
            let low = rows
                .iter()
                .filter(at)
                .map(|&i| phi[i])
                .fold(f64::INFINITY, f64::min);
            let here: Vec<usize> = rows
                .iter()
                .filter(at)
                .filter(|&&i| phi[i] == low && temp[i].is_finite())
                .copied()
                .collect();
            if here.is_empty() {
                continue;
            }
            out.push(Settled {
                st: s,
                phi: low,
                particles: size,
                runs: here.len(),
                temperature: median(here.iter().map(|&i| temp[i]).collect()),
                max_speed: median(here.iter().map(|&i| speed[i]).collect()),
            });
        }
    }
    Ok(out)
}

fn reference_lines(x: (f64, f64)) -> Vec<Curve> {
    let theory = composite::st_c2_cubed_phi_asymptote(Coefficients::Rederived);
    vec![
        Curve {
            label: format!("composite theory (5.21), re-derived: {theory:.3}"),
            points: vec![(x.0, theory), (x.1, theory)],
            color: RGBColor(0, 0, 0),
            dashed: false,
        },
        Curve {
            label: format!("the paper's simulations: {PAPER_ST3_PHI}"),
            points: vec![(x.0, PAPER_ST3_PHI), (x.1, PAPER_ST3_PHI)],
            color: PRINTED,
            dashed: true,
        },
    ]
}

fn marks(p: &Point, x: f64) -> (f64, f64, f64) {
    (x, p.x(), 0.5 * (p.bracket.1 - p.bracket.0))
}

/// Panel (a), at St = 10 or, if the protocol has no St = 10, its first Stokes number.
fn against_particles(points: &[Point]) -> Panel {
    let st = if points.iter().any(|p| p.st == 10.0) {
        10.0
    } else {
        points[0].st
    };
    let at: Vec<&Point> = points.iter().filter(|p| p.st == st).collect();
    let sizes = sorted(at.iter().map(|p| p.particles).collect());
    let span = (sizes[0] / 3.0, sizes[sizes.len() - 1] * 3.0);
    let mut curves = reference_lines(span);
    let mut dots = Vec::new();
    for (k, t) in sorted(at.iter().map(|p| p.t_obs).collect())
        .iter()
        .enumerate()
    {
        let mut pts: Vec<&&Point> = at.iter().filter(|p| p.t_obs == *t).collect();
        pts.sort_by(|a, b| a.particles.total_cmp(&b.particles));
        let color = SERIES[k % SERIES.len()];
        curves.push(Curve {
            label: format!("t_obs = {t}"),
            points: pts.iter().map(|p| (p.particles, p.x())).collect(),
            color,
            dashed: false,
        });
        dots.push(Marks {
            label: String::new(),
            points: pts.iter().map(|p| marks(p, p.particles)).collect(),
            color,
            filled: true,
        });
    }
    critical_panel(
        format!("(a) St_c^3 phi_c at St = {st} against N"),
        "particles N",
        span,
        curves,
        dots,
    )
}

/// A log-log panel of `St_c^3 phi_c` against `x_label` over `span`.
fn critical_panel(
    title: String,
    x_label: &str,
    span: (f64, f64),
    curves: Vec<Curve>,
    marks: Vec<Marks>,
) -> Panel {
    Panel {
        title,
        x_label: x_label.into(),
        y_label: "St_c^3 phi_c".into(),
        x: span,
        y: (0.05, 5.0),
        log_x: true,
        log_y: true,
        curves,
        marks,
        legend: SeriesLabelPosition::LowerLeft,
    }
}

fn collapse(points: &[Point], fits: &[(f64, Option<Line>)]) -> Panel {
    let nt: Vec<f64> = points.iter().map(|p| p.particles * p.t_obs).collect();
    let span = nt.iter().fold((f64::INFINITY, 0.0f64), |(a, b), &v| {
        (a.min(v / 3.0), b.max(v * 3.0))
    });
    let mut curves = reference_lines(span);
    let mut dots = Vec::new();
    for (k, (st, line)) in fits.iter().enumerate() {
        let color = SERIES[k % SERIES.len()];
        dots.push(Marks {
            label: format!("St = {st}"),
            points: points
                .iter()
                .filter(|p| p.st == *st)
                .map(|p| marks(p, p.particles * p.t_obs))
                .collect(),
            color,
            filled: true,
        });
        if let Some(l) = line {
            curves.push(Curve {
                label: format!("fit: x_c ∝ (N t_obs)^({:.3})", l.slope),
                points: [span.0, span.1]
                    .iter()
                    .map(|&v| (v, l.at(v.ln()).exp()))
                    .collect(),
                color,
                dashed: true,
            });
        }
    }
    critical_panel(
        "(b) St_c^3 phi_c against N t_obs, every St".into(),
        "N t_obs gamma",
        span,
        curves,
        dots,
    )
}

fn growth_panel(rates: &[(f64, growth::Estimate)]) -> Panel {
    let x = (3.0, 21.0);
    Panel {
        title: "(c) growth rate of a hot minority in the quenched state, N = infinity".into(),
        x_label: "Stokes number St".into(),
        y_label: "lambda / gamma".into(),
        x,
        y: (-0.4, 0.4),
        log_x: false,
        log_y: false,
        curves: vec![
            Curve {
                label: "linearized Boltzmann equation (theory::growth)".into(),
                points: rates.iter().map(|(st, e)| (*st, e.rate)).collect(),
                color: SERIES[0],
                dashed: false,
            },
            Curve {
                label: String::new(),
                points: vec![(x.0, 0.0), (x.1, 0.0)],
                color: RGBColor(0, 0, 0),
                dashed: true,
            },
        ],
        marks: vec![Marks {
            label: String::new(),
            points: rates
                .iter()
                .map(|(st, e)| (*st, e.rate, e.stderr))
                .collect(),
            color: SERIES[0],
            filled: true,
        }],
        legend: SeriesLabelPosition::LowerRight,
    }
}

fn tables(
    points: &[Point],
    fits: &[(f64, Option<Line>)],
    settled: &[Settled],
    rates: &[(f64, growth::Estimate)],
) -> String {
    let mut s = String::from(
        "Upper critical points (brackets of `St^3 phi`):\n\n| St | N | t_obs | St_c^3 phi_c | bracket |\n|---|---|---|---|---|\n",
    );
    for p in points {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3} | {:.3}–{:.3} |",
            p.st,
            p.particles,
            p.t_obs,
            p.x(),
            p.bracket.0,
            p.bracket.1
        );
    }
    s.push_str(
        "\nFits of `ln x_c = a + b ln(N t_obs)` over `t_obs >= 300` (standard errors from the residuals):\n\n| St | points | b | a | rms residual of ln x_c |\n|---|---|---|---|---|\n",
    );
    for (st, line) in fits {
        if let Some(l) = line {
            let _ = writeln!(
                s,
                "| {st} | {} | {:.4} ± {:.4} | {:.3} ± {:.3} | {:.3} |",
                l.points, l.slope, l.slope_stderr, l.intercept, l.intercept_stderr, l.residual
            );
        }
    }
    s.push_str(
        "\nFits of `ln x_c = a + b_N ln N + b_t ln t_obs`, N and t_obs apart, over `t_obs >= 300` (equal exponents: the critical point depends on N t_obs alone):\n\n| St | points | b_N | b_t | rms residual of ln x_c |\n|---|---|---|---|---|\n",
    );
    for (st, _) in fits {
        let pts: Vec<(f64, f64, f64)> = points
            .iter()
            .filter(|p| p.st == *st && p.t_obs >= FIT_FROM)
            .map(|p| (p.particles.ln(), p.t_obs.ln(), p.x().ln()))
            .collect();
        if let Some(f) = fit::plane(&pts) {
            let _ = writeln!(
                s,
                "| {st} | {} | {:.4} ± {:.4} | {:.4} ± {:.4} | {:.3} |",
                f.points, f.c[1], f.stderr[1], f.c[2], f.stderr[2], f.residual
            );
        }
    }
    s.push_str(
        "\nThe settled quenched state at the grid's lowest phi (medians over runs of the mean temperature and of the median `max |C|`; `V = gamma / (n pi sigma^2)` is the speed that collides once per shear time):\n\n| St | phi | N | runs | T | max abs C | max abs C / V |\n|---|---|---|---|---|---|---|\n",
    );
    for q in settled {
        let v = 1.0 / (3.0 * q.phi);
        let _ = writeln!(
            s,
            "| {} | {:.4e} | {} | {} | {:.4} | {:.3} | {:.2e} |",
            q.st,
            q.phi,
            q.particles,
            q.runs,
            q.temperature,
            q.max_speed,
            q.max_speed / v
        );
    }
    s.push_str(
        "\nHow the fastest particle grows with N: `max |C| ∝ N^c` fitted over the rows above at each St's lowest phi; a tail `P(|C| > v) ∝ v^-beta` gives `c = 1/beta`:\n\n| St | points | c | beta |\n|---|---|---|---|\n",
    );
    for st in sorted(settled.iter().map(|q| q.st).collect()) {
        let lowest = settled
            .iter()
            .filter(|q| q.st == st)
            .map(|q| q.phi)
            .fold(f64::INFINITY, f64::min);
        let pts: Vec<(f64, f64)> = settled
            .iter()
            .filter(|q| q.st == st && q.phi == lowest)
            .map(|q| (q.particles.ln(), q.max_speed.ln()))
            .collect();
        if let Some(l) = fit::line(&pts) {
            let _ = writeln!(
                s,
                "| {st} | {} | {:.3} ± {:.3} | {:.2} |",
                l.points,
                l.slope,
                l.slope_stderr,
                1.0 / l.slope
            );
        }
    }
    let _ = write!(
        s,
        "\nGrowth rate of a hot minority in an infinite quenched bath (`shearbox theory growth`, {} populations of {}):\n\n| St | lambda / gamma | stderr | mean speed / V |\n|---|---|---|---|\n",
        growth::POPULATIONS,
        growth::POPULATION
    );
    for (st, e) in rates {
        let _ = writeln!(
            s,
            "| {st} | {:.4} | {:.4} | {:.3} |",
            e.rate, e.stderr, e.mean_speed
        );
    }
    s
}
