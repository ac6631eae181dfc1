//! `gateway_node --uav N`: one UAV's LoRa gateway and flight brain. It subscribes to what UAV N
//! can observe at step t (its pose and status, its associated EDs' positions and gains, the
//! other UAVs it senses: `/uavN/neighbours`, of which the observation keeps those within the
//! sensing radius of its own pose), builds
//! o_N[t] with the model's observation builder (`ObservationLayout::write`, the code training
//! uses), asks its policy (an exported ONNX policy, factorised or flat, keeping its recurrent
//! state if it has one; or a built-in one) for an action, applies the model's return-to-home
//! failsafe, and publishes the move's end point as its setpoint and the action's SF and TP as
//! the LoRa configuration of its EDs.

use std::collections::BTreeMap;
use std::pin::Pin;
use std::sync::Arc;

use anyhow::{anyhow, Result};
use futures::{Stream, StreamExt};
use glo_model::nalgebra::Vector2;
use glo_model::rng::{self, Purpose};
use glo_model::{AgentPolicy, Model};
use glo_msgs::geometry_msgs::{PoseArray, PoseStamped};
use glo_msgs::glo_msgs::{AssociatedEds, LoraConfig, UavStatus};
use rand_chacha::ChaCha8Rng;
use ros2_client::Node;

use glo_ros::liveness::{self, Peer, Peers};
use glo_ros::mission::{self, Dropped, MissionId, Offer, Participant, Tally, Vouched};
use glo_ros::topics::Topics;
use glo_ros::{dds, wire};

/// Why an input was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum InputError {
    #[error("pose of UAV {uav}: the stamp is no step's sim time")]
    PoseStamp { uav: usize },
    #[error("pose of UAV {uav} at step {step} is not finite or not in frame `map`")]
    PoseValue { uav: usize, step: u32 },
    #[error("neighbours of UAV {uav}: the stamp is no step's sim time")]
    NeighbourStamp { uav: usize },
    #[error(
        "neighbours of UAV {uav} at step {step}: {got} poses, not finite, not in frame `map` or \
         more than the {max} other UAVs"
    )]
    NeighbourValue {
        uav: usize,
        step: u32,
        got: usize,
        max: usize,
    },
    #[error("status of step {step}: propulsion power {value} is not finite and >= 0")]
    Status { step: u32, value: f64 },
    #[error("associated EDs of step {step}: {what}")]
    Cell { step: u32, what: String },
    #[error("ignored a sample of mission {key} (this is mission {mission})")]
    OtherMission { key: MissionId, mission: MissionId },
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

/// How many steps behind the newest announced one a gateway still answers a step.
pub const ANSWER_WINDOW: u32 = 8;

/// What a gateway commands for one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    pub step: u32,
    /// The end point of the chosen move, map frame.
    pub setpoint: Vector2<f64>,
    /// The velocity feed-forward sent with the setpoint to an autopilot, ENU m/s (None: the
    /// position loop alone); the model's rule (`Model::flown_command`).
    pub velocity_ff: Option<Vector2<f64>>,
    /// Heading of the move (ENU yaw, radians).
    pub yaw: f64,
    pub spreading_factor: u8,
    pub tx_power_dbm: f64,
    /// The policy's action (indices), before the failsafe.
    pub action: glo_model::Action,
    /// Whether the return-to-home failsafe flies this move.
    pub returning: bool,
}

/// One gateway's view of the mission and its decision maker.
pub struct Gateway {
    model: Arc<Model>,
    uav: usize,
    agent: Box<dyn AgentPolicy>,
    noise: ChaCha8Rng,
    returning: bool,
    obs: Vec<f32>,
    /// Per step: the UAV's own position.
    poses: BTreeMap<u32, Vector2<f64>>,
    /// Per step: the other UAVs it senses (`/uavN/neighbours`), UAV index order.
    neighbours: BTreeMap<u32, Vec<Vector2<f64>>>,
    power: BTreeMap<u32, f64>,
    cells: BTreeMap<u32, AssociatedEds>,
    last_acted: Option<u32>,
    last_pos: Vector2<f64>,
    mission: MissionId,
}

