//! Many environments stepped together into flat, preallocated buffers, for training.
//!
//! Environment i of a batch is exactly `Env::new(model, i)`: stepping it alone with the same
//! actions gives the same numbers bit for bit. An environment whose episode ends is reset at
//! once (its next episode's streams follow from the episode number); the step's figures and the
//! ended episode's summary stay in the buffers.

use std::sync::Arc;

use crate::action::Action;
use crate::env::{Env, EpisodeSummary, Model};
use crate::error::ModelError;

/// A batch of `n` environments of one scenario.
#[derive(Debug, Clone)]
pub struct BatchEnv {
    model: Arc<Model>,
    envs: Vec<Env>,
    actions: Vec<Action>,
    /// o_u[t], n x U x obs_dim.
    pub obs: Vec<f32>,
    /// s[t], n x state_dim.
    pub state: Vec<f32>,
    /// R_u of the last step, n x U.
    pub reward: Vec<f32>,
    /// r[t] of the last step, n.
    pub team_reward: Vec<f32>,
    /// Whether the last step ended the episode (the environment has been reset since), n.
    pub done: Vec<bool>,
    /// Per-step figures of the last step: n, or n x U.
    pub ee_sys: Vec<f64>,
    pub ee_global: Vec<f64>,
    pub rate_bps: Vec<f64>,
    pub ed_power_w: Vec<f64>,
    pub ed_tx_power_w: Vec<f64>,
    pub associated: Vec<u32>,
    pub decoded: Vec<u32>,
    pub p_prop_w: Vec<f64>,
    pub collision: Vec<bool>,
    pub d_cs_m: Vec<f64>,
    /// Summary of each environment's last finished episode (valid once one has finished; all
    /// zero before), n; its `EpisodeSummary::metrics` are what a binding reports.
    pub finals: Vec<EpisodeSummary>,
    /// Number of episodes each environment has finished.
    pub episodes_done: Vec<u64>,
}

