//! Errors of the model library: every one names what is wrong and where.

use thiserror::Error;

/// A scenario configuration that cannot be used.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ConfigError {
    /// A key that the scenario schema does not have.
    #[error("unknown scenario key `{key}`{origin}")]
    UnknownKey { key: String, origin: String },
    /// A value outside its allowed range, or of the wrong type.
    #[error("scenario key `{key}`: {message}{origin}")]
    Invalid {
        key: String,
        message: String,
        origin: String,
    },
    /// A `--set key=value` override that is not of that form.
    #[error("override `{0}` is not of the form key=value (e.g. `uav.count=3`)")]
    BadOverride(String),
    /// TOML that does not parse.
    #[error("scenario TOML{origin} does not parse: {message}")]
    Parse { message: String, origin: String },
}

impl ConfigError {
    /// An out-of-range value for `key`.
    pub fn invalid(key: impl Into<String>, message: impl Into<String>) -> Self {
        ConfigError::Invalid {
            key: key.into(),
            message: message.into(),
            origin: String::new(),
        }
    }

    /// The same error, saying where the offending value came from (a file, `--set`).
    pub fn with_origin(self, origin: &str) -> Self {
        let o = format!(" (in {origin})");
        match self {
            ConfigError::UnknownKey { key, .. } => ConfigError::UnknownKey { key, origin: o },
            ConfigError::Invalid { key, message, .. } => ConfigError::Invalid {
                key,
                message,
                origin: o,
            },
            ConfigError::Parse { message, .. } => ConfigError::Parse { message, origin: o },
            other => other,
        }
    }
}

/// Bad input at run time: actions, gains, shapes.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ModelError {
    #[error("action of UAV {uav}: {component} index {value} is out of range 0..{len}")]
    ActionOutOfRange {
        uav: usize,
        component: &'static str,
        value: usize,
        len: usize,
    },
    #[error("action of UAV {uav}: {component} index {value} is negative")]
    NegativeAction {
        uav: usize,
        component: &'static str,
        value: i64,
    },
    #[error("flat action of UAV {uav}: index {value} is out of range 0..{len}")]
    FlatActionOutOfRange {
        uav: usize,
        value: usize,
        len: usize,
    },
    #[error("{what}: expected {expected} values, got {got}")]
    Shape {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("gain of UAV {uav} to ED {ed} is not a finite positive number ({value})")]
    BadGain { uav: usize, ed: usize, value: f64 },
    #[error("position of {what} {index} is not finite ({x}, {y})")]
    BadPosition {
        what: &'static str,
        index: usize,
        x: f64,
        y: f64,
    },
    #[error("flown speed of UAV {uav} is not a finite number >= 0 ({value} m/s)")]
    BadSpeed { uav: usize, value: f64 },
    #[error("the episode has ended at step {0}: call reset() before stepping again")]
    EpisodeOver(usize),
    #[error("ED {ed} is associated with UAV {uav}, but there are only {n_uavs} UAVs")]
    BadAssociation { ed: usize, uav: i64, n_uavs: usize },
    #[error("batch threads: {0}")]
    Threads(String),
    #[error("training layouts: {0}")]
    Layouts(String),
    #[error("layout of scenario seed {seed}: {source}")]
    Layout { seed: u64, source: ConfigError },
}
