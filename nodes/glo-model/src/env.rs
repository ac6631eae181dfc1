//! The POSG environment (Sec. V): one episode of the whole model, stepped by joint actions.
//!
//! Step t, given positions q[t], gains G[t] and association A[t] (Algorithm 1 at q[t]):
//! 1. each UAV's SF and TP apply to its EDs and the links of step t are evaluated (eqs. 18-22);
//! 2. every UAV moves (eqs. 1-7, Algorithm 2's constraint handling) to q[t+1];
//! 3. the rewards (eqs. 28-29) use the step's EE, the collision flags and d_cs at q[t+1], and
//!    the terminal penalty when t + 1 = T;
//! 4. G[t+1] and A[t+1] are computed, ready for the next observation.

use std::sync::Arc;

use nalgebra::Vector2;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::action::{Action, ActionSpace};
use crate::association::Ranking;
use crate::association::{Associator, UNASSOCIATED};
use crate::channel::{self, GainMatrix, LazyGains, PathLoss};
use crate::config::{sf_index, tp_index, AssociationScheme, EeObjective, Scenario};
use crate::dynamics::{self, DynamicsCfg, DynamicsKind, Multicopter};
use crate::energy;
use crate::error::{ConfigError, ModelError};
use crate::lora::{LinkMetrics, LinkParams};
use crate::mobility::Mobility;
use crate::observation::{ObservationLayout, StateLayout};
use crate::reward::{self, RewardInputs};
use crate::rng::{self, Purpose};

/// A scenario compiled once: tables, layouts, ED placement and start positions.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub scenario: Scenario,
    pub link: LinkParams,
    pub mobility: Mobility,
    pub actions: ActionSpace,
    pub obs: ObservationLayout,
    pub state: StateLayout,
    /// ED positions g_v.
    pub eds: Vec<Vector2<f64>>,
    /// UAV start positions q_u^init.
    pub starts: Vec<Vector2<f64>>,
    /// Area diagonal in metres (d_cs normalisation).
    pub diagonal_m: f64,
    /// End point of each UAV near the CS (return-to-home failsafe), from its start bearing.
    pub home: Vec<Vector2<f64>>,
    /// Quota x the highest TP in watts: the scale of the ED power cost (reward extension).
    pub ed_power_scale_w: f64,
    /// Index of the ablation's fixed SF and TP in the action tables.
    pub fixed_sf_idx: usize,
    pub fixed_tp_idx: usize,
    /// How Algorithm 1 ranks the UAVs of an ED in the step (by distance where the channel
    /// makes the gain fall with it: `channel::gain_falls_with_distance`).
    pub ranking: Ranking,
}

/// The vehicle dynamics of episode `episode` of environment `env_index` (reading 18):
/// `[dynamics]`, or under `robust.randomize_dynamics` a draw from `[robust]`'s ranges (stream
/// `Purpose::Dynamics`). Episode 0 of environment 0 keeps `dynamics.seed` itself, so that
/// `glo episode` flies the same gusts and noise as the stand-in vehicles of a mission with that
/// seed; every other episode gets its own seed mixed from it.
pub fn episode_dynamics(sc: &Scenario, env_index: u64, episode: u64) -> DynamicsCfg {
    let base = &sc.dynamics;
    let mut d = if sc.robust.randomize_dynamics {
        let mut r = rng::stream(sc.seed, Purpose::Dynamics, env_index, episode, 0);
        dynamics::randomized(&sc.robust, base, &mut r)
    } else {
        base.clone()
    };
    if (env_index, episode) != (0, 0) {
        d.seed = rng::splitmix64(rng::splitmix64(base.seed ^ rng::splitmix64(env_index)) ^ episode);
    }
    d
}

/// ED positions: the configured ones, else uniform in the area from the scenario seed (reading 13).
pub fn place_eds(sc: &Scenario) -> Vec<Vector2<f64>> {
    if !sc.ed.positions.is_empty() {
        return sc
            .ed
            .positions
            .iter()
            .map(|p| Vector2::new(p[0], p[1]))
            .collect();
    }
    let mut r = rng::stream(sc.seed, Purpose::EdPlacement, 0, 0, 0);
    (0..sc.ed.count)
        .map(|_| {
            Vector2::new(
                r.gen_range(0.0..=sc.area.x_max_m),
                r.gen_range(0.0..=sc.area.y_max_m),
            )
        })
        .collect()
}

/// UAV start positions: the configured ones, else spread evenly along the L of the edges
/// x = 0 and y = 0 (from (0, y_max) through the origin to (x_max, 0)), endpoints excluded
/// (reading 13).
pub fn start_positions(sc: &Scenario) -> Vec<Vector2<f64>> {
    if !sc.uav.start.is_empty() {
        return sc
            .uav
            .start
            .iter()
            .map(|p| Vector2::new(p[0], p[1]))
            .collect();
    }
    let (xm, ym) = (sc.area.x_max_m, sc.area.y_max_m);
    let n = sc.uav.count;
    (0..n)
        .map(|k| {
            let s = (xm + ym) * (k + 1) as f64 / (n + 1) as f64;
            if s <= ym {
                Vector2::new(0.0, ym - s)
            } else {
                Vector2::new(s - ym, 0.0)
            }
        })
        .collect()
}

impl Model {
    /// Compiles a validated scenario.
    pub fn new(scenario: Scenario) -> Result<Model, ConfigError> {
        scenario.validate()?;
        let sc = &scenario;
        let index_of = |key: &str, found: Option<usize>| {
            found.ok_or_else(|| ConfigError::invalid(key, "is not in its action table"))
        };
        let fixed_sf_idx = index_of(
            "ablation.fixed_sf",
            sf_index(&sc.lora.spreading_factors, sc.ablation.fixed_sf),
        )?;
        let fixed_tp_idx = index_of(
            "ablation.fixed_tp_dbm",
            tp_index(&sc.lora.tp_dbm, sc.ablation.fixed_tp_dbm),
        )?;
        let mobility = Mobility::new(sc);
        let starts = start_positions(sc);
        let home = mobility.home_points(
            &starts,
            sc.uav.arrival_radius_m,
            sc.dynamics.reported_noise_m(),
        );
        Ok(Model {
            link: LinkParams::new(sc),
            mobility,
            actions: ActionSpace::new(sc),
            obs: ObservationLayout::new(sc),
            state: StateLayout {
                n_uavs: sc.uav.count,
                n_eds: sc.ed.count,
            },
            eds: place_eds(sc),
            starts,
            home,
            diagonal_m: sc.area.x_max_m.hypot(sc.area.y_max_m),
            ed_power_scale_w: sc.association.quota.max(1) as f64
                * crate::channel::dbm_to_watts(
                    sc.lora.tp_dbm.iter().copied().fold(f64::MIN, f64::max),
                ),
            fixed_sf_idx,
            fixed_tp_idx,
            ranking: if crate::channel::gain_falls_with_distance(&sc.channel, sc.uav.altitude_m) {
                Ranking::Distance {
                    altitude_m: sc.uav.altitude_m,
                }
            } else {
                Ranking::Gains
            },
            scenario,
        })
    }

