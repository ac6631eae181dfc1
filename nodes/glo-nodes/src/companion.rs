//! The gateway's MAVLink side, as a companion computer: HEARTBEAT at 1 Hz as
//! MAV_TYPE_ONBOARD_CONTROLLER, the latest setpoint streamed as SET_POSITION_TARGET_LOCAL_NED at
//! a fixed rate (and at once when it changes), the mode handshake of the autopilot, and the
//! autopilot's LOCAL_POSITION_NED read back. It runs on its own thread; the gateway's async loop
//! talks to it through `Companion`. Once the autopilot has reported a position, a silence of
//! `POSITION_LOSS` (1 s) makes the link hold: it streams the last known position instead of the
//! policy's setpoints, and logs it, until positions come again.
//!
//! Handshakes (each command retried at most `MAX_TRIES` times, 1 s apart, until COMMAND_ACK
//! says ACCEPTED; a refusal or silence is logged and, after the last try, fails the link):
//! - PX4: stream setpoints for more than 1 s first (PX4 refuses OFFBOARD otherwise), then
//!   MAV_CMD_DO_SET_MODE (176) to OFFBOARD (custom main mode 6), then MAV_CMD_COMPONENT_ARM_DISARM
//!   (400). PX4 then flies the streamed position setpoints.
//! - ArduPilot Copter: DO_SET_MODE to GUIDED (4), arm, MAV_CMD_NAV_TAKEOFF (22) to altitude H.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Result;
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, COMMAND_LONG_DATA,
    HEARTBEAT_DATA,
};

use crate::mavlink_link::{
    ned_to_enu, position_target, Autopilot, Endpoint, LinkCounters, ARDUCOPTER_MODE_GUIDED,
    COMPANION_COMPONENT, PX4_MAIN_MODE_OFFBOARD,
};

/// The link holds when the autopilot's LOCAL_POSITION_NED is this old.
pub const POSITION_LOSS: Duration = Duration::from_secs(1);

/// How often a command is sent before the link gives up.
pub const MAX_TRIES: u32 = 5;
/// The link counts as lost when the autopilot's HEARTBEAT (1 Hz) stops for this long; the
/// peer is unlocked and the handshake starts again.
pub const LINK_LOSS: Duration = Duration::from_secs(3);

/// The companion link's settings.
#[derive(Debug, Clone)]
pub struct CompanionConfig {
    /// MAVLink URL: udpin:HOST:PORT, udpout:HOST:PORT, tcpout:HOST:PORT.
    pub url: String,
    pub autopilot: Autopilot,
    /// The vehicle's system id (the companion uses it too, component 191).
    pub system_id: u8,
    /// Setpoint stream rate, Hz (>= 2).
    pub rate_hz: f64,
    /// The autopilot's local origin in the map frame (ENU).
    pub origin: [f64; 3],
    /// MAVLink 2 signing secret.
    pub key: Option<[u8; 32]>,
    /// ArduPilot: take-off altitude, m.
    pub takeoff_alt_m: f64,
}

/// Where the handshake stands.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// Waiting for the vehicle's HEARTBEAT and streaming setpoints.
    Streaming,
    /// A command was sent and its COMMAND_ACK is awaited.
    Commanding(&'static str),
    /// The autopilot follows the setpoints.
    Ready,
    /// The handshake failed (logged).
    Failed(String),
}

#[derive(Debug, Clone, Copy)]
struct Setpoint {
    enu: [f64; 3],
    yaw: f64,
    velocity: Option<[f64; 3]>,
    time_boot_ms: u32,
}

#[derive(Debug)]
struct Shared {
    setpoint: Option<Setpoint>,
    /// New setpoints not sent yet: each goes out once at once, besides the periodic stream.
    fresh: std::collections::VecDeque<Setpoint>,
    phase: Phase,
    position: Option<[f64; 3]>,
    sent_setpoints: u64,
    counters: LinkCounters,
}

