//! What can be wrong with the user's input, and how each mistake is said in one line.

use std::fmt;

use super::*;

/// Where a piece of user input came from, for error messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Location {
    /// A position in a scenario file: 1-based line and column, columns
    /// counted in characters as ron counts them.
    File {
        /// File or path, as displayed.
        path: String,
        /// 1-based line.
        line: usize,
        /// 1-based column, in characters as ron counts them.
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
        /// File or path, as displayed.
        path: String,
        /// The reason.
        reason: std::io::Error,
    },
    /// The text is not valid RON, or not shaped like a scenario; `message` is ron's.
    #[error("{at}: {message}")]
    Syntax {
        /// Where in the input.
        at: Location,
        /// ron's message.
        message: String,
    },
    /// A field name that `Scenario` does not have, in the file or an override.
    #[error(
        "{at}: unknown field `{found}`{}; fields are: {}",
        did_you_mean(.suggestion),
        field_list()
    )]
    UnknownField {
        /// Where in the input.
        at: Location,
        /// The name as written.
        found: String,
        /// The closest field name by edit distance, if any is close.
        suggestion: Option<&'static str>,
    },
    /// A field that scenarios no longer have, in the file or an override.
    #[error("{at}: field `{field}` was retired: {why}; delete it")]
    RetiredField {
        /// Where in the input.
        at: Location,
        /// The field.
        field: &'static str,
        /// Why it was retired.
        why: &'static str,
    },
    /// The file gives the same field twice.
    #[error("{at}: field `{field}` is given more than once; keep only one")]
    DuplicateField {
        /// Where in the input.
        at: Location,
        /// The field.
        field: &'static str,
    },
    /// A required field is in neither the file nor the overrides.
    #[error(
        "{path}: missing field `{field}`; add a line `{field}: {example},` or pass the override `{field}={example}`"
    )]
    MissingField {
        /// File or path, as displayed.
        path: String,
        /// The field.
        field: &'static str,
        /// A valid value of the field.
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
        /// The field.
        field: &'static str,
        /// ron's description of the mismatch.
        problem: String,
        /// What the field must be.
        expects: &'static str,
        /// A valid value of the field.
        example: &'static str,
    },
    /// ron rejected the scenario at no particular field.
    #[error("{path}: {message}")]
    Rejected {
        /// File or path, as displayed.
        path: String,
        /// ron's message.
        message: String,
    },
    /// A command-line override without `=`, or with an empty side.
    #[error(
        "override `{text}` is not of the form field=value; write e.g. `particles=500` or `drag_time=Some(5.0)`"
    )]
    MalformedOverride {
        /// The override as typed.
        text: String,
    },
    /// A value of the right type outside its allowed range.
    #[error("{field} = {value} is out of range: it must be {allowed}")]
    OutOfRange {
        /// The field.
        field: &'static str,
        /// The value as written.
        value: String,
        /// What the field allows.
        allowed: String,
    },
    /// A scenario whose run could never finish or could not be represented in `f64`.
    #[error("{reason}")]
    Infeasible {
        /// The reason.
        reason: String,
    },
    /// Fewer than two particles: nothing would ever collide.
    #[error("particles = {particles}: need at least 2 particles")]
    TooFewParticles {
        /// Particles asked for.
        particles: usize,
    },
    /// A field name that the `output` section does not have.
    #[error(
        "{at}: unknown field `{found}` in `output`{}; its fields are: {}",
        did_you_mean(.suggestion),
        output_field_list()
    )]
    UnknownOutputField {
        /// Where in the input.
        at: Location,
        /// The name as written.
        found: String,
        /// The closest field name of `output`, if any is close.
        suggestion: Option<&'static str>,
    },
    /// A field of the `output` section with a value of the wrong type.
    #[error(
        "{at}: field `{field}` of `output` has the wrong type ({problem}); it must be {expects}, e.g. `{field}: {example}`"
    )]
    OutputWrongType {
        /// Where the offending value starts.
        at: Location,
        /// The field.
        field: &'static str,
        /// ron's description of the mismatch.
        problem: String,
        /// What the field must be.
        expects: &'static str,
        /// A valid value of the field.
        example: &'static str,
    },
    /// An `output` section without its log file.
    #[error(
        "{at}: `output` has no `mcap` file; write e.g. `output: Some((mcap: \"run.mcap\"))`, or `output: None` for no log"
    )]
    OutputWithoutFile {
        /// Where in the input.
        at: Location,
    },
    /// A scenario with an `output` section in a sweep, whose points do not log.
    #[error(
        "{path}: {field} does not apply to a sweep's points; remove it and log single runs with `shearbox run`"
    )]
    NotInSweep {
        /// File or path, as displayed.
        path: String,
        /// The field.
        field: &'static str,
    },
    /// A field that the chosen method does not use, set to something else than its default.
    #[error("{field} does not apply to method: {method:?}; {fix}")]
    NotForMethod {
        /// The field.
        field: &'static str,
        /// The scenario's method.
        method: Method,
        /// How to fix it.
        fix: &'static str,
    },
}

