//! The RON input files that hold a base scenario beside their own fields (sweep files,
//! critical-point protocols): reading them, parsing them with the scenario's RON options, and
//! errors that name the file, line and column.

use std::collections::BTreeMap;
use std::path::Path;

use serde::Deserialize;
use serde::de::{Deserializer, MapAccess, Visitor};

/// A RON input file (a sweep, a critical-point protocol) that cannot be used; one line naming the
/// file and, for syntax, the line and column.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The file cannot be read.
    #[error("{path}: cannot read {kind} file: {reason}; check the path and its permissions")]
    Unreadable {
        /// File.
        path: String,
        /// What the file should be (`sweep`, `protocol`).
        kind: &'static str,
        /// OS reason.
        reason: std::io::Error,
    },
    /// Not valid RON, or not shaped like the file it should be.
    #[error("{path}:{line}:{col}: {message}")]
    Syntax {
        /// File.
        path: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        col: usize,
        /// ron's message, on one line.
        message: String,
    },
}

/// The text of the `kind` file at `path`, without a leading byte-order mark.
pub fn read_file(path: &Path, kind: &'static str) -> Result<String, FileError> {
    std::fs::read_to_string(path)
        .map(without_bom)
        .map_err(|reason| FileError::Unreadable {
            path: path.display().to_string(),
            kind,
            reason,
        })
}

/// `text` without the UTF-8 byte-order mark some editors put first, which RON does not take
/// and which an editor does not show (so that columns are counted as the user sees them).
pub fn without_bom(text: String) -> String {
    match text.strip_prefix('\u{feff}') {
        Some(rest) => rest.to_owned(),
        None => text,
    }
}

/// A map of an input file keyed by field name, in which a key given twice is an error (as a
/// field given twice in a scenario is), not silently the last one.
#[derive(Debug)]
pub struct UniqueMap<V>(pub BTreeMap<String, V>);

impl<'de, V: Deserialize<'de>> Deserialize<'de> for UniqueMap<V> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Keys<V>(std::marker::PhantomData<V>);
        impl<'de, V: Deserialize<'de>> Visitor<'de> for Keys<V> {
            type Value = UniqueMap<V>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a map of field names to values")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut access: A) -> Result<Self::Value, A::Error> {
                let mut map = BTreeMap::new();
                while let Some((key, value)) = access.next_entry::<String, V>()? {
                    if map.contains_key(&key) {
                        return Err(serde::de::Error::custom(format!(
                            "`{key}` is given twice here; keep one of them"
                        )));
                    }
                    map.insert(key, value);
                }
                Ok(UniqueMap(map))
            }
        }
        deserializer.deserialize_map(Keys(std::marker::PhantomData))
    }
}

/// Parse RON of the project's input files (`Some` implicit); `origin` names the text.
pub fn parse_ron<'a, T: Deserialize<'a>>(text: &'a str, origin: &str) -> Result<T, FileError> {
    ron::Options::default()
        .with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
        .from_str(text)
        .map_err(|e| FileError::Syntax {
            path: origin.to_owned(),
            line: e.span.start.line,
            col: e.span.start.col,
            message: e.code.to_string().replace('\n', " "),
        })
}

/// The file text with everything but the base scenario blanked (newlines kept), so the scenario
/// reader's line and column numbers point into the sweep file.
pub fn masked_base(text: &str, base: &str) -> String {
    let start = (base.as_ptr() as usize).wrapping_sub(text.as_ptr() as usize);
    if start > text.len() || start + base.len() > text.len() {
        return base.to_owned();
    }
    let end = start + base.len();
    text.char_indices()
        .map(|(i, c)| {
            if (start..end).contains(&i) || c == '\n' {
                c
            } else {
                ' '
            }
        })
        .collect()
}
