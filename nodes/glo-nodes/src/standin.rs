//! What every stand-in autopilot shares, whatever it speaks (MAVLink in `crate::vehicle`,
//! PX4's uXRCE-DDS topics in `crate::px4_vehicle`): PX4's offboard rules, and the vehicle's
//! flight on its own clock with the dynamics of `crate::dynamics`.
//!
//! PX4's rules as the stand-in plays them:
//! - OFFBOARD is refused until the offboard stream (MAVLink setpoints, or
//!   `OffboardControlMode` over DDS) has run above 2 Hz for more than 1 s;
//! - in OFFBOARD and armed the vehicle follows the latest setpoint;
//! - without the stream for `OFFBOARD_LOSS` (PX4's COM_OF_LOSS_T, 1 s) it leaves OFFBOARD and
//!   holds where it is.
//!
//! The clock: in lock step (`lockstep`, the way a lock-step SITL runs on the simulator's time)
//! the vehicle flies one step of dt for each setpoint stamped with the next step's sim time
//! t dt, and reports its position stamped (t + 1) dt; it does not advance while it holds. In real
//! time it flies the latest setpoint by the wall clock and stamps reports with the time since it
//! started.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use crate::dynamics::{DynamicsCfg, Multicopter};

/// PX4's offboard-loss timeout COM_OF_LOSS_T.
pub const OFFBOARD_LOSS: Duration = Duration::from_secs(1);

/// PX4's offboard mode rules for one vehicle.
#[derive(Debug, Default)]
pub struct Offboard {
    offboard: bool,
    armed: bool,
    holding: bool,
    arrivals: VecDeque<Instant>,
    last_stream: Option<Instant>,
}

impl Offboard {
    /// One message of the offboard stream arrived at `now`.
    pub fn streamed(&mut self, now: Instant) {
        self.arrivals.push_back(now);
        self.last_stream = Some(now);
        while self
            .arrivals
            .front()
            .is_some_and(|&t| now.duration_since(t) > Duration::from_secs(3))
        {
            self.arrivals.pop_front();
        }
    }

    /// A mode change to OFFBOARD (`offboard`) or out of it: whether it is accepted (OFFBOARD
    /// needs the stream above 2 Hz for more than 1 s).
    pub fn set_mode(&mut self, offboard: bool, now: Instant) -> bool {
        if offboard {
            let since = now.checked_sub(Duration::from_secs(1)).unwrap_or(now);
            let recent = self.arrivals.iter().filter(|&&t| t >= since).count();
            let streamed_long = self.arrivals.front().is_some_and(|&t| t <= since);
            if !(recent > 2 && streamed_long) {
                return false;
            }
        }
        self.offboard = offboard;
        self.holding = false;
        true
    }

    /// Arms or disarms.
    pub fn arm(&mut self, armed: bool) {
        self.armed = armed;
    }

    /// Applies the offboard-loss failsafe at `now`; true when it just triggered.
    pub fn tick(&mut self, now: Instant) -> bool {
        if self.offboard
            && !self.holding
            && self
                .last_stream
                .is_some_and(|t| now.duration_since(t) > OFFBOARD_LOSS)
        {
            self.holding = true;
            self.offboard = false;
            return true;
        }
        false
    }

    /// Whether the vehicle follows setpoints (offboard, armed, not in failsafe).
    pub fn following(&self) -> bool {
        self.offboard && self.armed && !self.holding
    }

    /// Whether it is in OFFBOARD.
    pub fn offboard(&self) -> bool {
        self.offboard
    }

    /// Whether it is armed.
    pub fn armed(&self) -> bool {
        self.armed
    }
}

/// A position report: the vehicle's clock (µs), its map-frame position and ground velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Report {
    pub time_us: u64,
    pub enu: [f64; 3],
    pub velocity_enu: [f64; 3],
}

/// One stand-in vehicle's flight on its clock.
pub struct Flight {
    body: Multicopter,
    lockstep: bool,
    dt_us: u64,
    altitude_m: f64,
    time_us: u64,
    started: Instant,
    last_wall: Instant,
    target: Option<([f64; 2], Option<[f64; 2]>)>,
    hold: Option<[f64; 2]>,
    /// Lock step: the report of the current step (one noise draw per step, so that a mission
    /// does not depend on how often the report is repeated).
    reported: Option<Report>,
}