/// A running companion link.
pub struct Companion {
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Companion {
    /// Opens the link (errors at once for a bad URL or port) and starts its thread.
    pub fn start(cfg: CompanionConfig) -> Result<Companion> {
        if !(cfg.rate_hz.is_finite() && cfg.rate_hz >= 2.0) {
            anyhow::bail!(
                "--mavlink-rate-hz {} is below 2 Hz: PX4 leaves OFFBOARD below 2 Hz",
                cfg.rate_hz
            );
        }
        let ep = Endpoint::open(
            &format!("mavlink {}", cfg.url),
            &cfg.url,
            cfg.system_id,
            COMPANION_COMPONENT,
            cfg.key,
            cfg.system_id,
        )?;
        let shared = Arc::new(Mutex::new(Shared {
            setpoint: None,
            fresh: std::collections::VecDeque::new(),
            phase: Phase::Streaming,
            position: None,
            sent_setpoints: 0,
            counters: LinkCounters::default(),
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let (s, st) = (Arc::clone(&shared), Arc::clone(&stop));
        let handle = std::thread::Builder::new()
            .name("mavlink-companion".into())
            .spawn(move || worker(cfg, ep, s, st))?;
        Ok(Companion {
            shared,
            stop,
            handle: Some(handle),
        })
    }

    /// Streams this map-frame setpoint from now on (sent at once).
    pub fn set_setpoint(
        &self,
        enu: [f64; 3],
        yaw: f64,
        velocity: Option<[f64; 3]>,
        time_boot_ms: u32,
    ) {
        let mut s = self.shared.lock().expect("companion state");
        let sp = Setpoint {
            enu,
            yaw,
            velocity,
            time_boot_ms,
        };
        s.setpoint = Some(sp);
        s.fresh.push_back(sp);
    }

    /// The handshake's phase.
    pub fn phase(&self) -> Phase {
        self.shared.lock().expect("companion state").phase.clone()
    }

    /// The autopilot's last LOCAL_POSITION_NED, in the map frame.
    pub fn position(&self) -> Option<[f64; 3]> {
        self.shared.lock().expect("companion state").position
    }

    /// Stops the thread; returns the link's counters and how many setpoints went out.
    pub fn stop(mut self) -> (LinkCounters, u64) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        let s = self.shared.lock().expect("companion state");
        (s.counters, s.sent_setpoints)
    }
}

impl Drop for Companion {
    /// Stops the link's thread (it polls every 2 ms) so that it logs its totals, also when a
    /// mission ends in an error.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn command(target: u8, cmd: MavCmd, p: [f32; 7]) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: p[0],
        param2: p[1],
        param3: p[2],
        param4: p[3],
        param5: p[4],
        param6: p[5],
        param7: p[6],
        command: cmd,
        target_system: target,
        target_component: 1,
        confirmation: 0,
    })
}

fn worker(
    cfg: CompanionConfig,
    mut ep: Endpoint,
    shared: Arc<Mutex<Shared>>,
    stop: Arc<AtomicBool>,
) {
    let period = Duration::from_secs_f64(1.0 / cfg.rate_hz);
    let heartbeat = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    // Set the mode, arm, and (ArduPilot) take off.
    let (mode_name, mode) = match cfg.autopilot {
        Autopilot::Px4 => ("DO_SET_MODE OFFBOARD", PX4_MAIN_MODE_OFFBOARD),
        Autopilot::ArduPilot => ("DO_SET_MODE GUIDED", ARDUCOPTER_MODE_GUIDED),
    };
    let mut plan: Vec<(&'static str, MavMessage)> = vec![
        (
            mode_name,
            command(
                cfg.system_id,
                MavCmd::MAV_CMD_DO_SET_MODE,
                [1.0, mode, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        ),
        (
            "ARM",
            command(
                cfg.system_id,
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
        ),
    ];
    if cfg.autopilot == Autopilot::ArduPilot {
        plan.push((
            "NAV_TAKEOFF",
            command(
                cfg.system_id,
                MavCmd::MAV_CMD_NAV_TAKEOFF,
                [0.0, 0.0, 0.0, f32::NAN, 0.0, 0.0, cfg.takeoff_alt_m as f32],
            ),
        ));
    }
    // Only the vehicle's system may become the udpin peer.
    ep.expect_system = Some(cfg.system_id);
    let mut last_vehicle_hb: Option<Instant> = None;
    let mut next_hb = Instant::now();
    let mut next_sp = Instant::now();
    let mut streaming_since: Option<Instant> = None;
    let mut vehicle_seen = false;
    let mut step = 0usize;
    let mut tries = 0u32;
    let mut sent_at: Option<Instant> = None;
    let mut done = false;
    let mut position_at: Option<Instant> = None;
    let mut holding = false;
    let set_phase = |p: Phase| shared.lock().expect("companion state").phase = p;
    while !stop.load(Ordering::Relaxed) {
        match ep.poll() {
            Ok(msgs) => {
                for (h, m) in msgs {
                    match m {
                        MavMessage::HEARTBEAT(hb) if h.system_id == u32::from(cfg.system_id) => {
                            if !vehicle_seen {
                                tracing::info!(
                                    system_id = cfg.system_id,
                                    autopilot = ?hb.autopilot,
                                    custom_mode = hb.custom_mode,
                                    "autopilot heartbeat"
                                );
                            }
                            vehicle_seen = true;
                            last_vehicle_hb = Some(Instant::now());
                        }
                        MavMessage::COMMAND_ACK(ack) if step < plan.len() && sent_at.is_some() => {
                            let (name, MavMessage::COMMAND_LONG(c)) = &plan[step] else {
                                continue;
                            };
                            if ack.command != c.command {
                                continue;
                            }
                            if ack.result == MavResult::MAV_RESULT_ACCEPTED {
                                tracing::info!(command = name, "autopilot accepted");
                                step += 1;
                                tries = 0;
                                sent_at = None;
                            } else {
                                tracing::warn!(command = name, result = ?ack.result, try_ = tries, "autopilot refused; retrying");
                                // Retry after the usual second.
                            }
                        }
                        MavMessage::LOCAL_POSITION_NED(p) => {
                            let enu = ned_to_enu([p.x, p.y, p.z], cfg.origin);
                            if enu.iter().all(|x| x.is_finite()) {
                                shared.lock().expect("companion state").position = Some(enu);
                                position_at = Some(Instant::now());
                            }
                        }
                        _ => {}
                    }
                }
            }
            Err(e) => {
                tracing::error!(error = %e, "MAVLink link failed");
                set_phase(Phase::Failed(format!("{e:#}")));
                std::thread::sleep(Duration::from_millis(100));
            }
        }
        let now = Instant::now();
        if last_vehicle_hb.is_some_and(|t| now.duration_since(t) > LINK_LOSS) {
            tracing::warn!(
                system_id = cfg.system_id,
                "MAVLink link lost: no autopilot HEARTBEAT for {:.0} s; unlocking the peer and \
                 redoing the handshake",
                LINK_LOSS.as_secs_f64()
            );
            ep.unlock();
            (vehicle_seen, last_vehicle_hb, streaming_since) = (false, None, None);
            (step, tries, sent_at, done) = (0, 0, None, false);
            set_phase(Phase::Streaming);
        }
        if now >= next_hb {
            if let Err(e) = ep.send(&heartbeat) {
                tracing::debug!(error = %e, "heartbeat not sent");
            }
            next_hb = now + Duration::from_secs(1);
        }
        let stale = position_at.is_some_and(|t| now.duration_since(t) > POSITION_LOSS);
        if stale != holding {
            holding = stale;
            if holding {
                tracing::warn!(
                    system_id = cfg.system_id,
                    "no LOCAL_POSITION_NED for {:.1} s: holding at the last known position",
                    POSITION_LOSS.as_secs_f64()
                );
            } else {
                tracing::info!(
                    system_id = cfg.system_id,
                    "the autopilot's position is back: following the policy again"
                );
            }
        }
        let (fresh, periodic) = {
            let mut s = shared.lock().expect("companion state");
            let mut fresh: Vec<Setpoint> = s.fresh.drain(..).collect();
            let mut periodic = (now >= next_sp).then_some(s.setpoint).flatten();
            if holding {
                // The last known position, at the latest setpoint's stamp and altitude.
                let hold = |sp: Setpoint| Setpoint {
                    enu: s.position.map_or(sp.enu, |p| [p[0], p[1], sp.enu[2]]),
                    velocity: None,
                    ..sp
                };
                fresh.clear();
                periodic = periodic.map(hold);
            }
            (fresh, periodic)
        };
        if periodic.is_some() {
            // Drift-free: the stream keeps its rate however long a loop takes.
            next_sp = if next_sp + period < now {
                now + period
            } else {
                next_sp + period
            };
        }
        // Every new setpoint once at once (a fast mission's steps are none of them skipped),
        // and the latest one periodically.
        for sp in fresh.iter().chain(periodic.iter()) {
            let msg = position_target(
                sp.enu,
                sp.yaw,
                sp.velocity,
                cfg.origin,
                sp.time_boot_ms,
                (cfg.system_id, 1),
            );
            if ep.send(&msg).is_ok() {
                shared.lock().expect("companion state").sent_setpoints += 1;
                streaming_since.get_or_insert(now);
            }
        }
        if done {
            continue;
        }
        if step >= plan.len() {
            done = true;
            tracing::info!(autopilot = ?cfg.autopilot, "handshake done: the autopilot follows the setpoints");
            set_phase(Phase::Ready);
            continue;
        }
        let streamed =
            streaming_since.is_some_and(|s| now.duration_since(s) > Duration::from_millis(1200));
        if vehicle_seen
            && streamed
            && sent_at.is_none_or(|t| now.duration_since(t) >= Duration::from_secs(1))
        {
            let (name, msg) = &plan[step];
            if tries >= MAX_TRIES {
                let why = format!("no accepted COMMAND_ACK to {name} after {MAX_TRIES} tries");
                tracing::error!(reason = %why, "MAVLink handshake failed");
                set_phase(Phase::Failed(why));
                done = true;
                continue;
            }
            tries += 1;
            if ep.send(msg).is_ok() {
                set_phase(Phase::Commanding(name));
            }
            sent_at = Some(now);
        }
    }
    ep.log_totals();
    shared.lock().expect("companion state").counters = ep.scanner.counters;
}
