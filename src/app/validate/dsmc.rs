//! `shearbox validate dsmc`: MD against DSMC in the ignited state, and DSMC's convergence in the
//! time step and in the number of particles (docs/physics.md §6).
//!
//! Owns the three validation sweeps (shipped in `scenarios/validate/` and compiled in, so the
//! command runs the same thing from any folder) and the tables they reduce to. Each sweep runs
//! through [`crate::app::sweep`], so an interrupted validation resumes where it stopped.

use std::fmt::Write as _;
use std::path::Path;

use serde_json::Value;

use crate::app::figures::pm;
use crate::app::run::RunError;
use crate::app::sweep::{self, Sweep, SweepControl};
use crate::io::output::write_atomic;

use super::{Validation, sig};

/// The validation sweeps: name and file text.
pub const SWEEPS: [(&str, &str); 3] = [
    (
        "dsmc-vs-md",
        include_str!("../../../scenarios/validate/dsmc-vs-md.ron"),
    ),
    (
        "dsmc-step",
        include_str!("../../../scenarios/validate/dsmc-step.ron"),
    ),
    (
        "dsmc-particles",
        include_str!("../../../scenarios/validate/dsmc-particles.ron"),
    ),
];

/// Agreement criterion of the MD–DSMC comparison: within this many combined standard errors …
pub const AGREE_SIGMAS: f64 = 3.0;
/// … or within this relative difference, whichever is larger.
pub const AGREE_RELATIVE: f64 = 0.02;

/// Run the DSMC validation into `out` (one sub-folder per sweep) and write `dsmc.md` there.
pub fn dsmc(out: &Path, control: &SweepControl) -> Result<Validation, RunError> {
    let mut reports = Vec::new();
    for (name, text) in SWEEPS {
        let spec = Sweep::from_ron_str(text, &format!("scenarios/validate/{name}.ron"))
            .expect("the shipped validation sweeps are valid (a test reads them)");
        let report = sweep::run(&spec, &out.join(name), control)?;
        reports.push((spec, report));
        if control.stop.load(std::sync::atomic::Ordering::Relaxed) {
            break;
        }
    }
    let complete = reports.len() == SWEEPS.len()
        && reports
            .iter()
            .all(|(s, r)| r.finished.len() == s.points.len());
    let summaries: Vec<Vec<Value>> = reports
        .iter()
        .map(|(_, r)| r.finished.iter().map(|(_, s)| s.clone()).collect())
        .collect();
    let (table, agreed) = comparison(summaries.first().map_or(&[][..], |v| v));
    let mut markdown =
        String::from("# DSMC validation\n\nProduced by `shearbox validate dsmc`.\n\n");
    markdown.push_str(&table);
    if let Some(step) = summaries.get(1) {
        markdown.push_str(&convergence(
            "Time step",
            "time_step",
            step,
            "`auto` is the automatic step; the last column is each row's distance from the \
             shortest step's, in combined standard errors (`*`: an error that is only a lower \
             bound).",
        ));
    }
    if let Some(n) = summaries.get(2) {
        markdown.push_str(&convergence(
            "Number of particles",
            "particles",
            n,
            "Each row has about the same particle-time, so similar error bars; the last column is \
             each row's distance from the largest N's, in combined standard errors (`*`: an error \
             that is only a lower bound).",
        ));
    }
    if !complete {
        markdown.push_str("\n**Incomplete**: rerun the same command to finish.\n");
    }
    let path = out.join("dsmc.md");
    write_atomic(&path, markdown.as_bytes()).map_err(|reason| RunError::Output {
        path: path.display().to_string(),
        reason,
    })?;
    Ok(Validation {
        markdown,
        passed: agreed,
        complete,
        files: vec![path],
    })
}

fn num(s: &Value, key: &str) -> f64 {
    s[key].as_f64().unwrap_or(f64::NAN)
}

/// `mean ± error`, marked `*` where the run says its error is only a lower bound.
fn cell(s: &Value, key: &str) -> String {
    let lower = if s["errors"][key]["lower_bound"] == true {
        "*"
    } else {
        ""
    };
    format!(
        "{}{lower}",
        pm((num(s, key), num(s, &format!("{key}_stderr"))))
    )
}

fn label(s: &Value) -> &'static str {
    match (
        s["scenario"]["method"].as_str(),
        s["scenario"]["enskog"].as_bool(),
    ) {
        (Some("MD"), _) => "MD",
        (_, Some(true)) => "DSMC Enskog",
        _ => "DSMC Boltzmann",
    }
}

