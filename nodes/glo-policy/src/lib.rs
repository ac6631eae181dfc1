//! Trained GLo policies: an exported actor file `NAME.onnx` and its model card `NAME.json`
//! (written by `policies/glo_train/export.py`), checked against the scenario to fly and run as
//! decentralised [`AgentPolicy`] agents.
//!
//! - [`card`]: the model card (version 2: declared heads, a [`Decoding`], an optional recurrent
//!   state; version 1 is upgraded on read), its self-consistency check, its check against a
//!   [`glo_model::Model`] (observation version and dim, U, action tables: refused with every
//!   differing field named; other scenario keys: reported) and the ONNX file's sha256.
//! - [`backend`]: one [`Backend`] trait over ONNX Runtime ([`ort_backend`], the library loaded
//!   at run time from `ORT_DYLIB_PATH` or the project's `.venv`) and tract ([`tract_backend`],
//!   pure Rust), chosen by [`BackendChoice`] (`auto`: ONNX Runtime when its library is found and
//!   loads, else tract).
//! - [`OnnxPolicy`]: a loaded file, shared by its agents; [`OnnxPolicy::run`] runs a batch.
//! - [`OnnxAgent`]: UAV u's agent: its own recurrent state (if the policy has one), batch 1,
//!   greedy decoding as the card's `decoding` says (an argmax per head, or one argmax over the
//!   flat joint action decoded by [`glo_model::ActionSpace::unflatten`]).
//!
//! Errors: everything that can be checked is checked when the policy is loaded (the card, the
//! hash, the graph's inputs and outputs, and a dry run at batch 1 and 3 whose every output must
//! have the card's shape and be finite), so a policy that loads has the interface `act`
//! relies on. [`AgentPolicy::act`] is infallible; should a run still fail there (ONNX Runtime
//! reporting an error, or non-finite logits for some observation), the agent logs the error
//! with `tracing`, counts it in [`OnnxPolicy::failures`], keeps its recurrent state, and returns
//! the hover action (the straight-ahead direction at the lowest speed, with its previous SF and
//! TP). Callers check `failures()` after an episode and treat a non-zero count as a failed
//! run: `glo episode` does.

// Per-row quantities live in parallel arrays; index loops read best there.
#![allow(clippy::needless_range_loop)]

pub mod backend;
pub mod card;
pub mod error;
pub mod ort_backend;
pub mod tract_backend;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use glo_model::{Action, AgentPolicy, Model};

pub use backend::{argmax, find_onnxruntime, Backend, BackendChoice, Outputs};
pub use card::{card_path, CardCheck, Decoding, Head, ModelCard, Recurrent};
pub use error::{Difference, PolicyError};

struct Inner {
    card: ModelCard,
    onnx: PathBuf,
    backend: Box<dyn Backend>,
    obs_dim: usize,
    /// Length of the recurrent state, 0 for a feed-forward policy.
    hidden: usize,
    /// Length of every output the backend returns: the heads, then `h_next` if recurrent.
    output_sizes: Vec<(String, usize)>,
    /// Direction and speed indices of the hover action (straight ahead, lowest speed).
    hover: (usize, usize),
    failures: AtomicU64,
}

/// A loaded policy file; cheap to clone (the backend is shared).
#[derive(Clone)]
pub struct OnnxPolicy {
    inner: Arc<Inner>,
}

impl std::fmt::Debug for OnnxPolicy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxPolicy")
            .field("name", &self.inner.card.name)
            .field("onnx", &self.inner.onnx)
            .field("backend", &self.inner.backend.name())
            .finish()
    }
}

