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
use glo_model::{Action, Env, EpisodeSummary, Model, ModelError};
use glo_msgs::builtin_interfaces::Time;
use glo_msgs::geometry_msgs::PoseStamped;
use glo_msgs::glo_msgs::{
    Association, EdPositions, GainMatrix, LoraConfig, StepMetrics, UavStatus,
};
use glo_msgs::rosgraph_msgs::Clock;
use glo_ros::topics::Topics;
use glo_ros::{dds, wire};
use ros2_client::{Node, Publisher};
use serde::Serialize;

/// How the sim node paces the mission.
#[derive(Debug, Clone)]
pub struct SimOptions {
    /// Pace steps at dt with the latest inputs instead of waiting for every answer.
    pub realtime: bool,
    /// Lock step: how long to wait for one step's answers before giving up.
    pub step_timeout: Duration,
    /// How long to stay up after the last step so that readers get the final samples.
    pub linger: Duration,
    /// Write the per-step latencies (JSON) here.
    pub latency_out: Option<PathBuf>,
    /// Play each UAV's autopilot over MAVLink: UAV N's vehicle link URL and the signing key.
    /// The setpoints then come over MAVLink instead of /uavN/setpoint.
    pub vehicles: Option<(Vec<String>, Option<[u8; 32]>)>,
}

impl Default for SimOptions {
    fn default() -> Self {
        SimOptions {
            realtime: false,
            step_timeout: Duration::from_secs(30),
            linger: Duration::from_millis(500),
            latency_out: None,
            vehicles: None,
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
}

/// Why an answer was refused; the sim logs it, counts it, and keeps waiting for a good one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InputError {
    #[error(
        "refused an association: it must give each of the {eds} EDs a UAV in -1..{uavs} \
         (step {step}: {len} entries{})",
        bad_ed.map(|e| format!(", ED {e} out of range")).unwrap_or_default()
    )]
    Association {
        step: u32,
        len: usize,
        eds: usize,
        uavs: usize,
        bad_ed: Option<usize>,
    },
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
    /// An answer for another step, ignored (lock step).
    OtherStep(u32),
}

/// The answers of one step (lock step) or the latest answers (real time): A[t], and each UAV's
/// setpoint and (SF, TP) indices.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepInputs {
    pub association: Option<Vec<i32>>,
    pub setpoints: Vec<Option<Vector2<f64>>>,
    pub lora: Vec<Option<(usize, usize)>>,
}

impl StepInputs {
    /// No answer yet, for `n` UAVs.
    pub fn new(n: usize) -> Self {
        StepInputs {
            association: None,
            setpoints: vec![None; n],
            lora: vec![None; n],
        }
    }

    /// Forgets every answer.
    pub fn clear(&mut self) {
        self.association = None;
        self.setpoints.iter_mut().for_each(|s| *s = None);
        self.lora.iter_mut().for_each(|s| *s = None);
    }

    /// Whether every answer is in.
    pub fn complete(&self) -> bool {
        self.association.is_some()
            && self.setpoints.iter().all(Option::is_some)
            && self.lora.iter().all(Option::is_some)
    }

    /// The topics whose answer is still missing, for the timeout message.
    pub fn missing(&self, topics: &Topics) -> Vec<String> {
        let mut m = Vec::new();
        if self.association.is_none() {
            m.push(topics.association().ros());
        }
        for u in 0..self.setpoints.len() {
            if self.setpoints[u].is_none() {
                m.push(topics.setpoint(u).ros());
            }
            if self.lora[u].is_none() {
                m.push(topics.lora_config(u).ros());
            }
        }
        m
    }
}

/// The messages of one step's state: the sim time, each UAV's pose and status, and G[t] (none
/// after the last step, which has no answer to wait for).
#[derive(Debug, Clone, PartialEq)]
pub struct StateMsgs {
    pub clock: Clock,
    pub poses: Vec<PoseStamped>,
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
    rejected: u64,
}

