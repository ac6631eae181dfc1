//! A stand-in PX4 over MAVLink: one autopilot per UAV that behaves as PX4 does where it matters,
//! so the MAVLink path runs end to end without a flight stack. It plays one of two roles:
//! - inside the sim node (`sim_node --mavlink-vehicle URL`, vehicle source `model`): accepted
//!   setpoints go to the sim, which flies the model's moves and hands back the positions;
//! - a vehicle of its own (`vehicle_node --mavlink URL`): it flies the setpoints with the
//!   dynamics of `crate::dynamics` on its clock (`crate::standin::Flight`) and reports where
//!   it is, also on a telemetry link to the sim (`sim_node --vehicle-source mavlink`).
//!
//! What it does:
//! - HEARTBEAT at 1 Hz (MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, custom_mode = OFFBOARD's 6 << 16
//!   while in offboard, base_mode with SAFETY_ARMED once armed);
//! - COMMAND_ACK to DO_SET_MODE (176) and COMPONENT_ARM_DISARM (400); OFFBOARD is refused
//!   (TEMPORARILY_REJECTED) until setpoints have streamed above 2 Hz for more than 1 s;
//! - SET_POSITION_TARGET_LOCAL_NED must be MAV_FRAME_LOCAL_NED with the position bits of the
//!   type_mask set, else it is refused; in offboard and armed it is followed;
//! - offboard-loss failsafe (COM_OF_LOSS_T = 1 s): without setpoints for 1 s it leaves offboard
//!   and holds position (`crate::standin::Offboard`);
//! - LOCAL_POSITION_NED (with the ground velocity) after every step and repeated at 20 Hz, on its
//!   link and on the telemetry link; HEARTBEAT on both.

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
use crate::standin::{Flight, Offboard, Report};

pub use crate::standin::OFFBOARD_LOSS;

