//! Cone-constrained mobility (Sec. III-A, eqs. 1-7) and the constraint handling of Algorithm 2.

use nalgebra::Vector2;

use crate::config::Scenario;
use crate::propulsion;

/// The discretised movement tables and the constants of the constraints.
#[derive(Debug, Clone, PartialEq)]
pub struct Mobility {
    /// theta values in radians: -beta/2, -beta/2 + beta/N, ..., +beta/2.
    pub directions_rad: Vec<f64>,
    /// Speeds in m/s: 0, S_max/M, ..., S_max.
    pub speeds_mps: Vec<f64>,
    /// Whether each speed needs no more than P_max (the constraint below eq. 24).
    pub feasible: Vec<bool>,
    /// Propulsion power at each speed, W.
    pub power_w: Vec<f64>,
    pub dt_s: f64,
    pub area: [f64; 2],
    pub cs: Vector2<f64>,
    pub d_safe_m: f64,
    pub static_uavs: bool,
}

impl Mobility {
    /// The tables of a scenario.
    pub fn new(sc: &Scenario) -> Self {
        let m = &sc.mobility;
        let beta = m.cone_deg.to_radians();
        let directions_rad = (0..=m.direction_steps)
            .map(|i| -beta / 2.0 + beta * i as f64 / m.direction_steps as f64)
            .collect();
        let speeds_mps: Vec<f64> = (0..=m.speed_steps)
            .map(|i| sc.uav.s_max_mps * i as f64 / m.speed_steps as f64)
            .collect();
        let power_w: Vec<f64> = speeds_mps
            .iter()
            .map(|&s| propulsion::power(&sc.propulsion, s))
            .collect();
        let feasible = power_w
            .iter()
            .map(|&p| p <= sc.propulsion.p_max_w)
            .collect();
        Mobility {
            directions_rad,
            speeds_mps,
            feasible,
            power_w,
            dt_s: sc.dt(),
            area: [sc.area.x_max_m, sc.area.y_max_m],
            cs: Vector2::new(sc.uav.cs[0], sc.uav.cs[1]),
            d_safe_m: sc.uav.d_safe_m,
            static_uavs: sc.ablation.static_uavs,
        }
    }

    /// The fastest feasible speed index not above `speed` (P_max clamping, reading 7).
    pub fn clamp_speed(&self, speed: usize) -> usize {
        (0..=speed).rev().find(|&i| self.feasible[i]).unwrap_or(0)
    }

    /// The fastest feasible speed in m/s.
    pub fn max_feasible_speed_mps(&self) -> f64 {
        self.speeds_mps[self.clamp_speed(self.speeds_mps.len() - 1)]
    }
}

/// Heading theta_ref = atan2(y_cs - y, x_cs - x) - theta in radians (eq. 1 with atan2, reading 8).
pub fn heading(pos: &Vector2<f64>, cs: &Vector2<f64>, theta: f64) -> f64 {
    let d = cs - pos;
    d.y.atan2(d.x) - theta
}

/// Next position q + s dt (cos theta_ref, sin theta_ref) (eq. 2).
pub fn advance(pos: &Vector2<f64>, heading: f64, speed_mps: f64, dt_s: f64) -> Vector2<f64> {
    pos + Vector2::new(heading.cos(), heading.sin()) * (speed_mps * dt_s)
}

/// The position clipped to the area [0, x_max] x [0, y_max] (eqs. 4-5).
pub fn clip_to_area(p: Vector2<f64>, area: [f64; 2]) -> Vector2<f64> {
    Vector2::new(p.x.clamp(0.0, area[0]), p.y.clamp(0.0, area[1]))
}

/// Steps of `step_m` metres needed to cover `distance_m` (ceil; 0 for no distance, infinite
/// when the step is not positive): the flight time behind the return-to-home failsafe and the
/// time slack.
pub fn steps_to_cover(distance_m: f64, step_m: f64) -> f64 {
    if distance_m <= 0.0 {
        0.0
    } else if step_m <= 0.0 {
        f64::INFINITY
    } else {
        (distance_m / step_m).ceil()
    }
}

/// Horizontal distance d_{u,u'} between two UAVs (eq. 7).
pub fn uav_distance(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    (a - b).norm()
}

impl Mobility {
    /// Moves every UAV one step (eq. 2) in index order, enforcing eqs. 3-6 and P_max the way
    /// Algorithm 2 "reinitialises" a violating action: the speed is clamped to the fastest
    /// feasible one, positions are clipped to the area, and a move that would come closer than
    /// D_safe to another UAV (already moved ones at their new position) is slowed step by step,
    /// down to hovering. `speed_idx` is updated to the speed applied; `violated[u]` says whether
    /// u's requested move broke the safety distance.
    pub fn move_uavs(
        &self,
        pos: &mut [Vector2<f64>],
        direction_idx: &[usize],
        speed_idx: &mut [usize],
        violated: &mut [bool],
    ) {
        let n = pos.len();
        for u in 0..n {
            violated[u] = false;
            let mut s = if self.static_uavs {
                0
            } else {
                self.clamp_speed(speed_idx[u])
            };
            let h = heading(&pos[u], &self.cs, self.directions_rad[direction_idx[u]]);
            let here = pos[u];
            let next = loop {
                let cand =
                    clip_to_area(advance(&here, h, self.speeds_mps[s], self.dt_s), self.area);
                let safe = (0..n)
                    .filter(|&w| w != u)
                    .all(|w| uav_distance(&cand, &pos[w]) >= self.d_safe_m);
                if safe || s == 0 {
                    if !safe {
                        violated[u] = true;
                    }
                    break if safe { cand } else { here };
                }
                violated[u] = true;
                s = (0..s).rev().find(|&i| self.feasible[i]).unwrap_or(0);
            };
            pos[u] = next;
            speed_idx[u] = s;
        }
    }
}

