//! Many environments stepped together into flat, preallocated buffers, for training.
//!
//! Environment i of a batch is exactly `Env::new(model, i)`: stepping it alone with the same
//! actions gives the same numbers bit for bit. An environment whose episode ends is reset at
//! once (its next episode's streams follow from the episode number); the step's figures and the
//! ended episode's summary stay in the buffers.
//!
//! With a [`LayoutSchedule`] ([`BatchEnv::with_layouts`]) every episode flies an ED layout of its
//! own instead: episode k of environment i is episode 0 of environment 0 of the scenario with
//! seed `schedule.seed(i, k, n)` (what `glo episode --seed S` flies), compiled when it starts.

use std::sync::Arc;

use rayon::prelude::*;

use crate::action::Action;
use crate::env::{Env, EpisodeSummary, Model};
use crate::error::ModelError;

/// Which scenario seed (ED layout) each episode of a batch flies.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LayoutSchedule {
    /// A fresh layout every episode: episode k of environment i of n flies seed base + k n + i.
    Fresh { base: u64 },
    /// Cycling through given layouts: episode k of environment i of n flies
    /// seeds[(k n + i) mod len].
    Cycle(Vec<u64>),
}

impl LayoutSchedule {
    /// The scenario seed of episode `episode` of environment `env` in a batch of `n`.
    pub fn seed(&self, env: usize, episode: u64, n: usize) -> u64 {
        let slot = episode.wrapping_mul(n as u64).wrapping_add(env as u64);
        match self {
            LayoutSchedule::Fresh { base } => base.wrapping_add(slot),
            LayoutSchedule::Cycle(seeds) => seeds[(slot % seeds.len() as u64) as usize],
        }
    }

    /// The environment that flies episode `episode` of environment `env` (of `n`): environment 0
    /// of the base scenario with that episode's seed, at its episode 0.
    fn env(&self, base: &Model, env: usize, episode: u64, n: usize) -> Result<Env, ModelError> {
        let seed = self.seed(env, episode, n);
        let mut sc = base.scenario.clone();
        sc.seed = seed;
        let model = Model::new(sc).map_err(|source| ModelError::Layout { seed, source })?;
        Ok(Env::new(Arc::new(model), 0))
    }
}

/// The per-episode layouts of a batch: the schedule and the scenario they vary.
#[derive(Debug, Clone)]
struct Layouts {
    schedule: LayoutSchedule,
    base: Arc<Model>,
    n: usize,
}

