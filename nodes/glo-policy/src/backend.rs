//! The inference backends behind one trait: ONNX Runtime (`ort`, the library loaded at run
//! time) and tract (pure Rust), and the choice between them.

use std::path::{Path, PathBuf};

use glo_model::{Action, ActionSpace};

use crate::card::Decoding;
use crate::error::PolicyError;

/// The outputs of one batch, row-major: head `k` is `[batch, head_len(k)]` (the card's heads, in
/// its order); the next recurrent state is `[batch, hidden]` (empty for a feed-forward policy).
/// Built by [`crate::OnnxPolicy::run`], which has checked every size, so decoding never fails.
#[derive(Debug, Clone, PartialEq)]
pub struct Outputs {
    batch: usize,
    sizes: Vec<usize>,
    logits: Vec<Vec<f32>>,
    hidden: usize,
    h_next: Vec<f32>,
    decoding: Decoding,
    space: ActionSpace,
}

impl Outputs {
    /// Outputs of `batch` rows; `logits[k]` must hold `batch * sizes[k]` values and `h_next`
    /// `batch * hidden`, and the heads must be those `decoding` reads for `space` (the caller,
    /// [`crate::OnnxPolicy::run`], checks them).
    pub(crate) fn new(
        batch: usize,
        sizes: Vec<usize>,
        logits: Vec<Vec<f32>>,
        hidden: usize,
        h_next: Vec<f32>,
        decoding: Decoding,
        space: ActionSpace,
    ) -> Outputs {
        debug_assert_eq!(sizes.len(), logits.len());
        Outputs {
            batch,
            sizes,
            logits,
            hidden,
            h_next,
            decoding,
            space,
        }
    }

    /// Rows in the batch.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Number of heads.
    pub fn n_heads(&self) -> usize {
        self.sizes.len()
    }

    /// Length of head `k` per row.
    pub fn head_len(&self, k: usize) -> usize {
        self.sizes[k]
    }

    /// Length of the recurrent state per row (0: feed-forward).
    pub fn hidden(&self) -> usize {
        self.hidden
    }

    /// The values of head `k` (in the card's order) for row `row`.
    pub fn row_logits(&self, k: usize, row: usize) -> &[f32] {
        let n = self.sizes[k];
        &self.logits[k][row * n..(row + 1) * n]
    }

    /// The next recurrent state of row `row` (empty for a feed-forward policy).
    pub fn row_h_next(&self, row: usize) -> &[f32] {
        &self.h_next[row * self.hidden..(row + 1) * self.hidden]
    }

    /// Greedy decoding of row `row` as [direction, speed, SF, TP] indices: the argmax of each
    /// head (`factorised_argmax`) or the argmax of the one head decoded by
    /// [`ActionSpace::unflatten`] (`flat_argmax`); ties take the lowest index.
    pub fn greedy(&self, row: usize) -> [usize; 4] {
        let a = self.action(row);
        [a.direction, a.speed, a.sf, a.tp]
    }

    /// [`Outputs::greedy`] as an [`Action`].
    pub fn action(&self, row: usize) -> Action {
        match self.decoding {
            Decoding::FactorisedArgmax => {
                let k = |i: usize| argmax(self.row_logits(i, row));
                Action {
                    direction: k(0),
                    speed: k(1),
                    sf: k(2),
                    tp: k(3),
                }
            }
            Decoding::FlatArgmax => self
                .space
                .unflatten(0, argmax(self.row_logits(0, row)))
                .expect("the flat head has flat_len values (checked by the card and run)"),
        }
    }

    /// Whether every value is finite.
    pub fn all_finite(&self) -> bool {
        self.logits
            .iter()
            .chain(std::iter::once(&self.h_next))
            .all(|v| v.iter().all(|x| x.is_finite()))
    }
}

/// Index of the largest value, the lowest index among equals.
pub fn argmax(v: &[f32]) -> usize {
    let mut best = 0;
    for (i, &x) in v.iter().enumerate().skip(1) {
        if x > v[best] {
            best = i;
        }
    }
    best
}

/// An ONNX policy file ready to run. Implementations check the file's interface against the
/// card's (its heads, and the recurrent state if the card declares one) when they load it;
/// `run_raw` takes validated, correctly sized inputs and returns the raw outputs, whose sizes
/// the caller checks.
pub trait Backend: Send + Sync {
    /// `ort` or `tract`.
    fn name(&self) -> &'static str;
    /// Runs one batch: `obs` `[batch, obs_dim]`, `h` `[batch, hidden]` (empty, and not fed,
    /// for a feed-forward policy), `agent` `[batch]`; returns the card's outputs in its order,
    /// flattened: every head, then `h_next` for a recurrent policy.
    fn run_raw(
        &self,
        obs: &[f32],
        h: &[f32],
        agent: &[i64],
        batch: usize,
    ) -> Result<Vec<Vec<f32>>, PolicyError>;
}

