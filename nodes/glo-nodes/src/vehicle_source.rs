//! Where the sim node takes the UAVs' positions from (`sim_node --vehicle-source`): the model's
//! own moves (`model`, the default), or each UAV's autopilot, which reports where the vehicle
//! really is: LOCAL_POSITION_NED on a MAVLink link (`mavlink`), PX4's
//! `/fmu/out/vehicle_local_position` over uXRCE-DDS (`px4-dds`), or a `PoseStamped` on
//! `/uavN/vehicle_pose` (`ros-pose`: remapped onto MAVROS's `local_position/pose`, ENU about
//! the vehicle's origin in frame `map`; the speed is the displacement between two poses over
//! the time between their stamps).
//!
//! The local frame of UAV N's autopilot has its origin at UAV N's start, on the ground (where
//! a SITL instance is spawned, as `glo mission` places them): map = origin + (y_ned, x_ned,
//! -z_ned) (`mavlink_link::ned_to_enu`).
//!
//! Every report is checked before the channel sees it ([`VehicleWatch`]): a position or a
//! velocity that is not finite, a first position outside the area grown by the arrival radius,
//! and a jump of more than 10 S_max dt from the last good position, are refused and counted; a
//! vehicle with no good report for [`POSITION_LEASE`] is lost (the step's metrics say so, and
//! the sim keeps its last good position) until it reports again. Over DDS (`ros-pose`,
//! `px4-dds`) a vehicle's reports are taken from one participant only: the one whose report
//! was the vehicle's first good one (as a MAVLink `udpin` link locks to its first peer); any
//! other participant's are refused and counted. A lost vehicle is unlocked, so that a
//! restarted driver (a new participant) is heard again.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Result;
use mavlink::dialects::common::MavMessage;
use serde::Serialize;
use tokio::sync::mpsc::UnboundedSender;

use glo_ros::mission::Participant;

use crate::mavlink_link::{ned_to_enu, Endpoint, LinkCounters};
use crate::standin::Report;

/// A vehicle with no good position report for this long is lost.
pub const POSITION_LEASE: Duration = Duration::from_millis(750);

/// The MAVLink system id the sim listens as (a ground station's range).
pub const SIM_SYSTEM_ID: u8 = 245;

/// Where the sim takes the UAVs' positions from.
#[derive(Debug, Clone, Default, PartialEq)]
pub enum VehicleSource {
    /// The model flies each UAV's move towards its setpoint.
    #[default]
    Model,
    /// UAV N's autopilot reports LOCAL_POSITION_NED on MAVLink link `urls[N]`.
    Mavlink {
        urls: Vec<String>,
        key: Option<[u8; 32]>,
    },
    /// UAV N's PX4 publishes `VehicleLocalPosition` under namespace `namespaces[N]`.
    Px4Dds { namespaces: Vec<String> },
    /// UAV N's pose comes on `/uavN/vehicle_pose` (e.g. remapped onto MAVROS's).
    RosPose,
}

impl VehicleSource {
    /// Its name on the command line.
    pub fn name(&self) -> &'static str {
        match self {
            VehicleSource::Model => "model",
            VehicleSource::Mavlink { .. } => "mavlink",
            VehicleSource::Px4Dds { .. } => "px4-dds",
            VehicleSource::RosPose => "ros-pose",
        }
    }
}

/// Why a position report was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReportError {
    #[error("refused a position of UAV {uav}'s vehicle: not finite ({what})")]
    NotFinite { uav: usize, what: String },
    #[error(
        "refused a position of UAV {uav}'s vehicle: it jumped {jump_m:.1} m from the last good \
         one, more than 10 S_max dt = {max_m} m"
    )]
    Jump { uav: usize, jump_m: f64, max_m: f64 },
    #[error(
        "refused the first position of UAV {uav}'s vehicle: ({x:.1}, {y:.1}) is outside the area \
         grown by the arrival radius ({margin_m} m)"
    )]
    FirstOutside {
        uav: usize,
        x: f64,
        y: f64,
        margin_m: f64,
    },
    #[error(
        "refused a position of UAV {uav}'s vehicle from another participant than the one its \
         reports come from"
    )]
    Foreign { uav: usize },
}

/// What happened to a vehicle's position, at which step.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct VehicleEvent {
    pub step: usize,
    pub uav: usize,
    /// `lost` (no good report for the lease) or `back`.
    pub event: &'static str,
}

