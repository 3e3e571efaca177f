//! The user's input: scenario files (RON), `field=value` command-line
//! overrides, and their validation.
//!
//! Everything the user types reaches the simulation through this module, so
//! it is the only place that has to explain mistakes. Every
//! [`ScenarioError`] displays as one line that names the file (with line and
//! column where known) or the override, names the field, and says how to fix
//! it.
//!
//! Units throughout: length = particle radius `a`, time = `1/shear_rate` of
//! the reference shear flow, mass = particle mass.
//!
//! Reading works in two passes. The first pass splits the file into
//! `field: value` pairs, keeping each value's raw RON text and its position,
//! so that unknown or duplicated fields are reported with a suggestion and
//! overrides can replace single values (a generic `ron::Value` cannot hold
//! the enum `MD`). The second pass rebuilds the RON text, one value per line,
//! and deserializes it with serde, which keeps serde's defaults as the single
//! source of truth; a failing line tells which field had the wrong type.

use std::fmt;
use std::path::Path;

use ron::extensions::Extensions;
use ron::value::RawValue;
use serde::de::{Deserializer, MapAccess, Visitor};
use serde::{Deserialize, Serialize};

/// How the suspension is simulated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Method {
    /// Exact event-driven molecular dynamics of every particle.
    MD,
    /// Direct simulation Monte Carlo. Reserved: [`Scenario::validate`]
    /// rejects it until it is implemented.
    DSMC,
}

/// One simulation run as the user describes it.
///
/// A `Scenario` obtained from [`Scenario::load`] has passed
/// [`Scenario::validate`]; one built by hand or read with
/// [`Scenario::from_ron_str`] has not.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Simulation method; only [`Method::MD`] is available.
    pub method: Method,
    /// Number of particles in the periodic box, at least 2.
    pub particles: usize,
    /// Solid volume fraction `phi`, in (0, 0.6).
    pub volume_fraction: f64,
    /// Shear rate `gamma` of the gas, finite and >= 0; 0 means no shear.
    pub shear_rate: f64,
    /// Stokes drag relaxation time `tau_v`, finite and > 0; `None` means no drag.
    pub drag_time: Option<f64>,
    /// Initial granular temperature relative to the gas velocity, finite and
    /// >= 0; 0 starts every particle at the local gas velocity.
    pub initial_temperature: f64,
    /// Seed of the random-number generator.
    pub seed: u64,
    /// Time simulated before measuring starts, finite and >= 0.
    pub warmup: f64,
    /// Time over which averages are taken, finite and > 0.
    pub measure: f64,
    /// Coefficient of restitution `e`, in (0, 1]; 1 is elastic.
    #[serde(default = "default_restitution")]
    pub restitution: f64,
    /// Time between samples, in (0, measure]; `None` means `measure / 200`
    /// (see [`Scenario::effective_sample_interval`]).
    #[serde(default)]
    pub sample_interval: Option<f64>,
    /// Number of blocks for block-averaged error estimates, in 4..=10000.
    #[serde(default = "default_blocks")]
    pub blocks: usize,
    /// Stop after this many events even if `measure` is not reached; `None`
    /// means no limit, and `Some(0)` is rejected.
    #[serde(default)]
    pub max_events: Option<u64>,
}

fn default_restitution() -> f64 {
    1.0
}

fn default_blocks() -> usize {
    20
}

/// Where a piece of user input came from, for error messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// A position in a scenario file: 1-based line and column, columns
    /// counted in characters as ron counts them.
    File {
        path: String,
        line: usize,
        col: usize,
    },
    /// A command-line override as typed, control characters escaped.
    Override(String),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::File { path, line, col } => write!(f, "{path}:{line}:{col}"),
            Location::Override(text) => write!(f, "override `{text}`"),
        }
    }
}

/// Everything that can be wrong with the user's input.
///
/// Contract: `Display` is a single line (control characters in user text are
/// escaped) naming the file or override and the field, and saying how to fix
/// it. String fields hold text as displayed.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The scenario file could not be read.
    #[error("{path}: cannot read scenario file: {reason}; check the path and its permissions")]
    Unreadable {
        path: String,
        reason: std::io::Error,
    },
    /// The text is not valid RON, or not shaped like a scenario; `message` is ron's.
    #[error("{at}: {message}")]
    Syntax { at: Location, message: String },
    /// A field name that `Scenario` does not have, in the file or an override.
    #[error(
        "{at}: unknown field `{found}`{}; fields are: {}",
        did_you_mean(.suggestion),
        field_list()
    )]
    UnknownField {
        at: Location,
        found: String,
        /// The closest field name by edit distance, if any is close.
        suggestion: Option<&'static str>,
    },
    /// The file gives the same field twice.
    #[error("{at}: field `{field}` is given more than once; keep only one")]
    DuplicateField { at: Location, field: &'static str },
    /// A required field is in neither the file nor the overrides.
    #[error(
        "{path}: missing field `{field}`; add a line `{field}: {example},` or pass the override `{field}={example}`"
    )]
    MissingField {
        path: String,
        field: &'static str,
        example: &'static str,
    },
    /// A value that is valid RON but not of the field's type.
    #[error(
        "{at}: field `{field}` has the wrong type ({problem}); it must be {expects}, e.g. `{}`",
        assignment(.at, .field, .example)
    )]
    WrongType {
        /// Where the offending value starts.
        at: Location,
        field: &'static str,
        /// ron's description of the mismatch.
        problem: String,
        expects: &'static str,
        example: &'static str,
    },
    /// ron rejected the scenario at no particular field.
    #[error("{path}: {message}")]
    Rejected { path: String, message: String },
    /// A command-line override without `=`, or with an empty side.
    #[error(
        "override `{text}` is not of the form field=value; write e.g. `particles=500` or `drag_time=Some(5.0)`"
    )]
    MalformedOverride { text: String },
    /// A value of the right type outside its allowed range.
    #[error("{field} = {value} is out of range: it must be {allowed}")]
    OutOfRange {
        field: &'static str,
        value: String,
        allowed: String,
    },
    /// Fewer than two particles: nothing would ever collide.
    #[error("particles = {particles}: need at least 2 particles")]
    TooFewParticles { particles: usize },
    /// A method that is declared but not implemented.
    #[error("method: {method:?} is not available yet; use MD")]
    MethodUnavailable { method: Method },
}