impl Gateway {
    /// The gateway of UAV `uav` flying `agent`, at the start of the mission (episode 0 of
    /// environment 0: the same observation-noise stream as `glo episode`).
    pub fn new(
        model: Arc<Model>,
        uav: usize,
        mut agent: Box<dyn AgentPolicy>,
        mission: MissionId,
    ) -> Self {
        agent.reset(0);
        Gateway {
            noise: rng::stream(
                model.scenario.seed,
                Purpose::ObservationNoise,
                0,
                0,
                uav as u64,
            ),
            obs: vec![0.0; model.obs.dim()],
            uav,
            agent,
            model,
            returning: false,
            poses: BTreeMap::new(),
            neighbours: BTreeMap::new(),
            power: BTreeMap::new(),
            cells: BTreeMap::new(),
            last_acted: None,
            last_pos: Vector2::zeros(),
            mission,
        }
    }

    fn fresh(&self, step: u32) -> bool {
        self.last_acted.is_none_or(|d| step > d) && (step as usize) < self.model.steps()
    }

    /// Files the UAV's own pose.
    pub fn on_pose(&mut self, m: &PoseStamped) -> Result<(), InputError> {
        let uav = self.uav;
        let step = wire::step_of(&m.header.stamp, self.model.scenario.dt())
            .ok_or(InputError::PoseStamp { uav })?;
        let p = wire::horizontal(m);
        if !(p.x.is_finite() && p.y.is_finite() && wire::in_map_frame(&m.header)) {
            return Err(InputError::PoseValue { uav, step });
        }
        if self.fresh(step) {
            self.poses.insert(step, p);
        }
        Ok(())
    }

    /// Files the other UAVs the UAV senses at a step (at most U - 1 poses, map frame).
    pub fn on_neighbours(&mut self, m: &PoseArray) -> Result<(), InputError> {
        let uav = self.uav;
        let step = wire::step_of(&m.header.stamp, self.model.scenario.dt())
            .ok_or(InputError::NeighbourStamp { uav })?;
        let max = self.model.n_uavs() - 1;
        let finite = m
            .poses
            .iter()
            .all(|q| q.position.x.is_finite() && q.position.y.is_finite());
        if m.poses.len() > max || !finite || !wire::in_map_frame(&m.header) {
            return Err(InputError::NeighbourValue {
                uav,
                step,
                got: m.poses.len(),
                max,
            });
        }
        if self.fresh(step) {
            let ps = m
                .poses
                .iter()
                .map(|q| Vector2::new(q.position.x, q.position.y));
            self.neighbours.insert(step, ps.collect());
        }
        Ok(())
    }

    /// Refuses a keyed sample of another mission.
    fn check_mission<M: mission::Keyed>(&self, m: &M) -> Result<(), InputError> {
        mission::check(self.mission, m).map_err(|key| InputError::OtherMission {
            key,
            mission: self.mission,
        })
    }

    /// The mission this gateway flies.
    pub fn mission(&self) -> MissionId {
        self.mission
    }

    /// Files the UAV's status (its propulsion power kappa_u[t]).
    pub fn on_status(&mut self, m: &UavStatus) -> Result<(), InputError> {
        self.check_mission(m)?;
        let p = m.propulsion_power_w;
        if !(p.is_finite() && p >= 0.0) {
            return Err(InputError::Status {
                step: m.step,
                value: p,
            });
        }
        if self.fresh(m.step) {
            self.power.insert(m.step, p);
        }
        Ok(())
    }

    /// Files the UAV's associated EDs.
    pub fn on_cell(&mut self, m: AssociatedEds) -> Result<(), InputError> {
        self.check_mission(&m)?;
        let step = m.step;
        let bad = |what: String| Err(InputError::Cell { step, what });
        if m.uav as usize != self.uav {
            return bad(format!("for UAV {}, this is UAV {}", m.uav, self.uav));
        }
        let k = m.ed_ids.len();
        if m.positions.len() != k || m.gain_db.len() != k {
            return bad(format!(
                "{k} ids, {} positions and {} gains; they must be equal",
                m.positions.len(),
                m.gain_db.len()
            ));
        }
        let quota = self.model.scenario.association.quota;
        if k > quota {
            return bad(format!("{k} EDs, over the quota Lambda_max = {quota}"));
        }
        if m.ed_ids.windows(2).any(|w| w[0] >= w[1]) {
            return bad("ED ids must be distinct and in increasing order".to_string());
        }
        if let Some(&e) = m.ed_ids.iter().find(|&&e| e as usize >= self.model.n_eds()) {
            return bad(format!(
                "ED id {e} is out of range 0..{}",
                self.model.n_eds()
            ));
        }
        if let Some(i) = (0..k).find(|&i| {
            let p = &m.positions[i];
            !(p.x.is_finite() && p.y.is_finite() && m.gain_db[i].is_finite())
        }) {
            return bad(format!(
                "ED {} has a position or gain that is not finite",
                m.ed_ids[i]
            ));
        }
        if self.fresh(step) {
            self.cells.insert(step, m);
        }
        Ok(())
    }

