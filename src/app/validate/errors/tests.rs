use super::*;

#[test]
fn shipped_calibration_sweeps_are_valid() {
    for (name, text) in SWEEPS {
        let s = Sweep::from_ron_str(text, name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(s.points.len() >= 32, "{name}");
    }
}

fn synthetic_checks(tau: [f64; 4], shrink: f64, rng: &mut Xoshiro256PlusPlus) -> Vec<Check> {
    (0..3)
        .flat_map(|p| QUANTITIES.iter().zip(tau).map(move |(&q, t)| (p, q, t)))
        .map(|(p, quantity, tau)| {
            let design = Design {
                runs: 32,
                bins: 200,
                tau,
                window: 0,
            };
            let null = Null::of(&design, 400, rng);
            let mut quoted = design.synthetic(rng);
            // Errors too small by `shrink`: the spread stays, chi2 grows as 1/shrink^2.
            quoted.quoted *= shrink;
            quoted.ratio /= shrink;
            quoted.chi2 /= shrink * shrink;
            Check {
                point: p.to_string(),
                quantity,
                mean: 0.0,
                p_design: null.p_value(quoted.chi2),
                quoted,
                design,
                null,
                contrast: None,
                correlation_time: tau,
                lower_bounds: 0,
            }
        })
        .collect()
}

#[test]
fn an_honest_estimator_rarely_fails_and_a_dishonest_one_always_does() {
    // About the shipped design: 32 runs of 200 bins, the temperature's tau a few bins.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(2);
    let tau = [4.0, 0.6, 0.6, 0.6];
    let honest = synthetic_checks(tau, 1.0, &mut rng);
    let rate = false_alarm_rate(&honest, 200, &mut rng);
    assert!(rate < 0.2, "false-alarm rate {rate}");
    // Errors 30 % too small (what a fixed block count gives at these correlations).
    for trial in 0..5 {
        let dishonest = synthetic_checks(tau, 0.7, &mut rng);
        assert!(!passes(&dishonest), "trial {trial}");
    }
}

#[test]
fn the_null_is_wider_than_chi_square_for_estimated_errors() {
    // At 20 correlation times a run, a perfect estimator's chi2 exceeds the chi-square
    // law's 1 % point far more often than 1 % of the time; the design's null accounts for it.
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(4);
    let design = Design {
        runs: 32,
        bins: 200,
        tau: 10.0,
        window: 0,
    };
    let null = Null::of(&design, 1000, &mut rng);
    let textbook = 52.19; // chi-square(31) at 0.99
    assert!(null.p_value(textbook) > 0.05, "{}", null.p_value(textbook));
    let fresh: Vec<f64> = (0..300)
        .map(|_| null.p_value(design.synthetic(&mut rng).chi2))
        .collect();
    let below = fresh.iter().filter(|&&p| p < 0.05).count() as f64 / 300.0;
    assert!(
        (below - 0.05).abs() < 0.04,
        "p < 0.05 in {below} of fresh calibrations"
    );
}