    /// U.
    pub fn n_uavs(&self) -> usize {
        self.scenario.uav.count
    }

    /// V.
    pub fn n_eds(&self) -> usize {
        self.scenario.ed.count
    }

    /// T.
    pub fn steps(&self) -> usize {
        self.scenario.time.steps
    }

    /// The SF index a UAV uses for an action index (the fixed-SF ablation overrides it).
    pub fn effective_sf(&self, sf_idx: usize) -> usize {
        if self.scenario.ablation.fix_sf {
            self.fixed_sf_idx
        } else {
            sf_idx
        }
    }

    /// The TP index a UAV uses for an action index (the fixed-TP ablation overrides it).
    pub fn effective_tp(&self, tp_idx: usize) -> usize {
        if self.scenario.ablation.fix_tp {
            self.fixed_tp_idx
        } else {
            tp_idx
        }
    }

    /// The return-to-home failsafe's move (direction, speed indices) for UAV `u` at `pos` and
    /// step `t`: once the remaining steps only just suffice to reach its end point near the CS
    /// (plus `return_margin_steps`), and at every later step (`latched` is set), the best
    /// one-step move towards it; `None` while the policy flies or the failsafe is off.
    pub fn return_to_home_move(
        &self,
        u: usize,
        pos: &Vector2<f64>,
        t: usize,
        latched: &mut bool,
    ) -> Option<(usize, usize)> {
        let ideal = DynamicsCfg::default();
        match self.return_guard(u, pos, &Vector2::zeros(), t, &ideal, latched)? {
            GuardMove::Move { direction, speed } => Some((direction, speed)),
            GuardMove::Setpoint(_) => unreachable!("ideal vehicles get moves"),
        }
    }

    /// Steps UAV `u` at `pos`, moving at `vel` (m/s), needs to reach the CS with vehicles of
    /// `dynamics` (reading 18): ideal, the fastest feasible moves to its end point
    /// (`Mobility::steps_to`); a multicopter, the predicted flight under the guard's setpoints
    /// until it stays within `GUARD_ARRIVAL_FRACTION` of the arrival radius
    /// (`dynamics::steps_to_arrive`; T + 1 when it cannot within T).
    pub fn steps_home(
        &self,
        u: usize,
        pos: &Vector2<f64>,
        vel: &Vector2<f64>,
        dynamics: &DynamicsCfg,
    ) -> usize {
        if dynamics.kind == DynamicsKind::Ideal {
            return self.mobility.steps_to(pos, &self.home[u]);
        }
        let (home, cs) = (self.home[u], self.mobility.cs);
        dynamics::steps_to_arrive(
            dynamics,
            [pos.x, pos.y],
            [vel.x, vel.y],
            [home.x, home.y],
            [cs.x, cs.y],
            GUARD_ARRIVAL_FRACTION * self.scenario.uav.arrival_radius_m,
            self.scenario.dt(),
            self.steps(),
        )
    }

    /// The time slack of UAV `u` at `pos` moving at `vel` at step t, in steps (reading 17):
    /// with ideal vehicles T - t - ceil(max(0, d_cs - arrival radius) / max step)
    /// (`ObservationLayout::time_slack_steps`); with dynamics T - t - `steps_home` (reading 18).
    pub fn time_slack_steps(
        &self,
        u: usize,
        pos: &Vector2<f64>,
        vel: &Vector2<f64>,
        t: usize,
        dynamics: &DynamicsCfg,
    ) -> f64 {
        if dynamics.kind == DynamicsKind::Ideal {
            return self.obs.time_slack_steps(pos, t);
        }
        let need = self.steps_home(u, pos, vel, dynamics).min(self.steps());
        self.steps() as f64 - t as f64 - need as f64
    }

    /// The return guard (Simplex-style, reading 18): once the steps left only just suffice
    /// for UAV `u` at `pos`, moving at `vel`, to get home with vehicles of `dynamics`
    /// (`steps_home` + `return_margin_steps`), and at every later step (`latched` is set), what
    /// it flies instead of the policy: with ideal vehicles the best one-step move towards its
    /// end point near the CS (the return-to-home failsafe), with dynamics the setpoint towards
    /// its end point that flies the vehicle at the best speed it can brake from
    /// (`dynamics::braking_setpoint`). `None` while the
    /// policy flies or the guard is off (`mobility.return_to_home`).
    pub fn return_guard(
        &self,
        u: usize,
        pos: &Vector2<f64>,
        vel: &Vector2<f64>,
        t: usize,
        dynamics: &DynamicsCfg,
        latched: &mut bool,
    ) -> Option<GuardMove> {
        let mob = &self.scenario.mobility;
        if !mob.return_to_home {
            return None;
        }
        let left = self.steps().saturating_sub(t);
        if !*latched {
            let need = self.steps_home(u, pos, vel, dynamics);
            *latched = left
                <= need.saturating_add(guard_margin_steps(mob.return_margin_steps, need, dynamics));
        }
        if !*latched {
            return None;
        }
        Some(if dynamics.kind == DynamicsKind::Ideal {
            let (d, s) = self.mobility.best_move(pos, &self.home[u]);
            GuardMove::Move {
                direction: d,
                speed: s,
            }
        } else {
            let sp = dynamics::braking_setpoint(
                dynamics,
                [pos.x, pos.y],
                [vel.x, vel.y],
                [self.home[u].x, self.home[u].y],
            );
            GuardMove::Setpoint(Vector2::new(sp[0], sp[1]))
        })
    }

