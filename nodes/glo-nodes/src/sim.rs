//! `sim_node`: the ground truth. It places the EDs, publishes them once, and at every step t
//! publishes the sim time, each UAV's pose and status and the gain matrix G[t]; then it waits for
//! the association A[t] and every gateway's setpoint and LoRa configuration of step t (lock step),
//! or for dt (real time), flies each UAV towards its setpoint with the model's constraints, and
//! publishes the step's metrics.
//!
//! A setpoint is projected onto the UAV's feasible moves: the cone direction and speed of the
//! discretised sets whose move ends closest to it (`Mobility::best_move`, eqs. 1-2 under P_max);
//! the model's `Env` then enforces the area and the safety distance (Algorithm 2). A gateway's
//! setpoint is exactly the end point of the move it chose (`Mobility::setpoint`), so the sim flies
//! that move: this is what makes a mission over DDS equal to `glo episode`.
//!
//! The step itself is I/O-free: [`SimCore`] files the answers (refusing bad ones with an
//! [`InputError`]), steps the model's `Env` and builds the messages to publish; `run` only
//! moves messages between DDS (and the MAVLink vehicles) and the core, and paces the steps.

use std::path::PathBuf;
use std::pin::Pin;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _, Result};
use futures::{Stream, StreamExt};
use glo_model::config::{sf_index, tp_index};
use glo_model::nalgebra::Vector2;
use glo_model::{Action, Env, EpisodeSummary, FlownStep, Model, ModelError};
use glo_msgs::builtin_interfaces::Time;
use glo_msgs::geometry_msgs::{PoseArray, PoseStamped};
use glo_msgs::glo_msgs::{
    Association, EdPositions, GainMatrix, LoraConfig, StepMetrics, UavStatus,
};
use glo_msgs::rosgraph_msgs::Clock;
use glo_ros::liveness::{self, Change, Peer, Peers};
use glo_ros::mission::{self, Dropped, Keyed, MissionId, Offer, Participant, Tally, Vouched};
use glo_ros::topics::Topics;
use glo_ros::{dds, wire};
use ros2_client::{Node, Publisher};
use serde::Serialize;

use crate::standin::Report;
pub use crate::vehicle_source::VehicleSource;
use crate::vehicle_source::{ReportError, VehicleLog, VehicleWatch};

/// How the sim node paces the mission.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// Pace steps at dt with the latest inputs instead of waiting for every answer.
    pub realtime: bool,
    /// Lock step: how long to wait for one step's answers before giving up.
    pub step_timeout: Duration,
    /// Lock step: how long to wait for step 0's answers (the nodes may still be starting:
    /// loading a policy, building a large scenario).
    pub start_timeout: Duration,
    /// How long to stay up after the last step so that readers get the final samples.
    pub linger: Duration,
    /// Write the per-step latencies (JSON) here.
    pub latency_out: Option<PathBuf>,
    /// Play each UAV's autopilot over MAVLink: UAV N's vehicle link URL and the signing key.
    /// The setpoints then come over MAVLink instead of /uavN/setpoint.
    pub vehicles: Option<(Vec<String>, Option<[u8; 32]>)>,
    /// Where the UAVs' positions come from: the model's moves, or each UAV's autopilot.
    pub vehicle_source: VehicleSource,
    /// The mission: the key of every keyed sample it takes and publishes.
    pub mission: MissionId,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            realtime: false,
            step_timeout: Duration::from_secs(30),
            start_timeout: Duration::from_secs(300),
            linger: Duration::from_millis(500),
            latency_out: None,
            vehicles: None,
            vehicle_source: VehicleSource::Model,
            mission: MissionId::default(),
        }
    }
}

/// What a mission produced: the summary `glo episode --json` prints, plus the scenario's size.
#[derive(Debug, Clone, Serialize)]
pub struct MissionReport {
    #[serde(flatten)]
    pub summary: EpisodeSummary,
    pub uavs: usize,
    pub eds: usize,
    pub seed: u64,
    /// The mission id (16 hex digits).
    pub mission: String,
    /// Samples the sim did not take, per topic and why (other mission, unvouched, refused,
    /// stale, undecodable); empty when every sample was good.
    pub dropped: Tally,
    /// Which gateways flew which steps: steps flown with each gateway up, losses and rejoins.
    pub gateways: GatewayLog,
    /// With a vehicle source: where positions came from, lost steps, refused reports.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub vehicles: Option<VehicleLog>,
}

/// The per-step latency of the suite, microseconds: from just before the sim publishes the gains
/// of step t until the last answer the step waits for (association, every setpoint and LoRa
/// configuration) has arrived.
#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    pub uavs: usize,
    pub eds: usize,
    pub realtime: bool,
    pub step_us: Vec<f64>,
    /// When the sim had every answer of step 0 (the suite is up), seconds since the Unix epoch.
    pub step0_done_unix_s: f64,
}

/// One answer the sim takes: the association's, or a gateway's (UAV index first).
#[derive(Debug, Clone, PartialEq)]
pub enum Input {
    /// A[t] from the association node.
    Association(Association),
    /// A UAV's setpoint (from `/uavN/setpoint` or its MAVLink vehicle link).
    Setpoint(usize, PoseStamped),
    /// A UAV's LoRa configuration.
    Lora(usize, LoraConfig),
    /// A position report of a UAV's vehicle (a vehicle source).
    Position(usize, Report),
}

/// Why an answer was refused; the sim logs it, counts it, and keeps waiting for a good one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    #[error("ignored a sample of mission {key} (this is mission {mission})")]
    OtherMission { key: MissionId, mission: MissionId },
    #[error(
        "refused an answer stamped for step {step}: the mission is at step {t} (lock step takes \
         step t only, real time t - 1 and t)"
    )]
    StepWindow { step: u32, t: u32 },
    #[error("refused the association of step {step}: {what} (Algorithm 1's constraints)")]
    Association { step: u32, what: String },
    #[error(
        "refused a setpoint whose stamp is no step's sim time (t dt): UAV {uav}, stamp {} s + {} ns",
        stamp.sec,
        stamp.nanosec
    )]
    SetpointStamp { uav: usize, stamp: Time },
    #[error(
        "refused a setpoint: it must be finite and in frame `map` (UAV {uav}, frame `{frame}`, \
         x {x}, y {y})"
    )]
    SetpointValue {
        uav: usize,
        frame: String,
        x: f64,
        y: f64,
    },
    #[error(
        "refused a setpoint out of reach: UAV {uav} at step {step} asked for ({x}, {y}), outside \
         the area grown by one move of S_max dt = {reach_m} m"
    )]
    SetpointArea {
        uav: usize,
        step: u32,
        x: f64,
        y: f64,
        reach_m: f64,
    },
    #[error(
        "refused a LoRa configuration outside the scenario's tables: UAV {uav}, SF {sf}, TP \
         {tp_dbm} dBm (SFs {sf_table:?}, TPs {tp_table:?} dBm)"
    )]
    Lora {
        uav: usize,
        sf: u8,
        tp_dbm: f64,
        sf_table: Vec<u8>,
        tp_table: Vec<f64>,
    },
    #[error("refused an answer for UAV {uav}: the scenario has {uavs} UAVs")]
    Uav { uav: usize, uavs: usize },
    #[error(transparent)]
    Report(#[from] ReportError),
}

impl InputError {
    /// The column of the drop tally it counts in.
    pub fn kind(&self) -> Dropped {
        match self {
            InputError::OtherMission { .. } => Dropped::OtherMission,
            _ => Dropped::Refused,
        }
    }
}

/// Why a step could not be taken.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("step {t}: the association")]
    Association {
        t: usize,
        #[source]
        source: ModelError,
    },
    #[error("step {t}: stepping the model")]
    Model {
        t: usize,
        #[source]
        source: ModelError,
    },
}

/// What became of an answer that was not refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Filed {
    /// Filed for the current step (any step in real time).
    Taken,
    /// An answer for an earlier step, ignored (counted as stale).
    OtherStep(u32),
    /// A setpoint from a participant that has not vouched for it with a LoRa configuration of
    /// this mission yet: it waits.
    Waiting,
}

/// The answers of one step (lock step) or the latest answers (real time): A[t], and each UAV's
/// setpoint and (SF, TP) indices.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepInputs {
    pub association: Option<Vec<i32>>,
    pub setpoints: Vec<Option<Vector2<f64>>>,
    pub lora: Vec<Option<(usize, usize)>>,
    /// Whether each gateway's return guard flew its move (from its LoRa configuration).
    pub returning: Vec<bool>,
    /// With a vehicle source: each vehicle's report of where it ended the step (lock step)
    /// or its latest (real time); `None` without a vehicle source.
    pub positions: Option<Vec<Option<Report>>>,
}

impl StepInputs {
    /// No answer yet, for `n` UAVs.
    pub fn new(n: usize) -> Self {
        StepInputs {
            association: None,
            setpoints: vec![None; n],
            lora: vec![None; n],
            returning: vec![false; n],
            positions: None,
        }
    }

    /// No answer yet, for `n` UAVs whose positions come from their vehicles.
    pub fn with_vehicles(n: usize) -> Self {
        StepInputs {
            positions: Some(vec![None; n]),
            ..StepInputs::new(n)
        }
    }

    /// Forgets every answer.
    pub fn clear(&mut self) {
        self.association = None;
        self.setpoints.iter_mut().for_each(|s| *s = None);
        self.lora.iter_mut().for_each(|s| *s = None);
        if let Some(p) = &mut self.positions {
            p.iter_mut().for_each(|s| *s = None);
        }
    }

    /// Whether every answer is in.
    pub fn complete(&self) -> bool {
        let n = self.setpoints.len();
        self.complete_for(&vec![true; n], &vec![false; n])
    }

