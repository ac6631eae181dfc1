//! PX4 over ROS 2 (uXRCE-DDS, `px4_msgs` of PX4 v1.16; topics and QoS in `glo_ros::px4`):
//! - [`Px4Link`], the gateway's side (`gateway_node --px4-dds`): `OffboardControlMode`
//!   (position) every 100 ms, the setpoint as `TrajectorySetpoint` (NED, yaw) at once and with
//!   every stream period, `VehicleCommand`s for OFFBOARD (176, custom main mode 6) and arming
//!   (400) until `VehicleStatus` says both, and `VehicleLocalPosition` watched: with no position
//!   for 1 s the gateway holds (commands the last known position) and logs it;
//! - the sim's reader of where each vehicle is (`sim_node --vehicle-source px4-dds`);
//! - [`run_standins`], a stand-in PX4 per UAV speaking the same topics (`vehicle_node
//!   --px4-dds`), with PX4's offboard rules and the stand-in dynamics (`crate::standin`).
//!
//! Frames: PX4's local NED frame of UAV N has its origin at UAV N's start on the ground (see
//! `crate::vehicle_source`); positions go through `mavlink_link::{enu_to_ned, ned_to_enu}`, so
//! the float32 rounding is the same as over MAVLink.

use std::pin::Pin;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use futures::{Stream, StreamExt};
use glo_model::Model;
use glo_msgs::px4_msgs::{
    sitl_namespace, OffboardControlMode, TrajectorySetpoint, VehicleCommand, VehicleLocalPosition,
    VehicleStatus,
};
use glo_ros::dds;
use glo_ros::mission::Participant;
use glo_ros::px4 as topics;
use ros2_client::{Node, Publisher, Subscription};

use crate::dynamics::DynamicsCfg;
use crate::mavlink_link::{
    enu_to_ned, ned_to_enu, yaw_enu_to_ned, COMPANION_COMPONENT, PX4_MAIN_MODE_OFFBOARD,
};
use crate::standin::{Flight, Offboard, Report};

/// How often the gateway streams `OffboardControlMode` and repeats its setpoint (PX4 needs
/// more than 2 Hz).
pub const STREAM_PERIOD: Duration = Duration::from_millis(100);
/// The gateway holds when its vehicle's position is this old.
pub const POSITION_LOSS: Duration = Duration::from_secs(1);

/// UAV `u`'s PX4 namespace: the SITL instance's (none for 0, `px4_N` for N > 0), unless
/// `namespaces` names them.
pub fn namespace_of(u: usize, namespaces: &[String]) -> String {
    namespaces
        .get(u)
        .cloned()
        .unwrap_or_else(|| sitl_namespace(u as u32))
}

/// A `VehicleLocalPosition` as a position report in the map frame of `origin` (an invalid xy
/// estimate is reported as not finite, so that the sim refuses it).
pub fn report_of(m: &VehicleLocalPosition, origin: [f64; 3]) -> Report {
    let mut enu = ned_to_enu([m.x, m.y, m.z], origin);
    let mut v = ned_to_enu([m.vx, m.vy, m.vz], [0.0; 3]);
    if !m.xy_valid {
        enu[0] = f64::NAN;
    }
    if !m.v_xy_valid {
        v[0] = f64::NAN;
    }
    Report {
        time_us: m.timestamp,
        enu,
        velocity_enu: v,
    }
}

/// The sim's subscriptions to each UAV's `VehicleLocalPosition`, with their topic names.
pub fn position_subscriptions(
    node: &mut Node,
    uavs: usize,
    namespaces: &[String],
) -> Result<Vec<(String, Subscription<VehicleLocalPosition>)>> {
    (0..uavs)
        .map(|u| {
            let name = topics::topic::<VehicleLocalPosition>(&namespace_of(u, namespaces))?;
            let sub = dds::subscription_at(node, &name, &topics::from_px4())?;
            Ok((name.ros(), sub))
        })
        .collect()
}

/// A position report from PX4, or a sample that did not decode (topic, why).
pub type PositionSample = std::result::Result<(usize, Participant, Report), (String, String)>;

/// The reports of UAV `u`'s subscription, in the map frame of its start.
pub fn position_stream<'a>(
    model: &Model,
    u: usize,
    topic: &'a str,
    sub: &'a Subscription<VehicleLocalPosition>,
) -> Pin<Box<dyn Stream<Item = PositionSample> + 'a>> {
    let s = model.starts[u];
    let origin = [s.x, s.y, 0.0];
    Box::pin(sub.async_stream().map(move |r| match r {
        Ok((m, info)) => Ok((u, Participant::of(&info), report_of(&m, origin))),
        Err(e) => Err((topic.to_string(), format!("{e:?}"))),
    }))
}