/// The vehicles of a mission: where the positions came from, steps with a lost position,
/// refused reports, and every loss and return (the summary's `vehicles`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct VehicleLog {
    pub source: &'static str,
    pub lost_steps: Vec<usize>,
    pub refused_reports: Vec<u64>,
    pub events: Vec<VehicleEvent>,
}

/// The checks on each vehicle's reports: the last good one, and whether it is lost.
#[derive(Debug, Clone)]
pub struct VehicleWatch {
    max_jump_m: f64,
    /// The area (x, y maxima, from 0) and the arrival radius a first report may lie within.
    area: [f64; 2],
    margin_m: f64,
    /// Per vehicle, the participant its reports are taken from (over DDS).
    source_of: Vec<Option<Participant>>,
    started: Instant,
    last_good: Vec<Option<(Report, Instant)>>,
    lost: Vec<bool>,
    log: VehicleLog,
}

impl VehicleWatch {
    /// The watch of `n` vehicles whose speed is bounded by `s_max_mps`, stepping `dt_s`, in an
    /// area of `area` metres (x, y from 0) with arrival radius `margin_m`.
    pub fn new(
        source: &VehicleSource,
        n: usize,
        s_max_mps: f64,
        dt_s: f64,
        area: [f64; 2],
        margin_m: f64,
    ) -> VehicleWatch {
        VehicleWatch {
            max_jump_m: 10.0 * s_max_mps * dt_s,
            area,
            margin_m,
            source_of: vec![None; n],
            started: Instant::now(),
            last_good: vec![None; n],
            lost: vec![false; n],
            log: VehicleLog {
                source: source.name(),
                lost_steps: vec![0; n],
                refused_reports: vec![0; n],
                events: Vec::new(),
            },
        }
    }

    /// Checks UAV `uav`'s report `r` received at `now` (during step `step`): a good one becomes
    /// the last good one (and a lost vehicle is back).
    pub fn check(
        &mut self,
        uav: usize,
        r: &Report,
        now: Instant,
        step: usize,
    ) -> Result<(), ReportError> {
        let Some(last) = self.last_good.get_mut(uav) else {
            return Ok(());
        };
        let finite = r.enu[..2]
            .iter()
            .chain(&r.velocity_enu[..2])
            .all(|x| x.is_finite());
        let refuse = |e: ReportError, log: &mut VehicleLog| {
            log.refused_reports[uav] += 1;
            Err(e)
        };
        if !finite {
            let what = format!(
                "position ({}, {}), velocity ({}, {})",
                r.enu[0], r.enu[1], r.velocity_enu[0], r.velocity_enu[1]
            );
            return refuse(ReportError::NotFinite { uav, what }, &mut self.log);
        }
        match last {
            Some((l, _)) => {
                let jump_m = (r.enu[0] - l.enu[0]).hypot(r.enu[1] - l.enu[1]);
                if jump_m > self.max_jump_m {
                    let max_m = self.max_jump_m;
                    return refuse(ReportError::Jump { uav, jump_m, max_m }, &mut self.log);
                }
            }
            None => {
                let m = self.margin_m;
                let inside = |v: f64, max: f64| (-m..=max + m).contains(&v);
                if !(inside(r.enu[0], self.area[0]) && inside(r.enu[1], self.area[1])) {
                    let (x, y) = (r.enu[0], r.enu[1]);
                    let e = ReportError::FirstOutside {
                        uav,
                        x,
                        y,
                        margin_m: m,
                    };
                    return refuse(e, &mut self.log);
                }
            }
        }
        *last = Some((*r, now));
        if self.lost[uav] {
            self.lost[uav] = false;
            tracing::warn!(uav, step, "UAV {uav}'s vehicle reports its position again");
            self.log.events.push(VehicleEvent {
                step,
                uav,
                event: "back",
            });
        }
        Ok(())
    }

    /// Whether a report of UAV `uav`'s vehicle from participant `from` may be taken: from the
    /// participant of its first good report, or from any while it has none (never heard, or
    /// lost). A refused one is counted.
    pub fn admit(&mut self, uav: usize, from: Participant) -> Result<(), ReportError> {
        match self.source_of.get(uav).copied().flatten() {
            Some(p) if p != from => {
                self.log.refused_reports[uav] += 1;
                Err(ReportError::Foreign { uav })
            }
            _ => Ok(()),
        }
    }

