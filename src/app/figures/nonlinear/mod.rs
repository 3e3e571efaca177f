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

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use plotters::chart::SeriesLabelPosition;

use super::{FigureError, PRINTED, SERIES, THEORY, Table, first_finite, pm, write_table};
use crate::app::run::{Measurement, summarize_any};
use crate::app::sweep::exec::replica_runs;
use crate::io::plot::{self, Curve, Marks, Panel};
use crate::measure::marginal::Marginals;
use crate::measure::report::Moments;
use crate::scenario::Scenario;
use crate::theory::{Coefficients, nonlinear, quenched};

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
    /// `<C_x^2>`.
    p_xx: f64,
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
        p_xx: s["stress_kinetic"][0][0].as_f64().unwrap_or(f64::NAN),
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
    let shown = fig11_points(&points);
    files.extend(fig11(&points, &shown, st, out)?);
    files.extend(fig12_13(&points, &theory, st, (lo, hi), out)?);
    files.push(table(&points, &shown, st, ratio, &out.join("fig10-13.md"))?);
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

/// The ramp-down points figure 11 shows: the smallest phi at which every replica stayed ignited,
/// and the one nearest 1e-3 (where the paper finds `f_x` Maxwellian).
fn fig11_points(points: &[Point]) -> Vec<usize> {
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
fn peaks(r: &Reduced) -> Option<(f64, f64)> {
    let m = r.marginals.as_ref()?;
    let values = m.values.max(1) as f64;
    let peak = m.axes[0].linear.iter().copied().max()? as f64 / (values * m.width);
    Some((peak, 1.0 / (2.0 * std::f64::consts::PI * r.p_xx).sqrt()))
}

fn fig11(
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
        let Some(m) = r.marginals.as_ref() else {
            continue;
        };
        let values = m.values.max(1) as f64;
        let spread = 4.0 * r.p_xx.sqrt();
        let measured: Vec<(f64, f64)> = m.axes[0]
            .linear
            .iter()
            .enumerate()
            .map(|(k, &n)| {
                (
                    (k as f64 - m.half as f64) * m.width,
                    n as f64 / (values * m.width),
                )
            })
            .filter(|(c, _)| c.abs() <= spread)
            .collect();
        let v = r.p_xx;
        let maxwell: Vec<(f64, f64)> = (0..=400)
            .map(|k| {
                let c = -spread + 2.0 * spread * k as f64 / 400.0;
                (
                    c,
                    (-c * c / (2.0 * v)).exp() / (2.0 * std::f64::consts::PI * v).sqrt(),
                )
            })
            .collect();
        let top = measured.iter().map(|p| p.1).fold(0.0, f64::max);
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
                 v: fn(&Reduced) -> (f64, f64)|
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
            legend: SeriesLabelPosition::UpperRight,
        }
    };
    let mut files = plot::render(
        &[panel(
            format!("Nonlinear drag: particle viscosity, St = {st}"),
            "mu_p / mu_p*",
            theory.ignited_curves("", |s, phi| s.stress.viscosity_ratio(phi)),
            |r| r.viscosity_ratio,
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
            ),
            panel(
                format!("Nonlinear drag: second normal stress difference, St = {st}"),
                "N2",
                theory.ignited_curves("", |s, _| s.stress.n2()),
                |r| r.n2,
            ),
        ],
        &out.join("fig13"),
    )?);
    Ok(files)
}

/// Where the replicas of a ramp left the state they started in: the phi at which the first of
/// them and the phi by which all of them had ended in the other state, with the point before
/// each.
fn jump(points: &[Point], path: Route, hot_before: bool) -> Option<[(f64, f64); 2]> {
    let mut chain: Vec<&Point> = points.iter().filter(|p| p.path == path).collect();
    chain.sort_by_key(|p| p.step);
    let changed = |p: &Point| {
        if hot_before {
            p.replicas - p.ended_ignited
        } else {
            p.ended_ignited
        }
    };
    let first = chain.windows(2).find(|w| changed(w[1]) > 0)?;
    let all = chain
        .windows(2)
        .find(|w| changed(w[1]) == w[1].replicas)
        .map_or((f64::NAN, f64::NAN), |w| (w[0].phi, w[1].phi));
    Some([(first[0].phi, first[1].phi), all])
}