    /// Whether the association and the answers of every UAV whose gateway is up are in (with
    /// a vehicle source: its LoRa configuration, and the position of every vehicle not lost).
    pub fn complete_for(&self, up: &[bool], lost: &[bool]) -> bool {
        let is = |v: &[bool], u: usize, default: bool| v.get(u).copied().unwrap_or(default);
        self.association.is_some()
            && (0..self.setpoints.len()).all(|u| {
                let answered = match &self.positions {
                    None => self.setpoints[u].is_some() && self.lora[u].is_some(),
                    Some(_) => self.lora[u].is_some(),
                };
                !is(up, u, true) || answered
            })
            && self
                .positions
                .as_ref()
                .is_none_or(|p| (0..p.len()).all(|u| is(lost, u, false) || p[u].is_some()))
    }

    /// The topics whose answer is still missing (of the gateways that are up), for the timeout
    /// message.
    pub fn missing(&self, topics: &Topics, up: &[bool]) -> Vec<String> {
        let mut m = Vec::new();
        if self.association.is_none() {
            m.push(topics.association().ros());
        }
        if let Some(p) = &self.positions {
            m.extend(
                (0..p.len())
                    .filter(|&u| p[u].is_none())
                    .map(|u| format!("UAV {u}'s vehicle position")),
            );
        }
        for u in (0..self.setpoints.len()).filter(|&u| up.get(u).copied().unwrap_or(true)) {
            if self.setpoints[u].is_none() && self.positions.is_none() {
                m.push(topics.setpoint(u).ros());
            }
            if self.lora[u].is_none() {
                m.push(topics.lora_config(u).ros());
            }
        }
        m
    }
}

/// What happened to a gateway, at which step.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct GatewayEvent {
    /// The step during which it happened: a loss takes effect at once; a rejoin is the first
    /// step flown with the gateway up again (after it answered a current step).
    pub step: usize,
    pub uav: usize,
    /// `lost` (no heartbeat for the lease), `left` (it stopped in order) or `rejoined`.
    pub event: &'static str,
}

/// Which gateways flew the mission: per UAV the steps flown with its gateway up, and every
/// loss and rejoin (the summary's `gateways`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct GatewayLog {
    pub up_steps: Vec<usize>,
    pub events: Vec<GatewayEvent>,
}

/// The messages of one step's state: the sim time, each UAV's pose, neighbours and status, and
/// G[t] (none after the last step, which has no answer to wait for).
#[derive(Debug, Clone, PartialEq)]
pub struct StateMsgs {
    pub clock: Clock,
    pub poses: Vec<PoseStamped>,
    /// Per UAV u: the other UAVs it senses (`ObservationLayout::senses` with a margin of one
    /// step of flight, S_max dt), in UAV index order.
    pub neighbours: Vec<PoseArray>,
    pub statuses: Vec<UavStatus>,
    pub gains: Option<GainMatrix>,
}

/// The sim node without I/O: the model's `Env` of the mission (environment 0, episode 0), each
/// UAV's heading and LoRa configuration, and the answers filed for the step.
pub struct SimCore {
    model: Arc<Model>,
    env: Env,
    yaw: Vec<f64>,
    /// The LoRa configuration a UAV keeps until its gateway commands one (real time).
    lora_now: Vec<(usize, usize)>,
    inputs: StepInputs,
    mission: MissionId,
    /// Per UAV: the participants that sent its LoRa configuration, and setpoints waiting.
    vouched: Vec<Vouched<PoseStamped>>,
    tally: Tally,
    topics: Topics,
    /// Real time: the step of the answer in each slot (association, then per UAV setpoint and
    /// LoRa configuration), so that a late answer does not replace a newer one.
    filed_steps: Vec<Option<u32>>,
    /// Per UAV: whether its gateway is up now; a gateway never heard counts as up.
    up: Vec<bool>,
    /// The gateways that were up when the current step's state went out (the association
    /// node assigned over them).
    published_up: Vec<bool>,
    /// Gateways heard again after a loss; each is up again from the step after it answered a
    /// current step (so that a restarted gateway has caught up with the mission's history
    /// before the mission waits for it).
    rejoining: Vec<bool>,
    rejoin_ready: Vec<bool>,
    gateways: GatewayLog,
    /// With a vehicle source: the checks on the vehicles' reports.
    vehicles: Option<VehicleWatch>,
}

impl SimCore {
    /// Mission `mission`'s start: the UAVs at their starts, heading for the CS; `topics` name
    /// the drop tally's rows.
    pub fn new(model: Arc<Model>, mission: MissionId, topics: &Topics) -> SimCore {
        let n = model.n_uavs();
        let mut env = Env::new(Arc::clone(&model), 0);
        env.reset_to(0);
        let cs = model.mobility.cs;
        let yaw = env
            .positions()
            .iter()
            .map(|p| glo_model::mobility::heading(p, &cs, 0.0))
            .collect();
        SimCore {
            lora_now: vec![(model.fixed_sf_idx, model.fixed_tp_idx); n],
            inputs: StepInputs::new(n),
            mission,
            vouched: (0..n).map(|_| Vouched::default()).collect(),
            tally: Tally::default(),
            topics: topics.clone(),
            filed_steps: vec![None; 1 + 3 * n],
            up: vec![true; n],
            published_up: vec![true; n],
            rejoining: vec![false; n],
            rejoin_ready: vec![false; n],
            gateways: GatewayLog {
                up_steps: vec![0; n],
                events: Vec::new(),
            },
            vehicles: None,
            yaw,
            env,
            model,
        }
    }

    /// The same core with the UAVs' positions from `source`: the steps are flown where the
    /// vehicles report they are (`Env::step_flown`) instead of by the model's moves.
    pub fn with_vehicle_source(mut self, source: &VehicleSource) -> SimCore {
        if *source == VehicleSource::Model {
            return self;
        }
        let (n, sc) = (self.model.n_uavs(), &self.model.scenario);
        self.vehicles = Some(VehicleWatch::new(
            source,
            n,
            sc.uav.s_max_mps,
            sc.dt(),
            [sc.area.x_max_m, sc.area.y_max_m],
            sc.uav.arrival_radius_m,
        ));
        self.inputs = StepInputs::with_vehicles(n);
        self
    }

    /// Marks the vehicles silent for the position lease as lost (with a vehicle source); in
    /// lock step (`realtime` false) a vehicle never heard is waited for instead.
    pub fn expire_vehicles(&mut self, now: Instant, realtime: bool) {
        let t = self.t();
        if let Some(w) = &mut self.vehicles {
            w.expire(now, t, realtime);
        }
    }

    /// Per UAV: whether its vehicle's position is lost (all false without a vehicle source).
    pub fn vehicles_lost(&self) -> Vec<bool> {
        self.vehicles
            .as_ref()
            .map_or_else(|| vec![false; self.model.n_uavs()], |w| w.lost().to_vec())
    }

    /// The vehicles' log so far (with a vehicle source).
    pub fn vehicle_log(&self) -> Option<&VehicleLog> {
        self.vehicles.as_ref().map(VehicleWatch::log)
    }

    /// The model's environment (positions, gains, the last step's metrics).
    pub fn env(&self) -> &Env {
        &self.env
    }

    /// The current step t (the next to fly).
    pub fn t(&self) -> usize {
        self.env.t()
    }

    /// The answers filed so far.
    pub fn inputs(&self) -> &StepInputs {
        &self.inputs
    }

    /// Forgets the answers (lock step does at the start of every step).
    pub fn clear_inputs(&mut self) {
        self.inputs.clear();
        self.filed_steps.iter_mut().for_each(|s| *s = None);
    }

    /// Whether an answer of `step` may fill slot `slot` (no newer answer is in it); marks it.
    fn newest(&mut self, slot: usize, step: u32) -> bool {
        match self.filed_steps[slot] {
            Some(s) if s > step => false,
            _ => {
                self.filed_steps[slot] = Some(step);
                true
            }
        }
    }

    /// How many answers were refused (failed validation or did not decode).
    pub fn rejected(&self) -> u64 {
        self.tally.total(Dropped::Refused) + self.tally.total(Dropped::Undecodable)
    }

    /// The samples not taken so far, per topic and why.
    pub fn tally(&self) -> &Tally {
        &self.tally
    }

    /// Mutable access to the tally (for samples the core does not see, e.g. heartbeats).
    pub fn tally_mut(&mut self) -> &mut Tally {
        &mut self.tally
    }

    /// Gateway `u` is gone (`lost` or `left`): from now on the step does not wait for it, its
    /// EDs are served by no one until the association node re-associates them at the next
    /// step, and its UAV hovers.
    pub fn gateway_down(&mut self, u: usize, event: &'static str) {
        if u >= self.up.len() {
            return;
        }
        // One that was rejoining and fell silent again simply stays down.
        self.rejoining[u] = false;
        self.rejoin_ready[u] = false;
        if self.up[u] {
            self.up[u] = false;
            self.gateways.events.push(GatewayEvent {
                step: self.t(),
                uav: u,
                event,
            });
        }
    }

    /// Gateway `u` is heard (again): if it was down, it rejoins once it answers a current
    /// step.
    pub fn gateway_heard(&mut self, u: usize) {
        if u < self.up.len() && !self.up[u] {
            self.rejoining[u] = true;
        }
    }

    /// A LoRa configuration of UAV `u` for step `step` came in: a rejoining gateway that
    /// answers the current or the last step has caught up.
    fn answered(&mut self, u: usize, step: u32) {
        if self.rejoining.get(u).copied().unwrap_or(false) && step as usize + 1 >= self.t() {
            self.rejoin_ready[u] = true;
        }
    }

    /// Per UAV: whether its gateway is up now.
    pub fn gateways_up(&self) -> &[bool] {
        &self.up
    }

    /// The gateways' log so far.
    pub fn gateway_log(&self) -> &GatewayLog {
        &self.gateways
    }