/// The gateway's subscriptions to its PX4's position and status.
pub struct Px4Subscriptions {
    pub position: Subscription<VehicleLocalPosition>,
    pub status: Subscription<VehicleStatus>,
    pub position_topic: String,
    pub status_topic: String,
}

/// The gateway's link to its PX4 over DDS.
pub struct Px4Link {
    uav: usize,
    target_system: u8,
    origin: [f64; 3],
    offboard_mode: Publisher<OffboardControlMode>,
    setpoint_pub: Publisher<TrajectorySetpoint>,
    command_pub: Publisher<VehicleCommand>,
    setpoint: Option<TrajectorySetpoint>,
    streaming_since: Option<Instant>,
    last_command: Option<Instant>,
    status: Option<VehicleStatus>,
    position: Option<(Report, Instant)>,
    started: Instant,
    holding: bool,
    sent: u64,
}

impl Px4Link {
    /// The link of UAV `uav` (PX4 system id uav + 1) to the PX4 under `namespace`, whose local
    /// origin is `origin` in the map frame; also its subscriptions.
    pub fn new(
        node: &mut Node,
        uav: usize,
        namespace: &str,
        origin: [f64; 3],
    ) -> Result<(Px4Link, Px4Subscriptions)> {
        let target_system =
            u8::try_from(uav + 1).map_err(|_| anyhow!("UAV {uav}: PX4 system ids stop at 255"))?;
        let pos = topics::topic::<VehicleLocalPosition>(namespace)?;
        let st = topics::topic::<VehicleStatus>(namespace)?;
        let subs = Px4Subscriptions {
            position: dds::subscription_at(node, &pos, &topics::from_px4())?,
            status: dds::subscription_at(node, &st, &topics::from_px4())?,
            position_topic: pos.ros(),
            status_topic: st.ros(),
        };
        let to = topics::to_px4();
        let link = Px4Link {
            uav,
            target_system,
            origin,
            offboard_mode: dds::publisher_at(
                node,
                &topics::topic::<OffboardControlMode>(namespace)?,
                &to,
            )?,
            setpoint_pub: dds::publisher_at(
                node,
                &topics::topic::<TrajectorySetpoint>(namespace)?,
                &to,
            )?,
            command_pub: dds::publisher_at(
                node,
                &topics::topic::<VehicleCommand>(namespace)?,
                &to,
            )?,
            setpoint: None,
            streaming_since: None,
            last_command: None,
            status: None,
            position: None,
            started: Instant::now(),
            holding: false,
            sent: 0,
        };
        tracing::info!(
            uav,
            namespace,
            target_system,
            "PX4 link over uXRCE-DDS (px4_msgs v1.16)"
        );
        Ok((link, subs))
    }

    /// The setpoint of a step: map-frame point `enu`, ENU yaw, feed-forward velocity, stamped
    /// with the step's sim time in µs; sent at once (unless the link holds).
    pub async fn set_setpoint(
        &mut self,
        enu: [f64; 3],
        yaw_enu: f64,
        velocity_enu: Option<[f64; 3]>,
        stamp_us: u64,
    ) -> Result<()> {
        let p = enu_to_ned(enu, self.origin);
        let v = velocity_enu.map_or([f32::NAN; 3], |v| enu_to_ned(v, [0.0; 3]));
        self.setpoint = Some(TrajectorySetpoint {
            timestamp: stamp_us,
            position: p,
            velocity: v,
            acceleration: [f32::NAN; 3],
            jerk: [f32::NAN; 3],
            yaw: yaw_enu_to_ned(yaw_enu) as f32,
            yawspeed: f32::NAN,
        });
        if !self.holding {
            self.publish_setpoint().await?;
        }
        Ok(())
    }

    async fn publish_setpoint(&mut self) -> Result<()> {
        let sp = if self.holding {
            // Hold: the last known position, at the last setpoint's stamp and altitude.
            let (r, _) = self.position.expect("holding only after a position");
            let mut sp = self.setpoint.clone().unwrap_or_default();
            let n = enu_to_ned(r.enu, self.origin);
            sp.position = [n[0], n[1], sp.position[2]];
            sp.velocity = [f32::NAN; 3];
            sp
        } else {
            match &self.setpoint {
                Some(s) => s.clone(),
                None => return Ok(()),
            }
        };
        self.setpoint_pub
            .async_publish(sp)
            .await
            .map_err(|e| anyhow!("publishing the TrajectorySetpoint: {e:?}"))?;
        self.sent += 1;
        Ok(())
    }

