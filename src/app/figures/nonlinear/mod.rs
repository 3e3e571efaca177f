//! Figures 10–13: nonlinear drag (the paper's section 6; docs/physics.md §7, §8). From a `Ramp`
//! sweep in phi at one Stokes number and density ratio, whose chains are ramps (more than one
//! point; up or down in phi) and independent starts (one point; from rest or not):
//! - figure 10, T against phi, beside every positive root of the moment theory (6.5), re-derived
//!   (`kappa = 17/15`) and as printed (`34/15`), and the quenched state (4.11);
//! - figure 11, `f_x` on linear axes against the Maxwellian of the same variance, on the ramp
//!   down at the smallest phi where every replica stayed ignited and at the point nearest 1e-3;
//! - figures 12 and 13, `mu_p/mu_p*`, `N1` and `N2` of the ignited runs against phi, with the
//!   theory's ignited root.
//!
//! Near a jump the replicas of one point may end in different states, and an average over both
//! would be neither. So each replica is judged on its own: ignited or quenched if every bin of
//! its measurement is above or below [`crate::theory::threshold`], and otherwise *jumped* (it
//! changed state while being measured, so it measured no steady state and is counted but not
//! drawn). The ignited and the quenched replicas of a point are each reduced together, as
//! independent series of one error analysis. The table `fig10-13.md` gives, point by point, how
//! many replicas were in each state, and where along each ramp they jumped.

use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;

use super::{FigureError, PRINTED, SERIES, THEORY, Table, first_finite, kinetic_moments};
use crate::app::run::{Measurement, summarize_any};
use crate::app::sweep::exec::replica_runs;
use crate::io::plot::{self, Curve, Marks, Panel};
use crate::measure::marginal::Marginals;
use crate::measure::report::Moments;
use crate::scenario::Scenario;
use crate::theory::hermite::Grad;
use crate::theory::{Coefficients, nonlinear, quenched};

mod distribution;
mod table;

/// How a point was reached.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Route {
    Up,
    Down,
    FromRest,
    FromVariance,
}

impl Route {
    const ALL: [Route; 4] = [Route::Up, Route::Down, Route::FromRest, Route::FromVariance];

    fn label(self) -> &'static str {
        match self {
            Route::Up => "DSMC, phi ramped up from rest",
            Route::Down => "DSMC, phi ramped down from a large variance",
            Route::FromRest => "DSMC, independent start from rest",
            Route::FromVariance => "DSMC, independent start from a large variance",
        }
    }

    fn short(self) -> &'static str {
        match self {
            Route::Up => "ramp up",
            Route::Down => "ramp down",
            Route::FromRest => "from rest",
            Route::FromVariance => "from a large variance",
        }
    }
}

/// The replicas of one point in one state, reduced together.
struct Reduced {
    runs: usize,
    temperature: (f64, f64),
    viscosity_ratio: (f64, f64),
    n1: (f64, f64),
    n2: (f64, f64),
    /// Collisions per particle and unit time.
    collision_rate: f64,
    /// The distribution the moment theory assumes at these second moments, whose Maxwellian of
    /// the same variance figure 11 draws (`None` without a kinetic stress).
    grad: Option<Grad>,
    marginals: Option<Marginals>,
}

/// One point of the sweep.
struct Point {
    phi: f64,
    path: Route,
    /// Its position in its chain.
    step: usize,
    ignited: Option<Reduced>,
    quenched: Option<Reduced>,
    /// Replicas that changed state during the measurement.
    jumped: usize,
    /// Replicas whose last bin was ignited.
    ended_ignited: usize,
    replicas: usize,
}

/// What one replica measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fate {
    Ignited,
    Quenched,
    /// Changed state during the measurement; `ignited` says how it ended.
    Jumped {
        ignited: bool,
    },
}

fn fate(sc: &Scenario, m: &Measurement, level: f64) -> Fate {
    let flow = crate::app::run::flow(sc);
    let hot: Vec<bool> = m
        .bins
        .iter()
        .filter(|b| !b.warmup)
        .map(|b| Moments::of(&[&b.bin], sc.particles, &flow).temperature() > level)
        .collect();
    match (hot.iter().all(|&h| h), hot.iter().any(|&h| h)) {
        (true, _) => Fate::Ignited,
        (false, false) => Fate::Quenched,
        (false, true) => Fate::Jumped {
            ignited: hot.last() == Some(&true),
        },
    }
}

