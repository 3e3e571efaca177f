//! The tables printed by `shearbox theory`: one row per point of a sweep over `St` and `phi`,
//! with the columns of the figures they belong beside (figs 1–2 ignited, 3–4 quenched, 7–8 roots,
//! 9 critical, 10–13 nonlinear). The command line only parses and prints; the rows come from here.

use std::fmt::Write as _;
use std::str::FromStr;

use super::{
    Coefficients, TheoryError, check_phi, check_st, composite, ignited, nonlinear, quenched,
};

/// Which table (`shearbox theory KIND`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TableKind {
    /// Ignited state, linear drag (section 3): St, Theta, T, N1, N2, the stresses.
    Ignited,
    /// Quenched state (section 4): the stresses and tau_c.
    Quenched,
    /// Positive roots of the quartic (5.5).
    Roots,
    /// Critical points of the quartic over `phi` (5.13): St_c1 and St_c2.
    Critical,
    /// Ignited state with nonlinear drag (6.2), section 6.
    Nonlinear,
    /// Growth rate of a hot minority in the quenched state ([`super::growth`]).
    Growth,
}

impl TableKind {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TableKind::Ignited => "ignited",
            TableKind::Quenched => "quenched",
            TableKind::Roots => "roots",
            TableKind::Critical => "critical",
            TableKind::Nonlinear => "nonlinear",
            TableKind::Growth => "growth",
        }
    }

    /// Default `(St, phi)` sweeps, as sweep text.
    fn defaults(self) -> (&'static str, &'static str) {
        match self {
            TableKind::Ignited => ("5:50:46", "0.01"),
            TableKind::Quenched => ("5:30:26", "5e-4"),
            TableKind::Roots => ("10", "1e-4:1e-1:log31"),
            TableKind::Critical => ("", "1e-7:3e-2:log25"),
            TableKind::Nonlinear => ("10", "1e-4:1e-1:log31"),
            TableKind::Growth => ("3:20:18", "1e-3"),
        }
    }
}

/// A list of parameter values: `VALUE`, `START:STOP:COUNT` (evenly spaced, both ends included)
/// or `START:STOP:logCOUNT` (log-spaced, both ends positive).
#[derive(Debug, Clone, PartialEq)]
pub struct Sweep(pub Vec<f64>);

/// The most points a sweep may have.
const MAX_POINTS: usize = 100_000;

impl FromStr for Sweep {
    type Err = TheoryError;

    fn from_str(text: &str) -> Result<Self, TheoryError> {
        let bad = |reason: &str| TheoryError::BadRange {
            text: text.to_string(),
            reason: reason.to_string(),
        };
        let number = |s: &str| -> Result<f64, TheoryError> {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(&format!("{:?} is not a finite number", s.trim())))
        };
        let parts: Vec<&str> = text.split(':').collect();
        match parts[..] {
            [v] => Ok(Sweep(vec![number(v)?])),
            [a, b, n] => {
                let (a, b) = (number(a)?, number(b)?);
                let n = n.trim();
                let (log, count) = match n.strip_prefix("log") {
                    Some(rest) => (true, rest),
                    None => (false, n),
                };
                let count: usize = count
                    .parse()
                    .ok()
                    .filter(|c| (2..=MAX_POINTS).contains(c))
                    .ok_or_else(|| {
                        bad(&format!(
                            "the count must be an integer from 2 to {MAX_POINTS}"
                        ))
                    })?;
                if log && (a <= 0.0 || b <= 0.0) {
                    return Err(bad("a log sweep needs positive ends"));
                }
                let f = |k: usize| k as f64 / (count - 1) as f64;
                Ok(Sweep(
                    (0..count)
                        .map(|k| {
                            if log {
                                a * (b / a).powf(f(k))
                            } else {
                                a + (b - a) * f(k)
                            }
                        })
                        .collect(),
                ))
            }
            _ => Err(bad("expected one value or three fields separated by ':'")),
        }
    }
}

/// What to tabulate: sweeps over `St` and `phi` (`None`: the kind's default) and the density
/// ratio `rho_p/rho_f` for nonlinear drag.
#[derive(Debug, Clone, PartialEq)]
pub struct Axes {
    /// Stokes numbers.
    pub st: Option<Sweep>,
    /// Volume fractions.
    pub phi: Option<Sweep>,
    /// `rho_p/rho_f` (nonlinear drag only).
    pub density_ratio: Option<f64>,
}

