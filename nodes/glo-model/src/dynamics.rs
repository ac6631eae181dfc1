//! Vehicle dynamics (reading 18 of docs/READINGS.md): how a multicopter under position setpoints
//! really flies. Pure (no I/O, no clocks), horizontal only. The model steps with it
//! (`Scenario::dynamics`, `Env::step`), and so do the stand-in vehicles of glo-nodes.
//!
//! A stand-in PX4 vehicle receives position setpoints (map frame ENU, metres; altitude is held
//! and not modelled) and reports its position and velocity. Two kinds:
//! - `ideal`: the vehicle lands exactly on each setpoint at the end of the interval (the model's
//!   kinematics: velocity = displacement / duration, no speed bound, no wind, no noise);
//! - `multicopter`: a simplified PX4 multicopter position controller (MPC): a P position loop
//!   with velocity feed-forward, a bounded speed (MPC_XY_VEL_MAX-like) and acceleration
//!   (MPC_ACC_HOR_MAX-like), and a first-order lag of the velocity response, flying in a steady
//!   wind plus an Ornstein-Uhlenbeck gust; its reported position carries seeded Gaussian noise.
//!
//! Randomness is deterministic: each vehicle draws from its own ChaCha8 streams named by
//! (`seed`, vehicle index), one for the gust and one for the position noise, so a report's noise
//! does not depend on how the flight was split into `fly` calls.

use crate::rng::splitmix64;
use rand_chacha::rand_core::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Correlation time of the gust's Ornstein-Uhlenbeck process, seconds.
pub const GUST_CORRELATION_S: f64 = 2.0;

/// Largest integration step `validate` accepts, seconds.
pub const MAX_SUBSTEP_S: f64 = 0.1;

/// The preset names `DynamicsCfg::preset` knows.
pub const PRESETS: [&str; 3] = ["ideal", "mild", "rough"];

/// Stream tags (mixed with the seed and vehicle index) of the two random streams.
const STREAM_GUST: u64 = 0x4459_4E5F_4755_5354; // "DYN_GUST"
const STREAM_NOISE: u64 = 0x4459_4E5F_4E4F_4953; // "DYN_NOIS"

/// Which dynamics the stand-in vehicle flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DynamicsKind {
    /// Lands exactly on every setpoint at the end of the interval.
    #[default]
    Ideal,
    /// Simplified PX4 multicopter position control with lag, bounds, wind and noise.
    Multicopter,
}

/// Why a dynamics configuration was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DynamicsError {
    /// A field out of its range.
    #[error("dynamics: {field} = {value} is invalid: it must be {must}")]
    Field {
        field: &'static str,
        value: String,
        must: &'static str,
    },
    /// A preset name that is not one of `PRESETS`.
    #[error("dynamics: unknown preset `{name}` (known presets: {})", PRESETS.join(", "))]
    UnknownPreset { name: String },
}

/// Parameters of the stand-in multicopter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DynamicsCfg {
    /// `ideal` or `multicopter`.
    pub kind: DynamicsKind,
    /// Horizontal speed bound, m/s (default 30, the paper's S_max).
    pub max_speed_mps: f64,
    /// Horizontal acceleration bound, m/s² (default 5, like PX4's MPC_ACC_HOR_MAX).
    pub max_accel_mps2: f64,
    /// First-order time constant of the velocity response, s (default 0.3; 0 = no lag).
    pub lag_s: f64,
    /// P gain from position error to velocity, 1/s (default 1.0; PX4's MPC_XY_P is 0.95).
    pub position_gain: f64,
    /// Steady wind, ENU m/s (default 0, 0).
    pub wind_mps: [f64; 2],
    /// Time constant of the velocity loop's integrator, s (default 2; 0 = none): PX4's velocity
    /// controller integrates its error on the EKF's ground velocity (MPC_XY_VEL_I_ACC), so a
    /// steady wind leaves no offset once the integrator has learnt it, and only its changes
    /// (gusts) push the vehicle. Without it (0) the vehicle sits wind / position_gain
    /// downwind of its setpoint.
    pub wind_rejection_s: f64,
    /// Std dev per axis of a gust added to the wind, an OU process with 2 s correlation, m/s.
    pub gust_mps: f64,
    /// Std dev per axis of the reported position's noise, m (the true state is not noisy).
    pub position_noise_m: f64,
    /// Seed of the vehicles' random streams.
    pub seed: u64,
    /// Integration step, s (default 0.01, at most 0.1).
    pub substep_s: f64,
    /// The flown step sends each of the policy's moves as a position setpoint with its velocity
    /// (the move's displacement / dt) as feed-forward, as a PX4 TrajectorySetpoint with position
    /// and velocity or a MAVLink SET_POSITION_TARGET_LOCAL_NED with type_mask 2496 does (default
    /// true). Without it the P position loop commands gain x (one move, at most 15 m) = 15 m/s,
    /// half of S_max, whatever speed the policy chose. The return guard's braking setpoints carry
    /// none (they are meant for the position loop alone). Unused by an ideal vehicle.
    pub velocity_feed_forward: bool,
}

