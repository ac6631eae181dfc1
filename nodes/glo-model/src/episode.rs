//! Running whole episodes with decentralised agents, and the trace of a run.

use serde::{Deserialize, Serialize};

use crate::action::Action;
use crate::config::Scenario;
use crate::env::{Env, EpisodeSummary};
use crate::error::ModelError;
use crate::policy::AgentPolicy;

/// First line of a trace: the static scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceHeader {
    pub eds: Vec<[f64; 2]>,
    pub cs: [f64; 2],
    pub scenario: Scenario,
}

/// One UAV in one step of a trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceUav {
    /// q_u[t]: where the step's gains, association and rates were computed.
    pub x: f64,
    pub y: f64,
    /// Speed flown this step, m/s.
    pub speed: f64,
    pub sf: u8,
    pub tp_dbm: f64,
    pub p_prop_w: f64,
    /// EDs associated for this step's rates.
    pub associated: Vec<usize>,
    pub decoded: u32,
    pub rate_bps: f64,
    pub ed_power_w: f64,
    pub zeta: f64,
    /// Whether the return guard (or the return-to-home failsafe) flew this step.
    #[serde(default)]
    pub returning: bool,
}

/// One step of a trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceStep {
    pub episode: u64,
    pub t: usize,
    /// sum_u lambda_u zeta_u[t], bit/J.
    pub ee_sys: f64,
    pub ee_global: f64,
    pub reward: Vec<f64>,
    pub uav: Vec<TraceUav>,
}

impl TraceHeader {
    /// The header of an environment's episode.
    pub fn of(env: &Env) -> Self {
        let m = env.model();
        TraceHeader {
            eds: m.eds.iter().map(|g| [g.x, g.y]).collect(),
            cs: m.scenario.uav.cs,
            scenario: m.scenario.clone(),
        }
    }
}

impl TraceStep {
    /// The trace record of the step the environment just took.
    pub fn of(env: &Env) -> Self {
        let m = env.model();
        let s = env.last();
        let assoc = env.association_used();
        let uav = (0..m.n_uavs())
            .map(|u| TraceUav {
                x: s.pos[u].x,
                y: s.pos[u].y,
                speed: s.speed_mps[u],
                sf: m.link.spreading_factors[s.sf_idx[u]],
                tp_dbm: m.link.tp_dbm[s.tp_idx[u]],
                p_prop_w: s.p_prop_w[u],
                associated: assoc
                    .iter()
                    .enumerate()
                    .filter(|&(_, &a)| a == u as i32)
                    .map(|(v, _)| v)
                    .collect(),
                decoded: s.links.decoded[u],
                rate_bps: s.links.rate_bps[u],
                ed_power_w: s.links.ed_power_w[u],
                zeta: s.links.zeta[u],
                returning: s.returning[u],
            })
            .collect();
        TraceStep {
            episode: env.episode(),
            t: s.t,
            ee_sys: s.ee_sys,
            ee_global: s.ee_global,
            reward: s.reward.clone(),
            uav,
        }
    }
}

/// Runs episode number `episode` of `env` to its end with one agent per UAV, each acting on its
/// own observation; `on_step` sees the environment after every step (for traces).
pub fn run_episode(
    env: &mut Env,
    agents: &mut [Box<dyn AgentPolicy>],
    episode: u64,
    mut on_step: impl FnMut(&Env),
) -> Result<EpisodeSummary, ModelError> {
    let n = env.model().n_uavs();
    if agents.len() != n {
        return Err(ModelError::Shape {
            what: "agents (one per UAV)",
            expected: n,
            got: agents.len(),
        });
    }
    env.reset_to(episode);
    for a in agents.iter_mut() {
        a.reset(episode);
    }
    let d = env.model().obs.dim();
    let mut obs = vec![0.0f32; n * d];
    let mut actions = vec![Action::default(); n];
    while !env.done() {
        env.write_observations(&mut obs);
        for (u, a) in agents.iter_mut().enumerate() {
            actions[u] = a.act(&obs[u * d..(u + 1) * d]);
        }
        env.step(&actions)?;
        on_step(env);
    }
    Ok(env.summary())
}