/// A table: a title, a header and rows of numbers; `NaN` marks a quantity that does not exist at
/// that point (e.g. the ignited state below `St = 4.9425`).
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// One line saying what the table is.
    pub title: String,
    /// Column names.
    pub header: Vec<String>,
    /// One row per sweep point, as long as `header`.
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// Aligned columns with six significant digits under a `# title` line; `-` for `NaN`.
    pub fn to_text(&self) -> String {
        let width = 13;
        let mut out = format!("# {}\n", self.title);
        let line = |cells: Vec<String>| {
            cells
                .iter()
                .map(|c| format!("{c:>width$}"))
                .collect::<Vec<_>>()
                .join(" ")
        };
        let _ = writeln!(out, "{}", line(self.header.clone()));
        for row in &self.rows {
            let _ = writeln!(
                out,
                "{}",
                line(row.iter().map(|&v| significant(v)).collect())
            );
        }
        out
    }

    /// CSV with a header line, full precision; an empty field for `NaN`.
    pub fn to_csv(&self) -> String {
        let mut out = self.header.join(",") + "\n";
        for row in &self.rows {
            let cells: Vec<String> = row
                .iter()
                .map(|v| {
                    if v.is_nan() {
                        String::new()
                    } else {
                        format!("{v:e}")
                    }
                })
                .collect();
            out += &(cells.join(",") + "\n");
        }
        out
    }
}

/// `v` with six significant digits: integers as they are, fixed notation between 1e-3 and 1e6,
/// scientific otherwise.
fn significant(v: f64) -> String {
    if v.is_nan() {
        return "-".into();
    }
    let a = v.abs();
    if v.fract() == 0.0 && a < 1e6 {
        format!("{v}")
    } else if (1e-3..1e6).contains(&a) {
        let decimals = (5 - a.log10().floor() as i32).max(0) as usize;
        format!("{v:.decimals$}")
    } else {
        format!("{v:.5e}")
    }
}

/// The table of `kind` over `axes` with `coeffs` (see [`TableKind`] for what each holds; the
/// title names the coefficient set). Rows run over every `(St, phi)` pair, `phi` fastest.
///
/// Errors: [`TheoryError::OutOfRange`] for `St <= 0`, `phi` outside `(0, 0.6)` or a bad density ratio,
/// [`TheoryError::NotApplicable`] for `--st` with `critical` or a density ratio with anything but
/// `nonlinear`.
pub fn table(kind: TableKind, axes: &Axes, coeffs: Coefficients) -> Result<Table, TheoryError> {
    let (st_default, phi_default) = kind.defaults();
    if kind == TableKind::Critical && axes.st.is_some() {
        return Err(TheoryError::NotApplicable {
            option: "--st",
            kind: kind.name(),
        });
    }
    if kind != TableKind::Nonlinear && axes.density_ratio.is_some() {
        return Err(TheoryError::NotApplicable {
            option: "--density-ratio",
            kind: kind.name(),
        });
    }
    let sts = match (&axes.st, kind) {
        (Some(s), _) => s.0.clone(),
        (None, TableKind::Critical) => vec![f64::NAN],
        (None, _) => st_default.parse::<Sweep>()?.0,
    };
    let phis = match &axes.phi {
        Some(s) => s.0.clone(),
        None => phi_default.parse::<Sweep>()?.0,
    };
    for &phi in &phis {
        check_phi(phi)?;
    }
    if kind != TableKind::Critical {
        for &st in &sts {
            check_st(st)?;
        }
    }
    let set = match coeffs {
        Coefficients::Published => "published coefficients",
        Coefficients::Rederived => "re-derived coefficients",
    };
    let density_ratio = axes.density_ratio.unwrap_or(1000.0);
    let (title, header) = match kind {
        TableKind::Ignited => (
            "ignited state, linear drag (Tsao & Koch 1995 section 3)".to_string(),
            &["St", "phi", "Theta", "T", "N1", "N2", "P_xx", "P_yy", "P_zz", "P_xy"][..],
        ),
        TableKind::Quenched => (
            "quenched state, shear-induced collisions (section 4)".to_string(),
            &[
                "St", "phi", "T", "mu_ratio", "N1", "N2", "P_xx", "P_yy", "P_zz", "P_xy", "tau_c",
            ][..],
        ),
        TableKind::Roots => (
            "positive roots of the quartic (5.5) as T = xi^2 (section 5)".to_string(),
            &["St", "phi", "roots", "T_quenched", "T_unstable", "T_ignited"][..],
        ),
        TableKind::Critical => (
            "critical points g = g' = 0 of the quartic (5.13); St_c1: ignited state ends, St_c2: quenched state ends".to_string(),
            &["phi", "St_c1", "T_c1", "St_c2", "T_c2", "St_c2^3*phi"][..],
        ),
        TableKind::Nonlinear => (
            format!(
                "ignited state, nonlinear drag (section 6), rho_p/rho_f = {density_ratio}, Re_p = 9 St (rho_f/rho_p) |C|"
            ),
            &["St", "phi", "T", "lambda", "mu_ratio", "N1", "N2", "T_unstable"][..],
        ),
        TableKind::Growth => (
            format!(
                "growth rate of a hot minority in the quenched state, the Boltzmann equation linearized about a cold bath ({} populations of {} followed for {} shear times each)",
                super::growth::POPULATIONS,
                super::growth::POPULATION,
                super::growth::DURATION
            ),
            &["St", "phi", "lambda", "lambda_stderr", "mean_speed"][..],
        ),
    };
    let mut rows = Vec::new();
    for &st in &sts {
        for &phi in &phis {
            rows.push(row(kind, st, phi, density_ratio, coeffs)?);
        }
    }
    let set = if kind == TableKind::Growth {
        "lambda in units of the shear rate, mean_speed in units of gamma / (n pi sigma^2)"
    } else {
        set
    };
    Ok(Table {
        title: format!("{title}; {set}; paper units"),
        header: header.iter().map(|h| h.to_string()).collect(),
        rows,
    })
}