    /// Whether the association and the answers of every gateway that is up are in.
    pub fn step_complete(&self) -> bool {
        // Without a vehicle source no vehicle is lost (an empty slice reads as all false).
        let lost = self.vehicles.as_ref().map_or(&[][..], VehicleWatch::lost);
        self.inputs.complete_for(&self.up, lost)
    }

    /// The topics still missing for the step (of the gateways that are up).
    pub fn missing(&self) -> Vec<String> {
        self.inputs.missing(&self.topics, &self.up)
    }

    /// Counts a sample of `topic` that did not decode.
    pub fn count_undecodable(&mut self, topic: &str, why: &str) {
        self.tally.count(topic, Dropped::Undecodable, &why);
    }

    /// Counts the setpoints still waiting for a voucher as unvouched (at the mission's end).
    pub fn count_still_waiting(&mut self) {
        for u in 0..self.vouched.len() {
            let name = self.topics.setpoint(u).ros();
            for _ in 0..self.vouched[u].waiting() {
                self.tally.count(
                    &name,
                    Dropped::Unvouched,
                    &"no LoRa configuration of this mission came from its participant",
                );
            }
            self.vouched[u] = Vouched::default();
        }
    }

    /// The tally row of an input.
    fn topic_of(&self, input: &Input) -> String {
        match input {
            Input::Association(_) => self.topics.association().ros(),
            Input::Setpoint(u, _) => self.topics.setpoint(*u).ros(),
            Input::Lora(u, _) => self.topics.lora_config(*u).ros(),
            Input::Position(u, _) => format!("UAV {u}'s vehicle position"),
        }
    }

    /// The ED layout, sent once (stamped at step 0).
    pub fn eds(&self) -> EdPositions {
        let dt = self.model.scenario.dt();
        EdPositions {
            header: wire::header(0, dt, wire::MAP_FRAME),
            mission: self.mission.0,
            positions: self.model.eds.iter().map(|g| wire::point(g, 0.0)).collect(),
        }
    }

    /// The messages of the current step's state; the gateways heard again since the last step
    /// are up from this one, and the gains say which are up.
    pub fn state(&mut self) -> StateMsgs {
        for u in 0..self.up.len() {
            if self.rejoining[u] && self.rejoin_ready[u] {
                (self.rejoining[u], self.rejoin_ready[u]) = (false, false);
                self.up[u] = true;
                self.gateways.events.push(GatewayEvent {
                    step: self.t(),
                    uav: u,
                    event: "rejoined",
                });
            }
        }
        self.published_up = self.up.clone();
        // The whole G[t] for /gains (the step computed only the entries it needed).
        let gains = (self.env.t() < self.model.steps()).then(|| self.env.gains().clone());
        let (model, env) = (&self.model, &self.env);
        let t = env.t();
        let sc = &model.scenario;
        let (dt, h) = (sc.dt(), sc.uav.altitude_m);
        let last = env.last();
        let moved = t > 0;
        let poses: Vec<PoseStamped> = env
            .positions()
            .iter()
            .enumerate()
            .map(|(u, p)| wire::pose_stamped(p, h, self.yaw[u], t, dt))
            .collect();
        let margin = sc.uav.s_max_mps * dt;
        let neighbours = env
            .positions()
            .iter()
            .enumerate()
            .map(|(u, p)| PoseArray {
                header: wire::header(t, dt, wire::MAP_FRAME),
                poses: env
                    .positions()
                    .iter()
                    .enumerate()
                    .filter(|&(w, q)| w != u && model.obs.senses(p, q, margin))
                    .map(|(w, _)| poses[w].pose)
                    .collect(),
            })
            .collect();
        StateMsgs {
            clock: Clock {
                clock: wire::stamp(t, dt),
            },
            poses,
            neighbours,
            statuses: env
                .positions()
                .iter()
                .enumerate()
                .map(|(u, p)| UavStatus {
                    header: wire::header(t, dt, ""),
                    mission: self.mission.0,
                    step: t as u32,
                    propulsion_power_w: env.propulsion_power()[u],
                    speed_mps: if moved { last.speed_mps[u] } else { 0.0 },
                    returning: moved && last.returning[u],
                    collision: moved && last.collision[u],
                    arrived: model.arrived(p),
                })
                .collect(),
            gains: gains.map(|g| GainMatrix {
                header: wire::header(t, dt, ""),
                mission: self.mission.0,
                step: t as u32,
                n_uavs: g.n_uavs as u32,
                n_eds: g.n_eds as u32,
                gain_db: g.db,
                gateway_up: self.published_up.clone(),
            }),
        }
    }

    /// Checks an answer from `from` (a DDS participant; `None` for this process's own MAVLink
    /// vehicle links) against the mission and the scenario and files it for the current step
    /// (lock step: step t; real time: t - 1 or t). Another mission's sample, a refused one, a
    /// stale one and a setpoint whose participant never vouched are counted in the tally; the
    /// error says why.
    pub fn file(
        &mut self,
        from: Option<Participant>,
        input: Input,
        realtime: bool,
    ) -> Result<Filed, InputError> {
        let topic = self.topic_of(&input);
        let lora_step = match &input {
            Input::Lora(u, c) => Some((*u, c.step)),
            _ => None,
        };
        // A vehicle repeats its last report until it has flown the next step: not a drop.
        let repeat_ok = from.is_none() || matches!(input, Input::Position(..));
        let r = self.vouch_and_file(from, input, realtime);
        if let (Some((u, step)), Ok(Filed::Taken | Filed::OtherStep(_))) = (lora_step, &r) {
            self.answered(u, step);
        }
        match &r {
            Err(e) => self.tally.count(&topic, e.kind(), e),
            // A MAVLink setpoint stream repeats the latest setpoint until a new one comes (the
            // offboard keep-alive): an older step's repeat is not a dropped answer.
            Ok(Filed::OtherStep(_)) if repeat_ok => {}
            Ok(Filed::OtherStep(step)) => self.tally.count(
                &topic,
                Dropped::Stale,
                &format_args!("an answer for step {step}, the mission is at {}", self.t()),
            ),
            Ok(_) => {}
        }
        r
    }

    fn vouch_and_file(
        &mut self,
        from: Option<Participant>,
        input: Input,
        realtime: bool,
    ) -> Result<Filed, InputError> {
        let mission = self.mission;
        let key = |m: &dyn Keyed| {
            mission::check(mission, m).map_err(|key| InputError::OtherMission { key, mission })
        };
        match (&input, from) {
            (Input::Association(a), _) => key(a)?,
            (Input::Lora(u, c), from) => {
                key(c)?;
                if let (Some(p), Some(v)) = (from, self.vouched.get_mut(*u)) {
                    let u = *u;
                    for sp in v.vouch(p) {
                        // Setpoints that waited for this voucher: filed as if they came now.
                        let r = self.check_and_file(Input::Setpoint(u, sp), realtime);
                        let name = self.topics.setpoint(u).ros();
                        match r {
                            Err(e) => self.tally.count(&name, e.kind(), &e),
                            Ok(Filed::OtherStep(s)) => self.tally.count(
                                &name,
                                Dropped::Stale,
                                &format_args!("a setpoint for step {s}"),
                            ),
                            Ok(_) => {}
                        }
                    }
                }
            }
            (Input::Setpoint(u, _), Some(p)) if *u < self.vouched.len() => {
                let u = *u;
                let Input::Setpoint(_, sp) = input else {
                    unreachable!("matched above")
                };
                return match self.vouched[u].offer(p, sp) {
                    Offer::Taken(sp) => self.check_and_file(Input::Setpoint(u, sp), realtime),
                    Offer::Waiting { evicted } => {
                        let name = self.topics.setpoint(u).ros();
                        for _ in 0..evicted {
                            self.tally.count(
                                &name,
                                Dropped::Unvouched,
                                &"waited too long for a LoRa configuration of this mission",
                            );
                        }
                        Ok(Filed::Waiting)
                    }
                };
            }
            (Input::Position(u, _), Some(p)) => {
                // Over DDS a vehicle's positions come from one participant (`VehicleWatch`).
                let u = *u;
                if let Some(w) = &mut self.vehicles {
                    w.admit(u, p)?;
                }
                let r = self.check_and_file(input, realtime);
                if let (Ok(_), Some(w)) = (&r, &mut self.vehicles) {
                    w.lock(u, p);
                }
                return r;
            }
            (Input::Setpoint(..) | Input::Position(..), _) => {}
        }
        self.check_and_file(input, realtime)
    }