    /// Takes UAV `uav`'s reports from `from` from now on, if none is set (after a good report
    /// from it).
    pub fn lock(&mut self, uav: usize, from: Participant) {
        if let Some(s @ None) = self.source_of.get_mut(uav) {
            *s = Some(from);
        }
    }

    /// Marks the vehicles with no good report for the lease at `now` (during step `step`) as
    /// lost; true when one was newly lost. A vehicle never heard counts from the watch's start
    /// when `unheard_too` (real time); else it is waited for (lock step, where the start
    /// timeout names it).
    pub fn expire(&mut self, now: Instant, step: usize, unheard_too: bool) -> bool {
        let mut any = false;
        for u in 0..self.lost.len() {
            let heard = match self.last_good[u] {
                Some((_, at)) => at,
                None if unheard_too => self.started,
                None => continue,
            };
            if !self.lost[u] && now.saturating_duration_since(heard) > POSITION_LEASE {
                self.lost[u] = true;
                self.source_of[u] = None;
                any = true;
                tracing::warn!(
                    uav = u,
                    step,
                    "UAV {u}'s vehicle lost: no good position for {:.2} s; the mission keeps \
                     its last good position",
                    POSITION_LEASE.as_secs_f64()
                );
                self.log.events.push(VehicleEvent {
                    step,
                    uav: u,
                    event: "lost",
                });
            }
        }
        any
    }

    /// Whether UAV `u`'s vehicle is lost.
    pub fn lost(&self) -> &[bool] {
        &self.lost
    }

    /// The last good report of UAV `u`'s vehicle.
    pub fn last_good(&self, u: usize) -> Option<Report> {
        self.last_good.get(u).copied().flatten().map(|(r, _)| r)
    }

    /// Counts a flown step (a lost vehicle's is counted as lost).
    pub fn stepped(&mut self) {
        for (n, &l) in self.log.lost_steps.iter_mut().zip(&self.lost) {
            *n += usize::from(l);
        }
    }

    /// The log so far.
    pub fn log(&self) -> &VehicleLog {
        &self.log
    }
}

/// The report of a vehicle's `PoseStamped` (ENU about `origin`, frame `map`; `None` in another
/// frame), with the velocity from the previous pose of the same vehicle (`last`, updated).
pub fn report_of_pose(
    m: &glo_msgs::geometry_msgs::PoseStamped,
    origin: [f64; 3],
    last: &mut Option<(u64, [f64; 2])>,
) -> Option<Report> {
    if !glo_ros::wire::in_map_frame(&m.header) {
        return None;
    }
    let p = &m.pose.position;
    let time_us = u64::try_from(m.header.stamp.as_nanos() / 1000).unwrap_or(0);
    let enu = [origin[0] + p.x, origin[1] + p.y, origin[2] + p.z];
    let velocity = match *last {
        Some((t, q)) if time_us > t => {
            let dt = (time_us - t) as f64 * 1e-6;
            [(enu[0] - q[0]) / dt, (enu[1] - q[1]) / dt, 0.0]
        }
        _ => [0.0; 3],
    };
    if enu[..2].iter().all(|x| x.is_finite()) {
        *last = Some((time_us, [enu[0], enu[1]]));
    }
    Some(Report {
        time_us,
        enu,
        velocity_enu: velocity,
    })
}

/// A position report of UAV `uav`'s vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionIn {
    pub uav: usize,
    pub report: Report,
}

/// The MAVLink telemetry link of one vehicle, read on its own thread.
pub struct MavlinkPositions {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<LinkCounters>>,
}