    /// The flown step's command to the vehicle at `pos` for the move (`direction`, `speed`) the
    /// policy chose, given what the return guard decided (`return_guard`, reading 18): the
    /// guard's braking setpoint, else the move's end point (eqs. 1-5; the guard's own move where
    /// it chose one) with the move's velocity as feed-forward when the dynamics send it. Returns
    /// the command and the move (direction, speed) it flies. The one rule the model's flown step
    /// and the gateway share.
    pub fn flown_command(
        &self,
        pos: &Vector2<f64>,
        dynamics: &DynamicsCfg,
        guard: Option<GuardMove>,
        direction: usize,
        speed: usize,
    ) -> (FlownCommand, (usize, usize)) {
        let (direction, speed) = match guard {
            Some(GuardMove::Setpoint(p)) => {
                let cmd = FlownCommand {
                    setpoint: p,
                    velocity_ff: None,
                };
                return (cmd, (direction, speed));
            }
            Some(GuardMove::Move { direction, speed }) => (direction, speed),
            None => (direction, speed),
        };
        let setpoint = self.mobility.setpoint(pos, direction, speed);
        let ff = dynamics.velocity_feed_forward && dynamics.kind != DynamicsKind::Ideal;
        let cmd = FlownCommand {
            setpoint,
            velocity_ff: ff.then(|| (setpoint - pos) / self.scenario.dt()),
        };
        (cmd, (direction, speed))
    }

    /// Whether a UAV at `pos` is within the arrival radius of the CS (Xi_u, reading 12).
    pub fn arrived(&self, pos: &Vector2<f64>) -> bool {
        (pos - self.mobility.cs).norm() <= self.scenario.uav.arrival_radius_m
    }
}

/// Where the return guard ends the arrival test of its predicted flight: within this share of
/// the arrival radius of the CS (the rest is room for position noise and overshoot).
pub const GUARD_ARRIVAL_FRACTION: f64 = 0.8;

/// The return guard's spare steps on top of a predicted need of `need` steps: the configured
/// `return_margin_steps`, and with dynamics also GUARD_MARGIN_FRACTION of the need (the
/// prediction knows neither the gusts nor the noise of the reports it starts from).
pub fn guard_margin_steps(margin: usize, need: usize, dynamics: &DynamicsCfg) -> usize {
    if dynamics.kind == DynamicsKind::Ideal {
        margin
    } else {
        margin + (need as f64 * GUARD_MARGIN_FRACTION).ceil() as usize
    }
}

/// The share of the predicted need the return guard adds as spare steps with dynamics.
pub const GUARD_MARGIN_FRACTION: f64 = 0.15;

/// What the return guard flies for a UAV (`Model::return_guard`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GuardMove {
    /// Ideal vehicles: this move (direction and speed indices) of the action space.
    Move { direction: usize, speed: usize },
    /// Vehicles with dynamics: this position setpoint (the UAV's end point near the CS).
    Setpoint(Vector2<f64>),
}

/// What the flown step sends a vehicle for one step (`Model::flown_command`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlownCommand {
    /// The position setpoint, ENU m.
    pub setpoint: Vector2<f64>,
    /// The velocity feed-forward, ENU m/s (None: the position loop alone).
    pub velocity_ff: Option<Vector2<f64>>,
}

/// Everything one step produced, per UAV where it is a vector (buffers reused across steps).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepMetrics {
    /// The step index t (0-based) whose links these are.
    pub t: usize,
    /// q_u[t]: the positions the step's gains, association and rates were computed at.
    pub pos: Vec<Vector2<f64>>,
    /// The speed each UAV flew this step after constraint handling, m/s.
    pub speed_mps: Vec<f64>,
    /// Action indices applied after ablations and clamping.
    pub direction_idx: Vec<usize>,
    pub speed_idx: Vec<usize>,
    pub sf_idx: Vec<usize>,
    pub tp_idx: Vec<usize>,
    /// Propulsion power of the move, W.
    pub p_prop_w: Vec<f64>,
    /// Whether the return-to-home failsafe flew this UAV's move.
    pub returning: Vec<bool>,
    /// The links of step t.
    pub links: LinkMetrics,
    /// sum_u lambda_u zeta_u[t], bit/J (one term of eq. 22).
    pub ee_sys: f64,
    /// Total decoded rate over total ED power, bit/J.
    pub ee_global: f64,
    /// D_safe,u[t].
    pub collision: Vec<bool>,
    /// Whether UAV u ended the step outside the area (eqs. 4-5). The model's own moves are
    /// clipped to the area, so only a flown step (`Env::step_flown`) can set it.
    pub outside_area: Vec<bool>,
    /// d_cs,u after the move, m.
    pub d_cs_m: Vec<f64>,
    /// Xi_u after the move.
    pub arrived: Vec<bool>,
    /// R_u (eq. 28).
    pub reward: Vec<f64>,
    /// r[t] (eq. 29).
    pub team_reward: f64,
    /// t + 1 = T.
    pub done: bool,
}

impl StepMetrics {
    fn new(n_uavs: usize, n_eds: usize) -> Self {
        StepMetrics {
            pos: vec![Vector2::zeros(); n_uavs],
            speed_mps: vec![0.0; n_uavs],
            direction_idx: vec![0; n_uavs],
            speed_idx: vec![0; n_uavs],
            sf_idx: vec![0; n_uavs],
            tp_idx: vec![0; n_uavs],
            p_prop_w: vec![0.0; n_uavs],
            returning: vec![false; n_uavs],
            links: LinkMetrics::new(n_uavs, n_eds),
            collision: vec![false; n_uavs],
            outside_area: vec![false; n_uavs],
            d_cs_m: vec![0.0; n_uavs],
            arrived: vec![false; n_uavs],
            reward: vec![0.0; n_uavs],
            ..Default::default()
        }
    }
}