/// Which backend to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BackendChoice {
    /// ONNX Runtime when its library is found and loads, else tract.
    #[default]
    Auto,
    Ort,
    Tract,
}

impl std::str::FromStr for BackendChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(BackendChoice::Auto),
            "ort" => Ok(BackendChoice::Ort),
            "tract" => Ok(BackendChoice::Tract),
            other => Err(format!("unknown ONNX backend `{other}` (auto, ort, tract)")),
        }
    }
}

impl std::fmt::Display for BackendChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            BackendChoice::Auto => "auto",
            BackendChoice::Ort => "ort",
            BackendChoice::Tract => "tract",
        })
    }
}

/// Where the ONNX Runtime library is: `ORT_DYLIB_PATH` when set (even if it does not exist:
/// then loading it fails with that path named), else the onnxruntime wheel of a `.venv` found
/// by searching upwards from the current directory and then from the executable's directory
/// (`.venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so*`).
pub fn find_onnxruntime() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("ORT_DYLIB_PATH").filter(|p| !p.is_empty()) {
        return Some(PathBuf::from(p));
    }
    let mut starts = Vec::new();
    if let Ok(d) = std::env::current_dir() {
        starts.push(d);
    }
    if let Some(d) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        starts.push(d);
    }
    starts
        .iter()
        .flat_map(|s| s.ancestors())
        .find_map(|dir| venv_onnxruntime(&dir.join(".venv")))
}

/// The ONNX Runtime library of the onnxruntime wheel in a virtual environment, if any (the
/// highest-versioned file when there are several).
pub fn venv_onnxruntime(venv: &Path) -> Option<PathBuf> {
    let lib = std::fs::read_dir(venv.join("lib")).ok()?;
    let mut found: Vec<PathBuf> = Vec::new();
    for py in lib.flatten() {
        if !py.file_name().to_string_lossy().starts_with("python3") {
            continue;
        }
        let capi = py.path().join("site-packages/onnxruntime/capi");
        let Ok(entries) = std::fs::read_dir(&capi) else {
            continue;
        };
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with("libonnxruntime.so") && e.path().is_file() {
                found.push(e.path());
            }
        }
    }
    found.sort_by_key(|p| version_key(p));
    found.pop()
}

/// Sort key of `libonnxruntime.so[.MAJOR.MINOR.PATCH]`: its numeric version parts.
fn version_key(p: &Path) -> Vec<u64> {
    let name = p.file_name().map(|n| n.to_string_lossy().into_owned());
    name.unwrap_or_default()
        .trim_start_matches("libonnxruntime.so")
        .split('.')
        .filter_map(|x| x.parse().ok())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn argmax_takes_the_lowest_index_among_ties() {
        assert_eq!(argmax(&[0.0, 1.0, 1.0, -2.0]), 1);
        assert_eq!(argmax(&[3.0, 3.0]), 0);
        assert_eq!(argmax(&[-1.0, -0.5, -0.7]), 1);
    }

    #[test]
    fn backend_choice_parses() {
        assert_eq!("auto".parse(), Ok(BackendChoice::Auto));
        assert_eq!("ort".parse(), Ok(BackendChoice::Ort));
        assert_eq!("tract".parse(), Ok(BackendChoice::Tract));
        assert!("cuda"
            .parse::<BackendChoice>()
            .unwrap_err()
            .contains("auto, ort, tract"));
    }

    #[test]
    fn the_venv_library_with_the_highest_version_is_chosen() {
        let dir = std::env::temp_dir().join(format!("glo-policy-venv-{}", std::process::id()));
        let capi = dir.join(".venv/lib/python3.11/site-packages/onnxruntime/capi");
        std::fs::create_dir_all(&capi).unwrap();
        for f in [
            "libonnxruntime.so.1.9.0",
            "libonnxruntime.so.1.31.1",
            "libonnxruntime_providers_shared.so",
        ] {
            std::fs::write(capi.join(f), b"").unwrap();
        }
        let got = venv_onnxruntime(&dir.join(".venv")).unwrap();
        assert_eq!(got.file_name().unwrap(), "libonnxruntime.so.1.31.1");
        assert!(venv_onnxruntime(&dir.join("nothing")).is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