    fn check_and_file(&mut self, input: Input, realtime: bool) -> Result<Filed, InputError> {
        let m = &*self.model;
        let nu = m.n_uavs();
        let dt = m.scenario.dt();
        let t = self.env.t() as u32;
        // Lock step takes step t; real time the latest answers, of step t - 1 or t. An answer
        // for a step not flown yet is bogus; one for an older step is stale.
        let window = |step: u32| -> Result<bool, InputError> {
            if step > t {
                Err(InputError::StepWindow { step, t })
            } else {
                Ok(step == t || (realtime && step + 1 == t))
            }
        };
        let uav_in_range = |uav: usize| {
            if uav < nu {
                Ok(())
            } else {
                Err(InputError::Uav { uav, uavs: nu })
            }
        };
        match input {
            Input::Association(a) => {
                if !window(a.step)? {
                    return Ok(Filed::OtherStep(a.step));
                }
                let sc = &m.scenario;
                if let Some(what) = glo_model::association::violation(
                    &sc.association,
                    sc.uav.altitude_m,
                    t as usize,
                    self.env.positions(),
                    &m.eds,
                    &self.published_up,
                    &a.uav_of_ed,
                ) {
                    return Err(InputError::Association { step: a.step, what });
                }
                if !self.newest(0, a.step) {
                    return Ok(Filed::OtherStep(a.step));
                }
                self.inputs.association = Some(a.uav_of_ed);
            }
            Input::Setpoint(uav, sp) => {
                uav_in_range(uav)?;
                let step =
                    wire::step_of(&sp.header.stamp, dt).ok_or(InputError::SetpointStamp {
                        uav,
                        stamp: sp.header.stamp,
                    })?;
                if !window(step)? {
                    return Ok(Filed::OtherStep(step));
                }
                let p = &sp.pose.position;
                if !(wire::in_map_frame(&sp.header) && p.x.is_finite() && p.y.is_finite()) {
                    return Err(InputError::SetpointValue {
                        uav,
                        frame: sp.header.frame_id.clone(),
                        x: p.x,
                        y: p.y,
                    });
                }
                let area = &m.scenario.area;
                let reach_m = m.scenario.uav.s_max_mps * dt;
                let inside = |v: f64, max: f64| (-reach_m..=max + reach_m).contains(&v);
                if !(inside(p.x, area.x_max_m) && inside(p.y, area.y_max_m)) {
                    return Err(InputError::SetpointArea {
                        uav,
                        step,
                        x: p.x,
                        y: p.y,
                        reach_m,
                    });
                }
                if !self.newest(1 + 2 * uav, step) {
                    return Ok(Filed::OtherStep(step));
                }
                self.inputs.setpoints[uav] = Some(wire::horizontal(&sp));
            }
            Input::Lora(uav, c) => {
                uav_in_range(uav)?;
                if !window(c.step)? {
                    return Ok(Filed::OtherStep(c.step));
                }
                let lora = &m.scenario.lora;
                let sf = sf_index(&lora.spreading_factors, c.spreading_factor);
                let tp = tp_index(&lora.tp_dbm, c.tx_power_dbm);
                let (Some(sf), Some(tp)) = (sf, tp) else {
                    return Err(InputError::Lora {
                        uav,
                        sf: c.spreading_factor,
                        tp_dbm: c.tx_power_dbm,
                        sf_table: lora.spreading_factors.clone(),
                        tp_table: lora.tp_dbm.clone(),
                    });
                };
                if !self.newest(2 + 2 * uav, c.step) {
                    return Ok(Filed::OtherStep(c.step));
                }
                self.inputs.lora[uav] = Some((sf, tp));
                self.inputs.returning[uav] = c.returning;
            }
            Input::Position(uav, r) => {
                uav_in_range(uav)?;
                let Some(w) = &mut self.vehicles else {
                    return Ok(Filed::OtherStep(t));
                };
                w.check(uav, &r, Instant::now(), t as usize)?;
                // The vehicle's clock: lock step stamps the end of step s with (s + 1) dt; the
                // report at 0 is the vehicle at its start, before it flew.
                let dt_us = dt * 1e6;
                let ends = (r.time_us as f64 / dt_us).round() as u64;
                if !realtime {
                    let Some(step) = ends.checked_sub(1) else {
                        return Ok(Filed::OtherStep(0));
                    };
                    let step = u32::try_from(step).unwrap_or(u32::MAX);
                    if !window(step)? {
                        return Ok(Filed::OtherStep(step));
                    }
                }
                let stamp = u32::try_from(ends).unwrap_or(u32::MAX);
                if !self.newest(1 + 2 * nu + uav, stamp) {
                    return Ok(Filed::OtherStep(stamp));
                }
                if let Some(p) = &mut self.inputs.positions {
                    p[uav] = Some(r);
                }
            }
        }
        Ok(Filed::Taken)
    }

    /// The actions the filed answers ask for: each UAV's move towards its setpoint (hovering
    /// without one; `Mobility::best_move`) with its latest LoRa configuration.
    fn actions(&mut self) -> Vec<Action> {
        let before = self.env.positions();
        (0..self.model.n_uavs())
            .map(|u| {
                if let Some(l) = self.inputs.lora[u] {
                    self.lora_now[u] = l;
                }
                let target = self.inputs.setpoints[u].unwrap_or(before[u]);
                let (d, s) = self.model.mobility.best_move(&before[u], &target);
                Action {
                    direction: d,
                    speed: s,
                    sf: self.lora_now[u].0,
                    tp: self.lora_now[u].1,
                }
            })
            .collect()
    }

    /// Flies step t with the filed answers (the association, if one came, replaces the
    /// environment's own) and returns the step's metrics message.
    pub fn step(&mut self) -> Result<StepMetrics, StepError> {
        let t = self.env.t();
        if let Some(a) = &self.inputs.association {
            // A gateway lost during the step decodes nothing: its EDs are unserved this step.
            let a: Vec<i32> = a
                .iter()
                .map(|&x| {
                    if x >= 0 && !self.up.get(x as usize).copied().unwrap_or(true) {
                        glo_model::association::UNASSOCIATED
                    } else {
                        x
                    }
                })
                .collect();
            self.env
                .override_association(&a)
                .map_err(|source| StepError::Association { t, source })?;
        }
        for (u, &up) in self.up.iter().enumerate() {
            self.gateways.up_steps[u] += usize::from(up);
        }
        let before: Vec<Vector2<f64>> = self.env.positions().to_vec();
        let actions = self.actions();
        if let Some(w) = &mut self.vehicles {
            // Where each vehicle reports it is (a lost one: its last good report).
            let reports = self.inputs.positions.clone().unwrap_or_default();
            let flown: Vec<FlownStep> = (0..actions.len())
                .map(|u| {
                    let r = reports.get(u).copied().flatten().or_else(|| w.last_good(u));
                    FlownStep {
                        pos: r.map_or(before[u], |r| Vector2::new(r.enu[0], r.enu[1])),
                        speed_mps: r.map_or(0.0, |r| r.velocity_enu[0].hypot(r.velocity_enu[1])),
                        sf: actions[u].sf,
                        tp: actions[u].tp,
                        returning: self.inputs.returning.get(u).copied().unwrap_or(false),
                    }
                })
                .collect();
            w.stepped();
            self.env
                .step_flown(&flown)
                .map_err(|source| StepError::Model { t, source })?;
        } else {
            self.env
                .step(&actions)
                .map_err(|source| StepError::Model { t, source })?;
        }
        for (u, b) in before.iter().enumerate() {
            let d = self.env.positions()[u] - b;
            if d.norm() > 1e-9 {
                self.yaw[u] = d.y.atan2(d.x);
            }
        }
        Ok(self.metrics())
    }

    /// The metrics message of the last step.
    pub fn metrics(&self) -> StepMetrics {
        let m = self.env.last();
        let l = &m.links;
        StepMetrics {
            header: wire::header(m.t, self.model.scenario.dt(), ""),
            mission: self.mission.0,
            step: m.t as u32,
            ee_sys_bit_per_j: m.ee_sys,
            ee_global_bit_per_j: m.ee_global,
            team_reward: m.team_reward,
            zeta_bit_per_j: l.zeta.clone(),
            rate_bps: l.rate_bps.clone(),
            ed_tx_power_w: l.ed_tx_power_w.clone(),
            associated: l.associated.clone(),
            decoded: l.decoded.clone(),
            reward: m.reward.clone(),
            done: m.done,
            gateway_up: self.up.clone(),
            collision: m.collision.clone(),
            outside_area: if self.vehicles.is_some() {
                m.outside_area.clone()
            } else {
                Vec::new()
            },
            position_lost: self
                .vehicles
                .as_ref()
                .map_or_else(Vec::new, |w| w.lost().to_vec()),
        }
    }

    /// The mission's summary so far.
    pub fn summary(&self) -> EpisodeSummary {
        self.env.summary()
    }
}

/// One message the sim node receives, with the participant that sent it (`None`: this
/// process's MAVLink vehicle links).
enum Incoming {
    Input(Option<Participant>, Input),
    /// A heartbeat, and the gateway whose topic (`/uavN/gateway_heartbeat`) it came on (`None`:
    /// `/heartbeat`).
    Heartbeat(Participant, glo_msgs::glo_msgs::Heartbeat, Option<usize>),
    ReadError(String, String),
    /// A sample refused before it became an input (topic, why).
    Refused(String, String),
}

type Inbound<'a> = Pin<Box<dyn Stream<Item = Incoming> + 'a>>;

/// Files one message with the core and logs what became of it; true when it was taken.
fn accept(core: &mut SimCore, msg: Incoming, realtime: bool) -> bool {
    match msg {
        Incoming::ReadError(topic, e) => {
            core.count_undecodable(&topic, &e);
            false
        }
        Incoming::Refused(topic, why) => {
            core.tally_mut().count(&topic, Dropped::Refused, &why);
            false
        }
        // Every drop is counted and logged by the core's tally.
        Incoming::Input(from, input) => {
            matches!(core.file(from, input, realtime), Ok(Filed::Taken))
        }
        // Filed by the run loop, which watches the peers.
        Incoming::Heartbeat(..) => false,
    }
}

/// The sim's view of its peers: their heartbeats, and its own.
struct Watch {
    peers: Peers,
    /// How long a peer may be silent (`liveness::lease` of the scenario).
    lease: std::time::Duration,
    heartbeat: Publisher<glo_msgs::glo_msgs::Heartbeat>,
    seq: u64,
    mission: MissionId,
    topics: Topics,
}

impl Watch {
    /// Sends the sim's heartbeat.
    async fn beat(&mut self, leaving: bool) -> Result<()> {
        let hb = Peer::Sim.heartbeat(self.mission, self.seq, leaving);
        self.seq += 1;
        self.heartbeat
            .async_publish(hb)
            .await
            .map_err(|e| anyhow::anyhow!("publishing the heartbeat: {e:?}"))
    }