impl Default for DynamicsCfg {
    /// The ideal vehicle with PX4-like multicopter parameters ready for `kind = multicopter`.
    fn default() -> Self {
        DynamicsCfg {
            kind: DynamicsKind::Ideal,
            max_speed_mps: 30.0,
            max_accel_mps2: 5.0,
            lag_s: 0.3,
            position_gain: 1.0,
            wind_mps: [0.0, 0.0],
            wind_rejection_s: 2.0,
            gust_mps: 0.0,
            position_noise_m: 0.0,
            seed: 0,
            substep_s: 0.01,
            velocity_feed_forward: true,
        }
    }
}

/// The error for `field` holding `value`, which must be `must`.
fn field_error(
    field: &'static str,
    value: impl std::fmt::Debug,
    must: &'static str,
) -> DynamicsError {
    DynamicsError::Field {
        field,
        value: format!("{value:?}"),
        must,
    }
}

impl DynamicsCfg {
    /// Checks every field (finite, >= 0, > 0 where needed, substep <= 0.1); errors name the field and value.
    pub fn validate(&self) -> Result<(), DynamicsError> {
        let positive = [
            ("max_speed_mps", self.max_speed_mps),
            ("max_accel_mps2", self.max_accel_mps2),
            ("position_gain", self.position_gain),
        ];
        for (field, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(field_error(field, v, "finite and > 0"));
            }
        }
        let non_negative = [
            ("lag_s", self.lag_s),
            ("wind_rejection_s", self.wind_rejection_s),
            ("gust_mps", self.gust_mps),
            ("position_noise_m", self.position_noise_m),
        ];
        for (field, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(field_error(field, v, "finite and >= 0"));
            }
        }
        if !self.wind_mps.iter().all(|w| w.is_finite()) {
            return Err(field_error("wind_mps", self.wind_mps, "finite"));
        }
        let h = self.substep_s;
        if !(h.is_finite() && h > 0.0 && h <= MAX_SUBSTEP_S) {
            return Err(field_error("substep_s", h, "finite, > 0 and <= 0.1"));
        }
        Ok(())
    }

    /// Std dev per axis of the reported position's noise, m: `position_noise_m` for a
    /// multicopter, 0 for an ideal vehicle (which reports its true position).
    pub fn reported_noise_m(&self) -> f64 {
        match self.kind {
            DynamicsKind::Ideal => 0.0,
            DynamicsKind::Multicopter => self.position_noise_m,
        }
    }

    /// The named presets of the mismatch benchmark: `ideal`, `mild` and `rough` (see `PRESETS`).
    ///
    /// - `ideal`: the default (ideal kinematics);
    /// - `mild`: multicopter, lag 0.3 s, accel 8 m/s², position noise 0.5 m, no wind;
    /// - `rough`: multicopter, lag 1.0 s, accel 4 m/s², position noise 2 m, wind [3, -2] m/s,
    ///   gust 1.5 m/s.
    ///
    /// The other fields keep their defaults (speed 30 m/s, gain 1/s, substep 0.01 s).
    pub fn preset(name: &str, seed: u64) -> Result<DynamicsCfg, DynamicsError> {
        let base = DynamicsCfg {
            seed,
            ..DynamicsCfg::default()
        };
        match name {
            "ideal" => Ok(base),
            "mild" => Ok(DynamicsCfg {
                kind: DynamicsKind::Multicopter,
                lag_s: 0.3,
                max_accel_mps2: 8.0,
                position_noise_m: 0.5,
                wind_mps: [0.0, 0.0],
                gust_mps: 0.0,
                ..base
            }),
            "rough" => Ok(DynamicsCfg {
                kind: DynamicsKind::Multicopter,
                lag_s: 1.0,
                max_accel_mps2: 4.0,
                position_noise_m: 2.0,
                wind_mps: [3.0, -2.0],
                gust_mps: 1.5,
                ..base
            }),
            _ => Err(DynamicsError::UnknownPreset {
                name: name.to_string(),
            }),
        }
    }
}

/// Standard normal samples by Box-Muller on a ChaCha8 stream (the second of each pair is kept).
#[derive(Debug, Clone)]
struct Normal {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Normal {
    /// The stream tagged `tag` of vehicle `k` under `seed`.
    fn new(seed: u64, tag: u64, k: u64) -> Normal {
        let mut h = splitmix64(seed);
        for x in [tag, k] {
            h = splitmix64(h ^ x);
        }
        Normal {
            rng: ChaCha8Rng::seed_from_u64(h),
            spare: None,
        }
    }

    /// A uniform sample in (0, 1] (53 random bits).
    fn uniform(&mut self) -> f64 {
        ((self.rng.next_u64() >> 11) as f64 + 1.0) * (1.0 / (1u64 << 53) as f64)
    }