fn reduce(sc: &Scenario, runs: &[Measurement]) -> Option<Reduced> {
    if runs.is_empty() {
        return None;
    }
    let s = summarize_any(sc, runs).summary;
    let pair = |name: &str| {
        (
            s[name].as_f64().unwrap_or(f64::NAN),
            s[format!("{name}_stderr")].as_f64().unwrap_or(f64::NAN),
        )
    };
    let mut marginals: Option<Marginals> = None;
    for m in runs.iter().filter_map(|r| r.marginals.as_ref()) {
        match &mut marginals {
            None => marginals = Some(m.clone()),
            Some(all) => all.merge(m).ok()?,
        }
    }
    Some(Reduced {
        runs: runs.len(),
        temperature: pair("temperature"),
        viscosity_ratio: pair("viscosity_ratio"),
        n1: pair("n1"),
        n2: pair("n2"),
        collision_rate: s["collision_rate"].as_f64().unwrap_or(f64::NAN),
        grad: kinetic_moments(&s).map(Grad::from_moments),
        marginals,
    })
}

fn read(sweep_dir: &Path) -> Result<(Vec<Point>, f64, f64), FigureError> {
    let t = Table::read(sweep_dir)?;
    let phi = t.numbers("volume_fraction")?;
    let chain = t.numbers("chain")?;
    let labels = t.text("label")?;
    let start = t.text("initial_temperature")?;
    let st = first_finite(&t.numbers("stokes")?);
    let mut ratio = f64::NAN;
    let mut points = Vec::new();
    for i in 0..t.len() {
        let members: Vec<usize> = (0..t.len()).filter(|&j| chain[j] == chain[i]).collect();
        let first = members[0];
        let last = members[members.len() - 1];
        let path = if members.len() > 1 {
            if phi[last] > phi[first] {
                Route::Up
            } else {
                Route::Down
            }
        } else if start[i].trim().parse::<f64>().is_ok_and(|t0| t0 == 0.0) {
            Route::FromRest
        } else {
            Route::FromVariance
        };
        let runs = replica_runs(&sweep_dir.join("points").join(&labels[i]));
        let Some((sc, _)) = runs.first() else {
            return Err(FigureError::Malformed {
                path: sweep_dir
                    .join("points")
                    .join(&labels[i])
                    .display()
                    .to_string(),
                problem: "no replica records (replica-0.json); rerun the sweep to write them"
                    .to_owned(),
            });
        };
        let Some(r) = sc.nonlinear_drag else {
            return Err(FigureError::Malformed {
                path: sweep_dir.display().to_string(),
                problem: "figures 10-13 need points with nonlinear_drag: Some(rho_p/rho_f)"
                    .to_owned(),
            });
        };
        ratio = r;
        let level = sc.ignition_threshold().unwrap_or(f64::INFINITY);
        let fates: Vec<Fate> = runs.iter().map(|(sc, m)| fate(sc, m, level)).collect();
        let with = |f: Fate| -> Vec<Measurement> {
            runs.iter()
                .zip(&fates)
                .filter(|(_, g)| **g == f)
                .map(|((_, m), _)| m.clone())
                .collect()
        };
        points.push(Point {
            phi: phi[i],
            path,
            step: members.iter().position(|&j| j == i).unwrap_or(0),
            replicas: runs.len(),
            ignited: reduce(sc, &with(Fate::Ignited)),
            quenched: reduce(sc, &with(Fate::Quenched)),
            jumped: fates
                .iter()
                .filter(|f| matches!(f, Fate::Jumped { .. }))
                .count(),
            ended_ignited: fates
                .iter()
                .filter(|f| matches!(f, Fate::Ignited | Fate::Jumped { ignited: true }))
                .count(),
        });
    }
    Ok((points, st, ratio))
}