/// The MD–DSMC table and whether MD and Enskog DSMC agree everywhere.
fn comparison(summaries: &[Value]) -> (String, bool) {
    let mut text = String::from(
        "## MD against DSMC, ignited state, phi = 0.01\n\n\
         Agreement: within 3 combined standard errors or 2%, whichever is larger. An error \
         marked `*` is only a lower bound: the run holds fewer than 20 of its correlation times \
         (docs/errors.md), so the distance in σ beside it is an upper bound.\n\n\
         | St | quantity | MD | DSMC Enskog | DSMC Boltzmann | MD − Enskog (σ) | agree |\n\
         |---|---|---|---|---|---|---|\n",
    );
    let mut agreed = true;
    let mut stokes: Vec<f64> = summaries.iter().map(|s| num(s, "stokes")).collect();
    stokes.dedup();
    for st in stokes {
        let find = |which: &str| {
            summaries
                .iter()
                .find(|s| num(s, "stokes") == st && label(s) == which)
        };
        let (Some(md), Some(en)) = (find("MD"), find("DSMC Enskog")) else {
            continue;
        };
        let bo = find("DSMC Boltzmann");
        for key in ["temperature", "viscosity_ratio", "n1", "n2"] {
            let (a, b) = (num(md, key), num(en, key));
            let err = num(md, &format!("{key}_stderr")).hypot(num(en, &format!("{key}_stderr")));
            let ok = (a - b).abs() < (AGREE_SIGMAS * err).max(AGREE_RELATIVE * a.abs());
            // N2 is reported, not judged: the criterion names T, mu_p/mu_p* and N1.
            let judged = key != "n2";
            agreed &= ok || !judged;
            let _ = writeln!(
                text,
                "| {st} | {key} | {} | {} | {} | {:.2} | {} |",
                cell(md, key),
                cell(en, key),
                bo.map_or("–".into(), |s| cell(s, key)),
                (a - b) / err,
                match (judged, ok) {
                    (false, _) => "(not judged)",
                    (true, true) => "yes",
                    (true, false) => "**no**",
                }
            );
        }
    }
    text.push('\n');
    (text, agreed)
}

/// A convergence table over `field`, one block per state (ignited, quenched).
fn convergence(title: &str, field: &str, summaries: &[Value], note: &str) -> String {
    let mut text = format!("## Convergence: {title}\n\n{note}\n\n");
    for state in ["ignited", "quenched"] {
        let rows: Vec<&Value> = summaries.iter().filter(|s| s["state"] == state).collect();
        if rows.is_empty() {
            continue;
        }
        let keys: &[&str] = if state == "ignited" {
            &["temperature", "viscosity_ratio", "n1"]
        } else {
            &["temperature", "p_xx", "p_xy"]
        };
        let value = |s: &Value, key: &str| -> (f64, f64) {
            match key {
                "p_xx" => (
                    s["stress"][0][0].as_f64().unwrap_or(f64::NAN),
                    s["stress_stderr"][0][0].as_f64().unwrap_or(f64::NAN),
                ),
                "p_xy" => (
                    s["stress"][0][1].as_f64().unwrap_or(f64::NAN),
                    s["stress_stderr"][0][1].as_f64().unwrap_or(f64::NAN),
                ),
                _ => (num(s, key), num(s, &format!("{key}_stderr"))),
            }
        };
        let setting = |s: &Value| -> String {
            let v = &s["scenario"][field];
            if v.is_null() {
                let step = s["dsmc"]["max_step"].as_f64().unwrap_or(f64::NAN);
                format!("auto ({})", sig(step))
            } else {
                v.to_string()
            }
        };
        // The reference: the finest step (smallest given time_step) or the largest N.
        let reference = rows
            .iter()
            .filter(|s| !s["scenario"][field].is_null())
            .min_by(|a, b| {
                let (x, y) = (
                    a["scenario"][field].as_f64().unwrap_or(f64::INFINITY),
                    b["scenario"][field].as_f64().unwrap_or(f64::INFINITY),
                );
                if field == "particles" {
                    y.total_cmp(&x)
                } else {
                    x.total_cmp(&y)
                }
            })
            .copied();
        let _ = writeln!(
            text,
            "{state} (phi = {}):\n\n| {field} | {} | distance (σ) |\n|---|{}---|",
            rows[0]["scenario"]["volume_fraction"],
            keys.join(" | "),
            "---|".repeat(keys.len())
        );
        for s in &rows {
            let cells: Vec<String> = keys
                .iter()
                .map(|k| {
                    let name = k.replace("p_", "stress_");
                    let lower = s["errors"][name.as_str()]["lower_bound"] == true;
                    format!("{}{}", pm(value(s, k)), if lower { "*" } else { "" })
                })
                .collect();
            let distance = reference.map_or(String::from("–"), |r| {
                keys.iter()
                    .map(|k| {
                        let ((a, ea), (b, eb)) = (value(s, k), value(r, k));
                        format!("{:.1}", (a - b) / ea.hypot(eb).max(f64::MIN_POSITIVE))
                    })
                    .collect::<Vec<_>>()
                    .join(", ")
            });
            let _ = writeln!(
                text,
                "| {} | {} | {distance} |",
                setting(s),
                cells.join(" | ")
            );
        }
        text.push('\n');
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_validation_sweeps_are_valid() {
        for (name, text) in SWEEPS {
            let s = Sweep::from_ron_str(text, name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert!(s.points.len() >= 4, "{name}");
        }
    }

    #[test]
    fn four_significant_digits() {
        assert_eq!(sig(0.00123456), "0.001235");
        assert_eq!(sig(1234.4), "1234");
        assert_eq!(sig(0.8716), "0.8716");
    }
}