fn did_you_mean(suggestion: &Option<&'static str>) -> String {
    suggestion.map_or_else(String::new, |name| format!(" (did you mean `{name}`?)"))
}

/// `example` assigned to `field` in the syntax of the place the user wrote it.
fn assignment(at: &Location, field: &str, example: &str) -> String {
    match at {
        Location::File { .. } => format!("{field}: {example}"),
        Location::Override(_) => format!("{field}={example}"),
    }
}

fn field_list() -> String {
    let names: Vec<&str> = FIELDS.iter().map(|spec| spec.name).collect();
    names.join(", ")
}

/// What the user may write for a field, for error messages. Must list the
/// fields of `Scenario` in declaration order (a test checks this against
/// serde).
struct FieldSpec {
    name: &'static str,
    expects: &'static str,
    /// A valid RON value for the field.
    example: &'static str,
}

const FIELDS: [FieldSpec; 13] = [
    FieldSpec {
        name: "method",
        expects: "the method MD",
        example: "MD",
    },
    FieldSpec {
        name: "particles",
        expects: "a whole number >= 2",
        example: "1000",
    },
    FieldSpec {
        name: "volume_fraction",
        expects: "a number in (0, 0.6)",
        example: "0.01",
    },
    FieldSpec {
        name: "shear_rate",
        expects: "a number >= 0",
        example: "1.0",
    },
    FieldSpec {
        name: "drag_time",
        expects: "a number > 0, Some(number) or None",
        example: "Some(10.0)",
    },
    FieldSpec {
        name: "initial_temperature",
        expects: "a number >= 0",
        example: "1.0",
    },
    FieldSpec {
        name: "seed",
        expects: "a whole number >= 0",
        example: "1",
    },
    FieldSpec {
        name: "warmup",
        expects: "a number >= 0",
        example: "20.0",
    },
    FieldSpec {
        name: "measure",
        expects: "a number > 0",
        example: "60.0",
    },
    FieldSpec {
        name: "restitution",
        expects: "a number in (0, 1]",
        example: "1.0",
    },
    FieldSpec {
        name: "sample_interval",
        expects: "a number > 0, Some(number) or None",
        example: "None",
    },
    FieldSpec {
        name: "blocks",
        expects: "a whole number in 4..=10000",
        example: "20",
    },
    FieldSpec {
        name: "max_events",
        expects: "a whole number >= 1, Some(number) or None",
        example: "None",
    },
];

fn field_spec(name: &str) -> Option<&'static FieldSpec> {
    FIELDS.iter().find(|spec| spec.name == name)
}

/// The field the user most likely meant: the nearest by edit distance
/// (ignoring case) if it is close, or one that contains the typed name (or
/// vice versa), so that `temperature` still finds `initial_temperature`.
fn closest_field(found: &str) -> Option<&'static str> {
    let found = found.to_lowercase();
    let limit = (found.chars().count() / 3).max(1);
    FIELDS
        .iter()
        .filter_map(|spec| {
            let distance = edit_distance(&found, spec.name);
            let contained = found.len() >= 3
                && (spec.name.contains(found.as_str()) || found.contains(spec.name));
            (distance <= limit || contained).then_some((distance, spec.name))
        })
        .min()
        .map(|(_, name)| name)
}

/// Levenshtein distance over characters.
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut previous: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut current = Vec::with_capacity(b.len() + 1);
        current.push(i + 1);
        for (j, &cb) in b.iter().enumerate() {
            let substitute = previous[j] + usize::from(ca != cb);
            current.push(substitute.min(previous[j + 1] + 1).min(current[j] + 1));
        }
        previous = current;
    }
    previous[b.len()]
}

/// Escapes control characters (and Unicode line breaks) so that user text
/// cannot split an error message over several lines.
fn one_line(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        if c.is_control() || matches!(c, '\u{2028}' | '\u{2029}') {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
    }
    out
}