    /// One N(0, 1) sample.
    fn sample(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let r = (-2.0 * self.uniform().ln()).sqrt();
        let theta = std::f64::consts::TAU * self.uniform();
        self.spare = Some(r * theta.sin());
        r * theta.cos()
    }
}

/// Euclidean norm of a 2-vector.
fn norm(v: [f64; 2]) -> f64 {
    v[0].hypot(v[1])
}

/// `v` scaled down to norm at most `bound`.
fn clamp_norm(v: [f64; 2], bound: f64) -> [f64; 2] {
    let n = norm(v);
    if n > bound {
        let s = bound / n;
        [v[0] * s, v[1] * s]
    } else {
        v
    }
}

/// One vehicle's state.
#[derive(Debug, Clone)]
pub struct Multicopter {
    cfg: DynamicsCfg,
    /// True position, ENU m.
    pos: [f64; 2],
    /// Air-relative velocity (what the controller commands), ENU m/s.
    air_vel: [f64; 2],
    /// The velocity loop's integrator: the wind it has learnt to cancel, ENU m/s.
    wind_est: [f64; 2],
    /// Ground velocity over the last substep (air velocity + wind + gust - wind_est), ENU m/s.
    ground_vel: [f64; 2],
    /// Current gust, ENU m/s.
    gust: [f64; 2],
    gust_rng: Normal,
    noise_rng: Normal,
}

impl Multicopter {
    /// A vehicle at rest at `pos` (ENU m), vehicle index `k` (its own random stream from cfg.seed and k).
    ///
    /// At rest means zero ground velocity: in wind the vehicle starts already holding against
    /// it (air velocity = -wind); the gust starts at zero. `cfg` should have passed
    /// `validate` (an invalid one gives meaningless, possibly NaN, states).
    pub fn new(cfg: &DynamicsCfg, k: u64, pos: [f64; 2]) -> Multicopter {
        // At rest in a steady wind: the integrator has learnt it (when there is one), and the
        // rest is held against by the commanded velocity.
        let wind_est = match cfg.kind {
            DynamicsKind::Multicopter if cfg.wind_rejection_s > 0.0 => cfg.wind_mps,
            _ => [0.0, 0.0],
        };
        let air_vel = match cfg.kind {
            DynamicsKind::Ideal => [0.0, 0.0],
            DynamicsKind::Multicopter => {
                [wind_est[0] - cfg.wind_mps[0], wind_est[1] - cfg.wind_mps[1]]
            }
        };
        Multicopter {
            cfg: cfg.clone(),
            pos,
            air_vel,
            wind_est,
            ground_vel: [0.0, 0.0],
            gust: [0.0, 0.0],
            gust_rng: Normal::new(cfg.seed, STREAM_GUST, k),
            noise_rng: Normal::new(cfg.seed, STREAM_NOISE, k),
        }
    }

    /// Flies `duration_s` towards `setpoint` (ENU m) with feed-forward velocity `velocity_ff` (m/s; None = 0).
    ///
    /// - Ideal: lands exactly on the setpoint at the end of the interval (velocity =
    ///   displacement / duration): no speed bound, no wind, no noise; `velocity_ff` is unused.
    /// - Multicopter, a simplified PX4 MPC (P position loop, bounded speed and acceleration,
    ///   first-order lag), integrated in equal substeps h <= `substep_s`: per substep
    ///   v_cmd = velocity_ff + position_gain (setpoint - pos), its norm clamped to max_speed;
    ///   the air-relative velocity v follows v_cmd with time constant lag_s (exact step:
    ///   dv = (v_cmd - v)(1 - exp(-h / lag_s))), |dv| clamped to max_accel h; the gust steps
    ///   its OU process; the integrator's wind estimate w_est follows wind + gust with time
    ///   constant wind_rejection_s (exact step; none when 0); ground velocity = v + wind + gust
    ///   - w_est; pos += ground velocity h.
    ///
    /// A `duration_s` that is not finite and > 0 does nothing. A non-finite setpoint holds the
    /// current position instead; a non-finite feed-forward counts as None.
    pub fn fly(&mut self, setpoint: [f64; 2], velocity_ff: Option<[f64; 2]>, duration_s: f64) {
        if !(duration_s.is_finite() && duration_s > 0.0) {
            return;
        }
        let setpoint = if setpoint.iter().all(|x| x.is_finite()) {
            setpoint
        } else {
            self.pos
        };
        match self.cfg.kind {
            DynamicsKind::Ideal => {
                self.ground_vel = [
                    (setpoint[0] - self.pos[0]) / duration_s,
                    (setpoint[1] - self.pos[1]) / duration_s,
                ];
                self.air_vel = self.ground_vel;
                self.pos = setpoint;
            }
            DynamicsKind::Multicopter => {
                let ff = velocity_ff
                    .filter(|v| v.iter().all(|x| x.is_finite()))
                    .unwrap_or([0.0, 0.0]);
                let n = ((duration_s / self.cfg.substep_s) - 1e-9).ceil().max(1.0);
                let h = duration_s / n;
                for _ in 0..n as u64 {
                    self.substep(setpoint, ff, h);
                }
            }
        }
    }