    /// Files a heartbeat: a gateway heard again rejoins; the association node leaving in the
    /// middle of the mission is fatal.
    fn heard(
        &mut self,
        core: &mut SimCore,
        from: Participant,
        hb: &glo_msgs::glo_msgs::Heartbeat,
        on: Option<usize>,
    ) -> Result<()> {
        let topic = match on {
            Some(u) => self.topics.gateway_heartbeat(u).ros(),
            None => self.topics.heartbeat().ros(),
        };
        // On gateway N's topic only gateway N's heartbeat counts.
        if let Some(u) = on.filter(|&u| Peer::of(hb) != Some(Peer::Gateway(u as u32))) {
            core.tally_mut().count(
                &topic,
                Dropped::Refused,
                &format_args!(
                    "a heartbeat naming `{}` (UAV {}) on gateway {u}'s topic",
                    hb.node, hb.uav
                ),
            );
            return Ok(());
        }
        let change = self
            .peers
            .heard_in(self.mission, core.tally_mut(), &topic, hb, from);
        match change {
            Some(c) => self.apply(core, c),
            None => Ok(()),
        }
    }

    /// Looks for peers silent for longer than the lease.
    fn expire(&mut self, core: &mut SimCore) -> Result<()> {
        for c in self.peers.expire(Instant::now(), self.lease) {
            self.apply(core, c)?;
        }
        Ok(())
    }

    fn apply(&self, core: &mut SimCore, c: Change) -> Result<()> {
        let t = core.t();
        match c {
            Change::Joined(Peer::Gateway(u)) => {
                if !core.gateways_up().get(u as usize).copied().unwrap_or(true) {
                    tracing::warn!(
                        uav = u,
                        step = t,
                        "gateway {u} is back: it rejoins once it answers a current step"
                    );
                }
                core.gateway_heard(u as usize);
            }
            Change::Lost(Peer::Gateway(u)) | Change::Left(Peer::Gateway(u)) => {
                let event = if matches!(c, Change::Lost(_)) {
                    "lost"
                } else {
                    "left"
                };
                tracing::warn!(
                    uav = u,
                    step = t,
                    "gateway {u} {event} (no heartbeat for {:.1} s, or a goodbye): the mission \
                     goes on without it, its EDs are re-associated at the next step",
                    self.lease.as_secs_f64()
                );
                core.gateway_down(u as usize, event);
            }
            Change::Lost(Peer::Association) | Change::Left(Peer::Association) => bail!(
                "step {t}: the association node is gone (no heartbeat for {:.1} s, or it \
                 stopped): no mission without association",
                self.lease.as_secs_f64()
            ),
            Change::Joined(p) => tracing::debug!(peer = %p, "heard"),
            Change::Lost(Peer::Sim) | Change::Left(Peer::Sim) => {}
        }
        Ok(())
    }
}

struct Publishers {
    clock: Publisher<Clock>,
    gains: Publisher<GainMatrix>,
    metrics: Publisher<StepMetrics>,
    pose: Vec<Publisher<PoseStamped>>,
    neighbours: Vec<Publisher<PoseArray>>,
    status: Vec<Publisher<UavStatus>>,
}