/// Draw figures 10–13 from the sweep in `sweep_dir` into `out`.
pub fn draw(sweep_dir: &Path, out: &Path) -> Result<Vec<PathBuf>, FigureError> {
    let (points, st, ratio) = read(sweep_dir)?;
    let phis: Vec<f64> = points.iter().map(|p| p.phi).collect();
    let lo = phis.iter().copied().fold(f64::INFINITY, f64::min) / 1.3;
    let hi = phis.iter().copied().fold(0.0, f64::max) * 1.3;
    if !lo.is_finite() {
        return Err(FigureError::Malformed {
            path: sweep_dir.display().to_string(),
            problem: "no finished point to draw".to_owned(),
        });
    }
    let theory = Theory::sample(st, ratio, lo, hi);
    let mut files = Vec::new();
    files.extend(fig10(&points, &theory, st, ratio, (lo, hi), out)?);
    let shown = distribution::fig11_points(&points);
    files.extend(distribution::fig11(&points, &shown, st, out)?);
    files.extend(fig12_13(&points, &theory, st, (lo, hi), out)?);
    files.push(table::table(
        &points,
        &shown,
        st,
        ratio,
        &out.join("fig10-13.md"),
    )?);
    Ok(files)
}

/// The theory (6.5) sampled over phi: every positive root, for each coefficient set.
struct Theory {
    /// `(coefficients, phi, roots ascending)`.
    roots: Vec<(Coefficients, f64, Vec<nonlinear::NonlinearState>)>,
}

impl Theory {
    fn sample(st: f64, ratio: f64, lo: f64, hi: f64) -> Self {
        let mut roots = Vec::new();
        for coeffs in [Coefficients::Rederived, Coefficients::Published] {
            for k in 0..=400 {
                let phi = lo * (hi / lo).powf(k as f64 / 400.0);
                if let Ok(states) = nonlinear::states(st, phi, ratio, coeffs) {
                    roots.push((coeffs, phi, states));
                }
            }
        }
        Theory { roots }
    }

    /// The ignited (hottest) root's `f` against phi, or with `unstable` the cooler of two.
    fn line(
        &self,
        coeffs: Coefficients,
        unstable: bool,
        f: impl Fn(&nonlinear::NonlinearState, f64) -> f64,
    ) -> Vec<(f64, f64)> {
        self.roots
            .iter()
            .filter(|(c, _, s)| *c == coeffs && (!unstable || s.len() > 1))
            .filter_map(|(_, phi, s)| {
                let pick = if unstable { s.first() } else { s.last() };
                pick.map(|state| (*phi, f(state, *phi)))
            })
            .collect()
    }

    /// The ignited root's curves of `f`, re-derived and as printed.
    fn ignited_curves(
        &self,
        what: &str,
        f: impl Fn(&nonlinear::NonlinearState, f64) -> f64 + Copy,
    ) -> Vec<Curve> {
        [
            (Coefficients::Rederived, "re-derived 17/15", THEORY, false),
            (Coefficients::Published, "as printed 34/15", PRINTED, true),
        ]
        .into_iter()
        .map(|(coeffs, name, color, dashed)| Curve {
            label: format!("moment theory (6.5), {name}{what}"),
            points: self.line(coeffs, false, f),
            color,
            dashed,
        })
        .collect()
    }
}

fn marks_of(
    points: &[Point],
    path: Route,
    color: plotters::style::RGBColor,
    filled: bool,
    v: impl Fn(&Reduced) -> (f64, f64),
    ignited_only: bool,
) -> Marks {
    Marks {
        label: path.label().to_owned(),
        points: points
            .iter()
            .filter(|p| p.path == path)
            .flat_map(|p| {
                let states = if ignited_only {
                    [p.ignited.as_ref(), None]
                } else {
                    [p.ignited.as_ref(), p.quenched.as_ref()]
                };
                states.into_iter().flatten().map(|r| {
                    let (m, e) = v(r);
                    (p.phi, m, if e.is_finite() { e } else { 0.0 })
                })
            })
            .filter(|m| m.1.is_finite())
            .collect(),
        color,
        filled,
    }
}