fn make_backend(
    onnx: &Path,
    card: &ModelCard,
    choice: BackendChoice,
) -> Result<Box<dyn Backend>, PolicyError> {
    let tract = || -> Result<Box<dyn Backend>, PolicyError> {
        Ok(Box::new(tract_backend::TractBackend::load(onnx, card)?))
    };
    match choice {
        BackendChoice::Tract => tract(),
        BackendChoice::Ort => {
            let lib = find_onnxruntime().ok_or_else(|| {
                PolicyError::OrtUnavailable(
                    "no library found: set ORT_DYLIB_PATH, or install the onnxruntime wheel in \
                     the project's .venv (bash scripts/setup.sh)"
                        .into(),
                )
            })?;
            Ok(Box::new(ort_backend::OrtBackend::load(&lib, onnx, card)?))
        }
        BackendChoice::Auto => match find_onnxruntime() {
            None => {
                tracing::info!("ONNX Runtime library not found; using tract");
                tract()
            }
            Some(lib) => match ort_backend::OrtBackend::load(&lib, onnx, card) {
                Ok(b) => Ok(Box::new(b)),
                Err(e @ PolicyError::OrtUnavailable(_)) => {
                    tracing::warn!(error = %e, "using tract");
                    tract()
                }
                Err(e) => Err(e),
            },
        },
    }
}

impl OnnxPolicy {
    /// Opens `onnx` and its card (`onnx` with `.json`) without a scenario: the card must be
    /// well formed and consistent, the file's sha256 the card's, and the backend must load it
    /// and pass the dry run.
    pub fn open(onnx: &Path, choice: BackendChoice) -> Result<OnnxPolicy, PolicyError> {
        let card = ModelCard::read(&card_path(onnx))?;
        OnnxPolicy::from_card(onnx, card, choice)
    }

    /// Opens `onnx` to fly `model`: as [`OnnxPolicy::open`], after refusing a card whose
    /// observation layout, U or action tables differ from the model's. The returned check lists
    /// the other scenario keys that differ (to log as a warning).
    pub fn load(
        onnx: &Path,
        model: &Model,
        choice: BackendChoice,
    ) -> Result<(OnnxPolicy, CardCheck), PolicyError> {
        let path = card_path(onnx);
        let card = ModelCard::read(&path)?;
        let check = card.check_against(&path, model)?;
        Ok((OnnxPolicy::from_card(onnx, card, choice)?, check))
    }

    fn from_card(
        onnx: &Path,
        card: ModelCard,
        choice: BackendChoice,
    ) -> Result<OnnxPolicy, PolicyError> {
        card.verify_onnx(onnx)?;
        let expected = Path::new(&card.onnx.file);
        if onnx.file_name() != Some(expected.as_os_str()) {
            tracing::warn!(card_file = %card.onnx.file, onnx = %onnx.display(),
                "the card names another ONNX file (its sha256 matches)");
        }
        let backend = make_backend(onnx, &card, choice)?;
        let p = OnnxPolicy::with_backend(card, onnx, backend)?;
        tracing::info!(policy = %p.name(), backend = %p.backend_name(), onnx = %onnx.display(), "policy loaded");
        Ok(p)
    }

    /// A policy over any backend (e.g. one of another runtime, or a test double), after the
    /// same dry run as [`OnnxPolicy::open`]; `onnx` names the file in errors. The card is
    /// checked for consistency, not against a scenario or the file's hash.
    pub fn with_backend(
        card: ModelCard,
        onnx: &Path,
        backend: Box<dyn Backend>,
    ) -> Result<OnnxPolicy, PolicyError> {
        card.check_consistency(&card_path(onnx))?;
        let a = &card.actions;
        let hover_dir = (0..a.direction_deg.len())
            .min_by(|&i, &j| {
                a.direction_deg[i]
                    .abs()
                    .total_cmp(&a.direction_deg[j].abs())
            })
            .unwrap_or(0);
        let hover_speed = (0..a.speed_mps.len())
            .min_by(|&i, &j| a.speed_mps[i].total_cmp(&a.speed_mps[j]))
            .unwrap_or(0);
        let p = OnnxPolicy {
            inner: Arc::new(Inner {
                obs_dim: card.observation.dim,
                hidden: card.state_len(),
                output_sizes: card.expected_outputs(),
                hover: (hover_dir, hover_speed),
                onnx: onnx.to_path_buf(),
                backend,
                card,
                failures: AtomicU64::new(0),
            }),
        };
        p.dry_run()?;
        Ok(p)
    }

