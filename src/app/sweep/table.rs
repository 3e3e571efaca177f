//! The sweep's CSV: one row per finished point.
//!
//! Columns: `label`, the varied fields as written, in a ramp the point's `chain`, `replicas`, `seed`, `stokes`,
//! `volume_fraction`, `particles`, `state`, `steady`, `ignited_at` (the times runs ended by their
//! ignition were ended, `;`-separated), then every scalar of `summary.json` with its
//! standard error (`COLUMNS`), the total and the kinetic stress components with theirs, the
//! temperature's correlation time and the observables whose errors are only lower bounds
//! (`lower_bounds`, `;`-separated, see docs/errors.md), the energy-identity residual, the cost (`collisions`, `wall_seconds`), and the ignited moment theory at the point
//! (`theory_*`, re-derived coefficients, docs/physics.md §8, under the point's drag law; empty
//! where that state does not exist).

use serde_json::Value;

use super::{Mode, Sweep};

/// Summary scalars written with their standard errors, as `name,name_stderr`.
pub const COLUMNS: [&str; 7] = [
    "temperature",
    "viscosity_ratio",
    "n1",
    "n2",
    "compressibility",
    "collision_rate",
    "energy_balance",
];

/// Stress components written, with their indices in the 3x3 `stress` array.
const STRESS: [(&str, usize, usize); 4] = [
    ("p_xx", 0, 0),
    ("p_yy", 1, 1),
    ("p_zz", 2, 2),
    ("p_xy", 0, 1),
];

fn cell(v: &Value) -> String {
    match v {
        Value::Null => String::new(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The columns after the varied fields that describe the point; one the sweep varies is
/// written once, with the varied fields, as given.
const FIXED: [&str; 8] = [
    "replicas",
    "seed",
    "stokes",
    "volume_fraction",
    "particles",
    "state",
    "steady",
    "ignited_at",
];

/// The header: fixed columns around the sweep's varied fields.
fn header(sweep: &Sweep) -> Vec<String> {
    let mut h = vec!["label".to_owned()];
    h.extend(sweep.varied.iter().cloned());
    if sweep.mode == Mode::Ramp {
        h.push("chain".to_owned());
    }
    h.extend(
        FIXED
            .iter()
            .filter(|c| !sweep.varied.iter().any(|v| v == *c))
            .map(|c| c.to_string()),
    );
    for c in COLUMNS {
        h.push(c.to_owned());
        h.push(format!("{c}_stderr"));
    }
    for (c, _, _) in STRESS {
        h.push(c.to_owned());
        h.push(format!("{c}_stderr"));
    }
    for (c, _, _) in STRESS {
        h.push(format!("{c}_kinetic"));
        h.push(format!("{c}_kinetic_stderr"));
    }
    for c in [
        "temperature_correlation_time",
        "lower_bounds",
        "energy_identity_residual",
        "collisions",
        "wall_seconds",
    ] {
        h.push(c.to_owned());
    }
    for c in THEORY {
        h.push(c.to_owned());
    }
    h
}

/// The ignited moment theory at the point (re-derived coefficients), where it exists.
const THEORY: [&str; 4] = [
    "theory_temperature",
    "theory_viscosity_ratio",
    "theory_n1",
    "theory_n2",
];

/// One point's row, in the header's order.
pub fn row(sweep: &Sweep, point: usize, summary: &Value) -> Vec<String> {
    let p = &sweep.points[point];
    let mut r = vec![p.label.clone()];
    for field in &sweep.varied {
        let written = p.changes.iter().find(|(f, _)| f == field);
        r.push(written.map(|(_, v)| v.clone()).unwrap_or_default());
    }
    if sweep.mode == Mode::Ramp {
        r.push(p.chain.to_string());
    }
    let ignited: Vec<String> = summary["ignited_at"]
        .as_array()
        .map(|a| a.iter().map(cell).collect())
        .unwrap_or_default();
    let fixed = [
        sweep.replicas.to_string(),
        p.scenario.seed.to_string(),
        cell(&summary["stokes"]),
        p.scenario.volume_fraction.to_string(),
        p.scenario.particles.to_string(),
        cell(&summary["state"]),
        cell(&summary["steady"]),
        ignited.join(";"),
    ];
    r.extend(
        FIXED
            .iter()
            .zip(fixed)
            .filter(|(c, _)| !sweep.varied.iter().any(|v| v == *c))
            .map(|(_, value)| value),
    );
    for c in COLUMNS {
        r.push(cell(&summary[c]));
        r.push(cell(&summary[format!("{c}_stderr")]));
    }
    for (_, i, j) in STRESS {
        r.push(cell(&summary["stress"][i][j]));
        r.push(cell(&summary["stress_stderr"][i][j]));
    }
    for (_, i, j) in STRESS {
        r.push(cell(&summary["stress_kinetic"][i][j]));
        r.push(cell(&summary["stress_kinetic_stderr"][i][j]));
    }
    r.push(cell(&summary["errors"]["temperature"]["correlation_time"]));
    let lower: Vec<&str> = summary["errors"]
        .as_object()
        .into_iter()
        .flatten()
        .filter(|(_, e)| e["lower_bound"] == true)
        .map(|(name, _)| name.as_str())
        .collect();
    r.push(lower.join(";"));
    for c in ["energy_identity_residual", "collisions", "wall_seconds"] {
        r.push(cell(&summary[c]));
    }
    let sc = &p.scenario;
    let theory = super::theory_state(sc);
    match theory {
        Some(t) => r.extend(
            [t.t * sc.shear_rate.powi(2), t.viscosity_ratio, t.n1, t.n2].map(|v| v.to_string()),
        ),
        None => r.extend(THEORY.map(|_| String::new())),
    }
    r
}

/// The whole CSV for the finished points `(index, summary)`.
pub fn csv(sweep: &Sweep, finished: &[(usize, Value)]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header(sweep))
        .expect("writing to memory cannot fail");
    for (p, s) in finished {
        w.write_record(row(sweep, *p, s))
            .expect("writing to memory cannot fail");
    }
    String::from_utf8(w.into_inner().expect("writing to memory cannot fail"))
        .expect("CSV of UTF-8 fields is UTF-8")
}
