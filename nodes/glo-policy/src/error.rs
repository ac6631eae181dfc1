//! What can go wrong between a policy file and a flown agent.

use std::fmt;
use std::path::PathBuf;

/// One field where a model card and the scenario it is asked to fly disagree.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Difference {
    /// Dotted name of the card field, e.g. `observation.dim` or `actions.tp_dbm`.
    pub field: String,
    /// The card's value, as text.
    pub card: String,
    /// The scenario's value, as text.
    pub scenario: String,
}

impl fmt::Display for Difference {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: card {}, scenario {}",
            self.field, self.card, self.scenario
        )
    }
}

/// Why a policy was refused, or failed.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    #[error("reading {}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("model card {}: {message}", path.display())]
    CardParse { path: PathBuf, message: String },
    #[error("model card {}: not a GLo model card (format {found:?}, expected \"glo-policy\")", path.display())]
    CardFormat { path: PathBuf, found: String },
    #[error("model card {}: format_version {found} is not supported (this build reads {supported})", path.display())]
    CardVersion {
        path: PathBuf,
        found: u64,
        supported: &'static str,
    },
    /// The card contradicts itself (e.g. `onnx.outputs.sf` against `actions.nvec`).
    #[error("model card {}: {field} {reason}", path.display())]
    CardInconsistent {
        path: PathBuf,
        field: String,
        reason: String,
    },
    /// The card was made for another observation layout, U or action tables.
    #[error("policy {} does not fit the scenario: {}", path.display(), list(.differences))]
    Mismatch {
        path: PathBuf,
        differences: Vec<Difference>,
    },
    #[error("{}: sha256 {actual} differs from the model card's onnx.sha256 {card} (the ONNX file was changed or belongs to another card)", path.display())]
    Sha256 {
        path: PathBuf,
        card: String,
        actual: String,
    },
    #[error("ONNX Runtime is not available: {0}")]
    OrtUnavailable(String),
    #[error("backend {backend}: loading {}: {message}", path.display())]
    Load {
        backend: &'static str,
        path: PathBuf,
        message: String,
    },
    /// The ONNX graph's inputs or outputs are not the interface the card promises.
    #[error("backend {backend}: {} does not have the card's interface: {message}", path.display())]
    Interface {
        backend: &'static str,
        path: PathBuf,
        message: String,
    },
    #[error("backend {backend}: running the policy: {message}")]
    Run {
        backend: &'static str,
        message: String,
    },
    /// A caller handed `run` inputs of the wrong size.
    #[error("{what}: expected {expected} values, got {got}")]
    Input {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("a batch needs at least one row")]
    EmptyBatch,
    #[error("agent[{row}] = {value} is not a UAV index (0..{n_agents})")]
    Agent {
        row: usize,
        value: i64,
        n_agents: usize,
    },
}

fn list(d: &[Difference]) -> String {
    d.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join("; ")
}
