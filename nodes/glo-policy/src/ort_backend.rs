//! The ONNX Runtime backend (`ort`, `load-dynamic`): the shared library is loaded once per
//! process at run time, from `ORT_DYLIB_PATH` or the project's `.venv` (see
//! [`crate::backend::find_onnxruntime`]); nothing is downloaded or linked at build time.

use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use ort::logging::LogLevel;
use ort::session::Session;
use ort::value::{TensorElementType, TensorRef, ValueType};

use crate::backend::Backend;
use crate::card::{ModelCard, AGENT_INPUT, OBS_INPUT, STATE_INPUT};
use crate::error::PolicyError;

const NAME: &str = "ort";

struct Runtime {
    build_info: String,
    env: ort::environment::Environment,
}

/// The library this process loaded (or failed to load) ONNX Runtime from, and the outcome.
static RUNTIME: OnceLock<(PathBuf, Result<Runtime, String>)> = OnceLock::new();

/// Loads ONNX Runtime from `lib` (once per process: the first call decides, and a later call
/// naming another file is refused) and returns the process's environment and the library's
/// build information.
pub fn load_runtime(
    lib: &Path,
) -> Result<(&'static ort::environment::Environment, String), PolicyError> {
    let (path, r) = RUNTIME.get_or_init(|| {
        let load = || -> Result<Runtime, String> {
            let builder = ort::init_from(lib).map_err(|e| e.to_string())?;
            let env = builder
                .with_name("glo")
                .build()
                .map_err(|e| e.to_string())?;
            // ONNX Runtime narrates every session it builds at info level; keep its warnings.
            env.set_log_level(LogLevel::Warning);
            // (`ort::load_dynamic` logs the library's version at info level.)
            let build_info = ort::info().to_string();
            Ok(Runtime { build_info, env })
        };
        (lib.to_path_buf(), load())
    });
    if path != lib {
        return Err(PolicyError::OrtUnavailable(format!(
            "this process already chose ONNX Runtime at {}, not {}",
            path.display(),
            lib.display()
        )));
    }
    match r {
        Ok(rt) => Ok((&rt.env, rt.build_info.clone())),
        Err(e) => Err(PolicyError::OrtUnavailable(format!(
            "loading {}: {e}",
            lib.display()
        ))),
    }
}

/// One ONNX Runtime session of a policy file. `Session::run` takes `&mut self`, so the session
/// sits behind a mutex; the agents of one policy share it.
pub struct OrtBackend {
    session: Mutex<Session>,
    /// Whether the graph takes the recurrent state `h`.
    recurrent: bool,
    /// The outputs to return, in the card's order (its heads, then `h_next` if recurrent).
    outputs: Vec<String>,
}

fn tensor_of(v: &ValueType) -> Option<(TensorElementType, Vec<i64>)> {
    match v {
        ValueType::Tensor { ty, shape, .. } => Some((*ty, shape.iter().copied().collect())),
        _ => None,
    }
}