    /// The command for the newest step whose inputs are all in, that is not done yet and is
    /// within `ANSWER_WINDOW` steps of the newest step the sim announced.
    pub fn poll(&mut self) -> Option<Command> {
        // Only the steps near the newest one the sim announced (its status) are worth an
        // answer: a gateway that joins late gets the mission's history first and must not
        // answer all of it. A few steps of slack keep a replay at speed answering every step.
        let newest = *self.power.keys().next_back()?;
        let step = *self.poses.keys().rev().find(|s| {
            **s + ANSWER_WINDOW >= newest
                && self.fresh(**s)
                && self.neighbours.contains_key(s)
                && self.power.contains_key(s)
                && self.cells.contains_key(s)
        })?;
        let cmd = self.act(step);
        self.last_acted = Some(step);
        self.poses.retain(|&s, _| s > step);
        self.neighbours.retain(|&s, _| s > step);
        self.power.retain(|&s, _| s > step);
        self.cells.retain(|&s, _| s > step);
        Some(cmd)
    }

    /// Builds o_u[t] (eq. 25) from the filed inputs of `step` and decides.
    fn act(&mut self, step: u32) -> Command {
        let m = Arc::clone(&self.model);
        let u = self.uav;
        let pos = self.poses[&step];
        let cell = &self.cells[&step];
        // The measured ground velocity over the last step, as the model's Env has it: the
        // displacement since the previous step's pose over dt (zero at the first step or after
        // a gap).
        let dt = m.scenario.dt();
        let vel = match self.last_acted {
            Some(prev) if prev + 1 == step => (pos - self.last_pos) / dt,
            _ => Vector2::zeros(),
        };
        self.last_pos = pos;
        let eds = cell
            .positions
            .iter()
            .zip(&cell.gain_db)
            .map(|(p, &g)| (Vector2::new(p.x, p.y), g));
        let others = self.neighbours[&step].iter().copied();
        m.obs.write(
            &mut self.obs,
            &pos,
            self.power[&step],
            step as usize,
            eds,
            others,
            &m.eds,
            Some(&mut self.noise),
        );
        // The vehicle's dynamics (the scenario's: the gateway knows its vehicle) set the time
        // slack and the return guard's timing (reading 18).
        let dynamics = &m.scenario.dynamics;
        if dynamics.kind != glo_model::dynamics::DynamicsKind::Ideal {
            let slack = m.time_slack_steps(u, &pos, &vel, step as usize, dynamics);
            m.obs.write_time_slack(&mut self.obs, slack);
        }
        m.obs.write_home_vector(&mut self.obs, &pos, &m.home[u]);
        let action = self.agent.act(&self.obs);
        let was_returning = self.returning;
        let guard = m.return_guard(u, &pos, &vel, step as usize, dynamics, &mut self.returning);
        if self.returning && !was_returning {
            tracing::info!(uav = u, step, "return guard takes over: flying home");
        }
        let (flown, (d, _)) =
            m.flown_command(&pos, dynamics, guard, action.direction, action.speed);
        let setpoint = flown.setpoint;
        let delta = setpoint - pos;
        let yaw = if delta.norm() > 1e-9 {
            delta.y.atan2(delta.x)
        } else {
            glo_model::mobility::heading(&pos, &m.mobility.cs, m.mobility.directions_rad[d])
        };
        let lora = &m.scenario.lora;
        Command {
            step,
            setpoint,
            velocity_ff: flown.velocity_ff,
            yaw,
            spreading_factor: lora.spreading_factors[m.effective_sf(action.sf)],
            tx_power_dbm: lora.tp_dbm[m.effective_tp(action.tp)],
            action,
            returning: self.returning,
        }
    }

