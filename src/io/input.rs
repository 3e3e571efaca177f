//! The RON input files that hold a base scenario beside their own fields (sweep files,
//! critical-point protocols): reading them, parsing them with the scenario's RON options, and
//! errors that name the file, line and column.

use std::path::Path;

use serde::Deserialize;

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

/// The text of the `kind` file at `path`.
pub fn read_file(path: &Path, kind: &'static str) -> Result<String, FileError> {
    std::fs::read_to_string(path).map_err(|reason| FileError::Unreadable {
        path: path.display().to_string(),
        kind,
        reason,
    })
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
