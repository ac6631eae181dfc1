//! The tract backend (pure Rust, `tract-onnx`): handles the torch exports at opset 17 (the GRU
//! actors, and feed-forward and flat-head policies). The graph is typed with a symbolic batch `B` and optimised once; each batch
//! size gets its own plan (the symbolic graph concretised to that size and optimised again),
//! built on first use and cached, so an agent (batch 1) and a batch run share nothing mutable.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use tract_onnx::prelude::*;

use crate::backend::Backend;
use crate::card::{ModelCard, AGENT_INPUT};
use crate::error::PolicyError;

const NAME: &str = "tract";

type Plan = Arc<TypedRunnableModel>;

/// A policy file loaded into tract.
pub struct TractBackend {
    path: PathBuf,
    /// The typed, decluttered graph with the symbolic batch.
    typed: TypedModel,
    batch: Symbol,
    /// Input positions of the card's inputs (obs, h if recurrent, agent), in that order.
    input_order: Vec<usize>,
    /// Output positions of the card's outputs (its heads, then h_next if recurrent).
    output_order: Vec<usize>,
    /// Whether the graph takes the recurrent state `h`.
    recurrent: bool,
    plans: Mutex<HashMap<usize, Plan>>,
}

fn msg(e: impl std::fmt::Display) -> String {
    // tract errors carry their context chain in the alternate form.
    format!("{e:#}")
}

impl TractBackend {
    /// Loads `onnx`, fixes its input facts to the card's interface with a symbolic batch (`h`
    /// only when the card declares a recurrent state), and checks its output facts (the card's
    /// heads and `h_next`: names, f32, `[batch, n]`).
    pub fn load(onnx: &Path, card: &ModelCard) -> Result<TractBackend, PolicyError> {
        let load_err = |message: String| PolicyError::Load {
            backend: NAME,
            path: onnx.to_path_buf(),
            message,
        };
        let iface = |message: String| PolicyError::Interface {
            backend: NAME,
            path: onnx.to_path_buf(),
            message,
        };
        let mut model = tract_onnx::onnx()
            .model_for_path(onnx)
            .map_err(|e| load_err(msg(e)))?;
        let batch = model.sym("B");
        let names = |outlets: &[OutletId], m: &InferenceModel| -> Vec<String> {
            outlets
                .iter()
                .map(|&o| {
                    // ONNX graph outputs are outlet labels; inputs are source nodes.
                    m.outlet_label(o)
                        .map_or_else(|| m.node(o.node).name.clone(), str::to_string)
                })
                .collect()
        };
        let in_names = names(model.input_outlets().map_err(|e| load_err(msg(e)))?, &model);
        let out_names = names(
            model.output_outlets().map_err(|e| load_err(msg(e)))?,
            &model,
        );
        let position = |names: &[String], want: &[&str], kind: &str| {
            let refuse = || iface(format!("{kind}s are {names:?}, expected {want:?}"));
            if names.len() != want.len() {
                return Err(refuse());
            }
            want.iter()
                .map(|w| names.iter().position(|n| n == w).ok_or_else(refuse))
                .collect::<Result<Vec<usize>, PolicyError>>()
        };
        let want_in = card.expected_inputs();
        let want_out = card.expected_outputs();
        let in_want: Vec<&str> = want_in.iter().map(|w| w.0).collect();
        let out_want: Vec<&str> = want_out.iter().map(|w| w.0.as_str()).collect();
        let ins = position(&in_names, &in_want, "input")?;
        let outs = position(&out_names, &out_want, "output")?;
        for (&(name, size), &ix) in want_in.iter().zip(&ins) {
            let shape: Vec<TDim> = std::iter::once(batch.to_dim())
                .chain(size.map(|s| s.to_dim()))
                .collect();
            let fact: InferenceFact = if name == AGENT_INPUT {
                i64::fact(&shape).into()
            } else {
                f32::fact(&shape).into()
            };
            model = model.with_input_fact(ix, fact).map_err(|e| iface(msg(e)))?;
        }
        let typed = model
            .into_typed()
            .and_then(|m| m.into_decluttered())
            .map_err(|e| iface(msg(e)))?;
        for ((name, n), &ix) in want_out.iter().zip(&outs) {
            let fact = typed.output_fact(ix).map_err(|e| iface(msg(e)))?;
            let dims = fact.shape.dims();
            let fits = fact.datum_type == f32::datum_type()
                && dims.len() == 2
                && dims[0] == batch.to_dim()
                && dims[1] == n.to_dim();
            if !fits {
                return Err(iface(format!(
                    "output {name} is {fact:?}, expected f32 [B, {n}] (B: the batch)"
                )));
            }
        }
        Ok(TractBackend {
            path: onnx.to_path_buf(),
            typed,
            batch,
            input_order: ins,
            output_order: outs,
            recurrent: card.recurrent.is_some(),
            plans: Mutex::new(HashMap::new()),
        })
    }

    /// The plan of batch size `batch`, built on first use.
    fn plan(&self, batch: usize) -> Result<Plan, PolicyError> {
        let mut plans = self.plans.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(p) = plans.get(&batch) {
            return Ok(Arc::clone(p));
        }
        let values = HashMap::from([(self.batch.clone(), (batch as i64).to_dim())]);
        let plan = self
            .typed
            .set_symbols(&values)
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| PolicyError::Load {
                backend: NAME,
                path: self.path.clone(),
                message: format!("planning batch size {batch}: {}", msg(e)),
            })?;
        plans.insert(batch, Arc::clone(&plan));
        Ok(plan)
    }
}

impl Backend for TractBackend {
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
        let err = |e: TractError| PolicyError::Run {
            backend: NAME,
            message: msg(e),
        };
        let plan = self.plan(batch)?;
        let obs_dim = obs.len() / batch.max(1);
        let mut tensors = vec![Tensor::from_shape(&[batch, obs_dim], obs).map_err(err)?];
        if self.recurrent {
            let hidden = h.len() / batch.max(1);
            tensors.push(Tensor::from_shape(&[batch, hidden], h).map_err(err)?);
        }
        tensors.push(Tensor::from_shape(&[batch], agent).map_err(err)?);
        let mut slots: Vec<Option<Tensor>> = vec![None; self.input_order.len()];
        for (t, &ix) in tensors.into_iter().zip(&self.input_order) {
            slots[ix] = Some(t);
        }
        let inputs: TVec<TValue> = slots
            .into_iter()
            .map(|t| t.expect("distinct input positions").into_tvalue())
            .collect();
        let out = plan.run(inputs).map_err(err)?;
        let mut res = Vec::with_capacity(self.output_order.len());
        for &ix in &self.output_order {
            let t = out.get(ix).ok_or_else(|| PolicyError::Run {
                backend: NAME,
                message: format!("the plan returned {} outputs", out.len()),
            })?;
            let data = t
                .try_as_plain_ram()
                .and_then(|v| v.as_slice::<f32>().map(<[f32]>::to_vec))
                .map_err(err)?;
            res.push(data);
        }
        Ok(res)
    }
}