impl MavlinkPositions {
    /// Listens on `url` for UAV `uav`'s autopilot (system id uav + 1) and sends each
    /// LOCAL_POSITION_NED, in the map frame of `origin`, to `out`.
    pub fn start(
        uav: usize,
        url: &str,
        origin: [f64; 3],
        key: Option<[u8; 32]>,
        out: UnboundedSender<PositionIn>,
    ) -> Result<MavlinkPositions> {
        let system = u8::try_from(uav + 1)
            .map_err(|_| anyhow::anyhow!("UAV {uav}: MAVLink system ids stop at 255"))?;
        let mut ep = Endpoint::open(
            &format!("vehicle {uav} position {url}"),
            url,
            SIM_SYSTEM_ID,
            1,
            key,
            2,
        )?;
        ep.expect_system = Some(system);
        let stop = Arc::new(AtomicBool::new(false));
        let st = Arc::clone(&stop);
        let handle = std::thread::Builder::new()
            .name(format!("vehicle-position-{uav}"))
            .spawn(move || {
                while !st.load(Ordering::Relaxed) {
                    let msgs = match ep.poll() {
                        Ok(m) => m,
                        Err(e) => {
                            tracing::error!(uav, error = %e, "vehicle position link failed");
                            std::thread::sleep(Duration::from_millis(100));
                            continue;
                        }
                    };
                    for (h, m) in msgs {
                        if h.system_id != u32::from(system) {
                            continue;
                        }
                        if let MavMessage::LOCAL_POSITION_NED(p) = m {
                            let report = Report {
                                time_us: u64::from(p.time_boot_ms) * 1000,
                                enu: ned_to_enu([p.x, p.y, p.z], origin),
                                velocity_enu: ned_to_enu([p.vx, p.vy, p.vz], [0.0; 3]),
                            };
                            let _ = out.send(PositionIn { uav, report });
                        }
                    }
                }
                ep.log_totals();
                ep.scanner.counters
            })?;
        Ok(MavlinkPositions {
            stop,
            handle: Some(handle),
        })
    }