/// 1-based line and character column of byte `offset` in `text`, counted
/// the way ron counts them.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let (mut line, mut col) = (1, 1);
    for (i, c) in text.char_indices() {
        if i >= offset {
            break;
        }
        if c == '\n' {
            line += 1;
            col = 1;
        } else {
            col += 1;
        }
    }
    (line, col)
}

/// Byte offset of `part` in `text`; `part` must be a slice of `text`, which
/// holds for everything ron borrows from its input.
fn offset_in(text: &str, part: &str) -> usize {
    (part.as_ptr() as usize).saturating_sub(text.as_ptr() as usize)
}

fn file_location(path: &str, text: &str, part: &str) -> Location {
    let (line, col) = line_col(text, offset_in(text, part));
    Location::File {
        path: path.to_owned(),
        line,
        col,
    }
}

/// Implicit `Some` lets users write `drag_time: 10.0` for `Some(10.0)`.
fn ron_options() -> ron::Options {
    ron::Options::default().with_default_extension(Extensions::IMPLICIT_SOME)
}

/// A scenario as written, before any typing: `(field, raw RON value)` pairs
/// in file order, both borrowed from the file text.
struct RawScenario<'a>(Vec<(&'a str, &'a str)>);

impl<'de> Deserialize<'de> for RawScenario<'de> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct PairsVisitor;

        impl<'de> Visitor<'de> for PairsVisitor {
            type Value = RawScenario<'de>;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a scenario `(field: value, ...)`")
            }

            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
                let mut pairs = Vec::new();
                while let Some(key) = map.next_key::<&'de str>()? {
                    let value: &'de RawValue = map.next_value()?;
                    pairs.push((key, value.get_ron()));
                }
                Ok(RawScenario(pairs))
            }
        }

        // The name lets files start with `Scenario(` as well as `(`.
        deserializer.deserialize_struct("Scenario", &[], PairsVisitor)
    }
}

/// A checked `field=value` override.
struct Override<'a> {
    field: &'static FieldSpec,
    value: &'a str,
    text: &'a str,
}

fn parse_override(text: &str) -> Result<Override<'_>, ScenarioError> {
    let malformed = || ScenarioError::MalformedOverride {
        text: one_line(text),
    };
    let (name, value) = text.split_once('=').ok_or_else(malformed)?;
    let (name, value) = (name.trim(), value.trim());
    if name.is_empty() || value.is_empty() {
        return Err(malformed());
    }
    let at = || Location::Override(one_line(text));
    let field = field_spec(name).ok_or_else(|| ScenarioError::UnknownField {
        at: at(),
        found: one_line(name),
        suggestion: closest_field(name),
    })?;
    RawValue::from_ron(value).map_err(|error| ScenarioError::Syntax {
        at: at(),
        message: one_line(&format!(
            "{}; the value must be RON, e.g. `{}={}`",
            error.code, field.name, field.example
        )),
    })?;
    Ok(Override { field, value, text })
}

/// One field's value after merging, with where the user wrote it.
struct Entry<'a> {
    field: &'static FieldSpec,
    value: &'a str,
    at: Location,
}