impl OrtBackend {
    /// Opens `onnx` with the library `lib` and checks that its inputs and outputs are the
    /// card's (its heads, and `h`/`h_next` exactly when it declares a recurrent state): names,
    /// element types, and every dimension but the (dynamic) batch.
    pub fn load(lib: &Path, onnx: &Path, card: &ModelCard) -> Result<OrtBackend, PolicyError> {
        let (env, build_info) = load_runtime(lib)?;
        let load_err = |message: String| PolicyError::Load {
            backend: NAME,
            path: onnx.to_path_buf(),
            message,
        };
        let session = Session::builder(env)
            .map_err(|e| load_err(e.to_string()))?
            .with_intra_threads(1)
            .map_err(|e| load_err(e.to_string()))?
            .with_log_level(LogLevel::Warning)
            .map_err(|e| load_err(e.to_string()))?
            .commit_from_file(onnx)
            .map_err(|e| load_err(e.to_string()))?;
        let iface = |message: String| PolicyError::Interface {
            backend: NAME,
            path: onnx.to_path_buf(),
            message,
        };
        let want_in: Vec<(String, TensorElementType, Vec<i64>)> = card
            .expected_inputs()
            .into_iter()
            .map(|(name, size)| {
                let ty = if name == AGENT_INPUT {
                    TensorElementType::Int64
                } else {
                    TensorElementType::Float32
                };
                let shape = std::iter::once(-1).chain(size.map(|s| s as i64)).collect();
                (name.to_string(), ty, shape)
            })
            .collect();
        let want_out: Vec<(String, TensorElementType, Vec<i64>)> = card
            .expected_outputs()
            .into_iter()
            .map(|(name, n)| (name, TensorElementType::Float32, vec![-1, n as i64]))
            .collect();
        for (kind, outlets, want) in [
            ("input", session.inputs(), &want_in[..]),
            ("output", session.outputs(), &want_out[..]),
        ] {
            let names: Vec<&str> = outlets.iter().map(|o| o.name()).collect();
            if names.len() != want.len() || want.iter().any(|w| !names.contains(&w.0.as_str())) {
                let expected: Vec<&str> = want.iter().map(|w| w.0.as_str()).collect();
                return Err(iface(format!(
                    "{kind}s are {names:?}, expected {expected:?}"
                )));
            }
            for o in outlets {
                let w = want.iter().find(|w| w.0 == o.name()).expect("name checked");
                let Some((ty, shape)) = tensor_of(o.dtype()) else {
                    return Err(iface(format!("{kind} {} is not a tensor", o.name())));
                };
                // The batch dimension is dynamic (-1); every other one must be the card's.
                let fits = ty == w.1
                    && shape.len() == w.2.len()
                    && shape.iter().zip(&w.2).skip(1).all(|(a, b)| a == b);
                if !fits {
                    return Err(iface(format!(
                        "{kind} {} is {ty:?} {shape:?}, expected {:?} {:?} (-1: the batch)",
                        o.name(),
                        w.1,
                        w.2
                    )));
                }
            }
        }
        tracing::debug!(onnx = %onnx.display(), library = %lib.display(), %build_info, "ONNX Runtime session ready");
        Ok(OrtBackend {
            session: Mutex::new(session),
            recurrent: card.recurrent.is_some(),
            outputs: want_out.into_iter().map(|w| w.0).collect(),
        })
    }
}

impl Backend for OrtBackend {
    fn name(&self) -> &'static str {
        NAME
    }

    fn run_raw(
        &self,
        obs: &[f32],
        h: &[f32],
        agent: &[i64],
        batch: usize,
    ) -> Result<Vec<Vec<f32>>, PolicyError> {
        let err = |e: ort::Error| PolicyError::Run {
            backend: NAME,
            message: e.to_string(),
        };
        let obs_dim = obs.len() / batch.max(1);
        let hidden = h.len() / batch.max(1);
        let obs_t = TensorRef::from_array_view(([batch, obs_dim], obs)).map_err(err)?;
        let agent_t = TensorRef::from_array_view(([batch], agent)).map_err(err)?;
        let mut session = self.session.lock().unwrap_or_else(|p| p.into_inner());
        let out = if self.recurrent {
            let h_t = TensorRef::from_array_view(([batch, hidden], h)).map_err(err)?;
            session
                .run(ort::inputs![OBS_INPUT => obs_t, STATE_INPUT => h_t, AGENT_INPUT => agent_t])
        } else {
            session.run(ort::inputs![OBS_INPUT => obs_t, AGENT_INPUT => agent_t])
        }
        .map_err(err)?;
        let mut res = Vec::with_capacity(self.outputs.len());
        for name in &self.outputs {
            let value = out.get(name.as_str()).ok_or_else(|| PolicyError::Run {
                backend: NAME,
                message: format!("no output {name}"),
            })?;
            let (_, data) = value.try_extract_tensor::<f32>().map_err(err)?;
            res.push(data.to_vec());
        }
        Ok(res)
    }
}