    /// A `VehicleLocalPosition` of this UAV's PX4 arrived.
    pub fn on_position(&mut self, m: &VehicleLocalPosition) {
        let r = report_of(m, self.origin);
        if r.enu[..2].iter().all(|x| x.is_finite()) {
            self.position = Some((r, Instant::now()));
        }
    }

    /// A `VehicleStatus` arrived.
    pub fn on_status(&mut self, m: VehicleStatus) {
        self.status = Some(m);
    }

    /// Whether PX4 says it is in OFFBOARD and armed.
    pub fn following(&self) -> bool {
        self.status.as_ref().is_some_and(|s| {
            s.nav_state == VehicleStatus::NAVIGATION_STATE_OFFBOARD
                && s.arming_state == VehicleStatus::ARMING_STATE_ARMED
        })
    }

    /// The vehicle's last known position (map frame).
    pub fn position(&self) -> Option<[f64; 3]> {
        self.position.map(|(r, _)| r.enu)
    }

    /// Whether the link holds (no position for 1 s).
    pub fn holding(&self) -> bool {
        self.holding
    }

    /// Setpoints sent so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Every stream period: the offboard heartbeat, the setpoint again, the handshake, and
    /// the position watch.
    pub async fn tick(&mut self, stamp_us: u64) -> Result<()> {
        let now = Instant::now();
        let heard = self.position.map_or(self.started, |(_, at)| at);
        let stale = now.duration_since(heard) > POSITION_LOSS;
        if stale && !self.holding && self.position.is_some() {
            self.holding = true;
            tracing::warn!(
                uav = self.uav,
                "no VehicleLocalPosition from PX4 for {:.1} s: holding at its last known position",
                POSITION_LOSS.as_secs_f64()
            );
        } else if !stale && self.holding {
            self.holding = false;
            tracing::info!(
                uav = self.uav,
                "PX4's position is back: following the policy again"
            );
        }
        if self.setpoint.is_none() {
            return Ok(());
        }
        self.offboard_mode
            .async_publish(OffboardControlMode {
                timestamp: stamp_us,
                position: true,
                ..Default::default()
            })
            .await
            .map_err(|e| anyhow!("publishing the OffboardControlMode: {e:?}"))?;
        self.publish_setpoint().await?;
        let since = *self.streaming_since.get_or_insert(now);
        // PX4 refuses OFFBOARD until the stream has run for a second.
        if now.duration_since(since) < Duration::from_millis(1200)
            || self
                .last_command
                .is_some_and(|t| now.duration_since(t) < Duration::from_secs(1))
        {
            return Ok(());
        }
        let (nav, arming) = self
            .status
            .as_ref()
            .map_or((0, 0), |s| (s.nav_state, s.arming_state));
        let command = if nav != VehicleStatus::NAVIGATION_STATE_OFFBOARD {
            Some((
                VehicleCommand::VEHICLE_CMD_DO_SET_MODE,
                1.0,
                PX4_MAIN_MODE_OFFBOARD,
            ))
        } else if arming != VehicleStatus::ARMING_STATE_ARMED {
            Some((VehicleCommand::VEHICLE_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0))
        } else {
            None
        };
        if let Some((command, param1, param2)) = command {
            tracing::info!(uav = self.uav, command, "PX4 command");
            self.command_pub
                .async_publish(VehicleCommand {
                    timestamp: stamp_us,
                    param1,
                    param2,
                    command: u32::from(command),
                    target_system: self.target_system,
                    target_component: 1,
                    source_system: self.target_system,
                    source_component: u16::from(COMPANION_COMPONENT),
                    from_external: true,
                    ..Default::default()
                })
                .await
                .map_err(|e| anyhow!("publishing the VehicleCommand: {e:?}"))?;
            self.last_command = Some(now);
        }
        Ok(())
    }
}

/// One stand-in PX4: its offboard rules, its flight, its topics.
struct Standin {
    rules: Offboard,
    flight: Flight,
    position: Publisher<VehicleLocalPosition>,
    status: Publisher<VehicleStatus>,
    origin: [f64; 3],
    refused: u64,
}

enum StandinIn {
    Mode(OffboardControlMode),
    Setpoint(TrajectorySetpoint),
    Command(VehicleCommand),
    ReadError(String, String),
}

