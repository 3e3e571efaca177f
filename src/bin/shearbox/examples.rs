//! The shipped scenario, sweep and protocol files, built into the binary so that `shearbox
//! example NAME` can print them where there is no `scenarios/` folder (after `cargo install`).

/// Every shipped file: its name (its path under `scenarios/` without `.ron`) and its text.
pub const EXAMPLES: [(&str, &str); 20] = [
    (
        "quickstart",
        include_str!("../../../scenarios/quickstart.ron"),
    ),
    (
        "equilibrium",
        include_str!("../../../scenarios/equilibrium.ron"),
    ),
    (
        "critical-limit",
        include_str!("../../../scenarios/critical-limit.ron"),
    ),
    (
        "dsmc-ignited",
        include_str!("../../../scenarios/dsmc-ignited.ron"),
    ),
    (
        "dsmc-quenched",
        include_str!("../../../scenarios/dsmc-quenched.ron"),
    ),
    ("fig1-2", include_str!("../../../scenarios/fig1-2.ron")),
    ("fig3", include_str!("../../../scenarios/fig3.ron")),
    ("fig4", include_str!("../../../scenarios/fig4.ron")),
    ("fig5-6", include_str!("../../../scenarios/fig5-6.ron")),
    ("fig7", include_str!("../../../scenarios/fig7.ron")),
    ("fig8", include_str!("../../../scenarios/fig8.ron")),
    ("fig9", include_str!("../../../scenarios/fig9.ron")),
    ("fig10", include_str!("../../../scenarios/fig10.ron")),
    ("fig14", include_str!("../../../scenarios/fig14.ron")),
    (
        "validate/dsmc-vs-md",
        include_str!("../../../scenarios/validate/dsmc-vs-md.ron"),
    ),
    (
        "validate/dsmc-step",
        include_str!("../../../scenarios/validate/dsmc-step.ron"),
    ),
    (
        "validate/dsmc-particles",
        include_str!("../../../scenarios/validate/dsmc-particles.ron"),
    ),
    (
        "validate/errors-md",
        include_str!("../../../scenarios/validate/errors-md.ron"),
    ),
    (
        "validate/errors-dsmc-st10",
        include_str!("../../../scenarios/validate/errors-dsmc-st10.ron"),
    ),
    (
        "validate/errors-dsmc-st50",
        include_str!("../../../scenarios/validate/errors-dsmc-st50.ron"),
    ),
];

/// The text of the example called `name`.
pub fn find(name: &str) -> Option<&'static str> {
    let name = name.strip_suffix(".ron").unwrap_or(name);
    EXAMPLES
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, text)| *text)
}

/// The first line of each example's leading comment, or its kind, one example per line.
pub fn list() -> String {
    let width = EXAMPLES.iter().map(|(n, _)| n.len()).max().unwrap_or(0);
    EXAMPLES
        .iter()
        .map(|(name, text)| {
            let about = text
                .lines()
                .next()
                .and_then(|l| l.strip_prefix("//"))
                .map_or("", str::trim);
            format!("{name:width$}  {about}\n")
        })
        .collect()
}