impl Mobility {
    /// The setpoint of move (direction index `d`, speed index `s`) from `pos`: eq. 2 at the
    /// P_max-clamped speed (hovering for static UAVs), clipped to the area (eqs. 4-5), before
    /// the safety distance to other UAVs is enforced. `best_move` of this point gives the move
    /// back (what the sim node flies for a gateway's setpoint).
    pub fn setpoint(&self, pos: &Vector2<f64>, d: usize, s: usize) -> Vector2<f64> {
        let s = if self.static_uavs {
            0
        } else {
            self.clamp_speed(s)
        };
        let h = heading(pos, &self.cs, self.directions_rad[d]);
        clip_to_area(advance(pos, h, self.speeds_mps[s], self.dt_s), self.area)
    }

    /// The direction and speed indices whose move (eqs. 1-2, clipped to the area) ends closest
    /// to `target`; hovering when no move gets closer (ties: the slower move).
    pub fn best_move(&self, pos: &Vector2<f64>, target: &Vector2<f64>) -> (usize, usize) {
        self.best_move_within(pos, target, f64::INFINITY)
    }

    /// `best_move` among the speeds of at most `max_speed_mps` (the cone's moves, eqs. 1-2):
    /// the move that ends nearest `target` without flying faster than a vehicle can stop from.
    pub fn best_move_within(
        &self,
        pos: &Vector2<f64>,
        target: &Vector2<f64>,
        max_speed_mps: f64,
    ) -> (usize, usize) {
        let mid = self.directions_rad.len() / 2;
        let mut best = (mid, 0, (pos - target).norm());
        for (d, &theta) in self.directions_rad.iter().enumerate() {
            let h = heading(pos, &self.cs, theta);
            for (s, &speed) in self.speeds_mps.iter().enumerate().skip(1) {
                if !self.feasible[s] || speed > max_speed_mps {
                    continue;
                }
                let next = clip_to_area(advance(pos, h, speed, self.dt_s), self.area);
                let dist = (next - target).norm();
                if dist < best.2 - 1e-9 {
                    best = (d, s, dist);
                }
            }
        }
        (best.0, best.1)
    }

    /// Steps needed to fly from `pos` to `target` at the fastest feasible speed.
    pub fn steps_to(&self, pos: &Vector2<f64>, target: &Vector2<f64>) -> usize {
        let steps = steps_to_cover(
            (pos - target).norm(),
            self.max_feasible_speed_mps() * self.dt_s,
        );
        if steps.is_finite() {
            steps as usize
        } else {
            usize::MAX
        }
    }

    /// End points around the CS within the arrival radius, one per UAV (the CS's landing slots,
    /// reading 19): each ends on the side it arrives from (the bearing of `approach[u]` seen
    /// from the CS), at 0.6 x the arrival radius (closer when the reports are noisy: at most the
    /// radius less 3 sqrt(2) `position_noise_m` and 2 m, at least 2 D_safe), and UAVs arriving
    /// from similar sides are spread across their approach so that neighbouring end points are at least
    /// 2 D_safe + 4 `position_noise_m` apart (the reported positions of two vehicles hovering
    /// there then come within D_safe about once in 10^4 reports), or as far apart as the circle
    /// allows; the CS itself for a single UAV.
    pub fn home_points(
        &self,
        approach: &[Vector2<f64>],
        arrival_radius_m: f64,
        position_noise_m: f64,
    ) -> Vec<Vector2<f64>> {
        let n = approach.len();
        let cs = self.cs;
        if n <= 1 {
            return vec![cs; n];
        }
        let d_safe = self.d_safe_m;
        // Noisy reports land anywhere within about 3 sqrt(2) sigma of the slot: keep that (and
        // 2 m of gust wander) inside the arrival radius.
        let r = (0.6 * arrival_radius_m)
            .min(arrival_radius_m - 3.0 * std::f64::consts::SQRT_2 * position_noise_m - 2.0)
            .max(2.0 * d_safe);
        let half_sep = d_safe + 2.0 * position_noise_m;
        let min_gap =
            (2.0 * ((half_sep / r).min(1.0)).asin() * 1.05).min(std::f64::consts::TAU / n as f64);
        let bearing = |p: &Vector2<f64>| {
            let d = p - cs;
            if d.norm() < 1e-9 {
                0.0
            } else {
                d.y.atan2(d.x)
            }
        };
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| bearing(&approach[a]).total_cmp(&bearing(&approach[b])));
        let mut angle: Vec<f64> = order.iter().map(|&u| bearing(&approach[u])).collect();
        for k in 1..n {
            if angle[k] - angle[k - 1] < min_gap {
                angle[k] = angle[k - 1] + min_gap;
            }
        }
        // Centre the spread block on the mean of the approach bearings.
        let shift = order.iter().map(|&u| bearing(&approach[u])).sum::<f64>() / n as f64
            - angle.iter().sum::<f64>() / n as f64;
        let mut home = vec![cs; n];
        for (k, &u) in order.iter().enumerate() {
            let a = angle[k] + shift;
            home[u] = clip_to_area(cs + Vector2::new(a.cos(), a.sin()) * r, self.area);
        }
        home
    }
}