/// Runs a stand-in PX4 for every UAV of `model` on `node` (UAV N under `namespace_of(N)`)
/// until SIGINT/SIGTERM: PX4's offboard rules, the dynamics `cfg`, lock step (`lockstep`:
/// one step of dt per setpoint stamped with the step's sim time) or real time.
pub async fn run_standins(
    model: Arc<Model>,
    node: &mut Node,
    cfg: &DynamicsCfg,
    lockstep: bool,
    namespaces: &[String],
) -> Result<()> {
    let sc = &model.scenario;
    let (h, dt) = (sc.uav.altitude_m, sc.dt());
    let mut standins = Vec::new();
    let mut subs = Vec::new();
    for u in 0..model.n_uavs() {
        let ns = namespace_of(u, namespaces);
        let s = model.starts[u];
        let origin = [s.x, s.y, 0.0];
        let mode = topics::topic::<OffboardControlMode>(&ns)?;
        let sp = topics::topic::<TrajectorySetpoint>(&ns)?;
        let cmd = topics::topic::<VehicleCommand>(&ns)?;
        let names = [mode.ros(), sp.ros(), cmd.ros()];
        let q = topics::to_px4();
        subs.push((
            names,
            dds::subscription_at::<OffboardControlMode>(node, &mode, &q)?,
            dds::subscription_at::<TrajectorySetpoint>(node, &sp, &q)?,
            dds::subscription_at::<VehicleCommand>(node, &cmd, &q)?,
        ));
        standins.push(Standin {
            rules: Offboard::default(),
            flight: Flight::new(cfg, u as u64, [s.x, s.y], h, dt, lockstep),
            position: dds::publisher_at(
                node,
                &topics::topic::<VehicleLocalPosition>(&ns)?,
                &topics::px4_writer(),
            )?,
            status: dds::publisher_at(
                node,
                &topics::topic::<VehicleStatus>(&ns)?,
                &topics::px4_writer(),
            )?,
            origin,
            refused: 0,
        });
    }
    type In<'a> = Pin<Box<dyn Stream<Item = (usize, StandinIn)> + 'a>>;
    let mut streams: Vec<In<'_>> = Vec::new();
    for (u, (names, mode, sp, cmd)) in subs.iter().enumerate() {
        let [n0, n1, n2] = names.clone();
        streams.push(Box::pin(mode.async_stream().map(move |r| {
            (
                u,
                r.map_or_else(
                    |e| StandinIn::ReadError(n0.clone(), format!("{e:?}")),
                    |(m, _)| StandinIn::Mode(m),
                ),
            )
        })));
        streams.push(Box::pin(sp.async_stream().map(move |r| {
            (
                u,
                r.map_or_else(
                    |e| StandinIn::ReadError(n1.clone(), format!("{e:?}")),
                    |(m, _)| StandinIn::Setpoint(m),
                ),
            )
        })));
        streams.push(Box::pin(cmd.async_stream().map(move |r| {
            (
                u,
                r.map_or_else(
                    |e| StandinIn::ReadError(n2.clone(), format!("{e:?}")),
                    |(m, _)| StandinIn::Command(m),
                ),
            )
        })));
    }
    let mut incoming = futures::stream::select_all(streams);
    let shutdown = dds::shutdown_signal();
    tokio::pin!(shutdown);
    let mut fly = tokio::time::interval(Duration::from_millis(10));
    let mut report = tokio::time::interval(Duration::from_millis(50));
    let mut status = tokio::time::interval(Duration::from_millis(200));
    tracing::info!(
        vehicles = standins.len(),
        lockstep,
        dynamics = ?cfg.kind,
        "stand-in PX4s over uXRCE-DDS topics"
    );
    loop {
        tokio::select! {
            m = incoming.next() => {
                let Some((u, m)) = m else { break };
                let now = Instant::now();
                let v = &mut standins[u];
                match m {
                    StandinIn::Mode(m) => {
                        if m.position {
                            v.rules.streamed(now);
                        }
                    }
                    StandinIn::Setpoint(sp) => {
                        if !sp.position[..2].iter().all(|x| x.is_finite()) {
                            v.refused += 1;
                            tracing::warn!(uav = u, "refused a TrajectorySetpoint without a finite position");
                            continue;
                        }
                        if v.rules.following() {
                            let enu = ned_to_enu(sp.position, v.origin);
                            let vel = sp.velocity[..2]
                                .iter()
                                .all(|x| x.is_finite())
                                .then(|| ned_to_enu(sp.velocity, [0.0; 3]))
                                .map(|v| [v[0], v[1]]);
                            if v.flight.setpoint(sp.timestamp, [enu[0], enu[1]], vel) {
                                publish_position(v).await?;
                            }
                        }
                    }
                    StandinIn::Command(c) => {
                        if c.target_system != 0 && usize::from(c.target_system) != u + 1 {
                            continue;
                        }
                        if c.command == u32::from(VehicleCommand::VEHICLE_CMD_DO_SET_MODE) {
                            let offboard = c.param2 == PX4_MAIN_MODE_OFFBOARD;
                            let ok = v.rules.set_mode(offboard, now);
                            tracing::info!(uav = u, offboard, accepted = ok, "mode command");
                        } else if c.command == u32::from(VehicleCommand::VEHICLE_CMD_COMPONENT_ARM_DISARM) {
                            v.rules.arm(c.param1 == 1.0);
                            tracing::info!(uav = u, armed = c.param1 == 1.0, "arming command");
                        }
                    }
                    StandinIn::ReadError(topic, e) => {
                        v.refused += 1;
                        tracing::warn!(uav = u, %topic, error = %e, "a sample did not decode");
                    }
                }
            }
            _ = fly.tick() => {
                let now = Instant::now();
                for (u, v) in standins.iter_mut().enumerate() {
                    if v.rules.tick(now) {
                        tracing::warn!(uav = u, "offboard lost (no OffboardControlMode for 1 s): holding position");
                    }
                    let following = v.rules.following();
                    v.flight.advance(now, following);
                }
            }
            _ = report.tick() => {
                for v in standins.iter_mut() {
                    publish_position(v).await?;
                }
            }
            _ = status.tick() => {
                for (u, v) in standins.iter().enumerate() {
                    let st = VehicleStatus {
                        timestamp: v.flight.time_us(),
                        arming_state: if v.rules.armed() {
                            VehicleStatus::ARMING_STATE_ARMED
                        } else {
                            VehicleStatus::ARMING_STATE_DISARMED
                        },
                        nav_state: if v.rules.offboard() {
                            VehicleStatus::NAVIGATION_STATE_OFFBOARD
                        } else {
                            VehicleStatus::NAVIGATION_STATE_AUTO_LOITER
                        },
                        system_id: (u + 1) as u8,
                        component_id: 1,
                        // VEHICLE_TYPE_ROTARY_WING.
                        vehicle_type: 1,
                        pre_flight_checks_pass: true,
                        ..Default::default()
                    };
                    v.status
                        .async_publish(st)
                        .await
                        .map_err(|e| anyhow!("publishing VehicleStatus: {e:?}"))?;
                }
            }
            _ = &mut shutdown => break,
        }
    }
    let refused: u64 = standins.iter().map(|v| v.refused).sum();
    tracing::info!(refused, "stand-in PX4s stopped");
    Ok(())
}