    /// The agent's name.
    pub fn policy_name(&self) -> &'static str {
        self.agent.name()
    }

    /// The last step it acted on (0 before any).
    pub fn last_step(&self) -> u32 {
        self.last_acted.unwrap_or(0)
    }

    /// The UAV's position at the last step it acted on.
    pub fn last_position(&self) -> Vector2<f64> {
        self.last_pos
    }

    /// The last observation o_u[t] the gateway built.
    pub fn observation(&self) -> &[f32] {
        &self.obs
    }
}

enum Incoming {
    Heartbeat(Participant, glo_msgs::glo_msgs::Heartbeat),
    Px4Position(glo_msgs::px4_msgs::VehicleLocalPosition),
    Px4Status(glo_msgs::px4_msgs::VehicleStatus),
    Sensed(Participant, Sensed),
    Status(Participant, UavStatus),
    Cell(AssociatedEds),
    ReadError(String, String),
}

/// What the sim tells a gateway of its UAV: its pose, or the UAVs it senses.
enum Sensed {
    Pose(PoseStamped),
    Neighbours(PoseArray),
}

/// The gateway's autopilot link and how it is used.
pub struct AutopilotLink {
    pub companion: crate::companion::Companion,
    /// Observe the autopilot's LOCAL_POSITION_NED as the UAV's own position.
    pub pose_from_autopilot: bool,
}

/// The gateway's PX4 over ROS 2 (`--px4-dds`).
#[derive(Debug, Clone)]
pub struct Px4Options {
    /// The PX4 client's namespace ("" for none).
    pub namespace: String,
}

