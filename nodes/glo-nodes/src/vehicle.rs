//! The sim node as a MAVLink vehicle (`sim_node --mavlink-vehicle URL`): one stand-in autopilot
//! per UAV that behaves as PX4 does where it matters, so the MAVLink path runs end to end
//! without a flight stack:
//! - HEARTBEAT at 1 Hz (MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, custom_mode = OFFBOARD's 6 << 16
//!   while in offboard, base_mode with SAFETY_ARMED once armed);
//! - COMMAND_ACK to DO_SET_MODE (176) and COMPONENT_ARM_DISARM (400); OFFBOARD is refused
//!   (TEMPORARILY_REJECTED) until setpoints have streamed above 2 Hz for more than 1 s;
//! - SET_POSITION_TARGET_LOCAL_NED must be MAV_FRAME_LOCAL_NED with the position bits of the
//!   type_mask set, else it is refused; in offboard and armed it goes to the sim, which flies it
//!   with the model's kinematics;
//! - offboard-loss failsafe (COM_OF_LOSS_T = 1 s): without setpoints for 1 s it leaves offboard
//!   and holds position;
//! - LOCAL_POSITION_NED of the UAV after every step.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Result;
use mavlink::dialects::common::{
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, MavState, MavType,
    COMMAND_ACK_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
};
use tokio::sync::mpsc::UnboundedSender;

use crate::mavlink_link::{
    enu_to_ned, ned_to_enu, Endpoint, LinkCounters, PX4_MAIN_MODE_OFFBOARD,
    PX4_OFFBOARD_CUSTOM_MODE,
};

/// PX4's offboard-loss timeout COM_OF_LOSS_T.
pub const OFFBOARD_LOSS: Duration = Duration::from_secs(1);

/// A setpoint the vehicle accepted: the sender's time_boot_ms and the map-frame point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accepted {
    pub uav: usize,
    pub time_boot_ms: u32,
    pub enu: [f64; 3],
    pub yaw_ned: f32,
}

#[derive(Debug, Default)]
struct State {
    offboard: bool,
    armed: bool,
    holding: bool,
    report: Option<([f64; 3], u32)>,
    counters: LinkCounters,
    refused_setpoints: u64,
}

/// One stand-in vehicle.
pub struct Vehicle {
    state: Arc<Mutex<State>>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
}