    /// One multicopter integration step of `h` seconds.
    fn substep(&mut self, setpoint: [f64; 2], ff: [f64; 2], h: f64) {
        let c = &self.cfg;
        let v_cmd = clamp_norm(
            [
                ff[0] + c.position_gain * (setpoint[0] - self.pos[0]),
                ff[1] + c.position_gain * (setpoint[1] - self.pos[1]),
            ],
            c.max_speed_mps,
        );
        let alpha = if c.lag_s > 0.0 {
            -(-h / c.lag_s).exp_m1()
        } else {
            1.0
        };
        let dv = clamp_norm(
            [
                (v_cmd[0] - self.air_vel[0]) * alpha,
                (v_cmd[1] - self.air_vel[1]) * alpha,
            ],
            c.max_accel_mps2 * h,
        );
        self.air_vel = [self.air_vel[0] + dv[0], self.air_vel[1] + dv[1]];
        if c.gust_mps > 0.0 {
            // Exact OU step: stationary std gust_mps per axis, correlation GUST_CORRELATION_S.
            let a = (-h / GUST_CORRELATION_S).exp();
            let s = c.gust_mps * (1.0 - a * a).sqrt();
            for g in &mut self.gust {
                *g = a * *g + s * self.gust_rng.sample();
            }
        }
        let wind = [c.wind_mps[0] + self.gust[0], c.wind_mps[1] + self.gust[1]];
        if c.wind_rejection_s > 0.0 {
            let b = -(-h / c.wind_rejection_s).exp_m1();
            for k in 0..2 {
                self.wind_est[k] += (wind[k] - self.wind_est[k]) * b;
            }
        }
        self.ground_vel = [
            self.air_vel[0] + wind[0] - self.wind_est[0],
            self.air_vel[1] + wind[1] - self.wind_est[1],
        ];
        self.pos = [
            self.pos[0] + self.ground_vel[0] * h,
            self.pos[1] + self.ground_vel[1] * h,
        ];
    }

    /// True position, ENU m.
    pub fn position(&self) -> [f64; 2] {
        self.pos
    }

    /// True ground velocity (over the last substep, or the last interval when ideal), ENU m/s.
    pub fn velocity(&self) -> [f64; 2] {
        self.ground_vel
    }