/// Reads `text` (named `path` in messages), applies already checked
/// overrides, and deserializes; does not validate.
fn parse(text: &str, path: &str, overrides: &[Override<'_>]) -> Result<Scenario, ScenarioError> {
    let path = one_line(path);
    let RawScenario(pairs) =
        ron_options()
            .from_str(text)
            .map_err(|error| ScenarioError::Syntax {
                at: Location::File {
                    path: path.clone(),
                    line: error.span.start.line,
                    col: error.span.start.col,
                },
                message: one_line(&error.code.to_string()),
            })?;

    let mut entries: Vec<Entry<'_>> = Vec::with_capacity(FIELDS.len());
    for (key, value) in pairs {
        let at = file_location(&path, text, key);
        let Some(field) = field_spec(key) else {
            return Err(ScenarioError::UnknownField {
                at,
                found: one_line(key),
                suggestion: closest_field(key),
            });
        };
        if entries.iter().any(|entry| entry.field.name == field.name) {
            return Err(ScenarioError::DuplicateField {
                at,
                field: field.name,
            });
        }
        entries.push(Entry {
            field,
            value,
            at: file_location(&path, text, value),
        });
    }

    // Later overrides of the same field win, as usual on command lines.
    for o in overrides {
        let at = Location::Override(one_line(o.text));
        match entries
            .iter_mut()
            .find(|entry| entry.field.name == o.field.name)
        {
            Some(entry) => {
                entry.value = o.value;
                entry.at = at;
            }
            None => entries.push(Entry {
                field: o.field,
                value: o.value,
                at,
            }),
        }
    }

    // One value per line range, commas on their own lines so that a value
    // ending in a line comment cannot swallow the separator.
    let mut merged = String::from("(\n");
    let mut lines = Vec::with_capacity(entries.len());
    let mut line = 2;
    for entry in &entries {
        let last = line + entry.value.matches('\n').count();
        lines.push(line..=last);
        merged.push_str(entry.field.name);
        merged.push_str(": ");
        merged.push_str(entry.value);
        merged.push_str("\n,\n");
        line = last + 2;
    }
    merged.push(')');

    ron_options()
        .from_str::<Scenario>(&merged)
        .map_err(|error| match error.code {
            ron::Error::MissingStructField { field, .. } => ScenarioError::MissingField {
                path: path.clone(),
                field,
                example: field_spec(field).map_or("<value>", |spec| spec.example),
            },
            code => {
                let problem = one_line(&code.to_string());
                match entries
                    .iter()
                    .zip(&lines)
                    .find(|(_, range)| range.contains(&error.span.start.line))
                {
                    Some((entry, _)) => ScenarioError::WrongType {
                        at: entry.at.clone(),
                        field: entry.field.name,
                        problem,
                        expects: entry.field.expects,
                        example: entry.field.example,
                    },
                    // ron reports nothing outside values today except missing
                    // fields; keep its message rather than lose it.
                    None => ScenarioError::Rejected {
                        path: path.clone(),
                        message: problem,
                    },
                }
            }
        })
}

fn require(
    field: &'static str,
    value: f64,
    ok: bool,
    allowed: impl Into<String>,
) -> Result<(), ScenarioError> {
    if ok {
        Ok(())
    } else {
        Err(ScenarioError::OutOfRange {
            field,
            value: format!("{value:?}"),
            allowed: allowed.into(),
        })
    }
}

impl Scenario {
    /// Parses a scenario from RON text; `origin` names the text (usually the
    /// file path) in error messages.
    ///
    /// Accepts `drag_time: 10.0` as well as `Some(10.0)` for optional fields,
    /// and an optional `Scenario` name before the parentheses. Does not
    /// validate, so it reads back any [`Scenario::to_ron_string`] output; call
    /// [`Scenario::validate`] before simulating. Never panics.
    pub fn from_ron_str(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        parse(text, origin, &[])
    }

    /// Reads the scenario file at `path`, applies `overrides`, deserializes
    /// and validates.
    ///
    /// Each override is `field=value` with the value in RON syntax
    /// (`particles=500`, `method=MD`, `drag_time=5.0`, `drag_time=None`);
    /// it replaces the file's value or supplies a missing one, and the last
    /// override of a field wins. Overrides are checked (form, field name,
    /// RON syntax) before the file is read, since they are typed by hand too.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, ScenarioError> {
        let overrides = overrides
            .iter()
            .map(|text| parse_override(text))
            .collect::<Result<Vec<_>, _>>()?;
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|reason| ScenarioError::Unreadable {
            path: one_line(&shown),
            reason,
        })?;
        let scenario = parse(&text, &shown, &overrides)?;
        scenario.validate()?;
        Ok(scenario)
    }

    /// Checks every field against its allowed range (see the field docs) and
    /// returns the first violation in field order.
    pub fn validate(&self) -> Result<(), ScenarioError> {
        if self.method != Method::MD {
            return Err(ScenarioError::MethodUnavailable {
                method: self.method,
            });
        }
        if self.particles < 2 {
            return Err(ScenarioError::TooFewParticles {
                particles: self.particles,
            });
        }
        let phi = self.volume_fraction;
        require(
            "volume_fraction",
            phi,
            phi > 0.0 && phi < 0.6,
            "in (0, 0.6)",
        )?;
        let gamma = self.shear_rate;
        require(
            "shear_rate",
            gamma,
            gamma.is_finite() && gamma >= 0.0,
            "finite and >= 0 (0 = no shear)",
        )?;
        if let Some(tau) = self.drag_time {
            require(
                "drag_time",
                tau,
                tau.is_finite() && tau > 0.0,
                "finite and > 0, or None for no drag",
            )?;
        }
        let temperature = self.initial_temperature;
        require(
            "initial_temperature",
            temperature,
            temperature.is_finite() && temperature >= 0.0,
            "finite and >= 0",
        )?;
        let warmup = self.warmup;
        require(
            "warmup",
            warmup,
            warmup.is_finite() && warmup >= 0.0,
            "finite and >= 0",
        )?;
        let measure = self.measure;
        require(
            "measure",
            measure,
            measure.is_finite() && measure > 0.0,
            "finite and > 0",
        )?;
        let e = self.restitution;
        require("restitution", e, e > 0.0 && e <= 1.0, "in (0, 1]")?;
        if let Some(interval) = self.sample_interval {
            require(
                "sample_interval",
                interval,
                interval > 0.0 && interval <= measure,
                format!("in (0, measure] = (0, {measure:?}], or None for measure/200"),
            )?;
        }
        if !(4..=10000).contains(&self.blocks) {
            return Err(ScenarioError::OutOfRange {
                field: "blocks",
                value: self.blocks.to_string(),
                allowed: "in 4..=10000".to_owned(),
            });
        }
        if self.max_events == Some(0) {
            return Err(ScenarioError::OutOfRange {
                field: "max_events",
                value: "0".to_owned(),
                allowed: "at least 1, or None for no limit".to_owned(),
            });
        }
        Ok(())
    }

    /// The Stokes number `St = shear_rate * drag_time`; `None` unless both
    /// are positive (no shear or no drag).
    pub fn stokes(&self) -> Option<f64> {
        self.drag_time
            .filter(|&tau| tau > 0.0 && self.shear_rate > 0.0)
            .map(|tau| tau * self.shear_rate)
    }

    /// The time between samples: `sample_interval`, or `measure / 200` when
    /// it is `None`.
    pub fn effective_sample_interval(&self) -> f64 {
        self.sample_interval.unwrap_or(self.measure / 200.0)
    }

    /// Pretty RON listing every field (defaults included), which
    /// [`Scenario::from_ron_str`] reads back to an equal `Scenario`.
    pub fn to_ron_string(&self) -> String {
        ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default())
            .expect("a Scenario has only plain fields, and writing to a String cannot fail")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::path::PathBuf;

    const QUICKSTART: &str = include_str!("../scenarios/quickstart.ron");

    fn scenario_path(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(name)
    }

    fn quickstart() -> Scenario {
        Scenario {
            method: Method::MD,
            particles: 1000,
            volume_fraction: 0.01,
            shear_rate: 1.0,
            drag_time: Some(10.0),
            initial_temperature: 3000.0,
            seed: 1,
            warmup: 20.0,
            measure: 60.0,
            restitution: 1.0,
            sample_interval: None,
            blocks: 20,
            max_events: None,
        }
    }

    /// The message of `result`'s error, checked to be one line naming `needle`.
    fn message<T: fmt::Debug>(result: Result<T, ScenarioError>, needle: &str) -> String {
        let text = result.expect_err("expected an error").to_string();
        assert!(!text.contains('\n'), "not one line: {text}");
        assert!(text.contains(needle), "`{needle}` not in: {text}");
        text
    }

    fn parse_with(text: &str, overrides: &[&str]) -> Result<Scenario, ScenarioError> {
        let overrides = overrides
            .iter()
            .map(|text| parse_override(text))
            .collect::<Result<Vec<_>, _>>()?;
        parse(text, "x.ron", &overrides)
    }

    /// `QUICKSTART` without the line that sets `field`.
    fn without(field: &str) -> String {
        let prefix = format!("{field}:");
        QUICKSTART
            .lines()
            .filter(|line| !line.trim_start().starts_with(&prefix))
            .collect::<Vec<_>>()
            .join("\n")
    }

    #[test]
    fn scenario_files_load_and_validate() {
        let quick = Scenario::load(&scenario_path("quickstart.ron"), &[]).unwrap();
        assert_eq!(quick, quickstart());
        assert_eq!(quick.stokes(), Some(10.0));
        let equilibrium = Scenario::load(&scenario_path("equilibrium.ron"), &[]).unwrap();
        let expected = Scenario {
            particles: 2000,
            volume_fraction: 0.3,
            shear_rate: 0.0,
            drag_time: None,
            initial_temperature: 1.0,
            measure: 100.0,
            ..quickstart()
        };
        assert_eq!(equilibrium, expected);
        assert_eq!(equilibrium.stokes(), None);
    }

    /// The commented-out optional fields in quickstart.ron document the
    /// defaults; uncommenting them must not change anything.
    #[test]
    fn documented_defaults_are_the_defaults() {
        let mut uncommented = 0;
        let text: Vec<String> = QUICKSTART
            .lines()
            .map(|line| {
                let rest = line.trim_start().strip_prefix("// ");
                match rest.and_then(|rest| rest.split_once(':')) {
                    Some((name, _)) if field_spec(name).is_some() => {
                        uncommented += 1;
                        rest.unwrap_or_default().to_owned()
                    }
                    _ => line.to_owned(),
                }
            })
            .collect();
        assert_eq!(uncommented, 4);
        let parsed = Scenario::from_ron_str(&text.join("\n"), "q").unwrap();
        assert_eq!(parsed, quickstart());
    }

    #[test]
    fn field_table_matches_serde() {
        let text = quickstart().to_ron_string();
        let RawScenario(pairs) = ron_options().from_str(&text).unwrap();
        let serde_names: Vec<&str> = pairs.iter().map(|&(key, _)| key).collect();
        let table_names: Vec<&str> = FIELDS.iter().map(|spec| spec.name).collect();
        assert_eq!(serde_names, table_names);
    }

    #[test]
    fn field_examples_are_valid_values() {
        for spec in &FIELDS {
            let assignment = format!("{}={}", spec.name, spec.example);
            let scenario = parse_with(QUICKSTART, &[assignment.as_str()]).unwrap();
            scenario.validate().unwrap();
        }
    }

    #[test]
    fn round_trip_through_ron() {
        let full = Scenario {
            restitution: 0.9,
            sample_interval: Some(0.25),
            blocks: 40,
            max_events: Some(1_000_000),
            ..quickstart()
        };
        for scenario in [quickstart(), full] {
            let text = scenario.to_ron_string();
            assert!(text.contains('\n'), "not pretty: {text}");
            assert_eq!(Scenario::from_ron_str(&text, "rt").unwrap(), scenario);
        }
    }

    #[test]
    fn omitted_optional_fields_take_defaults() {
        let text = "(method: MD, particles: 10, volume_fraction: 0.1, shear_rate: 1, \
                    drag_time: None, initial_temperature: 0, seed: 3, warmup: 0, measure: 1)";
        let scenario = Scenario::from_ron_str(text, "t").unwrap();
        assert_eq!(scenario.restitution, 1.0);
        assert_eq!(scenario.sample_interval, None);
        assert_eq!(scenario.blocks, 20);
        assert_eq!(scenario.max_events, None);
        assert_eq!(scenario.effective_sample_interval(), 1.0 / 200.0);
        let named = format!("Scenario{text}");
        assert_eq!(Scenario::from_ron_str(&named, "t").unwrap(), scenario);
    }

    #[test]
    fn options_accept_bare_values_and_some() {
        for (value, expected) in [
            ("10.5", Some(10.5)),
            ("Some(10.5)", Some(10.5)),
            ("None", None),
        ] {
            let text = QUICKSTART.replace("Some(10.0)", value);
            let scenario = Scenario::from_ron_str(&text, "t").unwrap();
            assert_eq!(scenario.drag_time, expected, "drag_time: {value}");
        }
    }

    #[test]
    fn syntax_error_has_file_line_and_column() {
        let text = "(\n    method: MD,\n    particles: 1000\n    seed: 1,\n)";
        let text = message(
            Scenario::from_ron_str(text, "scenarios/x.ron"),
            "scenarios/x.ron:4:",
        );
        assert!(text.starts_with("scenarios/x.ron:4:5: "), "{text}");
    }

    #[test]
    fn unknown_field_suggests_the_closest() {
        let text = QUICKSTART.replace("volume_fraction:", "volume_fracton:");
        let line = text
            .lines()
            .position(|l| l.contains("volume_fracton"))
            .unwrap();
        let msg = message(
            Scenario::from_ron_str(&text, "scenarios/x.ron"),
            "unknown field `volume_fracton` (did you mean `volume_fraction`?); fields are: method, particles,",
        );
        assert!(
            msg.starts_with(&format!("scenarios/x.ron:{}:5: ", line + 1)),
            "{msg}"
        );
        assert!(msg.ends_with("blocks, max_events"), "{msg}");
    }

    #[test]
    fn suggestions() {
        assert_eq!(closest_field("Particles"), Some("particles"));
        assert_eq!(closest_field("temperature"), Some("initial_temperature"));
        assert_eq!(closest_field("seeds"), Some("seed"));
        assert_eq!(closest_field("zzzz"), None);
        let text = QUICKSTART.replace("seed:", "colour:");
        let msg = message(Scenario::from_ron_str(&text, "x.ron"), "`colour`");
        assert!(!msg.contains("did you mean"), "{msg}");
    }

    #[test]
    fn duplicate_field() {
        let text = QUICKSTART.replace("seed: 1,", "seed: 1, seed: 2,");
        message(
            Scenario::from_ron_str(&text, "x.ron"),
            "field `seed` is given more than once",
        );
    }

    #[test]
    fn missing_field_is_named() {
        let msg = message(
            Scenario::from_ron_str(&without("seed"), "scenarios/x.ron"),
            "scenarios/x.ron: missing field `seed`",
        );
        assert!(msg.contains("`seed=1`"), "{msg}");
    }

    #[test]
    fn wrong_type_names_the_field_and_its_position() {
        let cases = [
            ("particles: 1000", "particles: \"many\"", "particles"),
            ("particles: 1000", "particles: 1.5", "particles"),
            ("particles: 1000", "particles: -3", "particles"),
            ("method: MD", "method: md", "method"),
            (
                "drag_time: Some(10.0)",
                "drag_time: Some(Some(1.0))",
                "drag_time",
            ),
            ("seed: 1", "seed: [1]", "seed"),
        ];
        for (from, to, field) in cases {
            let text = QUICKSTART.replace(&format!("\n    {from},"), &format!("\n    {to},"));
            let line = 1 + text
                .lines()
                .position(|l| l.trim_start() == format!("{to},"))
                .unwrap();
            let col = 5 + field.len() + 2;
            let msg = message(
                Scenario::from_ron_str(&text, "x.ron"),
                &format!("x.ron:{line}:{col}: field `{field}` has the wrong type"),
            );
            assert!(msg.contains(&format!("e.g. `{field}: ")), "{msg}");
        }
    }

    #[test]
    fn override_changes_value_and_keeps_the_rest() {
        let path = scenario_path("quickstart.ron");
        let overrides = ["particles=500".to_owned(), "drag_time=Some(5.0)".to_owned()];
        let scenario = Scenario::load(&path, &overrides).unwrap();
        let expected = Scenario {
            particles: 500,
            drag_time: Some(5.0),
            ..quickstart()
        };
        assert_eq!(scenario, expected);
    }

    #[test]
    fn override_options_bare_or_none() {
        let bare = parse_with(QUICKSTART, &["drag_time=5.0"]).unwrap();
        assert_eq!(bare.drag_time, Some(5.0));
        let none = parse_with(QUICKSTART, &["drag_time = None", "max_events=7"]).unwrap();
        assert_eq!(none.drag_time, None);
        assert_eq!(none.max_events, Some(7));
        let last_wins = parse_with(QUICKSTART, &["seed=2", "seed=3", "method=MD"]).unwrap();
        assert_eq!(last_wins.seed, 3);
    }

    #[test]
    fn override_supplies_a_missing_field() {
        let scenario = parse_with(&without("seed"), &["seed=9"]).unwrap();
        assert_eq!(
            scenario,
            Scenario {
                seed: 9,
                ..quickstart()
            }
        );
    }

    #[test]
    fn override_errors() {
        message(
            parse_with(QUICKSTART, &["particles500"]),
            "override `particles500` is not of the form field=value",
        );
        message(
            parse_with(QUICKSTART, &["=5"]),
            "not of the form field=value",
        );
        message(parse_with(QUICKSTART, &["seed="]), "override `seed=`");
        message(
            parse_with(QUICKSTART, &["volume_fracton=0.1"]),
            "override `volume_fracton=0.1`: unknown field `volume_fracton` (did you mean `volume_fraction`?)",
        );
        message(
            parse_with(QUICKSTART, &["drag_time=Some(5"]),
            "override `drag_time=Some(5`: ",
        );
        message(
            parse_with(QUICKSTART, &["particles=lots"]),
            "override `particles=lots`: field `particles` has the wrong type",
        );
        message(parse_with(QUICKSTART, &["seed=1.5"]), "e.g. `seed=1`");
        message(parse_with(QUICKSTART, &["seed=\"a\nb\""]), "seed");
    }

    #[test]
    fn overrides_are_checked_before_the_file_is_read() {
        let missing = Path::new("/nonexistent/shearbox/x.ron");
        let result = Scenario::load(missing, &["partcles=5".to_owned()]);
        message(result, "did you mean `particles`?");
    }

    #[test]
    fn unreadable_file_names_path_and_reason() {
        let missing = Path::new("/nonexistent/shearbox/x.ron");
        let error = Scenario::load(missing, &[]).unwrap_err();
        let reason = match &error {
            ScenarioError::Unreadable { reason, .. } => reason.to_string(),
            other => panic!("wrong variant: {other:?}"),
        };
        let msg = message(
            Err::<(), _>(error),
            "/nonexistent/shearbox/x.ron: cannot read",
        );
        assert!(msg.contains(&reason), "{msg}");
    }

    #[test]
    fn load_validates() {
        let path = scenario_path("quickstart.ron");
        let result = Scenario::load(&path, &["volume_fraction=0.7".to_owned()]);
        let msg = message(result, "volume_fraction");
        assert_eq!(
            msg,
            "volume_fraction = 0.7 is out of range: it must be in (0, 0.6)"
        );
    }

    #[test]
    fn validation_messages() {
        let base = quickstart();
        let dsmc = Scenario {
            method: Method::DSMC,
            ..base.clone()
        };
        assert_eq!(
            message(dsmc.validate(), "method"),
            "method: DSMC is not available yet; use MD"
        );
        let one = Scenario {
            particles: 1,
            ..base.clone()
        };
        assert_eq!(
            message(one.validate(), "particles"),
            "particles = 1: need at least 2 particles"
        );
        let bad: Vec<(Scenario, &str)> = vec![
            (
                Scenario {
                    volume_fraction: 0.0,
                    ..base.clone()
                },
                "volume_fraction",
            ),
            (
                Scenario {
                    volume_fraction: 0.6,
                    ..base.clone()
                },
                "volume_fraction",
            ),
            (
                Scenario {
                    volume_fraction: f64::NAN,
                    ..base.clone()
                },
                "volume_fraction = NaN",
            ),
            (
                Scenario {
                    shear_rate: -1.0,
                    ..base.clone()
                },
                "shear_rate",
            ),
            (
                Scenario {
                    shear_rate: f64::INFINITY,
                    ..base.clone()
                },
                "shear_rate = inf",
            ),
            (
                Scenario {
                    drag_time: Some(0.0),
                    ..base.clone()
                },
                "drag_time",
            ),
            (
                Scenario {
                    drag_time: Some(f64::NAN),
                    ..base.clone()
                },
                "drag_time",
            ),
            (
                Scenario {
                    initial_temperature: -0.5,
                    ..base.clone()
                },
                "initial_temperature",
            ),
            (
                Scenario {
                    warmup: -1.0,
                    ..base.clone()
                },
                "warmup",
            ),
            (
                Scenario {
                    warmup: f64::INFINITY,
                    ..base.clone()
                },
                "warmup",
            ),
            (
                Scenario {
                    measure: 0.0,
                    ..base.clone()
                },
                "measure",
            ),
            (
                Scenario {
                    restitution: 0.0,
                    ..base.clone()
                },
                "restitution",
            ),
            (
                Scenario {
                    restitution: 1.01,
                    ..base.clone()
                },
                "restitution",
            ),
            (
                Scenario {
                    sample_interval: Some(0.0),
                    ..base.clone()
                },
                "sample_interval",
            ),
            (
                Scenario {
                    sample_interval: Some(60.5),
                    ..base.clone()
                },
                "sample_interval = 60.5",
            ),
            (
                Scenario {
                    blocks: 3,
                    ..base.clone()
                },
                "blocks = 3",
            ),
            (
                Scenario {
                    blocks: 10_001,
                    ..base.clone()
                },
                "blocks = 10001",
            ),
            (
                Scenario {
                    max_events: Some(0),
                    ..base.clone()
                },
                "max_events = 0",
            ),
        ];
        for (scenario, needle) in bad {
            let msg = message(scenario.validate(), needle);
            assert!(msg.contains("is out of range: it must be"), "{msg}");
        }
    }

    #[test]
    fn validation_accepts_the_edges() {
        let base = quickstart();
        let edges = [
            Scenario {
                particles: 2,
                ..base.clone()
            },
            Scenario {
                volume_fraction: 0.599,
                ..base.clone()
            },
            Scenario {
                shear_rate: 0.0,
                drag_time: None,
                ..base.clone()
            },
            Scenario {
                initial_temperature: 0.0,
                warmup: 0.0,
                ..base.clone()
            },
            Scenario {
                restitution: 1.0,
                ..base.clone()
            },
            Scenario {
                sample_interval: Some(60.0),
                ..base.clone()
            },
            Scenario {
                blocks: 4,
                ..base.clone()
            },
            Scenario {
                blocks: 10_000,
                max_events: Some(1),
                ..base.clone()
            },
        ];
        for scenario in edges {
            assert!(scenario.validate().is_ok(), "{scenario:?}");
        }
    }

    #[test]
    fn stokes_number() {
        let base = quickstart();
        assert_eq!(
            Scenario {
                shear_rate: 2.0,
                ..base.clone()
            }
            .stokes(),
            Some(20.0)
        );
        assert_eq!(
            Scenario {
                shear_rate: 0.0,
                ..base.clone()
            }
            .stokes(),
            None
        );
        assert_eq!(
            Scenario {
                drag_time: None,
                ..base
            }
            .stokes(),
            None
        );
    }

    #[test]
    fn user_text_cannot_break_the_line() {
        let msg = message(
            Scenario::from_ron_str("(\n  bogus: 1)", "a\nb.ron"),
            "a\\nb.ron:2:3: unknown field `bogus`",
        );
        assert!(!msg.contains('\n'));
        assert_eq!(one_line("x\u{2028}y\r"), "x\\u{2028}y\\r");
    }

    #[test]
    fn edit_distance_basics() {
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("seed", "seed"), 0);
    }

    fn finite_or_infinite() -> impl Strategy<Value = f64> {
        use proptest::num::f64::{INFINITE, NEGATIVE, NORMAL, POSITIVE, SUBNORMAL, ZERO};
        POSITIVE | NEGATIVE | NORMAL | SUBNORMAL | ZERO | INFINITE
    }

    fn any_scenario() -> impl Strategy<Value = Scenario> {
        let f = finite_or_infinite;
        (
            (
                prop_oneof![Just(Method::MD), Just(Method::DSMC)],
                any::<usize>(),
                f(),
                f(),
            ),
            (proptest::option::of(f()), f(), any::<u64>(), f(), f()),
            (f(), proptest::option::of(f()), any::<usize>()),
            proptest::option::of(any::<u64>()),
        )
            .prop_map(|(a, b, c, max_events)| Scenario {
                method: a.0,
                particles: a.1,
                volume_fraction: a.2,
                shear_rate: a.3,
                drag_time: b.0,
                initial_temperature: b.1,
                seed: b.2,
                warmup: b.3,
                measure: b.4,
                restitution: c.0,
                sample_interval: c.1,
                blocks: c.2,
                max_events,
            })
    }

    /// Reading (and validating whatever parses) must not panic, and every
    /// error must be one line.
    fn check_total(result: Result<Scenario, ScenarioError>) {
        let error = match result {
            Ok(scenario) => scenario.validate().err(),
            Err(error) => Some(error),
        };
        if let Some(error) = error {
            let text = error.to_string();
            assert!(!text.contains('\n'), "not one line: {text}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        #[test]
        fn any_scenario_round_trips(scenario in any_scenario()) {
            let text = scenario.to_ron_string();
            prop_assert_eq!(Scenario::from_ron_str(&text, "rt").unwrap(), scenario);
        }

        #[test]
        fn random_text_never_panics(text in any::<String>()) {
            check_total(Scenario::from_ron_str(&text, "r"));
        }

        #[test]
        fn ron_like_text_never_panics(text in "[(){}\\[\\],:a-z_A-Z0-9.\"' \n#!/*=-]{0,200}") {
            check_total(Scenario::from_ron_str(&text, "r"));
        }

        #[test]
        fn mutated_scenarios_never_panic(
            edits in proptest::collection::vec(
                (any::<prop::sample::Index>(), 0..3u8, proptest::char::any()),
                1..8,
            )
        ) {
            let mut chars: Vec<char> = QUICKSTART.chars().collect();
            for (index, op, c) in edits {
                let at = index.index(chars.len() + 1);
                match op {
                    0 => chars.insert(at, c),
                    1 if at < chars.len() => { chars.remove(at); }
                    _ if at < chars.len() => chars[at] = c,
                    _ => chars.push(c),
                }
            }
            let text: String = chars.into_iter().collect();
            check_total(Scenario::from_ron_str(&text, "m"));
        }

        #[test]
        fn random_overrides_never_panic(overrides in proptest::collection::vec("[a-z_]{0,20}=?[a-zA-Z0-9.()\"\n/-]{0,12}", 0..4)) {
            let refs: Vec<&str> = overrides.iter().map(String::as_str).collect();
            check_total(parse_with(QUICKSTART, &refs));
        }
    }
}