    /// Runs batch 1 on zeros and batch 3 on fixed pseudo-random inputs mixing the UAVs: every
    /// output must have its shape (checked by `run`) and be finite.
    fn dry_run(&self) -> Result<(), PolicyError> {
        let (d, hd, n) = (self.inner.obs_dim, self.inner.hidden, self.n_agents());
        let failed = |batch: usize, message: String| PolicyError::Interface {
            backend: self.backend_name(),
            path: self.inner.onnx.clone(),
            message: format!("the dry run at batch {batch} failed: {message}"),
        };
        let detail = |e: PolicyError| match e {
            PolicyError::Run { message, .. } => message,
            other => other.to_string(),
        };
        let out = self
            .run(&vec![0.0; d], &vec![0.0; hd], &[0], 1)
            .map_err(|e| failed(1, detail(e)))?;
        let mut x = 0x9e37_79b9_u32;
        let mut noise = |len: usize| -> Vec<f32> {
            (0..len)
                .map(|_| {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    (x as f32 / u32::MAX as f32) * 2.0 - 1.0
                })
                .collect()
        };
        let b = 3;
        let agents: Vec<i64> = (0..b).map(|i| (i % n) as i64).collect();
        let out3 = self
            .run(&noise(b * d), &noise(b * hd), &agents, b)
            .map_err(|e| failed(b, detail(e)))?;
        for (batch, o) in [(1, &out), (b, &out3)] {
            if !o.all_finite() {
                return Err(failed(batch, "non-finite outputs".into()));
            }
        }
        Ok(())
    }

    /// The model card.
    pub fn card(&self) -> &ModelCard {
        &self.inner.card
    }

    /// The card's name (what summaries call the policy).
    pub fn name(&self) -> &str {
        &self.inner.card.name
    }

    /// The backend that runs it: `ort` or `tract`.
    pub fn backend_name(&self) -> &'static str {
        self.inner.backend.name()
    }

    /// U.
    pub fn n_agents(&self) -> usize {
        self.inner.card.n_agents
    }

    /// Length of o_u.
    pub fn obs_dim(&self) -> usize {
        self.inner.obs_dim
    }

    /// Length of the recurrent state per row (0 for a feed-forward policy).
    pub fn hidden(&self) -> usize {
        self.inner.hidden
    }

    /// Whether the policy carries a recurrent state between steps.
    pub fn is_recurrent(&self) -> bool {
        self.inner.card.recurrent.is_some()
    }

    /// How actions are decoded from the heads.
    pub fn decoding(&self) -> Decoding {
        self.inner.card.decoding
    }

    /// Steps at which an agent's run failed and it hovered instead (see the crate docs).
    pub fn failures(&self) -> u64 {
        self.inner.failures.load(Ordering::Relaxed)
    }

    /// Runs one batch: `obs` `[batch, obs_dim]`, `h` `[batch, hidden]` (empty for a
    /// feed-forward policy) and `agent` `[batch]` (UAV indices), row-major; checks the input
    /// sizes and agent indices, and the number and size of the outputs.
    pub fn run(
        &self,
        obs: &[f32],
        h: &[f32],
        agent: &[i64],
        batch: usize,
    ) -> Result<Outputs, PolicyError> {
        let i = &self.inner;
        if batch == 0 {
            return Err(PolicyError::EmptyBatch);
        }
        for (what, expected, got) in [
            ("obs", batch * i.obs_dim, obs.len()),
            ("h", batch * i.hidden, h.len()),
            ("agent", batch, agent.len()),
        ] {
            if expected != got {
                return Err(PolicyError::Input {
                    what,
                    expected,
                    got,
                });
            }
        }
        let n = self.n_agents();
        if let Some((row, &value)) = agent
            .iter()
            .enumerate()
            .find(|(_, &a)| a < 0 || a as usize >= n)
        {
            return Err(PolicyError::Agent {
                row,
                value,
                n_agents: n,
            });
        }
        let mut outs = i.backend.run_raw(obs, h, agent, batch)?;
        let run_err = |message: String| PolicyError::Run {
            backend: i.backend.name(),
            message,
        };
        if outs.len() != i.output_sizes.len() {
            let names: Vec<&str> = i.output_sizes.iter().map(|(k, _)| k.as_str()).collect();
            return Err(run_err(format!(
                "the backend returned {} outputs, expected {} ({})",
                outs.len(),
                names.len(),
                names.join(", ")
            )));
        }
        for (v, (name, n)) in outs.iter().zip(&i.output_sizes) {
            if v.len() != batch * n {
                return Err(run_err(format!(
                    "output {name} has {} values, expected {batch} x {n}",
                    v.len()
                )));
            }
        }
        let h_next = if i.hidden > 0 {
            outs.pop().expect("sizes checked")
        } else {
            Vec::new()
        };
        let card = &i.card;
        Ok(Outputs::new(
            batch,
            card.heads.iter().map(|h| h.n).collect(),
            outs,
            i.hidden,
            h_next,
            card.decoding,
            card.action_space(),
        ))
    }

    /// The agent of UAV `uav` (panics unless `uav < n_agents()`).
    pub fn agent(&self, uav: usize) -> OnnxAgent {
        assert!(uav < self.n_agents(), "UAV {uav} of {}", self.n_agents());
        let mut a = OnnxAgent {
            policy: self.clone(),
            uav,
            h: vec![0.0; self.inner.hidden],
            last: Action::default(),
        };
        a.reset(0);
        a
    }

    /// One agent per UAV, sharing this policy's backend.
    pub fn agents(&self) -> Vec<Box<dyn AgentPolicy>> {
        (0..self.n_agents())
            .map(|u| Box::new(self.agent(u)) as Box<dyn AgentPolicy>)
            .collect()
    }
}