fn table(
    points: &[Point],
    shown: &[usize],
    st: f64,
    ratio: f64,
    path: &Path,
) -> Result<PathBuf, FigureError> {
    let mut s = format!(
        "Nonlinear drag, St = {st}, rho_p/rho_f = {ratio}. Replicas are judged ignited or quenched one by one; those in each state are reduced together.\n\n"
    );
    for (path, what, to) in [
        (Route::Up, "Ramp up from rest", "ignited"),
        (Route::Down, "Ramp down from a large variance", "quenched"),
    ] {
        if let Some([(a, b), (c, d)]) = jump(points, path, path == Route::Down) {
            let _ = writeln!(
                s,
                "- {what}: the first replica had {to} between phi = {a} and {b}, all of them between {c} and {d}."
            );
        }
    }
    let hottest = points
        .iter()
        .filter(|p| p.path == Route::Down)
        .filter_map(|p| p.ignited.as_ref().map(|r| (p.phi, r.temperature)))
        .max_by(|a, b| a.1.0.total_cmp(&b.1.0));
    if let Some((phi, t)) = hottest {
        let _ = writeln!(
            s,
            "- Hottest ignited point of the ramp down: T = {} at phi = {phi}.",
            pm(t)
        );
    }
    for &i in shown {
        if let Some((peak, maxwell)) = points[i].ignited.as_ref().and_then(peaks) {
            let _ = writeln!(
                s,
                "- Figure 11, phi = {}: the peak of f_x is {:.2} times that of the Maxwellian of the same variance ({peak:.4e} against {maxwell:.4e}).",
                points[i].phi,
                peak / maxwell
            );
        }
    }
    s.push_str("\n| phi | path | ignited / jumped / replicas | T ignited | T quenched | mu_p/mu_p* | N1 | N2 | gamma tau_c | theory T (re-derived; printed) | theory mu_p/mu_p*, N1, N2 (re-derived) |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for p in points {
        let hot = p.ignited.as_ref();
        let cold = p.quenched.as_ref();
        let th = |c| {
            nonlinear::states(st, p.phi, ratio, c)
                .ok()
                .and_then(|v| v.last().copied())
        };
        let (re, pr) = (th(Coefficients::Rederived), th(Coefficients::Published));
        let t_of = |s: Option<nonlinear::NonlinearState>| {
            s.map_or("–".to_owned(), |s| format!("{:.4e}", s.t))
        };
        let rheology = re.map_or("–".to_owned(), |s| {
            format!(
                "{:.4}, {:.4}, {:.4}",
                s.stress.viscosity_ratio(p.phi),
                s.stress.n1(),
                s.stress.n2()
            )
        });
        let f = |r: Option<&Reduced>, v: fn(&Reduced) -> (f64, f64)| {
            r.map_or("–".to_owned(), |r| pm(v(r)))
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} / {} / {} | {} | {} | {} | {} | {} | {} | {}; {} | {rheology} |",
            p.phi,
            p.path.short(),
            hot.map_or(0, |r| r.runs),
            p.jumped,
            p.replicas,
            f(hot, |r| r.temperature),
            f(cold, |r| r.temperature),
            f(hot, |r| r.viscosity_ratio),
            f(hot, |r| r.n1),
            f(hot, |r| r.n2),
            hot.map_or("–".to_owned(), |r| format!(
                "{:.3}",
                1.0 / r.collision_rate
            )),
            t_of(re),
            t_of(pr),
        );
    }
    write_table(path, &s)
}