    /// Stops reading; the link's counters.
    pub fn stop(mut self) -> LinkCounters {
        self.stop.store(true, Ordering::Relaxed);
        self.handle
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for MavlinkPositions {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(x: f64, y: f64) -> Report {
        Report {
            time_us: 0,
            enu: [x, y, 150.0],
            velocity_enu: [0.0; 3],
        }
    }

    #[test]
    fn a_pose_is_the_map_point_about_the_origin_and_its_speed_the_displacement_over_time() {
        let pose = |t_ms: i32, x: f64, y: f64, frame: &str| {
            let mut m = glo_ros::wire::pose_stamped(
                &glo_model::nalgebra::Vector2::new(x, y),
                150.0,
                0.0,
                0,
                0.5,
            );
            m.header.stamp =
                glo_msgs::builtin_interfaces::Time::from_secs_f64(f64::from(t_ms) * 1e-3);
            m.header.frame_id = frame.to_string();
            m
        };
        let mut last = None;
        let r =
            report_of_pose(&pose(1000, 3.0, 4.0, "map"), [100.0, 200.0, 0.0], &mut last).unwrap();
        assert_eq!(
            (r.time_us, r.enu, r.velocity_enu),
            (1_000_000, [103.0, 204.0, 150.0], [0.0; 3])
        );
        // 6 m east and 8 m north in 0.5 s: 12 and 16 m/s.
        let r = report_of_pose(
            &pose(1500, 9.0, 12.0, "map"),
            [100.0, 200.0, 0.0],
            &mut last,
        )
        .unwrap();
        assert_eq!(r.velocity_enu, [12.0, 16.0, 0.0]);
        assert!(report_of_pose(&pose(2000, 9.0, 12.0, "odom"), [0.0; 3], &mut last).is_none());
    }

    #[test]
    fn a_vehicle_never_heard_is_lost_only_in_real_time() {
        let mut w = VehicleWatch::new(&VehicleSource::Model, 1, 30.0, 0.5, AREA, 15.0);
        let later = Instant::now() + Duration::from_secs(2);
        assert!(!w.expire(later, 0, false));
        assert_eq!(w.lost(), &[false]);
        assert!(w.expire(later, 0, true));
        assert_eq!(w.lost(), &[true]);
    }

    #[test]
    fn nan_and_jumps_are_refused_and_counted() {
        let mut w = VehicleWatch::new(&VehicleSource::Model, 2, 30.0, 0.5, AREA, 15.0);
        let now = Instant::now();
        assert!(w.check(0, &report(10.0, 10.0), now, 0).is_ok());
        // 10 S_max dt = 150 m: 149 m is a move, 151 m a jump.
        assert!(w.check(0, &report(159.0, 10.0), now, 1).is_ok());
        let e = w.check(0, &report(310.0, 10.0), now, 2).unwrap_err();
        assert!(e.to_string().contains("jumped 151.0 m"), "{e}");
        let e = w.check(0, &report(f64::NAN, 10.0), now, 2).unwrap_err();
        assert!(matches!(e, ReportError::NotFinite { uav: 0, .. }));
        let mut v = report(159.0, 10.0);
        v.velocity_enu[1] = f64::INFINITY;
        assert!(w.check(0, &v, now, 2).is_err());
        assert_eq!(w.log().refused_reports, vec![3, 0]);
        assert_eq!(
            w.last_good(0).unwrap().enu[0],
            159.0,
            "the last good one stays"
        );
    }

    /// The paper's area.
    const AREA: [f64; 2] = [1000.0, 1000.0];

    #[test]
    fn a_first_report_outside_the_grown_area_is_refused() {
        let mut w = VehicleWatch::new(&VehicleSource::Model, 2, 30.0, 0.5, AREA, 15.0);
        let now = Instant::now();
        // Within 15 m of the area, on either side, is a start; farther out is not.
        for (x, y) in [(-15.0, 500.0), (1015.0, 1015.0), (0.0, -3.0)] {
            let mut w2 = w.clone();
            assert!(w2.check(0, &report(x, y), now, 0).is_ok(), "({x}, {y})");
        }
        let e = w.check(0, &report(-15.1, 500.0), now, 0).unwrap_err();
        assert!(
            e.to_string()
                .contains("(-15.1, 500.0) is outside the area grown by the arrival radius (15 m)"),
            "{e}"
        );
        let e = w.check(1, &report(400.0, 1100.0), now, 0).unwrap_err();
        assert!(matches!(e, ReportError::FirstOutside { uav: 1, .. }));
        assert_eq!(w.log().refused_reports, vec![1, 1]);
        // Once a first one is good, later ones are judged by their jump, not the area.
        w.check(0, &report(1010.0, 500.0), now, 0).unwrap();
        assert!(w.check(0, &report(1100.0, 500.0), now, 1).is_ok());
    }

    #[test]
    fn reports_are_taken_from_one_participant_until_the_vehicle_is_lost() {
        let mut w = VehicleWatch::new(&VehicleSource::RosPose, 2, 30.0, 0.5, AREA, 15.0);
        let (a, b) = (Participant([1; 12]), Participant([2; 12]));
        let t0 = Instant::now();
        // Before any good report, anyone may report; the first good one's sender is kept.
        assert!(w.admit(0, b).is_ok() && w.admit(0, a).is_ok());
        w.check(0, &report(10.0, 10.0), t0, 0).unwrap();
        w.lock(0, a);
        w.lock(0, b);
        assert!(w.admit(0, a).is_ok());
        let e = w.admit(0, b).unwrap_err();
        assert_eq!(e, ReportError::Foreign { uav: 0 });
        assert!(e.to_string().contains("another participant"), "{e}");
        // UAV 1 is not locked by UAV 0's sender.
        assert!(w.admit(1, b).is_ok());
        assert_eq!(w.log().refused_reports, vec![1, 0]);
        // Lost: the next good report, from whoever, locks again (a restarted driver).
        assert!(w.expire(t0 + Duration::from_secs(1), 1, true));
        assert!(w.admit(0, b).is_ok());
        w.check(0, &report(12.0, 10.0), t0 + Duration::from_secs(1), 2)
            .unwrap();
        w.lock(0, b);
        assert_eq!(w.admit(0, a), Err(ReportError::Foreign { uav: 0 }));
    }

    #[test]
    fn a_silent_vehicle_is_lost_after_the_lease_and_back_when_it_reports() {
        let mut w = VehicleWatch::new(&VehicleSource::Model, 2, 30.0, 0.5, AREA, 15.0);
        let t0 = Instant::now();
        w.check(0, &report(1.0, 1.0), t0, 0).unwrap();
        w.check(1, &report(2.0, 2.0), t0, 0).unwrap();
        assert!(!w.expire(t0 + Duration::from_millis(700), 1, true));
        w.check(1, &report(2.0, 3.0), t0 + Duration::from_millis(700), 1)
            .unwrap();
        assert!(w.expire(t0 + Duration::from_millis(800), 2, true));
        assert_eq!(w.lost(), &[true, false]);
        w.stepped();
        w.check(0, &report(1.0, 2.0), t0 + Duration::from_millis(900), 3)
            .unwrap();
        assert_eq!(w.lost(), &[false, false]);
        let events: Vec<_> = w
            .log()
            .events
            .iter()
            .map(|e| (e.step, e.uav, e.event))
            .collect();
        assert_eq!(events, vec![(2, 0, "lost"), (3, 0, "back")]);
        assert_eq!(w.log().lost_steps, vec![1, 0]);
    }
}