impl SimCore {
    /// The mission's start: the UAVs at their starts, heading for the CS.
    pub fn new(model: Arc<Model>) -> SimCore {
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
            rejected: 0,
            yaw,
            env,
            model,
        }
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
    }

    /// How many answers were refused.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// Counts one more refused answer (a sample that did not even decode).
    pub fn count_rejected(&mut self) {
        self.rejected += 1;
    }

    /// The ED layout, sent once (stamped at step 0).
    pub fn eds(&self) -> EdPositions {
        let dt = self.model.scenario.dt();
        EdPositions {
            header: wire::header(0, dt, wire::MAP_FRAME),
            positions: self.model.eds.iter().map(|g| wire::point(g, 0.0)).collect(),
        }
    }

    /// The messages of the current step's state.
    pub fn state(&self) -> StateMsgs {
        let (model, env) = (&self.model, &self.env);
        let t = env.t();
        let sc = &model.scenario;
        let (dt, h) = (sc.dt(), sc.uav.altitude_m);
        let last = env.last();
        let moved = t > 0;
        StateMsgs {
            clock: Clock {
                clock: wire::stamp(t, dt),
            },
            poses: env
                .positions()
                .iter()
                .enumerate()
                .map(|(u, p)| wire::pose_stamped(p, h, self.yaw[u], t, dt))
                .collect(),
            statuses: env
                .positions()
                .iter()
                .enumerate()
                .map(|(u, p)| UavStatus {
                    header: wire::header(t, dt, ""),
                    step: t as u32,
                    propulsion_power_w: env.propulsion_power()[u],
                    speed_mps: if moved { last.speed_mps[u] } else { 0.0 },
                    returning: moved && last.returning[u],
                    collision: moved && last.collision[u],
                    arrived: model.arrived(p),
                })
                .collect(),
            gains: (t < model.steps()).then(|| {
                let g = env.gains();
                GainMatrix {
                    header: wire::header(t, dt, ""),
                    step: t as u32,
                    n_uavs: g.n_uavs as u32,
                    n_eds: g.n_eds as u32,
                    gain_db: g.db.clone(),
                }
            }),
        }
    }

    /// Checks an answer against the scenario and files it for the current step (any step in
    /// real time); a refused one is counted and returned as the error.
    pub fn file(&mut self, input: Input, realtime: bool) -> Result<Filed, InputError> {
        let r = self.check_and_file(input, realtime);
        if r.is_err() {
            self.rejected += 1;
        }
        r
    }

    fn check_and_file(&mut self, input: Input, realtime: bool) -> Result<Filed, InputError> {
        let m = &*self.model;
        let (nu, nv) = (m.n_uavs(), m.n_eds());
        let dt = m.scenario.dt();
        let t = self.env.t() as u32;
        let current = |step: u32| realtime || step == t;
        let uav_in_range = |uav: usize| {
            if uav < nu {
                Ok(())
            } else {
                Err(InputError::Uav { uav, uavs: nu })
            }
        };
        match input {
            Input::Association(a) => {
                if !current(a.step) {
                    return Ok(Filed::OtherStep(a.step));
                }
                let bad_ed = a.uav_of_ed.iter().position(|&x| x < -1 || x >= nu as i32);
                if a.uav_of_ed.len() != nv || bad_ed.is_some() {
                    return Err(InputError::Association {
                        step: a.step,
                        len: a.uav_of_ed.len(),
                        eds: nv,
                        uavs: nu,
                        bad_ed,
                    });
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
                if !current(step) {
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
                self.inputs.setpoints[uav] = Some(wire::horizontal(&sp));
            }
            Input::Lora(uav, c) => {
                uav_in_range(uav)?;
                if !current(c.step) {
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
                self.inputs.lora[uav] = Some((sf, tp));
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
            self.env
                .override_association(a)
                .map_err(|source| StepError::Association { t, source })?;
        }
        let before: Vec<Vector2<f64>> = self.env.positions().to_vec();
        let actions = self.actions();
        self.env
            .step(&actions)
            .map_err(|source| StepError::Model { t, source })?;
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
        }
    }

    /// The mission's summary so far.
    pub fn summary(&self) -> EpisodeSummary {
        self.env.summary()
    }
}

/// One message the sim node receives.
enum Incoming {
    Input(Input),
    ReadError(String, String),
}

type Inbound<'a> = Pin<Box<dyn Stream<Item = Incoming> + 'a>>;

/// Files one message with the core and logs what became of it; true when it was taken.
fn accept(core: &mut SimCore, msg: Incoming, realtime: bool) -> bool {
    match msg {
        Incoming::ReadError(topic, e) => {
            core.count_rejected();
            tracing::warn!(topic, error = %e, "dropped a sample that does not decode");
            false
        }
        Incoming::Input(input) => match core.file(input, realtime) {
            Ok(Filed::Taken) => true,
            Ok(Filed::OtherStep(step)) => {
                tracing::debug!(
                    step,
                    expected = core.t(),
                    "ignoring an answer for another step"
                );
                false
            }
            Err(e) => {
                tracing::error!("{e}");
                false
            }
        },
    }
}

struct Publishers {
    clock: Publisher<Clock>,
    gains: Publisher<GainMatrix>,
    metrics: Publisher<StepMetrics>,
    pose: Vec<Publisher<PoseStamped>>,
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
        status: (0..n)
            .map(|u| dds::publisher(node, &topics.status(u)))
            .collect::<Result<_, _>>()?,
    };
    let assoc_sub = dds::subscription(node, &topics.association())?;
    let sp_subs = (0..n)
        .map(|u| dds::subscription(node, &topics.setpoint(u)))
        .collect::<Result<Vec<_>, _>>()?;
    let lora_subs = (0..n)
        .map(|u| dds::subscription(node, &topics.lora_config(u)))
        .collect::<Result<Vec<_>, _>>()?;
    let mut streams: Vec<Inbound<'_>> = Vec::new();
    streams.push(Box::pin(assoc_sub.async_stream().map(|r| match r {
        Ok((m, _)) => Incoming::Input(Input::Association(m)),
        Err(e) => Incoming::ReadError("association".into(), format!("{e:?}")),
    })));
    let h = sc.uav.altitude_m;
    let mut vehicles = Vec::new();
    if let Some((urls, key)) = &opts.vehicles {
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
        for (u, url) in urls.iter().enumerate() {
            let start = model.starts[u];
            let v =
                crate::vehicle::Vehicle::start(u, url, [start.x, start.y, 0.0], *key, tx.clone())?;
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
                    Incoming::Input(Input::Setpoint(
                        a.uav,
                        wire::pose_stamped(&p, a.enu[2], 0.0, step, dt),
                    ))
                },
            ),
        ));
    } else {
        for (u, s) in sp_subs.iter().enumerate() {
            streams.push(Box::pin(s.async_stream().map(move |r| match r {
                Ok((m, _)) => Incoming::Input(Input::Setpoint(u, m)),
                Err(e) => Incoming::ReadError(format!("uav{u}/setpoint"), format!("{e:?}")),
            })));
        }
    }
    for (u, s) in lora_subs.iter().enumerate() {
        streams.push(Box::pin(s.async_stream().map(move |r| match r {
            Ok((m, _)) => Incoming::Input(Input::Lora(u, m)),
            Err(e) => Incoming::ReadError(format!("uav{u}/lora_config"), format!("{e:?}")),
        })));
    }
    let mut incoming = futures::stream::select_all(streams);

    let mut core = SimCore::new(Arc::clone(&model));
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
        "mission starts"
    );

    let mut last_arrival: Option<Instant> = None;
    let mut latency = Vec::with_capacity(model.steps());
    let shutdown = dds::shutdown_signal();
    tokio::pin!(shutdown);
    let mut next_tick = tokio::time::Instant::now();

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
                    m = incoming.next() => match m {
                        Some(m) => {
                            if accept(&mut core, m, true) {
                                last_arrival = Some(Instant::now());
                            }
                            if !step_done && core.inputs().complete() {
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
            let deadline = tokio::time::Instant::now() + opts.step_timeout;
            while !core.inputs().complete() {
                tokio::select! {
                    m = incoming.next() => match m {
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
                        core.inputs().missing(topics).join(", "),
                        opts.step_timeout.as_secs_f64(),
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
    if core.rejected() > 0 {
        tracing::warn!(
            rejected = core.rejected(),
            "inputs were refused during the mission"
        );
    }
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
        };
        std::fs::write(path, serde_json::to_string(&l)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    tokio::time::sleep(opts.linger).await;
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
    })
}

/// Publishes step t's clock, poses, statuses and, last, the gains; returns when the gains went out.
async fn publish_state(pubs: &Publishers, state: StateMsgs, t: usize) -> Result<Instant> {
    let err = |what: &str, e: String| anyhow::anyhow!("step {t}: publishing {what}: {e}");
    pubs.clock
        .async_publish(state.clock)
        .await
        .map_err(|e| err("the clock", format!("{e:?}")))?;
    for (u, (pose, status)) in state.poses.into_iter().zip(state.statuses).enumerate() {
        pubs.pose[u]
            .async_publish(pose)
            .await
            .map_err(|e| err("a pose", format!("{e:?}")))?;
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
    use glo_model::policy::builtin_agent;
    use glo_model::{BuiltinPolicy, Scenario};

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
            let m = model(&["uav.count=3", "ed.count=60", "seed=23", "time.steps=40"]);
            let (n, dt) = (m.n_uavs(), m.scenario.dt());
            let mut core = SimCore::new(Arc::clone(&m));
            let mut env = Env::new(Arc::clone(&m), 0);
            let mut agents: Vec<_> = (0..n).map(|u| builtin_agent(policy, &m, 0, u)).collect();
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
                env.write_observations(&mut obs);
                let actions: Vec<Action> = agents
                    .iter_mut()
                    .enumerate()
                    .map(|(u, a)| a.act(&obs[u * d..(u + 1) * d]))
                    .collect();
                core.clear_inputs();
                let assoc = Association {
                    step: t as u32,
                    uav_of_ed: env.association().to_vec(),
                    ..Default::default()
                };
                assert_eq!(
                    core.file(Input::Association(assoc), false),
                    Ok(Filed::Taken)
                );
                for (u, a) in actions.iter().enumerate() {
                    for i in answers(&m, u, &env.positions()[u], a, t) {
                        assert_eq!(core.file(i, false), Ok(Filed::Taken));
                    }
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
            // After the last step: poses and statuses, no gains (nothing to wait for).
            let st = core.state();
            assert!(st.gains.is_none());
            assert_eq!(st.clock.clock, wire::stamp(m.steps(), dt));
            assert_eq!(st.poses.len(), n);
        }
    }

    #[test]
    fn without_answers_the_uavs_hover_and_a_step_past_the_end_is_refused() {
        let m = model(&["time.steps=4", "time.t_total_s=2"]);
        let mut core = SimCore::new(Arc::clone(&m));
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
    fn bad_answers_are_refused_with_clear_errors() {
        let m = model(&["uav.count=3", "ed.count=60", "seed=41"]);
        let (dt, v) = (m.scenario.dt(), m.n_eds());
        let mut core = SimCore::new(Arc::clone(&m));
        let assoc = |step: u32, uav_of_ed: Vec<i32>| {
            Input::Association(Association {
                step,
                uav_of_ed,
                ..Default::default()
            })
        };
        let short = core.file(assoc(0, vec![0; v - 1]), false).unwrap_err();
        assert_eq!(
            short,
            InputError::Association {
                step: 0,
                len: 59,
                eds: 60,
                uavs: 3,
                bad_ed: None
            }
        );
        assert!(
            short.to_string().starts_with(
                "refused an association: it must give each of the 60 EDs a UAV in -1..3"
            ),
            "{short}"
        );
        let mut a = vec![-1; v];
        a[17] = 3;
        let e = core.file(assoc(0, a), false).unwrap_err().to_string();
        assert!(e.contains("ED 17 out of range"), "{e}");
        // Lock step ignores another step's answer; real time takes the latest.
        assert_eq!(
            core.file(assoc(5, vec![-1; v]), false),
            Ok(Filed::OtherStep(5))
        );
        assert_eq!(core.inputs().association, None);
        assert_eq!(core.file(assoc(5, vec![2; v]), true), Ok(Filed::Taken));
        assert_eq!(core.inputs().association, Some(vec![2; v]));

        let p = Vector2::new(100.0, 200.0);
        let mut between = wire::pose_stamped(&p, 150.0, 0.0, 0, dt);
        between.header.stamp.nanosec += 1_000_000;
        let e = core.file(Input::Setpoint(1, between), false).unwrap_err();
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
            let e = core.file(Input::Setpoint(2, sp), false).unwrap_err();
            assert!(
                e.to_string()
                    .starts_with("refused a setpoint: it must be finite and in frame `map`")
                    && e.to_string().contains(&format!("frame `{frame}`")),
                "{e}"
            );
        }
        let good = wire::pose_stamped(&p, 150.0, 0.0, 0, dt);
        let e = core
            .file(Input::Setpoint(3, good.clone()), false)
            .unwrap_err();
        assert_eq!(e, InputError::Uav { uav: 3, uavs: 3 });
        assert_eq!(core.file(Input::Setpoint(0, good), false), Ok(Filed::Taken));
        assert_eq!(core.inputs().setpoints[0], Some(p));

        let lora = &m.scenario.lora;
        let cfg = |sf: u8, tp: f64| {
            Input::Lora(
                1,
                LoraConfig {
                    step: 0,
                    spreading_factor: sf,
                    tx_power_dbm: tp,
                    ..Default::default()
                },
            )
        };
        let (sf, tp) = (lora.spreading_factors[2], lora.tp_dbm[1]);
        for (bad_sf, bad_tp) in [(13, tp), (sf, tp + 1e-6), (sf, f64::NAN)] {
            let e = core.file(cfg(bad_sf, bad_tp), false).unwrap_err();
            assert!(
                e.to_string()
                    .starts_with("refused a LoRa configuration outside the scenario's tables"),
                "{e}"
            );
        }
        // Within the model's TP tolerance (a dBm value that crossed a text format) it is taken.
        assert_eq!(core.file(cfg(sf, tp + 1e-12), false), Ok(Filed::Taken));
        assert_eq!(core.inputs().lora[1], Some((2, 1)));
        assert_eq!(core.rejected(), 9);
        assert!(!core.inputs().complete());
        let topics = Topics::new("/", m.steps()).unwrap();
        assert_eq!(
            core.inputs().missing(&topics),
            [
                "/uav0/lora_config",
                "/uav1/setpoint",
                "/uav2/setpoint",
                "/uav2/lora_config"
            ]
        );
    }
}