/// Publishes the stand-in's position as PX4 does (valid estimates, NED).
async fn publish_position(v: &mut Standin) -> Result<()> {
    let r = v.flight.report();
    let p = enu_to_ned(r.enu, v.origin);
    let vel = enu_to_ned(r.velocity_enu, [0.0; 3]);
    v.position
        .async_publish(VehicleLocalPosition {
            timestamp: r.time_us,
            timestamp_sample: r.time_us,
            xy_valid: true,
            z_valid: true,
            v_xy_valid: true,
            v_z_valid: true,
            x: p[0],
            y: p[1],
            z: p[2],
            vx: vel[0],
            vy: vel[1],
            vz: vel[2],
            heading_good_for_control: true,
            ..Default::default()
        })
        .await
        .map_err(|e| anyhow!("publishing VehicleLocalPosition: {e:?}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_local_position_is_the_map_point_of_the_ned_offset() {
        let m = VehicleLocalPosition {
            timestamp: 1_500_000,
            xy_valid: true,
            v_xy_valid: true,
            // 20 m north, 10 m east, 150 m up.
            x: 20.0,
            y: 10.0,
            z: -150.0,
            vx: 3.0,
            vy: -4.0,
            ..Default::default()
        };
        let r = report_of(&m, [100.0, 200.0, 0.0]);
        assert_eq!(r.time_us, 1_500_000);
        assert_eq!(r.enu, [110.0, 220.0, 150.0]);
        assert_eq!(r.velocity_enu[..2], [-4.0, 3.0]);
        let bad = report_of(
            &VehicleLocalPosition {
                xy_valid: false,
                ..m
            },
            [0.0; 3],
        );
        assert!(bad.enu[0].is_nan(), "an invalid estimate is not a position");
    }

    #[test]
    fn uav_n_flies_px4_instance_n() {
        assert_eq!(namespace_of(0, &[]), "");
        assert_eq!(namespace_of(3, &[]), "px4_3");
        assert_eq!(namespace_of(1, &["a".into(), "b".into()]), "b");
    }
}