    /// What the vehicle reports: position plus seeded noise (fresh sample per call), and its ground velocity.
    ///
    /// The noise is N(0, position_noise_m²) per axis for a multicopter; an ideal vehicle
    /// reports its true position.
    pub fn report(&mut self) -> ([f64; 2], [f64; 2]) {
        let sigma = self.cfg.reported_noise_m();
        if sigma <= 0.0 {
            return (self.pos, self.ground_vel);
        }
        let noisy = [
            self.pos[0] + sigma * self.noise_rng.sample(),
            self.pos[1] + sigma * self.noise_rng.sample(),
        ];
        (noisy, self.ground_vel)
    }
}

/// Substep of the return predictor (`steps_to_arrive`), s: coarser than the flight's own
/// 0.01 s (its error is far below one step of 0.5 s) so that the guard and the time slack
/// cost a few microseconds a UAV.
pub const PREDICTOR_SUBSTEP_S: f64 = 0.05;

impl Multicopter {
    /// A noise-free copy of a vehicle of `cfg` at `pos` with ground velocity `ground_vel`, in
    /// the steady wind without gusts: what a planner that knows the vehicle's limits (not its
    /// future gusts and noise) can predict.
    pub fn predictor(cfg: &DynamicsCfg, pos: [f64; 2], ground_vel: [f64; 2]) -> Multicopter {
        let cfg = DynamicsCfg {
            gust_mps: 0.0,
            position_noise_m: 0.0,
            substep_s: cfg.substep_s.max(PREDICTOR_SUBSTEP_S),
            ..cfg.clone()
        };
        let mut m = Multicopter::new(&cfg, 0, pos);
        m.air_vel = [
            ground_vel[0] - cfg.wind_mps[0] + m.wind_est[0],
            ground_vel[1] - cfg.wind_mps[1] + m.wind_est[1],
        ];
        m.ground_vel = ground_vel;
        m
    }
}

/// The return guard's position setpoint for a vehicle of `cfg` at `pos`, moving at
/// `ground_vel`, that flies home to `target` (reading 18): the point on the straight line to
/// `target` at which the P position loop commands the braking speed
/// v = min(max_speed, sqrt(2 a_b d')), a_b = half the acceleration bound and d' the distance
/// left once the lag's travel (lag x speed) is taken off; never beyond `target`. A setpoint on
/// `target` itself would have the loop command full speed until the last metres and overshoot
/// by about v² / 2a (56 m from 30 m/s at 8 m/s²). An ideal vehicle gets `target`.
pub fn braking_setpoint(
    cfg: &DynamicsCfg,
    pos: [f64; 2],
    ground_vel: [f64; 2],
    target: [f64; 2],
) -> [f64; 2] {
    let to = [target[0] - pos[0], target[1] - pos[1]];
    let d = norm(to);
    if cfg.kind == DynamicsKind::Ideal || d < 1e-9 {
        return target;
    }
    let left = (d - cfg.lag_s * norm(ground_vel)).max(0.0);
    let v = (2.0 * 0.5 * cfg.max_accel_mps2 * left)
        .sqrt()
        .min(cfg.max_speed_mps);
    let ahead = (v / cfg.position_gain).min(d);
    [pos[0] + to[0] / d * ahead, pos[1] + to[1] / d * ahead]
}

/// The fastest move speed from which a vehicle of `cfg` that flies one more step of `dt_s` at
/// it and then brakes (the lag's travel, then half the acceleration bound, as
/// `braking_setpoint` assumes) still stops within `distance_m`: the positive root v of
/// v (dt + lag) + v² / (2 a_b) = d. Unbounded for an ideal vehicle.
pub fn stopping_speed(cfg: &DynamicsCfg, distance_m: f64, dt_s: f64) -> f64 {
    if cfg.kind == DynamicsKind::Ideal {
        return f64::INFINITY;
    }
    let a_b = 0.5 * cfg.max_accel_mps2;
    let k = dt_s + cfg.lag_s;
    let d = distance_m.max(0.0);
    a_b * (-k + (k * k + 2.0 * d / a_b).sqrt())
}

/// Steps of `dt_s` the vehicle settles in when it stays within `radius_m` of the goal.
const SETTLE_STEPS: usize = 6;

/// Steps of `dt_s` that a vehicle of `cfg` at `pos` moving at `ground_vel` needs to come home
/// to `target` under the return guard's setpoints (`braking_setpoint`, one per step) and stay
/// within `radius_m` of `goal` (`SETTLE_STEPS` steps, or until T), predicted noise-free in the
/// mean wind (`Multicopter::predictor`); `max_steps` + 1 when it is not home within
/// `max_steps`. An ideal vehicle lands on `target` in one step. (The return guard's and the time
/// slack's "steps needed", reading 18.)
#[allow(clippy::too_many_arguments)]
pub fn steps_to_arrive(
    cfg: &DynamicsCfg,
    pos: [f64; 2],
    ground_vel: [f64; 2],
    target: [f64; 2],
    goal: [f64; 2],
    radius_m: f64,
    dt_s: f64,
    max_steps: usize,
) -> usize {
    let within = |p: [f64; 2]| norm([p[0] - goal[0], p[1] - goal[1]]) <= radius_m;
    if cfg.kind == DynamicsKind::Ideal {
        return if within(pos) {
            0
        } else if within(target) {
            1
        } else {
            max_steps + 1
        };
    }
    let mut v = Multicopter::predictor(cfg, pos, ground_vel);
    let mut since = within(pos).then_some(0);
    let mut k = 0;
    while k < max_steps {
        if let Some(s) = since {
            if k - s >= SETTLE_STEPS {
                break;
            }
        }
        let sp = braking_setpoint(cfg, v.pos, v.ground_vel, target);
        v.fly(sp, None, dt_s);
        k += 1;
        since = match (within(v.pos), since) {
            (false, _) => None,
            (true, None) => Some(k),
            (true, s) => s,
        };
    }
    since.unwrap_or(max_steps + 1)
}

/// The dynamics of one episode under domain randomisation (reading 18): with probability
/// `r.p_ideal` ideal, else a multicopter whose lag, acceleration bound, position noise, wind
/// (speed uniform in its range, direction uniform) and gust are each uniform in `r`'s ranges;
/// the other fields (speed bound, gain, substep) and the seed are `base`'s.
pub fn randomized(
    r: &crate::config::RobustCfg,
    base: &DynamicsCfg,
    rng: &mut impl rand::Rng,
) -> DynamicsCfg {
    let mut uniform = |[lo, hi]: [f64; 2]| lo + (hi - lo) * rng.gen::<f64>();
    if uniform([0.0, 1.0]) < r.p_ideal {
        return DynamicsCfg {
            kind: DynamicsKind::Ideal,
            ..base.clone()
        };
    }
    let lag_s = uniform(r.lag_s);
    let max_accel_mps2 = uniform(r.max_accel_mps2);
    let position_noise_m = uniform(r.position_noise_m);
    let wind = uniform(r.wind_mps);
    let bearing = uniform([0.0, std::f64::consts::TAU]);
    let gust_mps = uniform(r.gust_mps);
    DynamicsCfg {
        kind: DynamicsKind::Multicopter,
        lag_s,
        max_accel_mps2,
        position_noise_m,
        wind_mps: [wind * bearing.cos(), wind * bearing.sin()],
        gust_mps,
        ..base.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn multicopter() -> DynamicsCfg {
        DynamicsCfg {
            kind: DynamicsKind::Multicopter,
            ..DynamicsCfg::default()
        }
    }

    fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
        (a[0] - b[0]).hypot(a[1] - b[1])
    }

    #[test]
    fn ideal_lands_exactly_with_displacement_velocity_and_no_noise() {
        // Noise and wind configured, but the ideal vehicle ignores them.
        let cfg = DynamicsCfg {
            position_noise_m: 5.0,
            wind_mps: [4.0, 1.0],
            ..DynamicsCfg::default()
        };
        cfg.validate().unwrap();
        let mut v = Multicopter::new(&cfg, 3, [1.0, 2.0]);
        assert_eq!(v.velocity(), [0.0, 0.0]);
        // 10 m east, 5 m south in 2 s: 5 m/s east, 2.5 m/s south; far beyond 30 m/s is fine too.
        v.fly([11.0, -3.0], Some([100.0, 100.0]), 2.0);
        assert_eq!(v.position(), [11.0, -3.0]);
        assert_eq!(v.velocity(), [5.0, -2.5]);
        for _ in 0..10 {
            assert_eq!(v.report(), ([11.0, -3.0], [5.0, -2.5]));
        }
        // 1000 m in 1 s: no speed bound.
        v.fly([1011.0, -3.0], None, 1.0);
        assert_eq!(v.position(), [1011.0, -3.0]);
        assert_eq!(v.velocity(), [1000.0, 0.0]);
        // A zero duration does nothing.
        v.fly([0.0, 0.0], None, 0.0);
        assert_eq!(v.position(), [1011.0, -3.0]);
    }

    #[test]
    fn multicopter_speed_and_accel_bounds_from_rest() {
        // Defaults: 30 m/s, 5 m/s², lag 0.3 s. Far target 1000 m away along (0.6, 0.8).
        let cfg = multicopter();
        let target = [600.0, 800.0];
        let mut v = Multicopter::new(&cfg, 0, [0.0, 0.0]);
        let mut max_speed_seen: f64 = 0.0;
        for step in 1..=6000 {
            v.fly(target, None, 0.01);
            let s = norm(v.velocity());
            assert!(s <= 30.0 + 1e-9, "step {step}: speed {s}");
            max_speed_seen = max_speed_seen.max(s);
            if step == 50 {
                // The lag asks for (30 - v) / 0.3 >= 90 m/s² > 5, so the bound is active
                // throughout: after 0.5 s the speed is exactly 5 * 0.5.
                assert!(s <= 5.0 * 0.5 + 1e-9, "speed after 0.5 s {s}");
                assert!(s >= 2.5 - 1e-6, "speed after 0.5 s {s}");
                let u = v.velocity();
                assert!((u[0] / s - 0.6).abs() < 1e-9 && (u[1] / s - 0.8).abs() < 1e-9);
            }
        }
        // It reached cruise speed on the way, and after 60 s it is near the target.
        assert!(max_speed_seen > 29.9, "max speed {max_speed_seen}");
        assert!(dist(v.position(), target) < 1.0, "{:?}", v.position());
    }

    #[test]
    fn multicopter_follows_the_first_order_lag_when_accel_is_not_bounding() {
        // v_cmd = 10 m/s (clamped), lag 0.3 s: the lag's largest demand is 10 / 0.3 = 33 m/s²,
        // under the 100 m/s² bound.
        let cfg = DynamicsCfg {
            max_speed_mps: 10.0,
            max_accel_mps2: 100.0,
            lag_s: 0.3,
            ..multicopter()
        };
        let mut v = Multicopter::new(&cfg, 0, [0.0, 0.0]);
        for _ in 0..50 {
            v.fly([-1000.0, 0.0], None, 0.01);
        }
        let s = norm(v.velocity());
        let analytic = 10.0 * (1.0 - (-0.5f64 / 0.3).exp()); // 8.111 m/s
        assert!((s - analytic).abs() < 0.01 * analytic, "{s} vs {analytic}");
        assert!(v.velocity()[0] < 0.0);
        // One 0.5 s call integrates the same substeps.
        let mut w = Multicopter::new(&cfg, 0, [0.0, 0.0]);
        w.fly([-1000.0, 0.0], None, 0.5);
        assert!((norm(w.velocity()) - s).abs() < 1e-9);
        assert!(dist(w.position(), v.position()) < 1e-9);
    }

    #[test]
    fn multicopter_converges_to_a_hover_setpoint() {
        let cfg = multicopter();
        let setpoint = [12.0, -16.0]; // 20 m away
        let mut v = Multicopter::new(&cfg, 0, [0.0, 0.0]);
        v.fly(setpoint, None, 30.0);
        let e = dist(v.position(), setpoint);
        assert!(e < 0.1, "error {e} m");
        assert!(norm(v.velocity()) < 0.1);
    }

    #[test]
    fn steady_wind_leaves_a_downwind_offset_of_wind_over_gain() {
        // At rest over ground the air velocity is -w = v_cmd = gain (setpoint - pos), so the
        // vehicle sits w / gain downwind: here (3, -2) / 0.8 = (3.75, -2.5), 4.507 m.
        let w = [3.0, -2.0];
        let gain = 0.8;
        let cfg = DynamicsCfg {
            wind_mps: w,
            position_gain: gain,
            wind_rejection_s: 0.0,
            ..multicopter()
        };
        let setpoint = [0.0, 20.0];
        let mut v = Multicopter::new(&cfg, 0, [0.0, 0.0]);
        v.fly(setpoint, None, 30.0);
        let p = v.position();
        let off = [p[0] - setpoint[0], p[1] - setpoint[1]];
        let expected = 13.0f64.sqrt() / gain;
        let got = norm(off);
        assert!(
            (got - expected).abs() < 0.05 * expected,
            "{got} vs {expected}"
        );
        let cos = (off[0] * w[0] + off[1] * w[1]) / (got * norm(w));
        assert!(cos > 0.999, "offset {off:?} not along the wind {w:?}");
        assert!(norm(v.velocity()) < 0.05);
    }

    #[test]
    fn the_velocity_integrator_rejects_a_steady_wind_and_a_wind_change_decays() {
        // Integrator on: at rest in the wind it holds, and after a minute at a setpoint it sits
        // on it (offset < 1 cm), as PX4's velocity loop does.
        let w = [3.0, -2.0];
        let cfg = DynamicsCfg {
            wind_mps: w,
            ..multicopter()
        };
        let mut v = Multicopter::new(&cfg, 0, [0.0, 0.0]);
        v.fly([0.0, 0.0], None, 1.0);
        assert!(dist(v.position(), [0.0, 0.0]) < 1e-9, "{:?}", v.position());
        v.fly([0.0, 20.0], None, 60.0);
        assert!(dist(v.position(), [0.0, 20.0]) < 0.01, "{:?}", v.position());
        // A vehicle whose integrator starts unaware (as after a wind change of w) is pushed
        // downwind first, then comes back: the push decays with the integrator.
        let mut fresh = Multicopter::new(&cfg, 0, [0.0, 0.0]);
        fresh.wind_est = [0.0, 0.0];
        fresh.air_vel = [0.0, 0.0];
        fresh.fly([0.0, 0.0], None, 2.0);
        let pushed = dist(fresh.position(), [0.0, 0.0]);
        assert!(pushed > 1.0, "pushed {pushed} m");
        let along = fresh.position()[0] * w[0] + fresh.position()[1] * w[1];
        assert!(along > 0.0, "downwind");
        fresh.fly([0.0, 0.0], None, 60.0);
        assert!(
            dist(fresh.position(), [0.0, 0.0]) < 0.05,
            "{:?}",
            fresh.position()
        );
    }

    #[test]
    fn report_noise_has_the_configured_statistics_and_is_seeded() {
        let cfg = DynamicsCfg {
            position_noise_m: 2.0,
            seed: 42,
            ..multicopter()
        };
        let truth = [100.0, -50.0];
        let mut v = Multicopter::new(&cfg, 1, truth);
        let n = 10_000;
        let (mut sum, mut sum2) = ([0.0; 2], [0.0; 2]);
        let mut reports = Vec::with_capacity(n);
        for _ in 0..n {
            let (p, vel) = v.report();
            assert_eq!(vel, [0.0, 0.0]);
            for i in 0..2 {
                sum[i] += p[i];
                sum2[i] += p[i] * p[i];
            }
            reports.push(p);
        }
        assert_eq!(v.position(), truth, "the true state is not noisy");
        for i in 0..2 {
            let mean = sum[i] / n as f64;
            let var = sum2[i] / n as f64 - mean * mean;
            let std = var.sqrt();
            assert!((mean - truth[i]).abs() < 0.1, "axis {i}: mean {mean}");
            assert!((std - 2.0).abs() < 0.1, "axis {i}: std {std}");
        }
        // Same seed and k: the same reports; another k or seed: others.
        let mut same = Multicopter::new(&cfg, 1, truth);
        let mut other_k = Multicopter::new(&cfg, 2, truth);
        let mut other_seed = Multicopter::new(
            &DynamicsCfg {
                seed: 43,
                ..cfg.clone()
            },
            1,
            truth,
        );
        let mut differ_k = 0;
        let mut differ_seed = 0;
        for r in reports.iter().take(100) {
            assert_eq!(same.report().0, *r);
            differ_k += usize::from(other_k.report().0 != *r);
            differ_seed += usize::from(other_seed.report().0 != *r);
        }
        assert_eq!(differ_k, 100);
        assert_eq!(differ_seed, 100);
    }

    #[test]
    fn gust_is_an_ou_process_with_the_configured_std_and_is_seeded() {
        let cfg = DynamicsCfg {
            gust_mps: 1.5,
            seed: 7,
            ..multicopter()
        };
        let mut v = Multicopter::new(&cfg, 0, [0.0, 0.0]);
        // 2000 s: about 500 correlation times, so the sample std is within a few percent.
        let (mut n, mut sum2, mut lag_prod) = (0usize, 0.0, 0.0);
        let lag_steps = 200; // 2 s at 0.01 s
        let mut history: Vec<f64> = Vec::new();
        for _ in 0..200_000 {
            v.fly([0.0, 0.0], None, 0.01);
            let g = v.gust[0];
            sum2 += g * g + v.gust[1] * v.gust[1];
            n += 2;
            if history.len() >= lag_steps {
                lag_prod += g * history[history.len() - lag_steps];
            }
            history.push(g);
        }
        let std = (sum2 / n as f64).sqrt();
        assert!((std - 1.5).abs() < 0.15, "gust std {std}");
        // Autocorrelation at one correlation time: exp(-1) = 0.37.
        let rho = lag_prod / (history.len() - lag_steps) as f64 / (std * std);
        assert!(
            (rho - (-1.0f64).exp()).abs() < 0.15,
            "autocorrelation {rho}"
        );
        // The vehicle is pushed around but holds near its setpoint.
        assert!(dist(v.position(), [0.0, 0.0]) < 10.0);
        // Deterministic per seed and k.
        let mut a = Multicopter::new(&cfg, 0, [0.0, 0.0]);
        let mut b = Multicopter::new(&cfg, 0, [0.0, 0.0]);
        let mut c = Multicopter::new(&cfg, 1, [0.0, 0.0]);
        a.fly([5.0, 5.0], None, 10.0);
        b.fly([5.0, 5.0], None, 10.0);
        c.fly([5.0, 5.0], None, 10.0);
        assert_eq!(a.position(), b.position());
        assert_ne!(a.position(), c.position());
    }

    #[test]
    fn feed_forward_velocity_is_tracked() {
        // A setpoint moving at 5 m/s east with that feed-forward: the vehicle ends up at the
        // setpoint's speed with no lagging error (the P term sees zero error at steady state).
        let cfg = multicopter();
        let mut v = Multicopter::new(&cfg, 0, [0.0, 0.0]);
        let mut sp = [0.0, 0.0];
        for _ in 0..3000 {
            // The setpoint of the interval is where it is at the interval's start.
            v.fly(sp, Some([5.0, 0.0]), 0.01);
            sp[0] += 5.0 * 0.01;
        }
        assert!((v.velocity()[0] - 5.0).abs() < 1e-3, "{:?}", v.velocity());
        assert!(
            dist(v.position(), sp) < 0.01,
            "{:?} vs {sp:?}",
            v.position()
        );
    }

    #[test]
    fn validate_names_the_field_and_value() {
        DynamicsCfg::default().validate().unwrap();
        multicopter().validate().unwrap();
        let cases: [(DynamicsCfg, &str, &str); 7] = [
            (
                DynamicsCfg {
                    lag_s: f64::NAN,
                    ..multicopter()
                },
                "lag_s",
                "NaN",
            ),
            (
                DynamicsCfg {
                    max_accel_mps2: -1.0,
                    ..multicopter()
                },
                "max_accel_mps2",
                "-1",
            ),
            (
                DynamicsCfg {
                    max_speed_mps: 0.0,
                    ..multicopter()
                },
                "max_speed_mps",
                "0",
            ),
            (
                DynamicsCfg {
                    position_gain: f64::INFINITY,
                    ..multicopter()
                },
                "position_gain",
                "inf",
            ),
            (
                DynamicsCfg {
                    gust_mps: -0.5,
                    ..multicopter()
                },
                "gust_mps",
                "-0.5",
            ),
            (
                DynamicsCfg {
                    position_noise_m: f64::NAN,
                    ..multicopter()
                },
                "position_noise_m",
                "NaN",
            ),
            (
                DynamicsCfg {
                    wind_mps: [1.0, f64::NAN],
                    ..multicopter()
                },
                "wind_mps",
                "NaN",
            ),
        ];
        for (cfg, field, value) in cases {
            let e = cfg.validate().unwrap_err();
            let msg = e.to_string();
            assert!(
                matches!(&e, DynamicsError::Field { field: f, .. } if *f == field),
                "{msg}"
            );
            assert!(msg.contains(field) && msg.contains(value), "{msg}");
        }
        for h in [0.0, -0.01, 0.2, f64::NAN] {
            let e = DynamicsCfg {
                substep_s: h,
                ..multicopter()
            }
            .validate()
            .unwrap_err();
            assert!(e.to_string().contains("substep_s"), "{e}");
        }
        DynamicsCfg {
            substep_s: 0.1,
            lag_s: 0.0,
            ..multicopter()
        }
        .validate()
        .unwrap();
    }

    #[test]
    fn presets_by_name() {
        let ideal = DynamicsCfg::preset("ideal", 9).unwrap();
        assert_eq!(
            ideal,
            DynamicsCfg {
                seed: 9,
                ..DynamicsCfg::default()
            }
        );
        let mild = DynamicsCfg::preset("mild", 9).unwrap();
        assert_eq!(mild.kind, DynamicsKind::Multicopter);
        assert_eq!(
            (mild.lag_s, mild.max_accel_mps2, mild.position_noise_m),
            (0.3, 8.0, 0.5)
        );
        assert_eq!(
            (mild.wind_mps, mild.gust_mps, mild.seed),
            ([0.0, 0.0], 0.0, 9)
        );
        let rough = DynamicsCfg::preset("rough", 1).unwrap();
        assert_eq!(rough.kind, DynamicsKind::Multicopter);
        assert_eq!(
            (rough.lag_s, rough.max_accel_mps2, rough.position_noise_m),
            (1.0, 4.0, 2.0)
        );
        assert_eq!((rough.wind_mps, rough.gust_mps), ([3.0, -2.0], 1.5));
        for name in PRESETS {
            DynamicsCfg::preset(name, 0).unwrap().validate().unwrap();
        }
        let e = DynamicsCfg::preset("stormy", 0).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("stormy"), "{msg}");
        for name in PRESETS {
            assert!(msg.contains(name), "{msg}");
        }
    }