impl Flight {
    /// A vehicle at rest at `start` (map frame, at `altitude_m`), vehicle `k` of the dynamics
    /// `cfg`, stepping `dt_s` per setpoint in lock step.
    pub fn new(
        cfg: &DynamicsCfg,
        k: u64,
        start: [f64; 2],
        altitude_m: f64,
        dt_s: f64,
        lockstep: bool,
    ) -> Flight {
        let now = Instant::now();
        Flight {
            body: Multicopter::new(cfg, k, start),
            lockstep,
            dt_us: (dt_s * 1e6).round() as u64,
            altitude_m,
            time_us: 0,
            started: now,
            last_wall: now,
            target: None,
            hold: None,
            reported: None,
        }
    }

    /// A setpoint stamped `stamp_us` (map frame, with the feed-forward velocity) came while the
    /// vehicle follows. Lock step: flies from its clock to `stamp_us` + dt towards it, once per
    /// step (a repeat of a step already flown changes nothing); true when it flew.
    pub fn setpoint(&mut self, stamp_us: u64, enu: [f64; 2], velocity: Option<[f64; 2]>) -> bool {
        self.hold = None;
        self.target = Some((enu, velocity));
        if !self.lockstep || stamp_us < self.time_us {
            return false;
        }
        let end = stamp_us + self.dt_us;
        self.body
            .fly(enu, velocity, (end - self.time_us) as f64 * 1e-6);
        self.time_us = end;
        true
    }

    /// Real time: flies from the last call to `now`, towards the latest setpoint while
    /// `following`, else holding where it was when it stopped following.
    pub fn advance(&mut self, now: Instant, following: bool) {
        if self.lockstep {
            return;
        }
        let elapsed = now.saturating_duration_since(self.last_wall).as_secs_f64();
        self.last_wall = now;
        self.time_us = now.saturating_duration_since(self.started).as_micros() as u64;
        if elapsed <= 0.0 {
            return;
        }
        let (sp, v) = match (following, self.target) {
            (true, Some(t)) => t,
            _ => {
                let here = *self.hold.get_or_insert(self.body.position());
                (here, None)
            }
        };
        self.body.fly(sp, v, elapsed);
    }

    /// What the vehicle reports now (position with the dynamics' noise: a fresh draw per call
    /// in real time, one per step in lock step).
    pub fn report(&mut self) -> Report {
        if let Some(r) = self
            .reported
            .filter(|r| self.lockstep && r.time_us == self.time_us)
        {
            return r;
        }
        let (p, v) = self.body.report();
        let r = Report {
            time_us: self.time_us,
            enu: [p[0], p[1], self.altitude_m],
            velocity_enu: [v[0], v[1], 0.0],
        };
        self.reported = Some(r);
        r
    }

    /// Whether it runs in lock step.
    pub fn lockstep(&self) -> bool {
        self.lockstep
    }

    /// The vehicle's clock, µs.
    pub fn time_us(&self) -> u64 {
        self.time_us
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offboard_needs_a_second_of_stream_and_falls_back_without_it() {
        let mut o = Offboard::default();
        let t0 = Instant::now();
        assert!(!o.set_mode(true, t0), "no stream yet");
        for i in 0..12 {
            o.streamed(t0 + Duration::from_millis(100 * i));
        }
        let t1 = t0 + Duration::from_millis(1150);
        assert!(o.set_mode(true, t1));
        assert!(!o.following(), "not armed");
        o.arm(true);
        assert!(o.following());
        assert!(!o.tick(t1), "streamed 50 ms ago");
        assert!(
            o.tick(t0 + Duration::from_millis(2200)),
            "1.1 s without the stream"
        );
        assert!(!o.following() && !o.offboard());
    }

    #[test]
    fn a_lockstep_flight_flies_one_step_per_new_setpoint() {
        let mut f = Flight::new(&DynamicsCfg::default(), 0, [10.0, 20.0], 150.0, 0.5, true);
        assert!(f.setpoint(0, [13.0, 24.0], None));
        let r = f.report();
        assert_eq!(r.time_us, 500_000);
        assert_eq!(r.enu, [13.0, 24.0, 150.0]);
        // 5 m in 0.5 s.
        assert!((r.velocity_enu[0] - 6.0).abs() < 1e-9 && (r.velocity_enu[1] - 8.0).abs() < 1e-9);
        assert!(!f.setpoint(0, [99.0, 99.0], None), "a repeat of step 0");
        assert_eq!(f.report().enu, [13.0, 24.0, 150.0]);
        assert!(f.setpoint(500_000, [13.0, 30.0], None));
        assert_eq!(f.report().time_us, 1_000_000);
        assert_eq!(f.report().enu, [13.0, 30.0, 150.0]);
    }
}