/// What the stand-in does with the setpoints it follows.
pub enum Role {
    /// Inside the sim node: accepted setpoints go to the sim, which reports positions back.
    Embedded(UnboundedSender<Accepted>),
    /// A vehicle of its own: it flies them, and also reports on the telemetry link (URL).
    Flying {
        flight: Box<Flight>,
        telemetry: Option<String>,
    },
}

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
    rules: Offboard,
    report: Option<Report>,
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
    /// Opens the vehicle's link for UAV `uav` (system id uav + 1) and starts it in `role`.
    pub fn start(
        uav: usize,
        url: &str,
        origin: [f64; 3],
        key: Option<[u8; 32]>,
        role: Role,
    ) -> Result<Vehicle> {
        let system_id = u8::try_from(uav + 1)
            .map_err(|_| anyhow::anyhow!("UAV {uav}: MAVLink system ids stop at 255"))?;
        let ep = Endpoint::open(&format!("vehicle {uav} {url}"), url, system_id, 1, key, 0)?;
        let mut role = match role {
            Role::Embedded(out) => Worker::Embedded(out),
            Role::Flying { flight, telemetry } => Worker::Flying {
                flight,
                telemetry: telemetry
                    .map(|t| {
                        Endpoint::open(
                            &format!("vehicle {uav} telemetry {t}"),
                            &t,
                            system_id,
                            1,
                            key,
                            1,
                        )
                        .map(Box::new)
                    })
                    .transpose()?,
            },
        };
        let mut first = State::default();
        if let Worker::Flying { flight, .. } = &mut role {
            // A vehicle reports where it is from the start (stamped with its clock, 0).
            first.report = Some(flight.report());
        }
        let state = Arc::new(Mutex::new(first));
        let stop = Arc::new(AtomicBool::new(false));
        let (s, st) = (Arc::clone(&state), Arc::clone(&stop));
        let handle = std::thread::Builder::new()
            .name(format!("mavlink-vehicle-{uav}"))
            .spawn(move || worker(uav, ep, origin, s, st, role))?;
        Ok(Vehicle {
            state,
            stop,
            handle: Some(handle),
        })
    }

    /// Embedded: reports the UAV's position (map frame) at sim time `time_boot_ms`, hovering.
    pub fn report(&self, enu: [f64; 3], time_boot_ms: u32) {
        self.state.lock().expect("vehicle state").report = Some(Report {
            time_us: u64::from(time_boot_ms) * 1000,
            enu,
            velocity_enu: [0.0; 3],
        });
    }

    /// Whether the vehicle is in offboard, armed, and not in failsafe.
    pub fn following(&self) -> bool {
        self.state.lock().expect("vehicle state").rules.following()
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

enum Worker {
    Embedded(UnboundedSender<Accepted>),
    Flying {
        flight: Box<Flight>,
        telemetry: Option<Box<Endpoint>>,
    },
}

/// How often a flying vehicle reports in real time.
const REPORT_PERIOD: Duration = Duration::from_millis(50);

fn worker(
    uav: usize,
    mut ep: Endpoint,
    origin: [f64; 3],
    state: Arc<Mutex<State>>,
    stop: Arc<AtomicBool>,
    mut role: Worker,
) {
    let me = ep.system_id;
    let mut next_hb = Instant::now();
    let mut next_report = Instant::now();
    let mut last_report: Option<u64> = None;
    let ack = |cmd: MavCmd, result: MavResult| {
        MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command: cmd,
            result,
        })
    };
    while !stop.load(Ordering::Relaxed) {
        let mut msgs = match ep.poll() {
            Ok(m) => m,
            Err(e) => {
                tracing::error!(uav, error = %e, "vehicle link failed");
                std::thread::sleep(Duration::from_millis(100));
                continue;
            }
        };
        if let Worker::Flying {
            telemetry: Some(t), ..
        } = &mut role
        {
            // The telemetry link only listens for its peer (the sim); commands come on the
            // offboard link.
            if let Err(e) = t.poll() {
                tracing::warn!(uav, error = %e, "vehicle telemetry link failed");
            }
        }
        let now = Instant::now();
        for (_, m) in msgs.drain(..) {
            match m {
                MavMessage::SET_POSITION_TARGET_LOCAL_NED(sp) => {
                    if sp.target_system != me && sp.target_system != 0 {
                        continue;
                    }
                    let position_ignored = sp.type_mask.bits() & 0b111 != 0;
                    let mut s = state.lock().expect("vehicle state");
                    if sp.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED || position_ignored {
                        s.refused_setpoints += 1;
                        tracing::warn!(
                            uav,
                            frame = ?sp.coordinate_frame,
                            type_mask = sp.type_mask.bits(),
                            "refused a setpoint: frame must be MAV_FRAME_LOCAL_NED with position"
                        );
                        continue;
                    }
                    s.rules.streamed(now);
                    if !s.rules.following() {
                        continue;
                    }
                    let enu = ned_to_enu([sp.x, sp.y, sp.z], origin);
                    match &mut role {
                        Worker::Embedded(out) => {
                            let _ = out.send(Accepted {
                                uav,
                                time_boot_ms: sp.time_boot_ms,
                                enu,
                                yaw_ned: sp.yaw,
                            });
                        }
                        Worker::Flying { flight, .. } => {
                            // Velocity bits (3..5) clear: the feed-forward velocity is used.
                            let v = (sp.type_mask.bits() & 0b11_1000 == 0)
                                .then(|| ned_to_enu([sp.vx, sp.vy, sp.vz], [0.0; 3]))
                                .filter(|v| v.iter().all(|x| x.is_finite()))
                                .map(|v| [v[0], v[1]]);
                            let stamp_us = u64::from(sp.time_boot_ms) * 1000;
                            if flight.setpoint(stamp_us, [enu[0], enu[1]], v) {
                                s.report = Some(flight.report());
                            }
                        }
                    }
                }
                MavMessage::COMMAND_LONG(c) if c.target_system == me || c.target_system == 0 => {
                    let mut s = state.lock().expect("vehicle state");
                    let reply = match c.command {
                        MavCmd::MAV_CMD_DO_SET_MODE => {
                            let offboard = c.param2 == PX4_MAIN_MODE_OFFBOARD;
                            if s.rules.set_mode(offboard, now) {
                                tracing::info!(uav, offboard, "mode set");
                                MavResult::MAV_RESULT_ACCEPTED
                            } else {
                                tracing::info!(
                                    uav,
                                    "OFFBOARD refused: setpoints must stream above 2 Hz for 1 s first"
                                );
                                MavResult::MAV_RESULT_TEMPORARILY_REJECTED
                            }
                        }
                        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => {
                            s.rules.arm(c.param1 == 1.0);
                            tracing::info!(uav, armed = c.param1 == 1.0, "arming");
                            MavResult::MAV_RESULT_ACCEPTED
                        }
                        _ => MavResult::MAV_RESULT_UNSUPPORTED,
                    };
                    drop(s);
                    let _ = ep.send(&ack(c.command, reply));
                }
                _ => {}
            }
        }
        let mut s = state.lock().expect("vehicle state");
        if s.rules.tick(now) {
            tracing::warn!(uav, "offboard lost (no setpoint for 1 s): holding position");
        }
        let repeat = now >= next_report;
        if repeat {
            next_report = now + REPORT_PERIOD;
        }
        if let Worker::Flying { flight, .. } = &mut role {
            flight.advance(now, s.rules.following());
            if repeat && !flight.lockstep() {
                s.report = Some(flight.report());
            }
        }
        let (rules_offboard, rules_armed, report) = (s.rules.offboard(), s.rules.armed(), s.report);
        drop(s);
        let mut send_all = |msg: &MavMessage, role: &mut Worker| {
            let _ = ep.send(msg);
            if let Worker::Flying {
                telemetry: Some(t), ..
            } = role
            {
                let _ = t.send(msg);
            }
        };
        if now >= next_hb {
            let mut base = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
            if rules_armed {
                base |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
            }
            let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: if rules_offboard {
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
            send_all(&hb, &mut role);
            next_hb = now + Duration::from_secs(1);
        }
        if let Some(r) = report {
            // Each new report at once, and the last one repeated at 20 Hz, as PX4 streams
            // LOCAL_POSITION_NED (lost datagrams, a reader that joins late, and a companion
            // that holds when positions stop).
            if last_report != Some(r.time_us) || repeat {
                let n = enu_to_ned(r.enu, origin);
                let v = enu_to_ned(r.velocity_enu, [0.0; 3]);
                let msg = MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
                    time_boot_ms: (r.time_us / 1000) as u32,
                    x: n[0],
                    y: n[1],
                    z: n[2],
                    vx: v[0],
                    vy: v[1],
                    vz: v[2],
                });
                send_all(&msg, &mut role);
                last_report = Some(r.time_us);
            }
        }
    }
    ep.log_totals();
    state.lock().expect("vehicle state").counters = ep.scanner.counters;
}