/// Figures of a whole episode (the `glo episode --json` summary).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeSummary {
    /// Time average of sum_u lambda_u zeta_u[t], Mbit/J (reading 6's headline).
    pub ee_mbit_per_j: f64,
    /// EE_sys of eq. 22 as written (a sum over time), bit/J.
    pub ee_sys_sum_bit_per_j: f64,
    /// Total decoded bits over total ED energy, Mbit/J (reading 15).
    pub ee_global_mbit_per_j: f64,
    /// Time average of the total transmit power of associated EDs, W.
    pub ed_tx_power_w: f64,
    /// Time average of the number of associated EDs (all UAVs).
    pub associated_mean: f64,
    /// Time average of the number of decoded links (all UAVs).
    pub decoded_mean: f64,
    /// Time average of the number of EDs each UAV serves (an idle gateway shows here).
    pub associated_mean_per_uav: Vec<f64>,
    /// Sum over time of the team reward r[t].
    pub reward_sum: f64,
    /// Number of (UAV, step) safety-distance violations.
    pub collisions: u64,
    /// Number of (UAV, step) ends outside the area (only flown steps can have any).
    #[serde(default)]
    pub outside_area: u64,
    /// UAVs within the arrival radius of the CS at t = T.
    pub arrived: usize,
    pub steps: usize,
    /// Each UAV's distance to the CS after the last step, m (issue 25: "arrived 0" from a
    /// few metres late).
    #[serde(default)]
    pub final_d_cs_m: Vec<f64>,
    /// Each UAV's arrival step: the step count from which it stayed within the arrival radius
    /// to the end (`None`: not there at the last step).
    #[serde(default)]
    pub arrival_step: Vec<Option<usize>>,
    /// Each UAV's steps flown by the return guard (or the return-to-home failsafe).
    #[serde(default)]
    pub guard_steps: Vec<u64>,
}

/// The value of one episode metric: a real number, or a count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MetricValue {
    Real(f64),
    Count(u64),
}

/// One figure of a finished episode that every consumer reports (training logs, evaluation,
/// the Python bindings' `final_*` entries).
#[derive(Debug, Clone, Copy)]
pub struct EpisodeMetric {
    /// The metric's name (a field of `EpisodeSummary`, and of `glo episode --json`).
    pub name: &'static str,
    /// Its unit and meaning, one line.
    pub doc: &'static str,
    /// Reads it from a finished episode's summary.
    pub get: fn(&EpisodeSummary) -> MetricValue,
}

/// The episode metrics, in the order they are reported: the one list every binding and logger
/// derives its names from.
pub const EPISODE_METRICS: &[EpisodeMetric] = &[
    EpisodeMetric {
        name: "ee_mbit_per_j",
        doc: "Mbit/J: time average of sum_u lambda_u zeta_u[t] (the headline)",
        get: |s| MetricValue::Real(s.ee_mbit_per_j),
    },
    EpisodeMetric {
        name: "ee_global_mbit_per_j",
        doc: "Mbit/J: total decoded bits over total ED energy",
        get: |s| MetricValue::Real(s.ee_global_mbit_per_j),
    },
    EpisodeMetric {
        name: "reward_sum",
        doc: "sum over time of the team reward r[t]",
        get: |s| MetricValue::Real(s.reward_sum),
    },
    EpisodeMetric {
        name: "associated_mean",
        doc: "EDs: time average of the number of associated EDs (all UAVs)",
        get: |s| MetricValue::Real(s.associated_mean),
    },
    EpisodeMetric {
        name: "ed_tx_power_w",
        doc: "W: time average of the total transmit power of associated EDs",
        get: |s| MetricValue::Real(s.ed_tx_power_w),
    },
    EpisodeMetric {
        name: "collisions",
        doc: "UAV-steps: number of (UAV, step) safety-distance violations",
        get: |s| MetricValue::Count(s.collisions),
    },
    EpisodeMetric {
        name: "arrived",
        doc: "UAVs: within the arrival radius of the CS at t = T",
        get: |s| MetricValue::Count(s.arrived as u64),
    },
];

impl EpisodeSummary {
    /// The `EPISODE_METRICS` of this episode, in that order, as (name, value) pairs.
    pub fn metrics(&self) -> impl Iterator<Item = (&'static str, MetricValue)> + '_ {
        EPISODE_METRICS.iter().map(move |m| (m.name, (m.get)(self)))
    }
}

/// Running sums behind an `EpisodeSummary`.
#[derive(Debug, Clone, Default, PartialEq)]
struct SummaryAcc {
    ee_sys_sum: f64,
    bits: f64,
    energy_j: f64,
    tx_power_sum: f64,
    associated_sum: f64,
    decoded_sum: f64,
    associated_per_uav: Vec<f64>,
    reward_sum: f64,
    collisions: u64,
    outside_area: u64,
    arrived: usize,
    steps: usize,
    final_d_cs_m: Vec<f64>,
    arrival_step: Vec<Option<usize>>,
    guard_steps: Vec<u64>,
}

impl SummaryAcc {
    fn reset(&mut self, n_uavs: usize) {
        *self = SummaryAcc {
            associated_per_uav: vec![0.0; n_uavs],
            final_d_cs_m: vec![0.0; n_uavs],
            arrival_step: vec![None; n_uavs],
            guard_steps: vec![0; n_uavs],
            ..Default::default()
        };
    }

    fn add(&mut self, m: &StepMetrics, dt: f64) {
        let l = &m.links;
        self.ee_sys_sum += m.ee_sys;
        self.bits += l.rate_bps.iter().sum::<f64>() * dt;
        self.energy_j += l.ed_power_w.iter().sum::<f64>() * dt;
        self.tx_power_sum += l.ed_tx_power_w.iter().sum::<f64>();
        for (acc, &a) in self.associated_per_uav.iter_mut().zip(&l.associated) {
            *acc += f64::from(a);
        }
        self.associated_sum += l.associated.iter().map(|&a| f64::from(a)).sum::<f64>();
        self.decoded_sum += l.decoded.iter().map(|&a| f64::from(a)).sum::<f64>();
        self.reward_sum += m.team_reward;
        self.collisions += m.collision.iter().filter(|&&c| c).count() as u64;
        self.outside_area += m.outside_area.iter().filter(|&&c| c).count() as u64;
        self.steps += 1;
        for u in 0..m.arrived.len() {
            self.final_d_cs_m[u] = m.d_cs_m[u];
            self.arrival_step[u] = match (m.arrived[u], self.arrival_step[u]) {
                (false, _) => None,
                (true, None) => Some(self.steps),
                (true, since) => since,
            };
            self.guard_steps[u] += u64::from(m.returning[u]);
        }
        if m.done {
            self.arrived = m.arrived.iter().filter(|&&a| a).count();
        }
    }

