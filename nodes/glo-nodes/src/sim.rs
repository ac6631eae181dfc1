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

use std::path::PathBuf;
use std::pin::Pin;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _, Result};
use futures::{Stream, StreamExt};
use glo_model::nalgebra::Vector2;
use glo_model::{Action, Env, EpisodeSummary, Model};
use glo_msgs::geometry_msgs::PoseStamped;
use glo_msgs::glo_msgs::{
    Association, EdPositions, GainMatrix, LoraConfig, StepMetrics, UavStatus,
};
use glo_msgs::rosgraph_msgs::Clock;
use ros2_client::{Node, Publisher};
use serde::Serialize;

use crate::topics::Topics;
use crate::{dds, qos, wire};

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

/// One message the sim node receives.
enum Incoming {
    Association(Association),
    Setpoint(usize, PoseStamped),
    Lora(usize, LoraConfig),
    ReadError(String, String),
}

type Inbound<'a> = Pin<Box<dyn Stream<Item = Incoming> + 'a>>;

/// The answers of one step (lock step) or the latest answers (real time).
struct Inbox {
    n: usize,
    assoc: Option<Vec<i32>>,
    setpoint: Vec<Option<Vector2<f64>>>,
    lora: Vec<Option<(usize, usize)>>,
    last_arrival: Option<Instant>,
    rejected: u64,
}

impl Inbox {
    fn new(n: usize) -> Self {
        Inbox {
            n,
            assoc: None,
            setpoint: vec![None; n],
            lora: vec![None; n],
            last_arrival: None,
            rejected: 0,
        }
    }

    fn clear(&mut self) {
        self.assoc = None;
        self.setpoint.iter_mut().for_each(|s| *s = None);
        self.lora.iter_mut().for_each(|s| *s = None);
        self.last_arrival = None;
    }

    fn complete(&self) -> bool {
        self.assoc.is_some()
            && self.setpoint.iter().all(Option::is_some)
            && self.lora.iter().all(Option::is_some)
    }

    /// What step t still waits for, for the timeout message.
    fn missing(&self, topics: &Topics) -> Vec<String> {
        let mut m = Vec::new();
        if self.assoc.is_none() {
            m.push(topics.association().ros());
        }
        for u in 0..self.n {
            if self.setpoint[u].is_none() {
                m.push(topics.setpoint(u).ros());
            }
            if self.lora[u].is_none() {
                m.push(topics.lora_config(u).ros());
            }
        }
        m
    }
}