impl Vehicle {
    /// Opens the vehicle's link for UAV `uav` (system id uav + 1) and starts it; accepted
    /// setpoints go to `out`.
    pub fn start(
        uav: usize,
        url: &str,
        origin: [f64; 3],
        key: Option<[u8; 32]>,
        out: UnboundedSender<Accepted>,
    ) -> Result<Vehicle> {
        let system_id = u8::try_from(uav + 1)
            .map_err(|_| anyhow::anyhow!("UAV {uav}: MAVLink system ids stop at 255"))?;
        let ep = Endpoint::open(&format!("vehicle {uav} {url}"), url, system_id, 1, key, 0)?;
        let state = Arc::new(Mutex::new(State::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let (s, st) = (Arc::clone(&state), Arc::clone(&stop));
        let handle = std::thread::Builder::new()
            .name(format!("mavlink-vehicle-{uav}"))
            .spawn(move || worker(uav, ep, origin, s, st, out))?;
        Ok(Vehicle {
            state,
            stop,
            handle: Some(handle),
        })
    }

    /// Reports the UAV's position (map frame) at sim time `time_boot_ms`.
    pub fn report(&self, enu: [f64; 3], time_boot_ms: u32) {
        self.state.lock().expect("vehicle state").report = Some((enu, time_boot_ms));
    }

    /// Whether the vehicle is in offboard, armed, and not in failsafe.
    pub fn following(&self) -> bool {
        let s = self.state.lock().expect("vehicle state");
        s.offboard && s.armed && !s.holding
    }

    /// Stops the vehicle; returns its link counters and refused setpoints.
    pub fn stop(mut self) -> (LinkCounters, u64) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        let s = self.state.lock().expect("vehicle state");
        (s.counters, s.refused_setpoints)
    }
}

impl Drop for Vehicle {
    /// Stops the link's thread (it polls every 2 ms) so that it logs its totals, also when a
    /// mission ends in an error.
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

fn worker(
    uav: usize,
    mut ep: Endpoint,
    origin: [f64; 3],
    state: Arc<Mutex<State>>,
    stop: Arc<AtomicBool>,
    out: UnboundedSender<Accepted>,
) {
    let me = ep.system_id;
    let mut next_hb = Instant::now();
    let mut arrivals: VecDeque<Instant> = VecDeque::new();
    let mut last_sp: Option<Instant> = None;
    let mut last_report: Option<u32> = None;
    let ack = |cmd: MavCmd, result: MavResult| {
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: cmd,
            result,
        })
    };
    while !stop.load(Ordering::Relaxed) {
        let msgs = match ep.poll() {
            Ok(m) => m,
            Err(e) => {
                tracing::error!(uav, error = %e, "vehicle link failed");
                std::thread::sleep(Duration::from_millis(100));
                continue;
            }
        };
        let now = Instant::now();
        for (_, m) in msgs {
            match m {
                MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => {
                    if sp.target_system != me && sp.target_system != 0 {
                        continue;
                    }
                    let position_ignored = sp.type_mask.bits() & 0b111 != 0;
                    if sp.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED || position_ignored {
                        state.lock().expect("vehicle state").refused_setpoints += 1;
                        tracing::warn!(
                            uav,
                            frame = ?sp.coordinate_frame,
                            type_mask = sp.type_mask.bits(),
                            "refused a setpoint: frame must be MAV_FRAME_LOCAL_NED with position"
                        );
                        continue;
                    }
                    arrivals.push_back(now);
                    last_sp = Some(now);
                    let s = state.lock().expect("vehicle state");
                    if s.offboard && s.armed && !s.holding {
                        let _ = out.send(Accepted {
                            uav,
                            time_boot_ms: sp.time_boot_ms,
                            enu: ned_to_enu([sp.x, sp.y, sp.z], origin),
                            yaw_ned: sp.yaw,
                        });
                    }
                }
                MavMessage::COMMAND_LONG(c) if c.target_system == me || c.target_system == 0 => {
                    let reply = match c.command {
                        MavCmd::MAV_CMD_DO_SET_MODE => {
                            let offboard = c.param2 == PX4_MAIN_MODE_OFFBOARD;
                            let since = now - Duration::from_secs(1);
                            while arrivals
                                .front()
                                .is_some_and(|&t| t < since - Duration::from_secs(1))
                            {
                                arrivals.pop_front();
                            }
                            let recent = arrivals.iter().filter(|&&t| t >= since).count();
                            let streamed_long = arrivals.front().is_some_and(|&t| t <= since);
                            let mut s = state.lock().expect("vehicle state");
                            if offboard && !(recent > 2 && streamed_long) {
                                tracing::info!(uav, recent, "OFFBOARD refused: setpoints must stream above 2 Hz for 1 s first");
                                MavResult::MAV_RESULT_TEMPORARILY_REJECTED
                            } else {
                                s.offboard = offboard;
                                s.holding = false;
                                tracing::info!(uav, offboard, "mode set");
                                MavResult::MAV_RESULT_ACCEPTED
                            }
                        }
                        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                            state.lock().expect("vehicle state").armed = c.param1 == 1.0;
                            tracing::info!(uav, armed = c.param1 == 1.0, "arming");
                            MavResult::MAV_RESULT_ACCEPTED
                        }
                        _ => MavResult::MAV_RESULT_UNSUPPORTED,
                    };
                    let _ = ep.send(&ack(c.command, reply));
                }
                _ => {}
            }
        }
        {
            let mut s = state.lock().expect("vehicle state");
            if s.offboard
                && !s.holding
                && last_sp.is_some_and(|t| now.duration_since(t) > OFFBOARD_LOSS)
            {
                s.holding = true;
                s.offboard = false;
                tracing::warn!(uav, "offboard lost (no setpoint for 1 s): holding position");
            }
        }
        if now >= next_hb {
            let s = state.lock().expect("vehicle state");
            let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
            if s.armed {
                base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: if s.offboard {
                    PX4_OFFBOARD_CUSTOM_MODE
                } else {
                    0
                },
                mavtype: MavType::MAV_TYPE_QUADROTOR,
                autopilot: MavAutopilot::MAV_AUTOPILOT_PX4,
                base_mode: base,
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            });
            drop(s);
            let _ = ep.send(&hb);
            next_hb = now + Duration::from_secs(1);
        }
        let report = state.lock().expect("vehicle state").report;
        if let Some((enu, ms)) = report {
            if last_report != Some(ms) {
                let n = enu_to_ned(enu, origin);
                let _ = ep.send(&MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: ms,
                    x: n[0],
                    y: n[1],
                    z: n[2],
                    vx: 0.0,
                    vy: 0.0,
                    vz: 0.0,
                }));
                last_report = Some(ms);
            }
        }
    }
    ep.log_totals();
    state.lock().expect("vehicle state").counters = ep.scanner.counters;
}