    fn summary(&self) -> EpisodeSummary {
        let n = self.steps.max(1) as f64;
        EpisodeSummary {
            ee_mbit_per_j: self.ee_sys_sum / n / 1e6,
            ee_sys_sum_bit_per_j: self.ee_sys_sum,
            ee_global_mbit_per_j: energy::uav_energy_efficiency(self.bits, self.energy_j) / 1e6,
            ed_tx_power_w: self.tx_power_sum / n,
            associated_mean: self.associated_sum / n,
            decoded_mean: self.decoded_sum / n,
            associated_mean_per_uav: self.associated_per_uav.iter().map(|a| a / n).collect(),
            reward_sum: self.reward_sum,
            collisions: self.collisions,
            outside_area: self.outside_area,
            arrived: self.arrived,
            steps: self.steps,
            final_d_cs_m: self.final_d_cs_m.clone(),
            arrival_step: self.arrival_step.clone(),
            guard_steps: self.guard_steps.clone(),
        }
    }
}

/// What one UAV's vehicle flew during a step (`Env::step_flown`): where it ended, its
/// measured ground speed, and the SF and TP indices its gateway commanded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlownStep {
    /// q_u[t+1], map frame, m.
    pub pos: Vector2<f64>,
    /// Measured horizontal ground speed during the step, m/s (eq. 24's V).
    pub speed_mps: f64,
    pub sf: usize,
    pub tp: usize,
    /// The gateway's return guard flew this step's move (counted in `guard_steps`).
    pub returning: bool,
}

/// One environment: the state of one episode and the buffers to step it without allocating.
#[derive(Debug, Clone)]
pub struct Env {
    model: Arc<Model>,
    env_index: u64,
    episode: u64,
    t: usize,
    pos: Vec<Vector2<f64>>,
    p_prop: Vec<f64>,
    /// G[t], entry by entry as the step needs them (the rest on demand).
    gains: LazyGains,
    /// Scratch of `write_observations`: the associated EDs grouped by UAV.
    cells: Vec<usize>,
    cells_start: Vec<usize>,
    assoc: Vec<i32>,
    assoc_used: Vec<i32>,
    associator: Associator,
    noise_rngs: Vec<ChaCha8Rng>,
    last: StepMetrics,
    acc: SummaryAcc,
    /// The episode's vehicle dynamics (`[dynamics]`, or drawn under `[robust]`).
    dynamics: DynamicsCfg,
    /// The episode's vehicles when they have dynamics (`None`: the model's kinematics).
    fleet: Option<Vec<Multicopter>>,
    /// Each UAV's measured ground velocity over the last step, (q[t] - q[t-1]) / dt (zero at
    /// t = 0): what the return guard and the time slack start from.
    vel: Vec<Vector2<f64>>,
    /// Each UAV's time slack at (q[t], t) (`Model::time_slack_steps`), and at the step before:
    /// computed once a step when something reads it (the observation, the slack rewards).
    slack: Vec<f64>,
    slack_before: Vec<f64>,
}

impl Env {
    /// Environment number `env_index` of a scenario, at the start of its episode 0.
    pub fn new(model: Arc<Model>, env_index: u64) -> Env {
        let (u, v) = (model.n_uavs(), model.n_eds());
        let seed = model.scenario.seed;
        let mut env = Env {
            env_index,
            episode: 0,
            t: 0,
            pos: model.starts.clone(),
            p_prop: vec![0.0; u],
            gains: LazyGains::new(u, v),
            cells: Vec::new(),
            cells_start: Vec::new(),
            assoc: vec![UNASSOCIATED; v],
            assoc_used: vec![UNASSOCIATED; v],
            associator: Associator::new(&model.scenario, env_index),
            noise_rngs: (0..u)
                .map(|k| rng::stream(seed, Purpose::ObservationNoise, env_index, 0, k as u64))
                .collect(),
            last: StepMetrics::new(u, v),
            acc: SummaryAcc::default(),
            dynamics: model.scenario.dynamics.clone(),
            fleet: None,
            vel: vec![Vector2::zeros(); u],
            slack: vec![0.0; u],
            slack_before: vec![0.0; u],
            model,
        };
        env.reset_to(0);
        env
    }

    /// Starts the next episode.
    pub fn reset(&mut self) {
        self.reset_to(self.episode + 1);
    }

    /// Starts episode number `episode` (its random streams are fixed by the number).
    pub fn reset_to(&mut self, episode: u64) {
        let m = &self.model;
        let seed = m.scenario.seed;
        self.episode = episode;
        self.t = 0;
        self.pos.copy_from_slice(&m.starts);
        let hover = crate::propulsion::hover_power(&m.scenario.propulsion);
        self.p_prop.iter_mut().for_each(|p| *p = hover);
        self.associator.reset(episode);
        for (k, r) in self.noise_rngs.iter_mut().enumerate() {
            *r = rng::stream(
                seed,
                Purpose::ObservationNoise,
                self.env_index,
                episode,
                k as u64,
            );
        }
        self.acc.reset(m.n_uavs());
        self.last.returning.iter_mut().for_each(|r| *r = false);
        self.vel.iter_mut().for_each(|v| *v = Vector2::zeros());
        self.dynamics = episode_dynamics(&m.scenario, self.env_index, episode);
        self.fleet = (self.dynamics.kind != DynamicsKind::Ideal).then(|| {
            m.starts
                .iter()
                .enumerate()
                .map(|(k, p)| Multicopter::new(&self.dynamics, k as u64, [p.x, p.y]))
                .collect()
        });
        // With dynamics q[0] is where the vehicles first report they are (their noise), as a
        // flown mission's sim takes it from its vehicles.
        if let Some(fleet) = &mut self.fleet {
            for (u, v) in fleet.iter_mut().enumerate() {
                let (p, _) = v.report();
                self.pos[u] = Vector2::new(p[0], p[1]);
            }
        }
        self.refresh_slack();
        self.update_channel();
    }

    /// Each UAV's time slack at (q[t], t) into `slack`, when the observation or a reward reads
    /// it (with dynamics each one is a predicted flight home, `dynamics::steps_to_arrive`).
    fn refresh_slack(&mut self) {
        let m = &*self.model;
        let rw = &m.scenario.reward;
        if !(m.obs.time_slack || rw.w_slack != 0.0 || rw.w_progress != 0.0) {
            return;
        }
        for u in 0..m.n_uavs() {
            self.slack[u] =
                m.time_slack_steps(u, &self.pos[u], &self.vel[u], self.t, &self.dynamics);
        }
    }