/// Checks one message against the scenario and files it for step `t` (any step in real time).
fn accept(model: &Model, inbox: &mut Inbox, msg: Incoming, t: u32, realtime: bool) {
    let dt = model.scenario.dt();
    let current = |step: u32, what: &str| -> bool {
        if realtime || step == t {
            true
        } else {
            tracing::debug!(
                step,
                expected = t,
                what,
                "ignoring an answer for another step"
            );
            false
        }
    };
    match msg {
        Incoming::ReadError(topic, e) => {
            inbox.rejected += 1;
            tracing::warn!(topic, error = %e, "dropped a sample that does not decode");
        }
        Incoming::Association(a) => {
            if !current(a.step, "association") {
                return;
            }
            let (nu, nv) = (model.n_uavs(), model.n_eds());
            let bad = a.uav_of_ed.iter().position(|&x| x < -1 || x >= nu as i32);
            if a.uav_of_ed.len() != nv || bad.is_some() {
                inbox.rejected += 1;
                tracing::error!(
                    step = a.step,
                    len = a.uav_of_ed.len(),
                    expected_len = nv,
                    bad_ed = ?bad,
                    "refused an association: it must give each of the {nv} EDs a UAV in -1..{nu}"
                );
                return;
            }
            inbox.assoc = Some(a.uav_of_ed);
            inbox.last_arrival = Some(Instant::now());
        }
        Incoming::Setpoint(u, sp) => {
            let Some(step) = wire::step_of(&sp.header.stamp, dt) else {
                inbox.rejected += 1;
                tracing::error!(
                    uav = u,
                    stamp = ?sp.header.stamp,
                    "refused a setpoint whose stamp is no step's sim time (t dt)"
                );
                return;
            };
            if !current(step, "setpoint") {
                return;
            }
            let p = &sp.pose.position;
            if !(wire::in_map_frame(&sp.header) && p.x.is_finite() && p.y.is_finite()) {
                inbox.rejected += 1;
                tracing::error!(
                    uav = u,
                    frame = %sp.header.frame_id,
                    x = p.x,
                    y = p.y,
                    "refused a setpoint: it must be finite and in frame `map`"
                );
                return;
            }
            inbox.setpoint[u] = Some(wire::horizontal(&sp));
            inbox.last_arrival = Some(Instant::now());
        }
        Incoming::Lora(u, c) => {
            if !current(c.step, "lora_config") {
                return;
            }
            let lora = &model.scenario.lora;
            let sf = lora
                .spreading_factors
                .iter()
                .position(|&s| s == c.spreading_factor);
            let tp = lora
                .tp_dbm
                .iter()
                .position(|&p| (p - c.tx_power_dbm).abs() <= 1e-9);
            match (sf, tp) {
                (Some(sf), Some(tp)) => {
                    inbox.lora[u] = Some((sf, tp));
                    inbox.last_arrival = Some(Instant::now());
                }
                _ => {
                    inbox.rejected += 1;
                    tracing::error!(
                        uav = u,
                        sf = c.spreading_factor,
                        tp_dbm = c.tx_power_dbm,
                        sf_table = ?lora.spreading_factors,
                        tp_table = ?lora.tp_dbm,
                        "refused a LoRa configuration outside the scenario's tables"
                    );
                }
            }
        }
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
    let eds_pub = dds::publisher::<EdPositions>(node, &topics.eds(), &qos::latched())?;
    let pubs = Publishers {
        clock: dds::publisher(node, &topics.clock(), &qos::clock())?,
        gains: dds::publisher(node, &topics.gains(), &qos::step(model.steps()))?,
        metrics: dds::publisher(node, &topics.metrics(), &qos::step(model.steps()))?,
        pose: (0..n)
            .map(|u| dds::publisher(node, &topics.pose(u), &qos::step(model.steps())))
            .collect::<Result<_>>()?,
        status: (0..n)
            .map(|u| dds::publisher(node, &topics.status(u), &qos::step(model.steps())))
            .collect::<Result<_>>()?,
    };
    let assoc_sub =
        dds::subscription::<Association>(node, &topics.association(), &qos::step(model.steps()))?;
    let sp_subs = (0..n)
        .map(|u| {
            dds::subscription::<PoseStamped>(node, &topics.setpoint(u), &qos::step(model.steps()))
        })
        .collect::<Result<Vec<_>>>()?;
    let lora_subs = (0..n)
        .map(|u| {
            dds::subscription::<LoraConfig>(node, &topics.lora_config(u), &qos::step(model.steps()))
        })
        .collect::<Result<Vec<_>>>()?;
    let mut streams: Vec<Inbound<'_>> = Vec::new();
    streams.push(Box::pin(assoc_sub.async_stream().map(|r| match r {
        Ok((m, _)) => Incoming::Association(m),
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
                    Incoming::Setpoint(a.uav, wire::pose_stamped(&p, a.enu[2], 0.0, step, dt))
                },
            ),
        ));
    } else {
        for (u, s) in sp_subs.iter().enumerate() {
            streams.push(Box::pin(s.async_stream().map(move |r| match r {
                Ok((m, _)) => Incoming::Setpoint(u, m),
                Err(e) => Incoming::ReadError(format!("uav{u}/setpoint"), format!("{e:?}")),
            })));
        }
    }
    for (u, s) in lora_subs.iter().enumerate() {
        streams.push(Box::pin(s.async_stream().map(move |r| match r {
            Ok((m, _)) => Incoming::Lora(u, m),
            Err(e) => Incoming::ReadError(format!("uav{u}/lora_config"), format!("{e:?}")),
        })));
    }
    let mut incoming = futures::stream::select_all(streams);

    let mut env = Env::new(Arc::clone(&model), 0);
    env.reset_to(0);
    eds_pub
        .async_publish(EdPositions {
            header: wire::header(0, dt, wire::MAP_FRAME),
            positions: model.eds.iter().map(|g| wire::point(g, 0.0)).collect(),
        })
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

    let cs = model.mobility.cs;
    let mut yaw: Vec<f64> = env
        .positions()
        .iter()
        .map(|p| glo_model::mobility::heading(p, &cs, 0.0))
        .collect();
    // The LoRa configuration a UAV keeps until its gateway commands one (real time).
    let mut lora_now = vec![(model.fixed_sf_idx, model.fixed_tp_idx); n];
    let mut inbox = Inbox::new(n);
    let mut latency = Vec::with_capacity(model.steps());
    let mut actions = vec![Action::default(); n];
    let shutdown = dds::shutdown_signal();
    tokio::pin!(shutdown);
    let mut next_tick = tokio::time::Instant::now();

    for t in 0..model.steps() {
        let published = publish_state(&model, &env, &pubs, &yaw, t).await?;
        if !opts.realtime {
            inbox.clear();
        }
        let tu = t as u32;
        if opts.realtime {
            next_tick += Duration::from_secs_f64(dt);
            let mut step_done = false;
            loop {
                tokio::select! {
                    _ = tokio::time::sleep_until(next_tick) => break,
                    m = incoming.next() => match m {
                        Some(m) => {
                            accept(&model, &mut inbox, m, tu, true);
                            if !step_done && inbox.complete() {
                                step_done = true;
                                if let Some(a) = inbox.last_arrival {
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
            while !inbox.complete() {
                tokio::select! {
                    m = incoming.next() => match m {
                        Some(m) => accept(&model, &mut inbox, m, tu, false),
                        None => bail!("the sim node's subscriptions closed"),
                    },
                    _ = tokio::time::sleep_until(deadline) => bail!(
                        "step {t}: nothing from {} within {:.1} s (is every node of the suite \
                         running on DDS domain {} under namespace `{}`?)",
                        inbox.missing(topics).join(", "),
                        opts.step_timeout.as_secs_f64(),
                        node.domain_id(),
                        topics.namespace
                    ),
                    _ = &mut shutdown => bail!("interrupted at step {t}"),
                }
            }
            if let Some(a) = inbox.last_arrival {
                latency.push((a - published).as_secs_f64() * 1e6);
            }
        }
        if let Some(a) = &inbox.assoc {
            env.override_association(a)
                .with_context(|| format!("step {t}: the association"))?;
        }
        let before: Vec<Vector2<f64>> = env.positions().to_vec();
        for u in 0..n {
            if let Some(l) = inbox.lora[u] {
                lora_now[u] = l;
            }
            let target = inbox.setpoint[u].unwrap_or(before[u]);
            let (d, s) = model.mobility.best_move(&before[u], &target);
            actions[u] = Action {
                direction: d,
                speed: s,
                sf: lora_now[u].0,
                tp: lora_now[u].1,
            };
        }
        env.step(&actions)
            .with_context(|| format!("step {t}: stepping the model"))?;
        for u in 0..n {
            let d = env.positions()[u] - before[u];
            if d.norm() > 1e-9 {
                yaw[u] = d.y.atan2(d.x);
            }
        }
        for (u, v) in vehicles.iter().enumerate() {
            let p = env.positions()[u];
            v.report([p.x, p.y, h], ((t + 1) as f64 * dt * 1000.0).round() as u32);
        }
        publish_metrics(&env, &pubs, dt).await?;
    }
    publish_state(&model, &env, &pubs, &yaw, model.steps()).await?;
    if inbox.rejected > 0 {
        tracing::warn!(
            rejected = inbox.rejected,
            "inputs were refused during the mission"
        );
    }
    let summary = env.summary();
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
async fn publish_state(
    model: &Model,
    env: &Env,
    pubs: &Publishers,
    yaw: &[f64],
    t: usize,
) -> Result<Instant> {
    let sc = &model.scenario;
    let (dt, h) = (sc.dt(), sc.uav.altitude_m);
    let err = |what: &str, e: String| anyhow::anyhow!("step {t}: publishing {what}: {e}");
    pubs.clock
        .async_publish(Clock {
            clock: wire::stamp(t, dt),
        })
        .await
        .map_err(|e| err("the clock", format!("{e:?}")))?;
    let last = env.last();
    for (u, p) in env.positions().iter().enumerate() {
        pubs.pose[u]
            .async_publish(wire::pose_stamped(p, h, yaw[u], t, dt))
            .await
            .map_err(|e| err("a pose", format!("{e:?}")))?;
        let moved = t > 0;
        pubs.status[u]
            .async_publish(UavStatus {
                header: wire::header(t, dt, ""),
                step: t as u32,
                propulsion_power_w: env.propulsion_power()[u],
                speed_mps: if moved { last.speed_mps[u] } else { 0.0 },
                returning: moved && last.returning[u],
                collision: moved && last.collision[u],
                arrived: model.arrived(p),
            })
            .await
            .map_err(|e| err("a status", format!("{e:?}")))?;
    }
    if t >= model.steps() {
        return Ok(Instant::now());
    }
    let g = env.gains();
    let at = Instant::now();
    pubs.gains
        .async_publish(GainMatrix {
            header: wire::header(t, dt, ""),
            step: t as u32,
            n_uavs: g.n_uavs as u32,
            n_eds: g.n_eds as u32,
            gain_db: g.db.clone(),
        })
        .await
        .map_err(|e| err("the gains", format!("{e:?}")))?;
    Ok(at)
}

/// Publishes what the last step produced.
async fn publish_metrics(env: &Env, pubs: &Publishers, dt: f64) -> Result<()> {
    let m = env.last();
    let l = &m.links;
    pubs.metrics
        .async_publish(StepMetrics {
            header: wire::header(m.t, dt, ""),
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
        })
        .await
        .map_err(|e| anyhow::anyhow!("step {}: publishing the metrics: {e:?}", m.t))
}
