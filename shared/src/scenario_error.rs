//! Why a scenario file could not be used: one error type for the scenario reader and the readers
//! of its sections (the sweep ranges), apart from both so that neither reads the other for it.

use std::path::PathBuf;

use crate::param::ParamError;

/// Why a scenario file could not be used. Every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{}: cannot read: {error}", file.display())]
    Io {
        /// The scenario file.
        file: PathBuf,
        /// The underlying I/O error (in the message, not a separate cause, so that a report
        /// of the error chain says it once).
        error: std::io::Error,
    },
    /// The file is not valid TOML or does not match the schema (unknown or missing field, wrong
    /// type); the message carries the line and the key.
    #[error("{}: {message}", file.display())]
    Parse {
        /// The scenario file.
        file: PathBuf,
        /// What the TOML reader reported.
        message: String,
    },
    /// A number outside its allowed range.
    #[error("{}: {param}", file.display())]
    Range {
        /// The scenario file.
        file: PathBuf,
        /// The field, its value and the allowed range (in the message, not a separate cause,
        /// so that a report of the error chain says it once).
        param: ParamError,
    },
}