    #[test]
    fn rough_preset_still_flies_to_its_setpoint() {
        // Lag 1 s, 4 m/s², wind and gust: after a minute hovering 200 m away it is within a few
        // metres of it: the integrator cancels the steady wind, the gust (1.5 m/s, 2 s) wanders.
        let cfg = DynamicsCfg::preset("rough", 5).unwrap();
        let mut v = Multicopter::new(&cfg, 0, [0.0, 0.0]);
        v.fly([200.0, 0.0], None, 60.0);
        assert!(dist(v.position(), [200.0, 0.0]) < 5.0, "{:?}", v.position());
    }

    #[test]
    fn config_from_toml_defaults_and_refuses_unknown_fields() {
        let cfg: DynamicsCfg =
            toml::from_str("kind = \"multicopter\"\nlag_s = 0.5\nwind_mps = [1.0, 2.0]\n").unwrap();
        assert_eq!(
            cfg,
            DynamicsCfg {
                kind: DynamicsKind::Multicopter,
                lag_s: 0.5,
                wind_mps: [1.0, 2.0],
                ..DynamicsCfg::default()
            }
        );
        assert!(toml::from_str::<DynamicsCfg>("lag = 0.5\n").is_err());
        assert!(toml::from_str::<DynamicsCfg>("kind = \"fixedwing\"\n").is_err());
        let back: DynamicsCfg = toml::from_str(&toml::to_string(&cfg).unwrap()).unwrap();
        assert_eq!(back, cfg);
    }
}
