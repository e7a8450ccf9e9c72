//! Error types: a scene error names the field; a simulation error says what failed.

use thiserror::Error;

/// A scene that cannot be run. Every variant names what is wrong and where.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SceneError {
    /// The TOML text does not parse or has a field of the wrong type / name.
    /// The message from the TOML parser names the field, the line and the column.
    #[error("scene file does not parse: {0}")]
    Parse(String),
    /// A field has a value that cannot be simulated.
    #[error("scene field `{field}`: {reason}")]
    Invalid { field: String, reason: String },
    /// Neither a built-in scene name nor a readable file.
    #[error("unknown scene `{0}`: not a built-in (see `concrete-mps scenes`) and not a readable file ({1})")]
    Unknown(String, String),
}

impl SceneError {
    pub fn invalid(field: impl Into<String>, reason: impl Into<String>) -> Self {
        SceneError::Invalid {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// A failure while building or advancing a simulation.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    #[error(transparent)]
    Scene(#[from] SceneError),
    /// A value passed through the API (pour rate, rheology, time) is unusable.
    #[error("invalid value for `{name}`: {reason}")]
    InvalidValue { name: String, reason: String },
    /// The state went non-finite: the step is refused and the state kept as it was before it.
    #[error("simulation diverged at t = {time:.6} s: {reason}")]
    Diverged { time: f64, reason: String },
    /// A snapshot that does not belong to this simulation or does not decode.
    #[error("bad snapshot: {0}")]
    Snapshot(String),
}

impl SimError {
    pub fn invalid(name: impl Into<String>, reason: impl Into<String>) -> Self {
        SimError::InvalidValue {
            name: name.into(),
            reason: reason.into(),
        }
    }
}