impl BatchEnv {
    /// `n` environments (indices 0..n) of a scenario, each at the start of its first episode.
    pub fn new(model: Arc<Model>, n: usize) -> BatchEnv {
        let (u, od, sd) = (model.n_uavs(), model.obs.dim(), model.state.dim());
        let envs = (0..n)
            .map(|i| Env::new(Arc::clone(&model), i as u64))
            .collect();
        let mut b = BatchEnv {
            envs,
            actions: vec![Action::default(); n * u],
            obs: vec![0.0; n * u * od],
            state: vec![0.0; n * sd],
            reward: vec![0.0; n * u],
            team_reward: vec![0.0; n],
            done: vec![false; n],
            ee_sys: vec![0.0; n],
            ee_global: vec![0.0; n],
            rate_bps: vec![0.0; n * u],
            ed_power_w: vec![0.0; n * u],
            ed_tx_power_w: vec![0.0; n * u],
            associated: vec![0; n * u],
            decoded: vec![0; n * u],
            p_prop_w: vec![0.0; n * u],
            collision: vec![false; n * u],
            d_cs_m: vec![0.0; n * u],
            finals: vec![EpisodeSummary::default(); n],
            episodes_done: vec![0; n],
            model,
        };
        b.write_all();
        b
    }

    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }
    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }
    pub fn envs(&self) -> &[Env] {
        &self.envs
    }

    /// Restarts every environment at episode 0.
    pub fn reset(&mut self) {
        for e in &mut self.envs {
            e.reset_to(0);
        }
        self.episodes_done.iter_mut().for_each(|x| *x = 0);
        self.done.iter_mut().for_each(|d| *d = false);
        self.write_all();
    }

    fn write_all(&mut self) {
        for i in 0..self.envs.len() {
            self.write_obs_state(i);
        }
    }

    fn write_obs_state(&mut self, i: usize) {
        let (u, od, sd) = (
            self.model.n_uavs(),
            self.model.obs.dim(),
            self.model.state.dim(),
        );
        self.envs[i].write_observations(&mut self.obs[i * u * od..(i + 1) * u * od]);
        self.envs[i].write_state(&mut self.state[i * sd..(i + 1) * sd]);
    }

    /// Steps every environment with MultiDiscrete actions, n x U x 4 indices.
    pub fn step_multi(&mut self, actions: &[i64]) -> Result<(), ModelError> {
        let n_agents = self.envs.len() * self.model.n_uavs();
        if actions.len() != n_agents * 4 {
            return Err(ModelError::Shape {
                what: "actions [n, U, 4]",
                expected: n_agents * 4,
                got: actions.len(),
            });
        }
        let u = self.model.n_uavs();
        for (k, c) in actions.chunks_exact(4).enumerate() {
            let idx = |j: usize| -> Result<usize, ModelError> {
                usize::try_from(c[j]).map_err(|_| ModelError::NegativeAction {
                    uav: k % u,
                    component: crate::action::ACTION_COMPONENTS[j],
                    value: c[j],
                })
            };
            self.actions[k] = Action {
                direction: idx(0)?,
                speed: idx(1)?,
                sf: idx(2)?,
                tp: idx(3)?,
            };
            self.model.actions.check(k % u, &self.actions[k])?;
        }
        self.step_prepared()
    }

    /// Steps every environment with flat Discrete actions, n x U indices.
    pub fn step_flat(&mut self, actions: &[i64]) -> Result<(), ModelError> {
        let n_agents = self.envs.len() * self.model.n_uavs();
        if actions.len() != n_agents {
            return Err(ModelError::Shape {
                what: "flat actions [n, U]",
                expected: n_agents,
                got: actions.len(),
            });
        }
        let u = self.model.n_uavs();
        for (k, &a) in actions.iter().enumerate() {
            let a = usize::try_from(a).map_err(|_| ModelError::NegativeAction {
                uav: k % u,
                component: "flat",
                value: a,
            })?;
            self.actions[k] = self.model.actions.unflatten(k % u, a)?;
        }
        self.step_prepared()
    }

    /// Steps every environment with one `Action` per (environment, UAV).
    pub fn step(&mut self, actions: &[Action]) -> Result<(), ModelError> {
        if actions.len() != self.actions.len() {
            return Err(ModelError::Shape {
                what: "actions [n, U]",
                expected: self.actions.len(),
                got: actions.len(),
            });
        }
        let u = self.model.n_uavs();
        for (k, a) in actions.iter().enumerate() {
            self.model.actions.check(k % u, a)?;
        }
        self.actions.copy_from_slice(actions);
        self.step_prepared()
    }

    fn step_prepared(&mut self) -> Result<(), ModelError> {
        let u = self.model.n_uavs();
        for i in 0..self.envs.len() {
            let m = self.envs[i].step(&self.actions[i * u..(i + 1) * u])?;
            let r = i * u..(i + 1) * u;
            for (k, j) in r.clone().enumerate() {
                self.reward[j] = m.reward[k] as f32;
            }
            self.team_reward[i] = m.team_reward as f32;
            self.done[i] = m.done;
            self.ee_sys[i] = m.ee_sys;
            self.ee_global[i] = m.ee_global;
            self.rate_bps[r.clone()].copy_from_slice(&m.links.rate_bps);
            self.ed_power_w[r.clone()].copy_from_slice(&m.links.ed_power_w);
            self.ed_tx_power_w[r.clone()].copy_from_slice(&m.links.ed_tx_power_w);
            self.associated[r.clone()].copy_from_slice(&m.links.associated);
            self.decoded[r.clone()].copy_from_slice(&m.links.decoded);
            self.p_prop_w[r.clone()].copy_from_slice(&m.p_prop_w);
            self.collision[r.clone()].copy_from_slice(&m.collision);
            self.d_cs_m[r].copy_from_slice(&m.d_cs_m);
            if m.done {
                self.finals[i] = self.envs[i].summary();
                self.episodes_done[i] += 1;
                self.envs[i].reset();
            }
            self.write_obs_state(i);
        }
        Ok(())
    }
}
