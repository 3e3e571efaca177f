//! Whole-run physics checks against independent references (docs/physics.md §5, §10).

use shearbox::app::run::{self, Control};
use shearbox::md::Simulation;
use shearbox::scenario::Scenario;

fn scenario(text: &str) -> Scenario {
    let s = Scenario::from_ron_str(text, "test").expect("valid scenario");
    s.validate().expect("valid scenario");
    s
}

fn ballistic_box(phi: f64, particles: usize, seed: u64) -> Scenario {
    scenario(&format!(
        "(method: MD, particles: {particles}, volume_fraction: {phi}, shear_rate: 0.0, drag_time: None,
          initial_temperature: 1.0, seed: {seed}, warmup: 0.0, measure: 1.0)"
    ))
}

fn totals(sim: &Simulation) -> (f64, [f64; 3]) {
    let t = sim.now();
    let mut energy = 0.0;
    let mut momentum = [0.0; 3];
    for p in 0..sim.len() {
        let c = sim.state_at(p, t).1;
        energy += 0.5 * c.norm_squared();
        for a in 0..3 {
            momentum[a] += c[a];
        }
    }
    (energy, momentum)
}

/// No drag, no shear: energy and momentum are invariants of elastic hard spheres.
#[test]
fn ballistic_conserves_energy_and_momentum_over_a_million_collisions() {
    let mut sim = run::build(&ballistic_box(0.3, 1000, 5)).unwrap();
    let (e0, p0) = totals(&sim);
    let speed = (2.0 * e0 / 1000.0).sqrt();
    let mut horizon = 1.0;
    while sim.counters().collisions < 1_000_000 {
        sim.run_until(horizon, |_| true);
        horizon += 1.0;
    }
    let (e1, p1) = totals(&sim);
    assert!(
        (e1 - e0).abs() <= 1e-10 * e0,
        "energy drift {}",
        (e1 - e0) / e0
    );
    for a in 0..3 {
        // Momentum starts at zero: compare with the momentum scale of one particle.
        assert!(
            (p1[a] - p0[a]).abs() <= 1e-10 * speed * 1000.0,
            "momentum drift {:?} -> {:?}",
            p0,
            p1
        );
    }
}

/// Kolafa's hard-sphere equation of state, accurate to ~0.01 % below the freezing density.
fn kolafa(phi: f64) -> f64 {
    (1.0 + phi + phi * phi - 2.0 / 3.0 * (phi.powi(3) + phi.powi(4))) / (1.0 - phi).powi(3)
}

fn equilibrium(phi: f64) {
    let sc = scenario(&format!(
        "(method: MD, particles: 2000, volume_fraction: {phi}, shear_rate: 0.0, drag_time: None,
          initial_temperature: 1.0, seed: 7, warmup: 20.0, measure: 200.0)"
    ));
    let out = run::execute(&sc, &Control::default()).unwrap();
    let s = &out.summary;
    let z = s["compressibility"].as_f64().unwrap();
    let z_err = s["compressibility_stderr"].as_f64().unwrap();
    let reference = kolafa(phi);
    assert!(
        (z - reference).abs() <= 0.01 * reference
            && (z - reference).abs() <= 3.0 * z_err.max(1e-4 * reference),
        "phi = {phi}: Z = {z} ± {z_err}, Kolafa {reference}"
    );
    // Collision rate 4 n sigma^2 g(sigma) sqrt(pi T) with the contact value from Z = 1 + 4 phi g.
    let t = s["temperature"].as_f64().unwrap();
    let n = phi / (4.0 / 3.0 * std::f64::consts::PI);
    let g = (reference - 1.0) / (4.0 * phi);
    let rate = 4.0 * n * 4.0 * g * (std::f64::consts::PI * t).sqrt();
    let measured = s["collision_rate"].as_f64().unwrap();
    assert!(
        (measured - rate).abs() <= 0.01 * rate,
        "phi = {phi}: rate {measured} vs {rate}"
    );
}