/// One row of `kind` at `(st, phi)`.
fn row(
    kind: TableKind,
    st: f64,
    phi: f64,
    density_ratio: f64,
    coeffs: Coefficients,
) -> Result<Vec<f64>, TheoryError> {
    let nan = f64::NAN;
    Ok(match kind {
        TableKind::Ignited => match ignited::state(st, phi, coeffs) {
            Ok(s) => {
                let p = s.stress;
                vec![st, phi, s.theta, s.t, s.n1, s.n2, p.xx, p.yy, p.zz, p.xy]
            }
            Err(TheoryError::NotIgnited { .. }) => {
                let mut r = vec![st, phi];
                r.resize(10, nan);
                r
            }
            Err(e) => return Err(e),
        },
        TableKind::Quenched => {
            let s = quenched::state(st, phi, coeffs)?;
            let p = s.stress;
            vec![
                st,
                phi,
                s.t,
                s.viscosity_ratio,
                s.n1,
                s.n2,
                p.xx,
                p.yy,
                p.zz,
                p.xy,
                s.collision_time,
            ]
        }
        TableKind::Roots => {
            let b = composite::branches(st, phi, coeffs)?;
            let t = |x: Option<f64>| x.map_or(nan, |x| x * x);
            let n = [b.quenched, b.unstable, b.ignited]
                .iter()
                .filter(|x| x.is_some())
                .count();
            vec![
                st,
                phi,
                n as f64,
                t(b.quenched),
                t(b.unstable),
                t(b.ignited),
            ]
        }
        TableKind::Critical => match composite::critical_points(phi, coeffs)? {
            Some(c) => vec![
                phi,
                c.lower.st,
                c.lower.xi * c.lower.xi,
                c.upper.st,
                c.upper.xi * c.upper.xi,
                c.upper.st.powi(3) * phi,
            ],
            None => vec![phi, nan, nan, nan, nan, nan],
        },
        TableKind::Nonlinear => {
            let states = nonlinear::states(st, phi, density_ratio, coeffs)?;
            let mut r = vec![st, phi];
            match states.split_last() {
                Some((ign, rest)) => {
                    let p = ign.stress;
                    r.extend([ign.t, ign.lambda, p.viscosity_ratio(phi), p.n1(), p.n2()]);
                    r.push(rest.last().map_or(nan, |u| u.t));
                }
                None => r.resize(8, nan),
            }
            r
        }
        TableKind::Growth => {
            let g = super::growth::rate(st, phi);
            vec![st, phi, g.rate, g.stderr, g.mean_speed]
        }
    })
}
