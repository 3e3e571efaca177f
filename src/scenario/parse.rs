//! The two-pass reader: split the file into raw `field: value` pairs, merge overrides, then
//! deserialize with serde (see the parent module).

use super::output::check_output;
use super::*;

/// Implicit `Some` lets users write `drag_time: 10.0` for `Some(10.0)`.
pub(super) fn ron_options() -> ron::Options {
    ron::Options::default().with_default_extension(Extensions::IMPLICIT_SOME)
}

/// A scenario as written, before any typing: `(field, raw RON value)` pairs
/// in file order, both borrowed from the file text.
pub(super) struct RawScenario<'a>(pub(super) Vec<(&'a str, &'a str)>);

/// Collects a struct's `(field, raw RON value)` pairs without typing them.
struct PairsVisitor;

impl<'de> Visitor<'de> for PairsVisitor {
    type Value = Vec<(&'de str, &'de str)>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a struct `(field: value, ...)`")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let mut pairs = Vec::new();
        while let Some(key) = map.next_key::<&'de str>()? {
            let value: &'de RawValue = map.next_value()?;
            pairs.push((key, value.get_ron()));
        }
        Ok(pairs)
    }
}

impl<'de> Deserialize<'de> for RawScenario<'de> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        // The name lets files start with `Scenario(` as well as `(`.
        deserializer
            .deserialize_struct("Scenario", &[], PairsVisitor)
            .map(RawScenario)
    }
}

/// The `(field, raw RON value)` pairs of a struct named `name` written as `text`.
pub(super) fn raw_pairs<'a>(
    text: &'a str,
    name: &'static str,
) -> Result<Vec<(&'a str, &'a str)>, ron::Error> {
    let mut de =
        ron::Deserializer::from_str_with_options(text, &ron_options()).map_err(|e| e.code)?;
    let pairs = de.deserialize_struct(name, &[], PairsVisitor)?;
    de.end()?;
    Ok(pairs)
}

/// What the reader does with a [`RETIRED`] field.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum Retired {
    /// Refuse it, saying why it went (what the user wrote).
    Reject,
    /// Drop it (what an older build recorded).
    Drop,
}

fn retired(name: &str) -> Option<(&'static str, &'static str)> {
    RETIRED.iter().copied().find(|(field, _)| *field == name)
}

/// A checked `field=value` override.
pub(super) struct Override<'a> {
    pub(super) field: &'static FieldSpec,
    pub(super) value: &'a str,
    pub(super) text: &'a str,
}

pub(super) fn parse_override(text: &str) -> Result<Override<'_>, ScenarioError> {
    let malformed = || ScenarioError::MalformedOverride {
        text: one_line(text),
    };
    let (name, value) = text.split_once('=').ok_or_else(malformed)?;
    let (name, value) = (name.trim(), value.trim());
    if name.is_empty() || value.is_empty() {
        return Err(malformed());
    }
    let at = || Location::Override(one_line(text));
    if let Some((field, why)) = retired(name) {
        return Err(ScenarioError::RetiredField {
            at: at(),
            field,
            why,
        });
    }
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
pub(super) struct Entry<'a> {
    pub(super) field: &'static FieldSpec,
    pub(super) value: &'a str,
    pub(super) at: Location,
}

/// Reads `text` (named `path` in messages), applies already checked
/// overrides, and deserializes; does not validate.
pub(super) fn parse(
    text: &str,
    path: &str,
    overrides: &[Override<'_>],
    retired_fields: Retired,
) -> Result<Scenario, ScenarioError> {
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
        if let Some((field, why)) = retired(key) {
            if retired_fields == Retired::Drop {
                continue;
            }
            return Err(ScenarioError::RetiredField { at, field, why });
        }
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

    for entry in entries.iter().filter(|e| e.field.name == "output") {
        // Positions in the file are found from the slices; an override is named as typed.
        check_output(entry.value, |part| match &entry.at {
            Location::File { .. } => file_location(&path, text, part),
            at @ Location::Override(_) => at.clone(),
        })?;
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

pub(super) fn require(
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