/// A batch of `n` environments of one scenario.
#[derive(Debug, Clone)]
pub struct BatchEnv {
    model: Arc<Model>,
    layouts: Option<Layouts>,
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
    /// The threads stepping the environments (`None`: the caller's).
    pool: Option<Arc<rayon::ThreadPool>>,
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
            pool: None,
            layouts: None,
            model,
        };
        b.write_all();
        b
    }

    /// `n` environments whose every episode flies the layout `schedule` gives it (episode k of
    /// environment i: the base scenario with seed `schedule.seed(i, k, n)`), each at its
    /// episode 0. Refuses an empty cycle.
    pub fn with_layouts(
        model: Arc<Model>,
        n: usize,
        schedule: LayoutSchedule,
    ) -> Result<BatchEnv, ModelError> {
        if matches!(&schedule, LayoutSchedule::Cycle(s) if s.is_empty()) {
            return Err(ModelError::Layouts(
                "the cycle of layout seeds is empty".into(),
            ));
        }
        let mut b = BatchEnv::new(Arc::clone(&model), n);
        b.layouts = Some(Layouts {
            schedule,
            base: model,
            n,
        });
        b.reset_to(0)?;
        Ok(b)
    }

    /// The layout schedule (`None`: every episode on the scenario's own layout).
    pub fn layout_schedule(&self) -> Option<&LayoutSchedule> {
        self.layouts.as_ref().map(|l| &l.schedule)
    }

    /// Restarts every environment at its episode `episode` (with a layout schedule, the layout
    /// of that episode; without one, the scenario's episode number `episode`), counting
    /// `episode` episodes as done.
    pub fn reset_to(&mut self, episode: u64) -> Result<(), ModelError> {
        match &self.layouts {
            Some(l) => {
                for (i, e) in self.envs.iter_mut().enumerate() {
                    *e = l.schedule.env(&l.base, i, episode, l.n)?;
                }
            }
            None => self.envs.iter_mut().for_each(|e| e.reset_to(episode)),
        }
        self.episodes_done.iter_mut().for_each(|x| *x = episode);
        self.done.iter_mut().for_each(|d| *d = false);
        self.write_all();
        Ok(())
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
        // Episode 0's layouts compiled when the batch was made, so this cannot fail.
        self.reset_to(0)
            .expect("episode 0's layouts were compiled at construction");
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

    /// Steps the environments on `threads` threads (1: on the caller's; see
    /// [`BatchEnv::set_threads`]); every environment is independent, so the results are the
    /// same bit for bit on any number of threads.
    fn step_prepared(&mut self) -> Result<(), ModelError> {
        let (u, od, sd) = (
            self.model.n_uavs(),
            self.model.obs.dim(),
            self.model.state.dim(),
        );
        let mut actions = self.actions.chunks(u);
        let mut obs = self.obs.chunks_mut(u * od);
        let mut state = self.state.chunks_mut(sd.max(1));
        let mut reward = self.reward.chunks_mut(u);
        let mut rate_bps = self.rate_bps.chunks_mut(u);
        let mut ed_power_w = self.ed_power_w.chunks_mut(u);
        let mut ed_tx_power_w = self.ed_tx_power_w.chunks_mut(u);
        let mut associated = self.associated.chunks_mut(u);
        let mut decoded = self.decoded.chunks_mut(u);
        let mut p_prop_w = self.p_prop_w.chunks_mut(u);
        let mut collision = self.collision.chunks_mut(u);
        let mut d_cs_m = self.d_cs_m.chunks_mut(u);
        let mut team_reward = self.team_reward.iter_mut();
        let mut done = self.done.iter_mut();
        let mut ee_sys = self.ee_sys.iter_mut();
        let mut ee_global = self.ee_global.iter_mut();
        let mut finals = self.finals.iter_mut();
        let mut episodes_done = self.episodes_done.iter_mut();
        let layouts = self.layouts.as_ref();
        // Every buffer holds exactly one chunk per environment (sized in `new`).
        let mut slots: Vec<Slot<'_>> = self
            .envs
            .iter_mut()
            .enumerate()
            .map(|(index, env)| Slot {
                env,
                index,
                layouts,
                actions: actions.next().expect("one chunk per environment"),
                obs: obs.next().expect("one chunk per environment"),
                state: state.next().expect("one chunk per environment"),
                reward: reward.next().expect("one chunk per environment"),
                rate_bps: rate_bps.next().expect("one chunk per environment"),
                ed_power_w: ed_power_w.next().expect("one chunk per environment"),
                ed_tx_power_w: ed_tx_power_w.next().expect("one chunk per environment"),
                associated: associated.next().expect("one chunk per environment"),
                decoded: decoded.next().expect("one chunk per environment"),
                p_prop_w: p_prop_w.next().expect("one chunk per environment"),
                collision: collision.next().expect("one chunk per environment"),
                d_cs_m: d_cs_m.next().expect("one chunk per environment"),
                team_reward: team_reward.next().expect("one per environment"),
                done: done.next().expect("one per environment"),
                ee_sys: ee_sys.next().expect("one per environment"),
                ee_global: ee_global.next().expect("one per environment"),
                finals: finals.next().expect("one per environment"),
                episodes_done: episodes_done.next().expect("one per environment"),
            })
            .collect();
        match &self.pool {
            Some(pool) if slots.len() > 1 => {
                pool.install(|| slots.par_iter_mut().try_for_each(Slot::step))
            }
            _ => slots.iter_mut().try_for_each(Slot::step),
        }
    }

    /// Steps the environments on `threads` threads from now on (a pool of its own; 1, the
    /// default, steps them on the caller's thread). Refuses 0 or a pool that cannot start.
    pub fn set_threads(&mut self, threads: usize) -> Result<(), ModelError> {
        self.pool = match threads {
            0 => {
                return Err(ModelError::Threads(
                    "the number of threads must be at least 1".into(),
                ))
            }
            1 => None,
            n => Some(Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .thread_name(|i| format!("glo-batch-{i}"))
                    .build()
                    .map_err(|e| ModelError::Threads(e.to_string()))?,
            )),
        };
        Ok(())
    }

    /// The number of threads the environments are stepped on.
    pub fn threads(&self) -> usize {
        self.pool.as_ref().map_or(1, |p| p.current_num_threads())
    }
}

/// One environment of a batch and its part of every buffer.
struct Slot<'a> {
    env: &'a mut Env,
    index: usize,
    layouts: Option<&'a Layouts>,
    actions: &'a [Action],
    obs: &'a mut [f32],
    state: &'a mut [f32],
    reward: &'a mut [f32],
    rate_bps: &'a mut [f64],
    ed_power_w: &'a mut [f64],
    ed_tx_power_w: &'a mut [f64],
    associated: &'a mut [u32],
    decoded: &'a mut [u32],
    p_prop_w: &'a mut [f64],
    collision: &'a mut [bool],
    d_cs_m: &'a mut [f64],
    team_reward: &'a mut f32,
    done: &'a mut bool,
    ee_sys: &'a mut f64,
    ee_global: &'a mut f64,
    finals: &'a mut EpisodeSummary,
    episodes_done: &'a mut u64,
}

impl Slot<'_> {
    /// Steps the environment, copies the step's figures out, resets it when its episode ended
    /// (keeping the summary), and writes its next observations and state.
    fn step(&mut self) -> Result<(), ModelError> {
        let m = self.env.step(self.actions)?;
        for (r, &x) in self.reward.iter_mut().zip(&m.reward) {
            *r = x as f32;
        }
        *self.team_reward = m.team_reward as f32;
        *self.done = m.done;
        *self.ee_sys = m.ee_sys;
        *self.ee_global = m.ee_global;
        self.rate_bps.copy_from_slice(&m.links.rate_bps);
        self.ed_power_w.copy_from_slice(&m.links.ed_power_w);
        self.ed_tx_power_w.copy_from_slice(&m.links.ed_tx_power_w);
        self.associated.copy_from_slice(&m.links.associated);
        self.decoded.copy_from_slice(&m.links.decoded);
        self.p_prop_w.copy_from_slice(&m.p_prop_w);
        self.collision.copy_from_slice(&m.collision);
        self.d_cs_m.copy_from_slice(&m.d_cs_m);
        if m.done {
            *self.finals = self.env.summary();
            *self.episodes_done += 1;
            match self.layouts {
                Some(l) => {
                    *self.env = l
                        .schedule
                        .env(&l.base, self.index, *self.episodes_done, l.n)?
                }
                None => self.env.reset(),
            }
        }
        self.env.write_observations(self.obs);
        self.env.write_state(self.state);
        Ok(())
    }
}