fn fig10(
    points: &[Point],
    theory: &Theory,
    st: f64,
    ratio: f64,
    (lo, hi): (f64, f64),
    out: &Path,
) -> Result<Vec<PathBuf>, FigureError> {
    let temperature = |s: &nonlinear::NonlinearState, _: f64| s.t;
    let mut curves = theory.ignited_curves(", ignited", temperature);
    for (coeffs, name, color) in [
        (Coefficients::Rederived, "re-derived", THEORY),
        (Coefficients::Published, "as printed", PRINTED),
    ] {
        curves.push(Curve {
            label: format!("moment theory (6.5), {name}, unstable root"),
            points: theory.line(coeffs, true, temperature),
            color,
            dashed: true,
        });
    }
    curves.push(Curve {
        label: "quenched state (4.11), re-derived".to_owned(),
        points: (0..=100)
            .map(|k| {
                let phi = lo * (hi / lo).powf(k as f64 / 100.0);
                (
                    phi,
                    quenched::stress(st, phi, Coefficients::Rederived).temperature(),
                )
            })
            .collect(),
        color: SERIES[4],
        dashed: true,
    });
    let marks: Vec<Marks> = Route::ALL
        .iter()
        .zip(SERIES)
        .enumerate()
        .map(|(k, (&path, color))| marks_of(points, path, color, k < 2, |r| r.temperature, false))
        .filter(|m| !m.points.is_empty())
        .collect();
    let panel = Panel {
        title: format!("Nonlinear drag: steady temperature, St = {st}, rho_p/rho_f = {ratio}"),
        x_label: "volume fraction phi".into(),
        y_label: "granular temperature T / (gamma a)^2".into(),
        x: (lo, hi),
        // Room above the ignited states for the legend.
        y: (1e-3, 1e9),
        log_x: true,
        log_y: true,
        curves,
        marks,
        legend: SeriesLabelPosition::UpperRight,
    };
    Ok(plot::render(&[panel], &out.join("fig10"))?)
}

fn fig12_13(
    points: &[Point],
    theory: &Theory,
    st: f64,
    (lo, hi): (f64, f64),
    out: &Path,
) -> Result<Vec<PathBuf>, FigureError> {
    let panel = |title: String,
                 y_label: &str,
                 curves: Vec<Curve>,
                 v: fn(&Reduced) -> (f64, f64),
                 legend: SeriesLabelPosition|
     -> Panel {
        let marks: Vec<Marks> = Route::ALL
            .iter()
            .zip(SERIES)
            .enumerate()
            .map(|(k, (&path, color))| marks_of(points, path, color, k < 2, v, true))
            .filter(|m| !m.points.is_empty())
            .collect();
        let ys = curves
            .iter()
            .flat_map(|c| c.points.iter().map(|p| p.1))
            .chain(marks.iter().flat_map(|m| m.points.iter().map(|p| p.1)))
            .filter(|y| y.is_finite());
        let (y0, y1) = ys.fold((0.0f64, 0.0f64), |(a, b), y| (a.min(y), b.max(y)));
        let pad = 0.08 * (y1 - y0).max(1e-12);
        Panel {
            title,
            x_label: "volume fraction phi".into(),
            y_label: y_label.into(),
            x: (lo, hi),
            y: (y0 - pad, y1 + pad),
            log_x: true,
            log_y: false,
            curves,
            marks,
            legend,
        }
    };
    let mut files = plot::render(
        &[panel(
            format!("Nonlinear drag: particle viscosity, St = {st}"),
            "mu_p / mu_p*",
            theory.ignited_curves("", |s, phi| s.stress.viscosity_ratio(phi)),
            |r| r.viscosity_ratio,
            // mu_p/mu_p* rises with phi: the upper left is empty.
            SeriesLabelPosition::UpperLeft,
        )],
        &out.join("fig12"),
    )?;
    files.extend(plot::render(
        &[
            panel(
                format!("Nonlinear drag: first normal stress difference, St = {st}"),
                "N1",
                theory.ignited_curves("", |s, _| s.stress.n1()),
                |r| r.n1,
                SeriesLabelPosition::UpperRight,
            ),
            panel(
                format!("Nonlinear drag: second normal stress difference, St = {st}"),
                "N2",
                theory.ignited_curves("", |s, _| s.stress.n2()),
                |r| r.n2,
                SeriesLabelPosition::UpperRight,
            ),
        ],
        &out.join("fig13"),
    )?);
    Ok(files)
}