    /// G[t] and A[t] at the current positions (eqs. 8-10 and the gain matrix of Sec. VI-A,
    /// Algorithm 1 or its ablations). Only the gains Algorithm 1 compares and those of the
    /// associated EDs are computed here (a UAV that did not move keeps its gains); the rest of
    /// the matrix when asked for (`gains`, `gain_db`, `write_state`), with the same function,
    /// so every entry is the same bit for bit however it was reached.
    fn update_channel(&mut self) {
        let m = Arc::clone(&self.model);
        let pl = PathLoss::new(&m.scenario.channel, m.scenario.uav.altitude_m);
        self.gains.move_to(&self.pos);
        let gains = &mut self.gains;
        self.associator.assign_with(
            self.t,
            &self.pos,
            &m.eds,
            &mut self.assoc,
            m.ranking,
            |u, v| gains.get_db(&pl, &m.eds, u, v),
        );
        self.ensure_associated_gains();
    }

    /// Computes the gains of the associated EDs, which the links, the observations and the
    /// gateways read from the matrix.
    fn ensure_associated_gains(&mut self) {
        let m = &*self.model;
        let pl = PathLoss::new(&m.scenario.channel, m.scenario.uav.altitude_m);
        for (v, &a) in self.assoc.iter().enumerate() {
            if a >= 0 {
                self.gains.get_db(&pl, &m.eds, a as usize, v);
            }
        }
    }

    /// Steps the episode with one action per UAV; returns what the step produced.
    pub fn step(&mut self, actions: &[Action]) -> Result<&StepMetrics, ModelError> {
        let m = Arc::clone(&self.model);
        let n = m.n_uavs();
        self.check_steppable("actions (one per UAV)", actions.len())?;
        for (u, a) in actions.iter().enumerate() {
            m.actions.check(u, a)?;
        }
        let last = &mut self.last;
        last.t = self.t;
        last.pos.copy_from_slice(&self.pos);
        for (u, a) in actions.iter().enumerate() {
            last.direction_idx[u] = a.direction;
            last.speed_idx[u] = a.speed;
            last.sf_idx[u] = m.effective_sf(a.sf);
            last.tp_idx[u] = m.effective_tp(a.tp);
        }
        if self.fleet.is_some() {
            self.fly_with_dynamics();
            return Ok(&self.last);
        }
        // Return-to-home failsafe: replace the move once the remaining steps only just suffice.
        for u in 0..n {
            if let Some((d, s)) =
                m.return_to_home_move(u, &self.pos[u], self.t, &mut last.returning[u])
            {
                last.direction_idx[u] = d;
                last.speed_idx[u] = s;
            }
        }
        // 1. Links of step t (eqs. 18-22).
        self.links_of_step();
        // 2. Moves (eqs. 1-7, 24).
        let last = &mut self.last;
        m.mobility.move_uavs(
            &mut self.pos,
            &last.direction_idx,
            &mut last.speed_idx,
            &mut last.collision,
        );
        for u in 0..n {
            let s = last.speed_idx[u];
            last.speed_mps[u] = m.mobility.speeds_mps[s];
            last.p_prop_w[u] = m.mobility.power_w[s];
            last.outside_area[u] = false;
        }
        self.finish_step();
        Ok(&self.last)
    }

    /// Steps the episode with what the vehicles flew instead of the model's moves (a vehicle
    /// source drives the sim): each UAV's position at the end of the step and its measured
    /// ground speed, with its SF and TP indices. The links of step t are those of `step`
    /// (eqs. 18-22); propulsion is eq. 24 at the measured speed; the constraints are checks,
    /// never clamps: `collision` (D_safe, eq. 6) and `outside_area` (eqs. 4-5) say what the
    /// vehicles did. No return-to-home move is flown for them (their gateways command it).
    pub fn step_flown(&mut self, flown: &[FlownStep]) -> Result<&StepMetrics, ModelError> {
        let m = Arc::clone(&self.model);
        self.check_steppable("flown steps (one per UAV)", flown.len())?;
        let mid = m.mobility.directions_rad.len() / 2;
        for (u, f) in flown.iter().enumerate() {
            m.actions.check(
                u,
                &Action {
                    direction: mid,
                    speed: 0,
                    sf: f.sf,
                    tp: f.tp,
                },
            )?;
            if !(f.pos.x.is_finite() && f.pos.y.is_finite()) {
                return Err(ModelError::BadPosition {
                    what: "flown UAV",
                    index: u,
                    x: f.pos.x,
                    y: f.pos.y,
                });
            }
            if !(f.speed_mps.is_finite() && f.speed_mps >= 0.0) {
                return Err(ModelError::BadSpeed {
                    uav: u,
                    value: f.speed_mps,
                });
            }
        }
        let last = &mut self.last;
        last.t = self.t;
        last.pos.copy_from_slice(&self.pos);
        for (u, f) in flown.iter().enumerate() {
            last.direction_idx[u] = mid;
            last.speed_idx[u] = 0;
            last.sf_idx[u] = m.effective_sf(f.sf);
            last.tp_idx[u] = m.effective_tp(f.tp);
            last.returning[u] = f.returning;
        }
        self.links_of_step();
        let area = m.mobility.area;
        let last = &mut self.last;
        for (u, f) in flown.iter().enumerate() {
            self.pos[u] = f.pos;
            last.speed_mps[u] = f.speed_mps;
            last.p_prop_w[u] = crate::propulsion::power(&m.scenario.propulsion, f.speed_mps);
            last.collision[u] = false;
            last.outside_area[u] =
                !((0.0..=area[0]).contains(&f.pos.x) && (0.0..=area[1]).contains(&f.pos.y));
        }
        self.finish_step();
        Ok(&self.last)
    }