#[test]
fn equilibrium_equation_of_state_phi_0_1() {
    equilibrium(0.1);
}

#[test]
fn equilibrium_equation_of_state_phi_0_3() {
    equilibrium(0.3);
}

/// Ignited shear flow with drag: the energy identity's steady-state form (drag dissipation equals
/// shear work) holds, and the parry audit finds no overlap.
#[test]
fn sheared_ignited_energy_balance_with_audit() {
    let sc = scenario(
        "(method: MD, particles: 1000, volume_fraction: 0.01, shear_rate: 1.0, drag_time: Some(10.0),
          initial_temperature: 2860.0, seed: 3, warmup: 20.0, measure: 100.0)",
    );
    let control = Control {
        check: true,
        ..Control::default()
    };
    let out = run::execute(&sc, &control).unwrap();
    let s = &out.summary;
    let balance = s["energy_balance"].as_f64().unwrap();
    assert!((balance - 1.0).abs() < 0.02, "energy balance {balance}");
    let residual = s["energy_identity_residual"].as_f64().unwrap();
    assert!(
        residual.abs() < 1e-10,
        "energy identity residual {residual}"
    );
    assert_eq!(s["state"], "ignited");
}

/// Same scenario and seed: the same bits, apart from timings.
#[test]
fn runs_are_deterministic() {
    let sc = scenario(
        "(method: MD, particles: 300, volume_fraction: 0.05, shear_rate: 1.0, drag_time: Some(5.0),
          initial_temperature: 100.0, seed: 11, warmup: 2.0, measure: 10.0)",
    );
    let strip = |mut v: serde_json::Value| {
        for k in [
            "wall_seconds",
            "events_per_second",
            "collisions_per_second",
            "peak_memory_bytes",
            "peak_memory_per_particle",
        ] {
            v.as_object_mut().unwrap().remove(k);
        }
        v
    };
    let a = run::execute(&sc, &Control::default()).unwrap();
    let b = run::execute(&sc, &Control::default()).unwrap();
    assert_eq!(strip(a.summary), strip(b.summary));
    assert_eq!(a.timeseries, b.timeseries);
}

/// MD's sampled velocity distribution of an equilibrium gas is the Maxwellian: `<C_a^2> = T`
/// (the energy is exact) and the flatness `<C_a^4>/<C_a^2>^2` is 3. Over seeds 1-8 the
/// flatness of this run scatters by 0.013 per axis (by 0.026 with 2000 particles, where two runs
/// of 24 missed the bound), so the bound of 0.06 is 4.5 standard deviations.
#[test]
fn md_samples_the_maxwellian_distribution_at_equilibrium() {
    let sc = scenario(
        "(method: MD, particles: 6000, volume_fraction: 0.1, shear_rate: 0.0, drag_time: None,
          initial_temperature: 4.0, seed: 8, warmup: 1.0, measure: 20.0,
          velocity_distribution: true)",
    );
    let m = run::System::build(&sc)
        .unwrap()
        .measure(&sc, &Control::default())
        .unwrap();
    let marginals = m
        .marginals
        .expect("velocity_distribution samples MD velocities");
    assert_eq!(marginals.samples, 200);
    for axis in 0..3 {
        let m2 = marginals.linear_moment(axis, 2);
        let flatness = marginals.linear_moment(axis, 4) / (m2 * m2);
        assert!((m2 / 4.0 - 1.0).abs() < 0.02, "axis {axis}: <C^2> = {m2}");
        assert!(
            (flatness - 3.0).abs() < 0.06,
            "axis {axis}: flatness {flatness}"
        );
    }
    // Without the field MD samples nothing.
    let plain = Scenario {
        velocity_distribution: false,
        ..sc.clone()
    };
    let m = run::System::build(&plain)
        .unwrap()
        .measure(&plain, &Control::default())
        .unwrap();
    assert!(m.marginals.is_none());
}