pub(super) fn did_you_mean(suggestion: &Option<&'static str>) -> String {
    suggestion.map_or_else(String::new, |name| format!(" (did you mean `{name}`?)"))
}

/// `example` assigned to `field` in the syntax of the place the user wrote it.
pub(super) fn assignment(at: &Location, field: &str, example: &str) -> String {
    match at {
        Location::File { .. } => format!("{field}: {example}"),
        Location::Override(_) => format!("{field}={example}"),
    }
}

/// Fields that scenarios once had, with why they went. Scenario files and overrides that still
/// give one are refused with the reason; recorded scenarios (logs, result files) drop them.
pub const RETIRED: [(&str, &str); 1] = [(
    "blocks",
    "error bars choose their own correlation window from the data (docs/errors.md)",
)];

pub(super) fn field_list() -> String {
    let names: Vec<&str> = FIELDS.iter().map(|spec| spec.name).collect();
    names.join(", ")
}

pub(super) fn output_field_list() -> String {
    let names: Vec<&str> = super::output::OUTPUT_FIELDS
        .iter()
        .map(|spec| spec.name)
        .collect();
    names.join(", ")
}

/// What the user may write for a field, for error messages. Must list the
/// fields of `Scenario` in declaration order (a test checks this against
/// serde).
pub(super) struct FieldSpec {
    pub(super) name: &'static str,
    pub(super) expects: &'static str,
    /// A valid RON value for the field.
    pub(super) example: &'static str,
}

pub(super) const FIELDS: [FieldSpec; 17] = [
    FieldSpec {
        name: "method",
        expects: "the method MD or DSMC",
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
        name: "max_events",
        expects: "a whole number >= 1, Some(number) or None",
        example: "None",
    },
    FieldSpec {
        name: "time_step",
        expects: "a number > 0, Some(number) or None",
        example: "None",
    },
    FieldSpec {
        name: "enskog",
        expects: "true or false",
        example: "false",
    },
    FieldSpec {
        name: "nonlinear_drag",
        expects: "a density ratio > 0, Some(number) or None",
        example: "None",
    },
    FieldSpec {
        name: "velocity_distribution",
        expects: "true or false",
        example: "false",
    },
    FieldSpec {
        name: "output",
        expects: "Some((mcap: \"FILE.mcap\", ...)) or None",
        example: "Some((mcap: \"run.mcap\"))",
    },
];

pub(super) fn field_spec(name: &str) -> Option<&'static FieldSpec> {
    FIELDS.iter().find(|spec| spec.name == name)
}

/// The field the user most likely meant: the nearest by edit distance
/// (ignoring case) if it is close, or one that contains the typed name (or
/// vice versa), so that `temperature` still finds `initial_temperature`.
pub(super) fn closest_field(found: &str) -> Option<&'static str> {
    closest(found, &FIELDS)
}

/// [`closest_field`] among `fields`.
pub(super) fn closest(found: &str, fields: &'static [FieldSpec]) -> Option<&'static str> {
    let found = found.to_lowercase();
    let limit = (found.chars().count() / 3).max(1);
    fields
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
pub(super) fn edit_distance(a: &str, b: &str) -> usize {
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
pub(super) fn one_line(text: &str) -> String {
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
pub(super) fn line_col(text: &str, offset: usize) -> (usize, usize) {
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
pub(super) fn offset_in(text: &str, part: &str) -> usize {
    (part.as_ptr() as usize).saturating_sub(text.as_ptr() as usize)
}

pub(super) fn file_location(path: &str, text: &str, part: &str) -> Location {
    let (line, col) = line_col(text, offset_in(text, part));
    Location::File {
        path: path.to_owned(),
        line,
        col,
    }
}