    /// The rest of `step` with vehicle dynamics (reading 18): the links of step t, then each
    /// UAV's vehicle flies dt towards its move's end point as a position setpoint (the
    /// gateways' setpoints; the return guard's end point when it flies), and the step is the
    /// flown step (`step_flown`) at the positions the vehicles report: their noise and speed
    /// are what the model sees, D_safe and the area are checks, not clamps.
    fn fly_with_dynamics(&mut self) {
        let m = Arc::clone(&self.model);
        let dt = m.scenario.dt();
        self.links_of_step();
        let area = m.mobility.area;
        let last = &mut self.last;
        let fleet = self
            .fleet
            .as_mut()
            .expect("fly_with_dynamics needs a fleet");
        for (u, vehicle) in fleet.iter_mut().enumerate() {
            let here = self.pos[u];
            let guard = m.return_guard(
                u,
                &here,
                &self.vel[u],
                self.t,
                &self.dynamics,
                &mut last.returning[u],
            );
            let (cmd, (direction, speed)) = m.flown_command(
                &here,
                &self.dynamics,
                guard,
                last.direction_idx[u],
                last.speed_idx[u],
            );
            last.direction_idx[u] = direction;
            last.speed_idx[u] = speed;
            vehicle.fly(
                [cmd.setpoint.x, cmd.setpoint.y],
                cmd.velocity_ff.map(|v| [v.x, v.y]),
                dt,
            );
            let (p, v) = vehicle.report();
            let speed = v[0].hypot(v[1]);
            self.pos[u] = Vector2::new(p[0], p[1]);
            last.speed_mps[u] = speed;
            last.p_prop_w[u] = crate::propulsion::power(&m.scenario.propulsion, speed);
            last.collision[u] = false;
            last.outside_area[u] =
                !((0.0..=area[0]).contains(&p[0]) && (0.0..=area[1]).contains(&p[1]));
        }
        self.finish_step();
    }

    /// The episode's vehicle dynamics (`[dynamics]`, or this episode's draw under `[robust]`).
    pub fn dynamics(&self) -> &DynamicsCfg {
        &self.dynamics
    }

    /// Each UAV's measured ground velocity over the last step, m/s (zero at t = 0).
    pub fn velocities(&self) -> &[Vector2<f64>] {
        &self.vel
    }

    /// Refuses a step with `got` inputs (`what`) for U UAVs, or after the episode's end.
    fn check_steppable(&self, what: &'static str, got: usize) -> Result<(), ModelError> {
        let n = self.model.n_uavs();
        if got != n {
            return Err(ModelError::Shape {
                what,
                expected: n,
                got,
            });
        }
        if self.t >= self.model.steps() {
            return Err(ModelError::EpisodeOver(self.t));
        }
        Ok(())
    }

    /// The links of step t (eqs. 18-22) with the step's SF and TP indices, the step's EE, and
    /// A[t] set aside as the one used.
    fn links_of_step(&mut self) {
        let m = &*self.model;
        let last = &mut self.last;
        last.links.compute(
            &m.link,
            self.gains.partial(),
            &self.assoc,
            &last.sf_idx,
            &last.tp_idx,
        );
        last.ee_sys = energy::system_energy_efficiency(&last.links.zeta);
        last.ee_global =
            energy::global_energy_efficiency(&last.links.rate_bps, &last.links.ed_power_w);
        std::mem::swap(&mut self.assoc, &mut self.assoc_used);
        if m.scenario.association.scheme == AssociationScheme::Fixed {
            self.assoc.copy_from_slice(&self.assoc_used);
        }
    }

    /// The rest of a step once the UAVs are at q[t+1] with their speeds and propulsion: the
    /// safety distance (eq. 6), d_cs and arrival, the rewards (eqs. 28-29), the summary, and
    /// G[t+1], A[t+1].
    fn finish_step(&mut self) {
        let m = Arc::clone(&self.model);
        let n = m.n_uavs();
        let last = &mut self.last;
        self.t += 1;
        last.done = self.t == m.steps();
        let d_safe = m.scenario.uav.d_safe_m;
        let dt = m.scenario.dt();
        for u in 0..n {
            self.vel[u] = (self.pos[u] - last.pos[u]) / dt;
        }
        std::mem::swap(&mut self.slack, &mut self.slack_before);
        self.refresh_slack();
        let last = &mut self.last;
        for u in 0..n {
            self.p_prop[u] = last.p_prop_w[u];
            let close = (0..n).any(|w| w != u && (self.pos[w] - self.pos[u]).norm() < d_safe);
            last.collision[u] |= close;
            last.d_cs_m[u] = (self.pos[u] - m.mobility.cs).norm();
            last.arrived[u] = m.arrived(&self.pos[u]);
        }
        // 3. Rewards (eqs. 28-29).
        let ee = match m.scenario.reward.ee_objective {
            EeObjective::WeightedSum => last.ee_sys,
            EeObjective::Global => last.ee_global,
        };
        let rw = &m.scenario.reward;
        let margin = rw.slack_margin_steps;
        for u in 0..n {
            // The extension terms cost a pass over the UAVs and two slacks: only when weighted.
            let nearest_uav_m = if rw.w_separation != 0.0 {
                (0..n)
                    .filter(|&w| w != u)
                    .map(|w| (self.pos[w] - self.pos[u]).norm())
                    .fold(f64::INFINITY, f64::min)
            } else {
                f64::INFINITY
            };
            let slack_deficit_steps = if rw.w_slack != 0.0 {
                (margin - self.slack[u]).max(0.0)
            } else {
                0.0
            };
            let urgent =
                rw.w_progress != 0.0 && m.obs.max_step_m > 0.0 && self.slack_before[u] < margin;
            let urgent_progress = if urgent {
                // Towards the CS, or the UAV's landing slot when its observation points there.
                let (before, after) = if m.obs.home_vector {
                    let h = &m.home[u];
                    ((last.pos[u] - h).norm(), (self.pos[u] - h).norm())
                } else {
                    ((last.pos[u] - m.mobility.cs).norm(), last.d_cs_m[u])
                };
                ((before - after) / m.obs.max_step_m).clamp(0.0, 1.0)
            } else {
                0.0
            };
            last.reward[u] = reward::agent_reward(
                &m.scenario.reward,
                m.diagonal_m,
                &RewardInputs {
                    decoded: last.links.decoded[u],
                    ee_bit_per_j: ee,
                    collision: last.collision[u],
                    d_cs_m: last.d_cs_m[u],
                    last_step: last.done,
                    arrived: last.arrived[u],
                    ed_power_frac: last.links.ed_tx_power_w[u] / m.ed_power_scale_w,
                    slack_deficit_steps,
                    nearest_uav_m,
                    urgent_progress,
                },
            );
        }
        last.team_reward = reward::team_reward(&last.reward);
        self.acc.add(last, m.scenario.dt());
        // 4. G[t+1], A[t+1].
        self.update_channel();
    }

