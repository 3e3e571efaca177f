//! The table of figures 10–13 (`fig10-13.md`): where each ramp jumped, the hottest point, the
//! peaks of figure 11, and every point with its replicas' states beside the theory.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use super::distribution::peaks;
use super::{Point, Reduced, Route};
use crate::app::figures::{FigureError, pm, write_table};
use crate::theory::{Coefficients, nonlinear};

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

pub(super) fn table(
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