/// Runs one mission on `node` and returns its report.
pub async fn run(
    model: Arc<Model>,
    topics: &Topics,
    node: &mut Node,
    opts: &SimOptions,
) -> Result<MissionReport> {
    let (n, v) = (model.n_uavs(), model.n_eds());
    let sc = &model.scenario;
    let dt = sc.dt();
    let eds_pub = dds::publisher(node, &topics.eds())?;
    let pubs = Publishers {
        clock: dds::publisher(node, &topics.clock())?,
        gains: dds::publisher(node, &topics.gains())?,
        metrics: dds::publisher(node, &topics.metrics())?,
        pose: (0..n)
            .map(|u| dds::publisher(node, &topics.pose(u)))
            .collect::<Result<_, _>>()?,
        neighbours: (0..n)
            .map(|u| dds::publisher(node, &topics.neighbours(u)))
            .collect::<Result<_, _>>()?,
        status: (0..n)
            .map(|u| dds::publisher(node, &topics.status(u)))
            .collect::<Result<_, _>>()?,
    };
    let assoc_sub = dds::subscription(node, &topics.association())?;
    let hb_sub = dds::subscription(node, &topics.heartbeat())?;
    let mut watch = Watch {
        peers: Peers::default(),
        lease: liveness::lease(n, v),
        heartbeat: dds::publisher(node, &topics.heartbeat())?,
        seq: 0,
        mission: opts.mission,
        topics: topics.clone(),
    };
    let gw_hb_subs = (0..n)
        .map(|u| dds::subscription(node, &topics.gateway_heartbeat(u)))
        .collect::<Result<Vec<_>, _>>()?;
    let sp_subs = (0..n)
        .map(|u| dds::subscription(node, &topics.setpoint(u)))
        .collect::<Result<Vec<_>, _>>()?;
    let lora_subs = (0..n)
        .map(|u| dds::subscription(node, &topics.lora_config(u)))
        .collect::<Result<Vec<_>, _>>()?;
    let pose_subs = if opts.vehicle_source == VehicleSource::RosPose {
        (0..n)
            .map(|u| dds::subscription(node, &topics.vehicle_pose(u)))
            .collect::<Result<Vec<_>, _>>()?
    } else {
        Vec::new()
    };
    let px4_subs = match &opts.vehicle_source {
        VehicleSource::Px4Dds { namespaces } => {
            crate::px4::position_subscriptions(node, n, namespaces)?
        }
        _ => Vec::new(),
    };
    let mut streams: Vec<Inbound<'_>> = Vec::new();
    streams.push(Box::pin(assoc_sub.async_stream().map(|r| match r {
        Ok((m, info)) => Incoming::Input(Some(Participant::of(&info)), Input::Association(m)),
        Err(e) => Incoming::ReadError(topics.association().ros(), format!("{e:?}")),
    })));
    streams.push(Box::pin(hb_sub.async_stream().map(|r| match r {
        Ok((m, info)) => Incoming::Heartbeat(Participant::of(&info), m, None),
        Err(e) => Incoming::ReadError(topics.heartbeat().ros(), format!("{e:?}")),
    })));
    for (u, s) in gw_hb_subs.iter().enumerate() {
        streams.push(Box::pin(s.async_stream().map(move |r| match r {
            Ok((m, info)) => Incoming::Heartbeat(Participant::of(&info), m, Some(u)),
            Err(e) => Incoming::ReadError(topics.gateway_heartbeat(u).ros(), format!("{e:?}")),
        })));
    }
    let h = sc.uav.altitude_m;
    let mut vehicles = Vec::new();
    if let Some((urls, key)) = &opts.vehicles {
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
        for (u, url) in urls.iter().enumerate() {
            let start = model.starts[u];
            let v = crate::vehicle::Vehicle::start(
                u,
                url,
                [start.x, start.y, 0.0],
                *key,
                crate::vehicle::Role::Embedded(tx.clone()),
            )?;
            v.report([start.x, start.y, h], 0);
            vehicles.push(v);
        }
        tracing::info!(
            vehicles = urls.len(),
            signed = key.is_some(),
            "playing the UAVs' autopilots over MAVLink"
        );
        let step_ms = dt * 1000.0;
        streams.push(Box::pin(
            futures::stream::poll_fn(move |cx| rx.poll_recv(cx)).map(
                move |a: crate::vehicle::Accepted| {
                    let step = (f64::from(a.time_boot_ms) / step_ms).round() as usize;
                    let p = Vector2::new(a.enu[0], a.enu[1]);
                    Incoming::Input(
                        None,
                        Input::Setpoint(a.uav, wire::pose_stamped(&p, a.enu[2], 0.0, step, dt)),
                    )
                },
            ),
        ));
    } else if opts.vehicle_source == VehicleSource::Model {
        for (u, s) in sp_subs.iter().enumerate() {
            streams.push(Box::pin(s.async_stream().map(move |r| match r {
                Ok((m, info)) => {
                    Incoming::Input(Some(Participant::of(&info)), Input::Setpoint(u, m))
                }
                Err(e) => Incoming::ReadError(topics.setpoint(u).ros(), format!("{e:?}")),
            })));
        }
    }
    // With a vehicle source the vehicles report where they are.
    let mut position_links = Vec::new();
    match &opts.vehicle_source {
        VehicleSource::Model => {}
        VehicleSource::Mavlink { urls, key } => {
            let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
            for (u, url) in urls.iter().enumerate().take(n) {
                let start = model.starts[u];
                position_links.push(crate::vehicle_source::MavlinkPositions::start(
                    u,
                    url,
                    [start.x, start.y, 0.0],
                    *key,
                    tx.clone(),
                )?);
            }
            tracing::info!(
                vehicles = urls.len(),
                "positions from the vehicles over MAVLink"
            );
            streams.push(Box::pin(
                futures::stream::poll_fn(move |cx| rx.poll_recv(cx)).map(
                    |p: crate::vehicle_source::PositionIn| {
                        Incoming::Input(None, Input::Position(p.uav, p.report))
                    },
                ),
            ));
        }
        VehicleSource::Px4Dds { .. } => {
            for (u, (topic, sub)) in px4_subs.iter().enumerate() {
                streams.push(Box::pin(
                    crate::px4::position_stream(&model, u, topic, sub).map(|r| match r {
                        Ok((u, from, report)) => {
                            Incoming::Input(Some(from), Input::Position(u, report))
                        }
                        Err((topic, e)) => Incoming::ReadError(topic, e),
                    }),
                ));
            }
            tracing::info!(
                vehicles = px4_subs.len(),
                "positions from PX4 over uXRCE-DDS"
            );
        }
        VehicleSource::RosPose => {
            for (u, sub) in pose_subs.iter().enumerate() {
                let s = model.starts[u];
                let origin = [s.x, s.y, 0.0];
                let topic = topics.vehicle_pose(u).ros();
                let mut last = None;
                streams.push(Box::pin(sub.async_stream().map(move |r| match r {
                    Ok((m, info)) => {
                        match crate::vehicle_source::report_of_pose(&m, origin, &mut last) {
                            Some(report) => Incoming::Input(
                                Some(Participant::of(&info)),
                                Input::Position(u, report),
                            ),
                            None => Incoming::Refused(
                                topic.clone(),
                                format!(
                                    "a vehicle pose in frame `{}`, not `map`",
                                    m.header.frame_id
                                ),
                            ),
                        }
                    }
                    Err(e) => Incoming::ReadError(topic.clone(), format!("{e:?}")),
                })));
            }
            tracing::info!(
                vehicles = pose_subs.len(),
                "positions from the vehicles' poses"
            );
        }
    }
    for (u, s) in lora_subs.iter().enumerate() {
        streams.push(Box::pin(s.async_stream().map(move |r| match r {
            Ok((m, info)) => Incoming::Input(Some(Participant::of(&info)), Input::Lora(u, m)),
            Err(e) => Incoming::ReadError(topics.lora_config(u).ros(), format!("{e:?}")),
        })));
    }
    let mut incoming = futures::stream::select_all(streams);

    let mut core = SimCore::new(Arc::clone(&model), opts.mission, topics)
        .with_vehicle_source(&opts.vehicle_source);
    eds_pub
        .async_publish(core.eds())
        .await
        .map_err(|e| anyhow::anyhow!("publishing the ED positions: {e:?}"))?;
    tracing::info!(
        uavs = n,
        eds = v,
        seed = sc.seed,
        steps = model.steps(),
        realtime = opts.realtime,
        mission = %opts.mission,
        "mission starts"
    );

    let mut last_arrival: Option<Instant> = None;
    let mut latency = Vec::with_capacity(model.steps());
    let mut step0_done = std::time::SystemTime::now();
    let shutdown = dds::shutdown_signal();
    tokio::pin!(shutdown);
    let mut next_tick = tokio::time::Instant::now();
    let mut beat = tokio::time::interval(liveness::PERIOD);

    for t in 0..model.steps() {
        let published = publish_state(&pubs, core.state(), t).await?;
        if !opts.realtime {
            core.clear_inputs();
            last_arrival = None;
        }
        if opts.realtime {
            next_tick += Duration::from_secs_f64(dt);
            let mut step_done = false;
            loop {
                tokio::select! {
                    _ = tokio::time::sleep_until(next_tick) => break,
                    _ = beat.tick() => {
                        watch.beat(false).await?;
                        watch.expire(&mut core)?;
                        core.expire_vehicles(Instant::now(), opts.realtime);
                    }
                    m = incoming.next() => match m {
                        Some(Incoming::Heartbeat(from, hb, on)) => {
                            watch.heard(&mut core, from, &hb, on)?
                        }
                        Some(m) => {
                            if accept(&mut core, m, true) {
                                last_arrival = Some(Instant::now());
                            }
                            if !step_done && core.step_complete() {
                                step_done = true;
                                if let Some(a) = last_arrival {
                                    latency.push((a - published).as_secs_f64() * 1e6);
                                }
                            }
                        }
                        None => bail!("the sim node's subscriptions closed"),
                    },
                    _ = &mut shutdown => bail!("interrupted at step {t}"),
                }
            }
        } else {
            let timeout = if t == 0 {
                opts.start_timeout.max(opts.step_timeout)
            } else {
                opts.step_timeout
            };
            let deadline = tokio::time::Instant::now() + timeout;
            while !core.step_complete() {
                tokio::select! {
                    _ = beat.tick() => {
                        watch.beat(false).await?;
                        watch.expire(&mut core)?;
                        core.expire_vehicles(Instant::now(), opts.realtime);
                    }
                    m = incoming.next() => match m {
                        Some(Incoming::Heartbeat(from, hb, on)) => {
                            watch.heard(&mut core, from, &hb, on)?
                        }
                        Some(m) => {
                            if accept(&mut core, m, false) {
                                last_arrival = Some(Instant::now());
                            }
                        }
                        None => bail!("the sim node's subscriptions closed"),
                    },
                    _ = tokio::time::sleep_until(deadline) => bail!(
                        "step {t}: nothing from {} within {:.1} s (is every node of the suite \
                         running on DDS domain {} under namespace `{}`?)",
                        core.missing().join(", "),
                        timeout.as_secs_f64(),
                        node.domain_id(),
                        topics.namespace
                    ),
                    _ = &mut shutdown => bail!("interrupted at step {t}"),
                }
            }
            if let Some(a) = last_arrival {
                latency.push((a - published).as_secs_f64() * 1e6);
            }
        }
        if t == 0 {
            step0_done = std::time::SystemTime::now();
        }
        let metrics = core.step()?;
        for (u, v) in vehicles.iter().enumerate() {
            let p = core.env().positions()[u];
            v.report([p.x, p.y, h], ((t + 1) as f64 * dt * 1000.0).round() as u32);
        }
        pubs.metrics
            .async_publish(metrics)
            .await
            .map_err(|e| anyhow::anyhow!("step {t}: publishing the metrics: {e:?}"))?;
    }
    publish_state(&pubs, core.state(), model.steps()).await?;
    core.count_still_waiting();
    if core.rejected() > 0 {
        tracing::warn!(
            rejected = core.rejected(),
            "inputs were refused during the mission"
        );
    }
    core.tally().log_totals("sim");
    let summary = core.summary();
    tracing::info!(
        ee_mbit_per_j = summary.ee_mbit_per_j,
        ee_global_mbit_per_j = summary.ee_global_mbit_per_j,
        arrived = summary.arrived,
        collisions = summary.collisions,
        "mission done"
    );
    if let Some(path) = &opts.latency_out {
        let l = Latency {
            uavs: n,
            eds: v,
            realtime: opts.realtime,
            step_us: latency,
            step0_done_unix_s: step0_done
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64()),
        };
        std::fs::write(path, serde_json::to_string(&l)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    tokio::time::sleep(opts.linger).await;
    watch.beat(true).await?;
    for l in position_links {
        let c = l.stop();
        if c.refused() > 0 {
            tracing::warn!(
                refused_frames = c.refused(),
                "a vehicle position link refused input"
            );
        }
    }
    for v in vehicles {
        let (c, refused) = v.stop();
        if c.refused() > 0 || refused > 0 {
            tracing::warn!(
                refused_frames = c.refused(),
                garbage_bytes = c.garbage_bytes,
                refused_setpoints = refused,
                "a vehicle link refused input"
            );
        }
    }
    Ok(MissionReport {
        summary,
        uavs: n,
        eds: v,
        seed: sc.seed,
        mission: opts.mission.to_string(),
        dropped: core.tally().clone(),
        gateways: core.gateway_log().clone(),
        vehicles: core.vehicle_log().cloned(),
    })
}

/// Publishes step t's clock, poses, neighbours, statuses and, last, the gains; returns when the
/// gains went out.
async fn publish_state(pubs: &Publishers, state: StateMsgs, t: usize) -> Result<Instant> {
    let err = |what: &str, e: String| anyhow::anyhow!("step {t}: publishing {what}: {e}");
    pubs.clock
        .async_publish(state.clock)
        .await
        .map_err(|e| err("the clock", format!("{e:?}")))?;
    let each = state.poses.into_iter().zip(state.neighbours);
    for (u, ((pose, neighbours), status)) in each.zip(state.statuses).enumerate() {
        pubs.pose[u]
            .async_publish(pose)
            .await
            .map_err(|e| err("a pose", format!("{e:?}")))?;
        pubs.neighbours[u]
            .async_publish(neighbours)
            .await
            .map_err(|e| err("a neighbour list", format!("{e:?}")))?;
        pubs.status[u]
            .async_publish(status)
            .await
            .map_err(|e| err("a status", format!("{e:?}")))?;
    }
    let Some(gains) = state.gains else {
        return Ok(Instant::now());
    };
    let at = Instant::now();
    pubs.gains
        .async_publish(gains)
        .await
        .map_err(|e| err("the gains", format!("{e:?}")))?;
    Ok(at)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glo_model::policy::builtin_agents;
    use glo_model::{BuiltinPolicy, Scenario};

    /// The mission of the tests, and the participants of a gateway and of a stranger.
    const MISSION: MissionId = MissionId(0x5eed);
    const GW: Participant = Participant([7; 12]);
    const STRANGER: Participant = Participant([9; 12]);

    fn core(m: &Arc<Model>) -> SimCore {
        SimCore::new(
            Arc::clone(m),
            MISSION,
            &Topics::new("/", m.steps()).unwrap(),
        )
    }

    fn model(sets: &[&str]) -> Arc<Model> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Arc::new(Model::new(Scenario::default().with_overrides(&sets).unwrap()).unwrap())
    }

    /// What a gateway sends for `a` at step t from `pos`: the move's end point and the action's
    /// SF and TP values (as `gateway::Gateway` does).
    fn answers(m: &Model, u: usize, pos: &Vector2<f64>, a: &Action, t: usize) -> [Input; 2] {
        let (dt, lora) = (m.scenario.dt(), &m.scenario.lora);
        let sp = m.mobility.setpoint(pos, a.direction, a.speed);
        [
            Input::Setpoint(u, wire::pose_stamped(&sp, 150.0, 0.0, t, dt)),
            Input::Lora(
                u,
                LoraConfig {
                    mission: MISSION.0,
                    step: t as u32,
                    spreading_factor: lora.spreading_factors[m.effective_sf(a.sf)],
                    tx_power_dbm: lora.tp_dbm[m.effective_tp(a.tp)],
                    ..Default::default()
                },
            ),
        ]
    }

    #[test]
    fn the_core_flies_the_mission_as_the_models_environment() {
        for policy in [BuiltinPolicy::Heuristic, BuiltinPolicy::Random] {
            let m = model(&[
                "uav.count=3",
                "ed.count=60",
                "seed=23",
                "time.steps=40",
                "observation.sensing_radius_m=300",
            ]);
            let (n, dt) = (m.n_uavs(), m.scenario.dt());
            // (UAV, other) pairs listed as neighbours and pairs left out, over the mission.
            let (mut sensed, mut unsensed) = (0, 0);
            let mut core = core(&m);
            let mut env = Env::new(Arc::clone(&m), 0);
            let mut agents = builtin_agents(policy, &m, 0);
            let d = m.obs.dim();
            let mut obs = vec![0.0f32; n * d];
            assert_eq!(core.eds().positions.len(), m.n_eds());
            while !env.done() {
                let t = env.t();
                // The state the core publishes is the environment's.
                let st = core.state();
                assert_eq!(st.clock.clock, wire::stamp(t, dt));
                for (u, p) in st.poses.iter().enumerate() {
                    assert_eq!(wire::horizontal(p), env.positions()[u], "t {t} UAV {u}");
                    assert_eq!(st.statuses[u].step, t as u32);
                }
                assert_eq!(st.gains.as_ref().unwrap().gain_db, env.gains().db);
                // Neighbours: the others within 300 m plus one step of flight (S_max = 30 m/s
                // times dt, 5 s here: T = 40 steps over 200 s).
                for (u, nb) in st.neighbours.iter().enumerate() {
                    let p = env.positions()[u];
                    let want: Vec<(f64, f64)> = (0..n)
                        .filter(|&w| w != u)
                        .map(|w| env.positions()[w])
                        .filter(|q| (q.x - p.x).hypot(q.y - p.y) <= 300.0 + 30.0 * dt)
                        .map(|q| (q.x, q.y))
                        .collect();
                    let got: Vec<(f64, f64)> = nb
                        .poses
                        .iter()
                        .map(|q| (q.position.x, q.position.y))
                        .collect();
                    assert_eq!(got, want, "t {t} UAV {u}");
                    assert_eq!(nb.header.frame_id, "map");
                    assert_eq!(nb.header.stamp, wire::stamp(t, dt));
                    sensed += got.len();
                    unsensed += n - 1 - got.len();
                }
                env.write_observations(&mut obs);
                let actions: Vec<Action> = agents
                    .iter_mut()
                    .enumerate()
                    .map(|(u, a)| a.act(&obs[u * d..(u + 1) * d]))
                    .collect();
                core.clear_inputs();
                let assoc = Association {
                    mission: MISSION.0,
                    step: t as u32,
                    uav_of_ed: env.association().to_vec(),
                    ..Default::default()
                };
                assert_eq!(
                    core.file(Some(GW), Input::Association(assoc), false),
                    Ok(Filed::Taken)
                );
                for (u, a) in actions.iter().enumerate() {
                    let [sp, lora] = answers(&m, u, &env.positions()[u], a, t);
                    // At step 0 the setpoint waits until the LoRa configuration vouches for
                    // its participant, then both are in; later on it is taken at once.
                    let first = if t == 0 { Filed::Waiting } else { Filed::Taken };
                    assert_eq!(core.file(Some(GW), sp, false), Ok(first));
                    assert_eq!(core.file(Some(GW), lora, false), Ok(Filed::Taken));
                }
                assert!(core.inputs().complete());
                let msg = core.step().unwrap();
                let last = env.step(&actions).unwrap().clone();
                assert_eq!(core.env().positions(), env.positions(), "{policy:?} t {t}");
                assert_eq!(msg.step, t as u32);
                assert_eq!(msg.ee_sys_bit_per_j, last.ee_sys);
                assert_eq!(msg.ee_global_bit_per_j, last.ee_global);
                assert_eq!(msg.team_reward, last.team_reward);
                assert_eq!(msg.reward, last.reward);
                assert_eq!(msg.associated, last.links.associated);
                assert_eq!(msg.decoded, last.links.decoded);
                assert_eq!(msg.rate_bps, last.links.rate_bps);
                assert_eq!(msg.done, last.done);
                assert_eq!(core.env().last().sf_idx, last.sf_idx);
                assert_eq!(core.env().last().tp_idx, last.tp_idx);
            }
            assert_eq!(core.summary(), env.summary(), "{policy:?}");
            assert!(core.tally().is_empty(), "{:?}", core.tally());
            // After the last step: poses and statuses, no gains (nothing to wait for).
            let st = core.state();
            assert!(st.gains.is_none());
            assert_eq!(st.clock.clock, wire::stamp(m.steps(), dt));
            assert_eq!(st.poses.len(), n);
            // Both cases happened: a UAV sensed another, and one did not.
            assert!(
                sensed > 0 && unsensed > 0,
                "{policy:?}: {sensed} {unsensed}"
            );
        }
    }

    #[test]
    fn without_answers_the_uavs_hover_and_a_step_past_the_end_is_refused() {
        let m = model(&["time.steps=4", "time.t_total_s=2"]);
        let mut core = core(&m);
        let mut env = Env::new(Arc::clone(&m), 0);
        let hover = Action {
            direction: m.mobility.directions_rad.len() / 2,
            speed: 0,
            sf: m.fixed_sf_idx,
            tp: m.fixed_tp_idx,
        };
        for _ in 0..m.steps() {
            core.step().unwrap();
            env.step(&vec![hover; m.n_uavs()]).unwrap();
            assert_eq!(core.env().positions(), env.positions());
            assert_eq!(core.env().positions(), &m.starts[..]);
        }
        assert_eq!(core.summary(), env.summary());
        let e = core.step().unwrap_err();
        assert!(matches!(e, StepError::Model { t: 4, .. }), "{e:?}");
        assert_eq!(e.to_string(), "step 4: stepping the model");
    }

    #[test]
    fn with_a_vehicle_source_the_step_waits_for_the_vehicles_and_flies_where_they_are() {
        let m = model(&["time.steps=10", "time.t_total_s=5"]);
        let source = VehicleSource::Px4Dds {
            namespaces: Vec::new(),
        };
        let mut core = core(&m).with_vehicle_source(&source);
        let report = |t_us: u64, x: f64, y: f64| Report {
            time_us: t_us,
            enu: [x, y, 150.0],
            velocity_enu: [3.0, 4.0, 0.0],
        };
        let _ = core.state();
        let a = core.env().association().to_vec();
        core.file(
            None,
            Input::Association(Association {
                mission: MISSION.0,
                step: 0,
                uav_of_ed: a,
                ..Default::default()
            }),
            false,
        )
        .unwrap();
        for u in 0..2 {
            let [_, lora] = answers(&m, u, &m.starts[u], &Action::default(), 0);
            core.file(Some(GW), lora, false).unwrap();
        }
        // No setpoint is needed: the vehicles' positions at the end of step 0 are.
        assert!(!core.step_complete());
        assert_eq!(
            core.missing(),
            ["UAV 0's vehicle position", "UAV 1's vehicle position"]
        );
        // The start report (stamp 0) and a report of another step fill nothing.
        let start = report(0, m.starts[0].x, m.starts[0].y);
        assert_eq!(
            core.file(None, Input::Position(0, start), false),
            Ok(Filed::OtherStep(0))
        );
        // A NaN is refused and counted, never filed.
        let e = core
            .file(
                None,
                Input::Position(0, report(500_000, f64::NAN, 1.0)),
                false,
            )
            .unwrap_err();
        assert!(
            matches!(e, InputError::Report(ReportError::NotFinite { uav: 0, .. })),
            "{e}"
        );
        // UAV 0 ends step 0 outside the area (x < 0), UAV 1 at (40, 30).
        let p0 = report(500_000, -2.0, m.starts[0].y);
        let p1 = report(500_000, 40.0, 30.0);
        assert_eq!(
            core.file(None, Input::Position(0, p0), false),
            Ok(Filed::Taken)
        );
        assert_eq!(
            core.file(None, Input::Position(1, p1), false),
            Ok(Filed::Taken)
        );
        assert!(core.step_complete());
        let metrics = core.step().unwrap();
        assert_eq!(core.env().positions()[0], Vector2::new(-2.0, m.starts[0].y));
        assert_eq!(core.env().positions()[1], Vector2::new(40.0, 30.0));
        assert_eq!(metrics.outside_area, [true, false]);
        assert_eq!(metrics.position_lost, [false, false]);
        // Propulsion at the measured 5 m/s (eq. 24).
        let want = glo_model::propulsion::power(&m.scenario.propulsion, 5.0);
        assert_eq!(core.env().propulsion_power(), [want, want]);
        assert_eq!(core.rejected(), 1);
        // A vehicle silent for the lease is lost: the step no longer waits for it.
        let _ = core.state();
        core.expire_vehicles(Instant::now() + Duration::from_secs(2), false);
        assert_eq!(core.vehicles_lost(), [true, true]);
        assert!(!core
            .missing()
            .iter()
            .any(|t| t.contains("vehicle position")));
        assert_eq!(core.vehicle_log().unwrap().events.len(), 2);
    }

    #[test]
    fn a_lost_gateway_flies_no_ed_and_rejoins_after_answering_a_current_step() {
        let m = model(&["time.steps=10", "time.t_total_s=5"]);
        let mut core = core(&m);
        let hover = |core: &mut SimCore| {
            let st = core.state();
            let t = core.t() as u32;
            let a = core.env().association().to_vec();
            core.file(
                None,
                Input::Association(Association {
                    mission: MISSION.0,
                    step: t,
                    uav_of_ed: a,
                    ..Default::default()
                }),
                false,
            )
            .unwrap();
            (st, core.step().unwrap())
        };
        let (st, _) = hover(&mut core);
        assert_eq!(st.gains.unwrap().gateway_up, [true, true]);
        // Lost during step 1: the step does not wait for it and its EDs are served by no one.
        let _ = core.state();
        core.gateway_down(1, "lost");
        assert!(!core.missing().iter().any(|t| t.contains("uav1")));
        let t = core.t() as u32;
        let a = core.env().association().to_vec();
        assert!(a.contains(&1));
        core.file(
            None,
            Input::Association(Association {
                mission: MISSION.0,
                step: t,
                uav_of_ed: a,
                ..Default::default()
            }),
            false,
        )
        .unwrap();
        let metrics = core.step().unwrap();
        assert_eq!(metrics.associated[1], 0);
        assert_eq!(metrics.gateway_up, [true, false]);
        // Step 2: the gains say it is down; an association giving it EDs is refused.
        let st = core.state();
        assert_eq!(st.gains.unwrap().gateway_up, [true, false]);
        let mut a = vec![-1; m.n_eds()];
        a[0] = 1;
        let e = core
            .file(
                None,
                Input::Association(Association {
                    mission: MISSION.0,
                    step: 2,
                    uav_of_ed: a,
                    ..Default::default()
                }),
                false,
            )
            .unwrap_err();
        assert!(e.to_string().contains("whose gateway is down"), "{e}");
        // Heard again during step 2, it answers step 2: up again from step 3.
        core.gateway_heard(1);
        let lora = LoraConfig {
            mission: MISSION.0,
            step: 2,
            spreading_factor: m.scenario.lora.spreading_factors[0],
            tx_power_dbm: m.scenario.lora.tp_dbm[0],
            ..Default::default()
        };
        core.file(Some(GW), Input::Lora(1, lora), false).unwrap();
        assert_eq!(core.gateways_up(), [true, false]);
        core.clear_inputs();
        core.file(
            None,
            Input::Association(Association {
                mission: MISSION.0,
                step: 2,
                uav_of_ed: vec![-1; m.n_eds()],
                ..Default::default()
            }),
            false,
        )
        .unwrap();
        core.step().unwrap();
        let (st, _) = hover(&mut core);
        assert_eq!(st.gains.unwrap().gateway_up, [true, true]);
        let log = core.gateway_log();
        assert_eq!(log.up_steps, [4, 2]);
        assert_eq!(
            log.events,
            [
                GatewayEvent {
                    step: 1,
                    uav: 1,
                    event: "lost"
                },
                GatewayEvent {
                    step: 3,
                    uav: 1,
                    event: "rejoined"
                }
            ]
        );
    }

    #[test]
    fn bad_answers_are_refused_with_clear_errors() {
        let m = model(&["uav.count=3", "ed.count=60", "seed=41"]);
        let (dt, v) = (m.scenario.dt(), m.n_eds());
        let mut core = core(&m);
        let assoc = |step: u32, uav_of_ed: Vec<i32>| {
            Input::Association(Association {
                mission: MISSION.0,
                step,
                uav_of_ed,
                ..Default::default()
            })
        };
        let short = core
            .file(None, assoc(0, vec![0; v - 1]), false)
            .unwrap_err();
        assert_eq!(
            short,
            InputError::Association {
                step: 0,
                what: "59 entries for 60 EDs".into()
            }
        );
        assert_eq!(
            short.to_string(),
            "refused the association of step 0: 59 entries for 60 EDs (Algorithm 1's constraints)"
        );
        let mut a = vec![-1; v];
        a[17] = 3;
        let e = core.file(None, assoc(0, a), false).unwrap_err().to_string();
        assert!(e.contains("ED 17 is given UAV 3, not one of -1..3"), "{e}");
        // The model's own A[0] is taken; every ED on UAV 0 breaks the quota of 16.
        let own = core.env().association().to_vec();
        assert_eq!(
            core.file(None, assoc(0, own.clone()), false),
            Ok(Filed::Taken)
        );
        let e = core
            .file(None, assoc(0, vec![0; v]), false)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("UAV 0 serves 60 EDs, over the quota Lambda_max = 16"),
            "{e}"
        );
        // A step not flown yet is refused in lock step and in real time.
        for realtime in [false, true] {
            let e = core
                .file(None, assoc(5, own.clone()), realtime)
                .unwrap_err();
            assert_eq!(e, InputError::StepWindow { step: 5, t: 0 });
        }
        assert_eq!(core.inputs().association, Some(own.clone()));
        // Another mission's association is ignored and counted as such.
        let mut foreign = Association {
            mission: 0xbad,
            uav_of_ed: own.clone(),
            ..Default::default()
        };
        foreign.step = 0;
        let e = core
            .file(Some(STRANGER), Input::Association(foreign), false)
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "ignored a sample of mission 0000000000000bad (this is mission 0000000000005eed)"
        );
        assert_eq!(core.tally().get("/association", Dropped::OtherMission), 1);
        assert_eq!(core.tally().get("/association", Dropped::Refused), 5);

        let p = Vector2::new(100.0, 200.0);
        let mut between = wire::pose_stamped(&p, 150.0, 0.0, 0, dt);
        between.header.stamp.nanosec += 1_000_000;
        let e = core
            .file(None, Input::Setpoint(1, between), false)
            .unwrap_err();
        assert!(
            matches!(e, InputError::SetpointStamp { uav: 1, .. }),
            "{e:?}"
        );
        assert!(
            e.to_string()
                .starts_with("refused a setpoint whose stamp is no step's sim time"),
            "{e}"
        );
        let nan = wire::pose_stamped(&Vector2::new(f64::NAN, 1.0), 150.0, 0.0, 0, dt);
        let mut odom = wire::pose_stamped(&p, 150.0, 0.0, 0, dt);
        odom.header.frame_id = "odom".into();
        for (sp, frame) in [(nan, "map"), (odom, "odom")] {
            let e = core.file(None, Input::Setpoint(2, sp), false).unwrap_err();
            assert!(
                e.to_string()
                    .starts_with("refused a setpoint: it must be finite and in frame `map`")
                    && e.to_string().contains(&format!("frame `{frame}`")),
                "{e}"
            );
        }
        // Out of reach: beyond the area grown by one move (S_max dt = 15 m).
        for far in [Vector2::new(1e12, -1e12), Vector2::new(-15.5, 10.0)] {
            let sp = wire::pose_stamped(&far, 150.0, 0.0, 0, dt);
            let e = core.file(None, Input::Setpoint(2, sp), false).unwrap_err();
            assert!(
                e.to_string().starts_with("refused a setpoint out of reach"),
                "{e}"
            );
        }
        let edge = wire::pose_stamped(&Vector2::new(-14.5, 1014.5), 150.0, 0.0, 0, dt);
        assert_eq!(
            core.file(None, Input::Setpoint(2, edge), false),
            Ok(Filed::Taken)
        );
        let good = wire::pose_stamped(&p, 150.0, 0.0, 0, dt);
        let e = core
            .file(None, Input::Setpoint(3, good.clone()), false)
            .unwrap_err();
        assert_eq!(e, InputError::Uav { uav: 3, uavs: 3 });
        assert_eq!(
            core.file(None, Input::Setpoint(0, good.clone()), false),
            Ok(Filed::Taken)
        );
        assert_eq!(core.inputs().setpoints[0], Some(p));
        // Over DDS a setpoint waits for its participant to send a LoRa configuration of this
        // mission: a stranger's never does, and its setpoint never reaches the step.
        let elsewhere = wire::pose_stamped(&Vector2::new(900.0, 900.0), 150.0, 0.0, 0, dt);
        assert_eq!(
            core.file(Some(STRANGER), Input::Setpoint(0, elsewhere.clone()), false),
            Ok(Filed::Waiting)
        );
        let foreign_lora = LoraConfig {
            mission: 0xbad,
            spreading_factor: m.scenario.lora.spreading_factors[0],
            tx_power_dbm: m.scenario.lora.tp_dbm[0],
            ..Default::default()
        };
        assert!(matches!(
            core.file(Some(STRANGER), Input::Lora(0, foreign_lora), false),
            Err(InputError::OtherMission { .. })
        ));
        assert_eq!(core.inputs().setpoints[0], Some(p));

        let lora = &m.scenario.lora;
        let cfg = |sf: u8, tp: f64| {
            Input::Lora(
                1,
                LoraConfig {
                    mission: MISSION.0,
                    step: 0,
                    spreading_factor: sf,
                    tx_power_dbm: tp,
                    ..Default::default()
                },
            )
        };
        let (sf, tp) = (lora.spreading_factors[2], lora.tp_dbm[1]);
        for (bad_sf, bad_tp) in [(13, tp), (sf, tp + 1e-6), (sf, f64::NAN)] {
            let e = core.file(None, cfg(bad_sf, bad_tp), false).unwrap_err();
            assert!(
                e.to_string()
                    .starts_with("refused a LoRa configuration outside the scenario's tables"),
                "{e}"
            );
        }
        // Within the model's TP tolerance (a dBm value that crossed a text format) it is taken.
        assert_eq!(
            core.file(None, cfg(sf, tp + 1e-12), false),
            Ok(Filed::Taken)
        );
        assert_eq!(core.inputs().lora[1], Some((2, 1)));
        // Every refusal above is counted under its topic.
        assert_eq!(core.rejected(), 14);
        assert_eq!(core.tally().get("/uav2/setpoint", Dropped::Refused), 4);
        assert_eq!(core.tally().get("/uav1/lora_config", Dropped::Refused), 3);
        assert_eq!(
            core.tally().get("/uav0/lora_config", Dropped::OtherMission),
            1
        );
        // The stranger's setpoint still waits; at the mission's end it counts as unvouched.
        core.count_still_waiting();
        assert_eq!(core.tally().get("/uav0/setpoint", Dropped::Unvouched), 1);
        assert!(!core.inputs().complete());
        assert_eq!(
            core.missing(),
            ["/uav0/lora_config", "/uav1/setpoint", "/uav2/lora_config"]
        );
    }
}