    /// Replaces A[t] with an assignment decided elsewhere (the association node's broadcast):
    /// `uav_of_ed[v]` is ED v's UAV or -1. Refuses a wrong length or a UAV index out of range.
    pub fn override_association(&mut self, uav_of_ed: &[i32]) -> Result<(), ModelError> {
        let (u, v) = (self.model.n_uavs(), self.model.n_eds());
        if uav_of_ed.len() != v {
            return Err(ModelError::Shape {
                what: "association (one UAV index per ED)",
                expected: v,
                got: uav_of_ed.len(),
            });
        }
        if let Some((ed, &a)) = uav_of_ed
            .iter()
            .enumerate()
            .find(|&(_, &a)| a < UNASSOCIATED || a >= u as i32)
        {
            return Err(ModelError::BadAssociation {
                ed,
                uav: i64::from(a),
                n_uavs: u,
            });
        }
        self.assoc.copy_from_slice(uav_of_ed);
        self.ensure_associated_gains();
        Ok(())
    }

    /// Writes every UAV's observation o_u[t], U x obs_dim, into `out`.
    pub fn write_observations(&mut self, out: &mut [f32]) {
        let m = &*self.model;
        let d = m.obs.dim();
        debug_assert_eq!(out.len(), d * m.n_uavs());
        // Each UAV's associated EDs in index order, grouped in one pass (counting sort).
        let (start, by_uav) = (&mut self.cells_start, &mut self.cells);
        start.clear();
        start.resize(m.n_uavs() + 1, 0);
        for &a in &self.assoc {
            if a >= 0 {
                start[a as usize + 1] += 1;
            }
        }
        for u in 0..m.n_uavs() {
            start[u + 1] += start[u];
        }
        by_uav.resize(start[m.n_uavs()], 0);
        let mut next = start.clone();
        for (v, &a) in self.assoc.iter().enumerate() {
            if a >= 0 {
                by_uav[next[a as usize]] = v;
                next[a as usize] += 1;
            }
        }
        for (u, chunk) in out.chunks_exact_mut(d).enumerate() {
            let (gains, eds) = (self.gains.partial(), &m.eds);
            let mine = self.cells[self.cells_start[u]..self.cells_start[u + 1]]
                .iter()
                .map(move |&v| (eds[v], gains.get_db(u, v)));
            let others = self
                .pos
                .iter()
                .enumerate()
                .filter(move |&(w, _)| w != u)
                .map(|(_, q)| *q);
            m.obs.write(
                chunk,
                &self.pos[u],
                self.p_prop[u],
                self.t,
                mine,
                others,
                eds,
                Some(&mut self.noise_rngs[u]),
            );
            if self.dynamics.kind != DynamicsKind::Ideal {
                m.obs.write_time_slack(chunk, self.slack[u]);
            }
            m.obs.write_home_vector(chunk, &self.pos[u], &m.home[u]);
        }
    }

    /// Every UAV's observation as one vector (U x obs_dim, row-major).
    pub fn observations(&mut self) -> Vec<f32> {
        let mut out = vec![0.0; self.model.obs.dim() * self.model.n_uavs()];
        self.write_observations(&mut out);
        out
    }

    /// Completes G[t] (kept for the UAVs that do not move) and writes the global state s[t]
    /// into `out`.
    pub fn write_state(&mut self, out: &mut [f32]) {
        let m = Arc::clone(&self.model);
        let pl = PathLoss::new(&m.scenario.channel, m.scenario.uav.altitude_m);
        let gains = self.gains.complete(&pl, &m.eds);
        m.state.write(
            &m.obs,
            out,
            &self.pos,
            &m.eds,
            &self.p_prop,
            |u, v| gains.get_db(u, v),
            self.t,
        );
    }

    /// The global state s[t] as a vector.
    pub fn state(&mut self) -> Vec<f32> {
        let mut out = vec![0.0; self.model.state.dim()];
        self.write_state(&mut out);
        out
    }

    pub fn model(&self) -> &Arc<Model> {
        &self.model
    }
    /// The current step t.
    pub fn t(&self) -> usize {
        self.t
    }
    pub fn episode(&self) -> u64 {
        self.episode
    }
    pub fn env_index(&self) -> u64 {
        self.env_index
    }
    /// Whether t = T.
    pub fn done(&self) -> bool {
        self.t >= self.model.steps()
    }
    /// q_u[t].
    pub fn positions(&self) -> &[Vector2<f64>] {
        &self.pos
    }
    /// kappa_u[t], the propulsion power of each UAV's last move (hover at t = 0).
    pub fn propulsion_power(&self) -> &[f64] {
        &self.p_prop
    }
    /// G[t], the whole matrix (computing the entries the step did not need).
    pub fn gains(&mut self) -> &GainMatrix {
        let m = &*self.model;
        let pl = PathLoss::new(&m.scenario.channel, m.scenario.uav.altitude_m);
        self.gains.complete(&pl, &m.eds)
    }

    /// How many entries of G[t] are computed (in the matrix): the rest are computed when
    /// asked for.
    pub fn gains_computed(&self) -> usize {
        self.gains.known()
    }

    /// G_{u,v}[t] in dB (eq. 10), from the matrix where it is computed, else computed now.
    pub fn gain_db(&self, u: usize, v: usize) -> f64 {
        self.gains.known_db(u, v).unwrap_or_else(|| {
            let m = &*self.model;
            let pl = PathLoss::new(&m.scenario.channel, m.scenario.uav.altitude_m);
            channel::gain_db(&pl, &self.pos[u], &m.eds[v])
        })
    }
    /// A[t]: the UAV of each ED, -1 for none.
    pub fn association(&self) -> &[i32] {
        &self.assoc
    }
    /// The association the last step's links used.
    pub fn association_used(&self) -> &[i32] {
        &self.assoc_used
    }
    /// What the last step produced.
    pub fn last(&self) -> &StepMetrics {
        &self.last
    }
    /// Figures of the episode so far.
    pub fn summary(&self) -> EpisodeSummary {
        self.acc.summary()
    }
}