/// Runs gateway `uav` on `node` until SIGINT/SIGTERM; with `link`, every setpoint also goes to
/// the UAV's autopilot over MAVLink, with `px4` to its PX4 over uXRCE-DDS (`crate::px4`).
#[allow(clippy::too_many_arguments)]
pub async fn run(
    model: Arc<Model>,
    topics: &Topics,
    node: &mut Node,
    uav: usize,
    agent: Box<dyn AgentPolicy>,
    link: Option<AutopilotLink>,
    px4: Option<Px4Options>,
    mission: MissionId,
) -> Result<()> {
    let dt = model.scenario.dt();
    let h = model.scenario.uav.altitude_m;
    let lease = liveness::lease(model.n_uavs(), model.n_eds());
    let pose_sub = dds::subscription(node, &topics.pose(uav))?;
    let neighbours_sub = dds::subscription(node, &topics.neighbours(uav))?;
    let status_sub = dds::subscription(node, &topics.status(uav))?;
    let cell_sub = dds::subscription(node, &topics.associated_eds(uav))?;
    let sp_pub = dds::publisher(node, &topics.setpoint(uav))?;
    let lora_pub = dds::publisher(node, &topics.lora_config(uav))?;
    let hb_sub = dds::subscription(node, &topics.heartbeat())?;
    let hb_pub = dds::publisher(node, &topics.gateway_heartbeat(uav))?;
    let start = model.starts[uav];
    let mut px4_link = None;
    let mut px4_subs = None;
    if let Some(o) = &px4 {
        let (l, s) = crate::px4::Px4Link::new(node, uav, &o.namespace, [start.x, start.y, 0.0])?;
        px4_link = Some(l);
        px4_subs = Some(s);
    }
    let mut streams: Vec<Pin<Box<dyn Stream<Item = Incoming> + '_>>> = vec![
        Box::pin(hb_sub.async_stream().map(|r| match r {
            Ok((m, i)) => Incoming::Heartbeat(Participant::of(&i), m),
            Err(e) => Incoming::ReadError(topics.heartbeat().ros(), format!("{e:?}")),
        })),
        Box::pin(status_sub.async_stream().map(|r| match r {
            Ok((m, i)) => Incoming::Status(Participant::of(&i), m),
            Err(e) => Incoming::ReadError(topics.status(uav).ros(), format!("{e:?}")),
        })),
        Box::pin(cell_sub.async_stream().map(|r| match r {
            Ok((m, _)) => Incoming::Cell(m),
            Err(e) => Incoming::ReadError(topics.associated_eds(uav).ros(), format!("{e:?}")),
        })),
        Box::pin(pose_sub.async_stream().map(|r| match r {
            Ok((m, i)) => Incoming::Sensed(Participant::of(&i), Sensed::Pose(m)),
            Err(e) => Incoming::ReadError(topics.pose(uav).ros(), format!("{e:?}")),
        })),
        Box::pin(neighbours_sub.async_stream().map(|r| match r {
            Ok((m, i)) => Incoming::Sensed(Participant::of(&i), Sensed::Neighbours(m)),
            Err(e) => Incoming::ReadError(topics.neighbours(uav).ros(), format!("{e:?}")),
        })),
    ];
    if let Some(s) = &px4_subs {
        streams.push(Box::pin(s.position.async_stream().map(|r| match r {
            Ok((m, _)) => Incoming::Px4Position(m),
            Err(e) => Incoming::ReadError(s.position_topic.clone(), format!("{e:?}")),
        })));
        streams.push(Box::pin(s.status.async_stream().map(|r| match r {
            Ok((m, _)) => Incoming::Px4Status(m),
            Err(e) => Incoming::ReadError(s.status_topic.clone(), format!("{e:?}")),
        })));
    }
    let mut incoming = futures::stream::select_all(streams);
    let mut gw = Gateway::new(Arc::clone(&model), uav, agent, mission);
    // Poses and neighbours are taken from the participant that sent this UAV's status of this
    // mission.
    let mut vouched: Vouched<Sensed> = Vouched::default();
    let mut tally = Tally::default();
    let me = Peer::Gateway(uav as u32);
    let mut peers = Peers::default();
    let mut beat = tokio::time::interval(liveness::PERIOD);
    let mut seq = 0u64;
    let shutdown = dds::shutdown_signal();
    tokio::pin!(shutdown);
    tracing::info!(uav, policy = gw.policy_name(), mission = %mission, "gateway up");
    // The autopilot link is checked at least every 100 ms, also while no sample arrives.
    let mut tick = tokio::time::interval(std::time::Duration::from_millis(100));
    loop {
        let msg = tokio::select! {
            m = incoming.next() => Some(m.ok_or_else(|| anyhow!("subscriptions closed"))?),
            _ = tick.tick() => {
                if let Some(l) = &mut px4_link {
                    let stamp_us = (gw.last_step() as f64 * dt * 1e6).round() as u64;
                    l.tick(stamp_us).await?;
                }
                None
            }
            _ = beat.tick() => {
                hb_pub
                    .async_publish(me.heartbeat(mission, seq, false))
                    .await
                    .map_err(|e| anyhow!("publishing the heartbeat: {e:?}"))?;
                seq += 1;
                let now = std::time::Instant::now();
                if let Some(lost) = crate::associator::sim_lost(peers.expire(now, lease), lease) {
                    anyhow::bail!("gateway {uav}: {lost}");
                }
                None
            }
            _ = &mut shutdown => break,
        };
        if let Some(l) = &link {
            if let crate::companion::Phase::Failed(why) = l.companion.phase() {
                anyhow::bail!("UAV {uav}'s autopilot link failed: {why}");
            }
        }
        let Some(msg) = msg else {
            continue;
        };
        let mut filed: Vec<(String, Result<(), InputError>)> = Vec::new();
        let mut sensed = Vec::new();
        match msg {
            Incoming::Heartbeat(p, hb) => {
                let topic = topics.heartbeat().ros();
                peers.heard_in(mission, &mut tally, &topic, &hb, p);
            }
            Incoming::Sensed(p, m) => match vouched.offer(p, m) {
                Offer::Taken(m) => sensed.push(m),
                Offer::Waiting { evicted } => {
                    for _ in 0..evicted {
                        tally.count(
                            &format!(
                                "{} or {}",
                                topics.pose(uav).ros(),
                                topics.neighbours(uav).ros()
                            ),
                            Dropped::Unvouched,
                            &"no status of this mission came from its participant",
                        );
                    }
                }
            },
            Incoming::Status(p, m) => {
                let r = gw.on_status(&m);
                if r.is_ok() {
                    sensed = vouched.vouch(p);
                }
                filed.push((topics.status(uav).ros(), r));
            }
            Incoming::Cell(m) => filed.push((topics.associated_eds(uav).ros(), gw.on_cell(m))),
            Incoming::ReadError(topic, e) => tally.count(&topic, Dropped::Undecodable, &e),
            Incoming::Px4Position(m) => {
                if let Some(l) = &mut px4_link {
                    l.on_position(&m);
                }
            }
            Incoming::Px4Status(m) => {
                if let Some(l) = &mut px4_link {
                    l.on_status(m);
                }
            }
        }
        for m in sensed {
            match m {
                Sensed::Pose(mut m) => {
                    if let Some(p) = link
                        .as_ref()
                        .filter(|l| l.pose_from_autopilot)
                        .and_then(|l| l.companion.position())
                    {
                        m.pose.position.x = p[0];
                        m.pose.position.y = p[1];
                    }
                    filed.push((topics.pose(uav).ros(), gw.on_pose(&m)));
                }
                Sensed::Neighbours(m) => {
                    filed.push((topics.neighbours(uav).ros(), gw.on_neighbours(&m)))
                }
            }
        }
        for (topic, r) in filed {
            if let Err(e) = r {
                tally.count(&topic, e.kind(), &e);
            }
        }
        while let Some(c) = gw.poll() {
            let t = c.step as usize;
            // The feed-forward of the autopilot links, as the model's flown step sends it.
            let ff = c.velocity_ff.map(|v| [v.x, v.y, 0.0]);
            if let Some(l) = &link {
                l.companion.set_setpoint(
                    [c.setpoint.x, c.setpoint.y, h],
                    c.yaw,
                    ff,
                    (t as f64 * dt * 1000.0).round() as u32,
                );
            }
            if let Some(l) = &mut px4_link {
                l.set_setpoint(
                    [c.setpoint.x, c.setpoint.y, h],
                    c.yaw,
                    ff,
                    (t as f64 * dt * 1e6).round() as u64,
                )
                .await?;
            }
            lora_pub
                .async_publish(LoraConfig {
                    header: wire::header(t, dt, ""),
                    mission: mission.0,
                    step: c.step,
                    spreading_factor: c.spreading_factor,
                    tx_power_dbm: c.tx_power_dbm,
                    returning: c.returning,
                })
                .await
                .map_err(|e| anyhow!("publishing the LoRa configuration: {e:?}"))?;
            sp_pub
                .async_publish(wire::pose_stamped(&c.setpoint, h, c.yaw, t, dt))
                .await
                .map_err(|e| anyhow!("publishing the setpoint: {e:?}"))?;
            tracing::debug!(
                step = c.step,
                x = c.setpoint.x,
                y = c.setpoint.y,
                sf = c.spreading_factor,
                "commanded"
            );
        }
    }
    if let Some(l) = link {
        let (c, sent) = l.companion.stop();
        tracing::info!(
            uav,
            setpoints_sent = sent,
            frames_in = c.frames,
            refused = c.refused(),
            "autopilot link closed"
        );
    }
    if let Some(l) = px4_link {
        tracing::info!(uav, setpoints_sent = l.sent(), "PX4 link closed");
    }
    let _ = hb_pub.async_publish(me.heartbeat(mission, seq, true)).await;
    tally.log_totals("gateway");
    tracing::info!(uav, "gateway stopped");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use glo_model::policy::builtin_agent;
    use glo_model::{Action, BuiltinPolicy, Env, Scenario};
    use glo_msgs::geometry_msgs::Point;

    fn model(sets: &[&str]) -> Arc<Model> {
        let s: Vec<String> = sets.iter().map(|x| x.to_string()).collect();
        Arc::new(Model::new(Scenario::default().with_overrides(&s).unwrap()).unwrap())
    }

    /// The messages the sim and association nodes would send UAV `u` at the env's step.
    fn feed(gw: &mut Gateway, env: &Env, u: usize) {
        let m = env.model();
        let (t, dt) = (env.t(), m.scenario.dt());
        let ps = env.positions();
        gw.on_pose(&wire::pose_stamped(&ps[u], 150.0, 0.3, t, dt))
            .unwrap();
        // Every other UAV: the gateway keeps those within its sensing radius.
        let others = (0..ps.len()).filter(|&w| w != u);
        gw.on_neighbours(&PoseArray {
            header: wire::header(t, dt, wire::MAP_FRAME),
            poses: others
                .map(|w| wire::pose_stamped(&ps[w], 150.0, 0.3, t, dt).pose)
                .collect(),
        })
        .unwrap();
        gw.on_status(&UavStatus {
            step: t as u32,
            propulsion_power_w: env.propulsion_power()[u],
            ..Default::default()
        })
        .unwrap();
        let ids: Vec<u32> = (0..m.n_eds())
            .filter(|&v| env.association()[v] == u as i32)
            .map(|v| v as u32)
            .collect();
        gw.on_cell(AssociatedEds {
            step: t as u32,
            uav: u as u32,
            positions: ids
                .iter()
                .map(|&v| wire::point(&m.eds[v as usize], 0.0))
                .collect(),
            gain_db: ids.iter().map(|&v| env.gain_db(u, v as usize)).collect(),
            ed_ids: ids,
            ..Default::default()
        })
        .unwrap();
    }

    #[test]
    fn the_gateway_observes_what_the_environment_observes() {
        // Noisy gains and a sensing radius that sees some neighbours: every block of eq. 25.
        let m = model(&[
            "uav.count=3",
            "ed.count=40",
            "observation.noisy_gains=true",
            "observation.sensing_radius_m=400",
        ]);
        let d = m.obs.dim();
        let mut env = Env::new(Arc::clone(&m), 0);
        let u = 1;
        let agent = builtin_agent(BuiltinPolicy::Heuristic, &m, 0, u);
        let mut gw = Gateway::new(Arc::clone(&m), u, agent, MissionId::default());
        let mut reference = builtin_agent(BuiltinPolicy::Heuristic, &m, 0, u);
        reference.reset(0);
        for _ in 0..30 {
            let obs = env.observations();
            feed(&mut gw, &env, u);
            let c = gw.poll().expect("all inputs of the step are in");
            assert!(gw.poll().is_none(), "one command per step");
            let mine = &obs[u * d..(u + 1) * d];
            assert_eq!(
                gw.observation()
                    .iter()
                    .map(|x| x.to_bits())
                    .collect::<Vec<_>>(),
                mine.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                "step {}",
                env.t()
            );
            let a = reference.act(mine);
            assert_eq!(c.action, a);
            let pos = env.positions()[u];
            assert_eq!(c.setpoint, m.mobility.setpoint(&pos, a.direction, a.speed));
            assert_eq!(c.spreading_factor, m.scenario.lora.spreading_factors[a.sf]);
            let acts: Vec<Action> = (0..3).map(|_| a).collect();
            env.step(&acts).unwrap();
        }
    }

    #[test]
    fn bad_inputs_are_refused_by_name_and_stale_ones_ignored() {
        let m = model(&["uav.count=2", "ed.count=5"]);
        let agent = builtin_agent(BuiltinPolicy::Heuristic, &m, 0, 0);
        let mut gw = Gateway::new(Arc::clone(&m), 0, agent, MissionId::default());
        let cell = |f: &dyn Fn(&mut AssociatedEds)| {
            let mut c = AssociatedEds {
                step: 0,
                uav: 0,
                ed_ids: vec![1],
                positions: vec![Point::default()],
                gain_db: vec![-90.0],
                ..Default::default()
            };
            f(&mut c);
            c
        };
        let e = gw.on_cell(cell(&|c| c.uav = 1)).unwrap_err();
        assert!(e.to_string().contains("for UAV 1, this is UAV 0"), "{e}");
        let e = gw.on_cell(cell(&|c| c.gain_db.clear())).unwrap_err();
        assert!(
            e.to_string().contains("1 ids, 1 positions and 0 gains"),
            "{e}"
        );
        let e = gw.on_cell(cell(&|c| c.ed_ids[0] = 5)).unwrap_err();
        assert!(
            e.to_string().contains("ED id 5 is out of range 0..5"),
            "{e}"
        );
        let e = gw.on_cell(cell(&|c| c.gain_db[0] = f64::NAN)).unwrap_err();
        assert!(e.to_string().contains("not finite"), "{e}");
        let e = gw
            .on_cell(cell(&|c| {
                c.ed_ids = (0..17).collect();
                c.positions = vec![Point::default(); 17];
                c.gain_db = vec![-90.0; 17];
            }))
            .unwrap_err();
        assert!(
            e.to_string()
                .contains("17 EDs, over the quota Lambda_max = 16"),
            "{e}"
        );
        let e = gw
            .on_cell(cell(&|c| {
                c.ed_ids = vec![1, 1];
                c.positions = vec![Point::default(); 2];
                c.gain_db = vec![-90.0; 2];
            }))
            .unwrap_err();
        assert!(e.to_string().contains("distinct and in increasing"), "{e}");
        let e = gw.on_cell(cell(&|c| c.mission = 8)).unwrap_err();
        assert_eq!(e.kind(), Dropped::OtherMission);
        let e = gw
            .on_status(&UavStatus {
                mission: 8,
                ..Default::default()
            })
            .unwrap_err();
        assert_eq!(e.kind(), Dropped::OtherMission);
        let mut p = wire::pose_stamped(&Vector2::new(1.0, 2.0), 150.0, 0.0, 0, 0.5);
        p.header.frame_id = "odom".into();
        assert_eq!(
            gw.on_pose(&p),
            Err(InputError::PoseValue { uav: 0, step: 0 })
        );
        p.header.frame_id = "map".into();
        p.pose.position.x = f64::INFINITY;
        assert!(gw.on_pose(&p).is_err());
        p.pose.position.x = 1.0;
        p.header.stamp.nanosec = 250_000_000;
        assert_eq!(gw.on_pose(&p), Err(InputError::PoseStamp { uav: 0 }));
        // Neighbours: at most U - 1 = 1 pose, finite, map frame, a step's stamp.
        let near = |n: usize, x: f64| PoseArray {
            header: wire::header(0, 0.5, wire::MAP_FRAME),
            poses: vec![wire::pose_stamped(&Vector2::new(x, 20.0), 150.0, 0.0, 0, 0.5).pose; n],
        };
        let e = gw.on_neighbours(&near(2, 10.0)).unwrap_err();
        assert_eq!(
            e,
            InputError::NeighbourValue {
                uav: 0,
                step: 0,
                got: 2,
                max: 1
            }
        );
        assert!(
            e.to_string()
                .contains("neighbours of UAV 0 at step 0: 2 poses"),
            "{e}"
        );
        assert!(gw.on_neighbours(&near(1, f64::NAN)).is_err());
        let mut odd = near(1, 10.0);
        odd.header.frame_id = "odom".into();
        assert!(gw.on_neighbours(&odd).is_err());
        odd.header.frame_id = "map".into();
        odd.header.stamp.nanosec = 250_000_000;
        assert_eq!(
            gw.on_neighbours(&odd),
            Err(InputError::NeighbourStamp { uav: 0 })
        );
        let e = gw
            .on_status(&UavStatus {
                propulsion_power_w: -1.0,
                ..Default::default()
            })
            .unwrap_err();
        assert!(e.to_string().contains("propulsion power -1"), "{e}");
        // Nothing complete yet; then a full step 0 and a command.
        assert!(gw.poll().is_none());
        gw.on_cell(cell(&|_| {})).unwrap();
        gw.on_pose(&wire::pose_stamped(
            &Vector2::new(10.0, 0.0),
            150.0,
            0.0,
            0,
            0.5,
        ))
        .unwrap();
        gw.on_status(&UavStatus {
            propulsion_power_w: 168.0,
            ..Default::default()
        })
        .unwrap();
        // Without its neighbours (an empty list is one) the step is not complete.
        assert!(gw.poll().is_none());
        gw.on_neighbours(&near(1, 10.0)).unwrap();
        assert_eq!(gw.poll().map(|c| c.step), Some(0));
        // Step 0 again (a late duplicate) is ignored, and so is a step past the mission.
        gw.on_cell(cell(&|_| {})).unwrap();
        assert!(gw.poll().is_none());
        let t_end = m.steps() as u32;
        gw.on_cell(cell(&|c| c.step = t_end)).unwrap();
        assert!(gw.poll().is_none());
    }
}