/// UAV u's agent of an [`OnnxPolicy`]: its own recurrent state (zeros at `reset`; none for a
/// feed-forward policy), batch 1, greedy decoding as the card's `decoding` says.
pub struct OnnxAgent {
    policy: OnnxPolicy,
    uav: usize,
    h: Vec<f32>,
    last: Action,
}

impl OnnxAgent {
    /// The recurrent state the next `act` starts from (empty for a feed-forward policy).
    pub fn hidden_state(&self) -> &[f32] {
        &self.h
    }

    fn hover(&self) -> Action {
        let (direction, speed) = self.policy.inner.hover;
        Action {
            direction,
            speed,
            ..self.last
        }
    }
}

impl AgentPolicy for OnnxAgent {
    fn name(&self) -> &'static str {
        "onnx"
    }

    fn reset(&mut self, _episode: u64) {
        self.h.fill(0.0);
        self.last = Action::default();
        self.last = self.hover();
    }

    fn act(&mut self, obs: &[f32]) -> Action {
        let result = self
            .policy
            .run(obs, &self.h, &[self.uav as i64], 1)
            .and_then(|o| {
                if o.all_finite() {
                    Ok(o)
                } else {
                    Err(PolicyError::Run {
                        backend: self.policy.backend_name(),
                        message: "non-finite outputs".into(),
                    })
                }
            });
        match result {
            Ok(out) => {
                self.h.copy_from_slice(out.row_h_next(0));
                self.last = out.action(0);
                self.last
            }
            Err(e) => {
                self.policy.inner.failures.fetch_add(1, Ordering::Relaxed);
                tracing::error!(uav = self.uav, policy = %self.policy.name(), error = %e,
                    "the policy failed; this UAV hovers this step");
                self.hover()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::AtomicBool;

    use glo_model::{ActionSpace, Scenario};

    use super::*;

    /// Logits peaking at `obs[k]` (mod n) for component k, plus the agent index on direction
    /// (with `flat`: one head peaking at the flat index of those four); h_next = h + 1 unless
    /// `feed_forward`. `fail` makes a run fail; `nan` and `short` spoil its outputs; `state`
    /// returns h_next even for a feed-forward card.
    #[derive(Default)]
    struct Mock {
        fail: Arc<AtomicBool>,
        nan: Arc<AtomicBool>,
        short: bool,
        flat: bool,
        feed_forward: bool,
        state: bool,
        nvec: [usize; 4],
    }

    impl Backend for Mock {
        fn name(&self) -> &'static str {
            "mock"
        }
        fn run_raw(
            &self,
            obs: &[f32],
            h: &[f32],
            agent: &[i64],
            batch: usize,
        ) -> Result<Vec<Vec<f32>>, PolicyError> {
            if self.fail.load(Ordering::Relaxed) {
                return Err(PolicyError::Run {
                    backend: "mock",
                    message: "boom".into(),
                });
            }
            let d = obs.len() / batch;
            let space = ActionSpace { nvec: self.nvec };
            let peak = |n: usize, target: usize| {
                (0..n).map(move |j| -((j as f32) - target as f32).powi(2))
            };
            let mut out: Vec<Vec<f32>> = vec![Vec::new(); if self.flat { 1 } else { 4 }];
            for r in 0..batch {
                let t: Vec<usize> = (0..4)
                    .map(|k| {
                        let mut target = obs[r * d + k].max(0.0) as usize;
                        if k == 0 {
                            target += agent[r] as usize;
                        }
                        target % self.nvec[k]
                    })
                    .collect();
                if self.flat {
                    let a = Action {
                        direction: t[0],
                        speed: t[1],
                        sf: t[2],
                        tp: t[3],
                    };
                    out[0].extend(peak(space.flat_len(), space.flatten(&a)));
                } else {
                    for k in 0..4 {
                        out[k].extend(peak(self.nvec[k], t[k]));
                    }
                }
            }
            if !self.feed_forward || self.state {
                out.push(h.iter().map(|x| x + 1.0).collect());
            }
            let k = |factorised: usize| if self.flat { 0 } else { factorised };
            if self.nan.load(Ordering::Relaxed) {
                out[k(1)][0] = f32::NAN;
            }
            if self.short {
                out[k(2)].pop();
            }
            Ok(out)
        }
    }

    fn model() -> Model {
        Model::new(Scenario::default()).unwrap()
    }

    fn policy(mock: Mock) -> Result<OnnxPolicy, PolicyError> {
        let m = model();
        let decoding = if mock.flat {
            Decoding::FlatArgmax
        } else {
            Decoding::FactorisedArgmax
        };
        let hidden = (!mock.feed_forward).then_some(128);
        let card =
            ModelCard::describe_as(&m, "mock", "mock.onnx", &"0".repeat(64), decoding, hidden);
        let mock = Mock {
            nvec: m.actions.nvec,
            ..mock
        };
        OnnxPolicy::with_backend(card, Path::new("mock.onnx"), Box::new(mock))
    }

    #[test]
    fn agents_decode_greedily_and_carry_their_own_hidden_state() {
        let p = policy(Mock::default()).unwrap();
        let d = p.obs_dim();
        let mut obs = vec![0.0f32; d];
        obs[..4].copy_from_slice(&[3.0, 2.0, 5.0, 1.0]);
        let mut agents: Vec<OnnxAgent> = (0..2).map(|u| p.agent(u)).collect();
        let a0 = agents[0].act(&obs);
        let a1 = agents[1].act(&obs);
        assert_eq!((a0.direction, a0.speed, a0.sf, a0.tp), (3, 2, 5, 1));
        assert_eq!(a1.direction, 4, "UAV 1's row carries agent = 1");
        agents[0].act(&obs);
        assert!(agents[0].hidden_state().iter().all(|&x| x == 2.0));
        assert!(agents[1].hidden_state().iter().all(|&x| x == 1.0));
        agents[0].reset(1);
        assert!(agents[0].hidden_state().iter().all(|&x| x == 0.0));
        assert_eq!(p.failures(), 0);
    }

    #[test]
    fn a_run_that_fails_in_act_hovers_logs_and_counts() {
        let fail = Arc::new(AtomicBool::new(false));
        let nan = Arc::new(AtomicBool::new(false));
        let p = policy(Mock {
            fail: Arc::clone(&fail),
            nan: Arc::clone(&nan),
            ..Mock::default()
        })
        .unwrap();
        let m = model();
        let mut obs = vec![0.0f32; p.obs_dim()];
        obs[..4].copy_from_slice(&[1.0, 4.0, 3.0, 2.0]);
        let mut a = p.agent(0);
        let first = a.act(&obs);
        fail.store(true, Ordering::Relaxed);
        let hover = a.act(&obs);
        let straight = m
            .mobility
            .directions_rad
            .iter()
            .position(|&r| r.abs() < 1e-12)
            .unwrap();
        assert_eq!((hover.direction, hover.speed), (straight, 0));
        assert_eq!(
            (hover.sf, hover.tp),
            (first.sf, first.tp),
            "keeps its SF and TP"
        );
        assert!(
            a.hidden_state().iter().all(|&x| x == 1.0),
            "h is kept on failure"
        );
        fail.store(false, Ordering::Relaxed);
        nan.store(true, Ordering::Relaxed);
        assert_eq!(a.act(&obs).speed, 0);
        assert_eq!(p.failures(), 2);
        // An observation of the wrong length is a failure too, never a panic.
        nan.store(false, Ordering::Relaxed);
        assert_eq!(a.act(&obs[1..]).speed, 0);
        assert_eq!(p.failures(), 3);
    }

    #[test]
    fn bad_outputs_are_refused_at_load() {
        let e = policy(Mock {
            short: true,
            ..Mock::default()
        })
        .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("dry run at batch 1") && msg.contains("output sf has 5 values"),
            "{msg}"
        );
        let e = policy(Mock {
            nan: Arc::new(AtomicBool::new(true)),
            ..Mock::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("non-finite"), "{e}");
        let e = policy(Mock {
            fail: Arc::new(AtomicBool::new(true)),
            ..Mock::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("boom"), "{e}");
    }

    #[test]
    fn run_checks_its_inputs() {
        let p = policy(Mock::default()).unwrap();
        let (d, h) = (p.obs_dim(), p.hidden());
        let e = p.run(&vec![0.0; d], &vec![0.0; h], &[0], 2).unwrap_err();
        assert!(
            e.to_string().contains("obs: expected 204 values, got 102"),
            "{e}"
        );
        let e = p.run(&vec![0.0; d], &vec![0.0; h], &[2], 1).unwrap_err();
        assert!(e.to_string().contains("agent[0] = 2"), "{e}");
        assert!(matches!(
            p.run(&[], &[], &[], 0),
            Err(PolicyError::EmptyBatch)
        ));
        let out = p
            .run(&vec![0.0; 2 * d], &vec![0.0; 2 * h], &[0, 1], 2)
            .unwrap();
        assert_eq!(out.greedy(0), [0, 0, 0, 0]);
        assert_eq!(out.greedy(1), [1, 0, 0, 0]);
    }

    #[test]
    fn flat_and_feed_forward_policies_decode_the_same_actions() {
        let d = model().obs.dim();
        let mut obs = vec![0.0f32; d];
        obs[..4].copy_from_slice(&[3.0, 2.0, 5.0, 1.0]);
        let mut seen = Vec::new();
        for (flat, feed_forward) in [(false, false), (true, false), (false, true), (true, true)] {
            let p = policy(Mock {
                flat,
                feed_forward,
                ..Mock::default()
            })
            .unwrap();
            assert_eq!(p.is_recurrent(), !feed_forward);
            assert_eq!(p.hidden(), if feed_forward { 0 } else { 128 });
            let mut a0 = p.agent(0);
            let mut a1 = p.agent(1);
            let (x, y) = (a0.act(&obs), a1.act(&obs));
            assert_eq!(a0.hidden_state().len(), p.hidden());
            seen.push((x, y));
            let out = p
                .run(
                    &[obs.clone(), obs.clone()].concat(),
                    &vec![0.0; 2 * p.hidden()],
                    &[0, 1],
                    2,
                )
                .unwrap();
            assert_eq!(out.greedy(1), [4, 2, 5, 1]);
            assert_eq!(out.n_heads(), if flat { 1 } else { 4 });
            assert_eq!(out.row_h_next(0).len(), p.hidden());
        }
        assert_eq!(seen[0].0.direction, 3);
        assert!(seen.iter().all(|s| *s == seen[0]), "{seen:?}");
        // A feed-forward policy takes no state.
        let p = policy(Mock {
            feed_forward: true,
            ..Mock::default()
        })
        .unwrap();
        let e = p.run(&obs, &[0.0; 128], &[0], 1).unwrap_err();
        assert!(
            e.to_string().contains("h: expected 0 values, got 128"),
            "{e}"
        );
    }

    #[test]
    fn a_backend_with_other_outputs_than_the_card_is_refused_at_load() {
        let e = policy(Mock {
            feed_forward: true,
            state: true,
            ..Mock::default()
        })
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("the backend returned 5 outputs, expected 4 (direction, speed, sf, tp)"),
            "{e}"
        );
        let e = policy(Mock {
            flat: true,
            short: true,
            ..Mock::default()
        })
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("output q has 3059 values, expected 1 x 3060"),
            "{e}"
        );
    }
}
