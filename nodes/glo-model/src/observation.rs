//! The per-agent observation o_u[t] (eq. 25, "observation space" of Sec. V) and the global state
//! s[t] of the centralised critic, as fixed-size normalised vectors (readings 10 and 11).
//!
//! The same builder serves the training environment and a deployed gateway: it takes only what
//! UAV u can observe (its own pose and propulsion power, its associated EDs' positions and gains,
//! the other UAVs' positions, the mission clock).

use nalgebra::Vector2;
use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::config::Scenario;

/// The newest version of the observation layout; bump it whenever the layout or a
/// normalisation changes. A scenario picks its version with `observation.version`.
pub const OBSERVATION_VERSION: u32 = 2;

/// Features of one associated-ED slot: x, y, gain, present.
pub const ED_SLOT: usize = 4;
/// Features of one neighbour slot: x, y, present.
pub const NEIGHBOUR_SLOT: usize = 3;

/// One named block of the observation vector.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Field {
    pub name: String,
    pub offset: usize,
    pub len: usize,
    /// How the raw value is normalised.
    pub normalisation: String,
}

/// Where each feature of o_u sits, and how it is normalised.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservationLayout {
    pub version: u32,
    pub n_uavs: usize,
    /// Lambda_max: number of ED slots.
    pub ed_slots: usize,
    pub mission_clock: bool,
    pub area: [f64; 2],
    pub cs: [f64; 2],
    pub p_max_w: f64,
    pub gain_db_center: f64,
    pub gain_db_scale: f64,
    pub sensing_radius_m: f64,
    pub steps: usize,
    /// Std-dev of the noise added to observed gain features (0: none).
    pub gain_noise_std: f64,
    /// v2 blocks (all off under version 1): relative neighbour slots, time slack, CS vector,
    /// ED map of `ed_map_cells` x `ed_map_cells` cells of `ed_map_cell_m`.
    pub time_slack: bool,
    pub slack_scale_steps: f64,
    pub cs_vector: bool,
    /// The CS vector block points to the UAV's landing slot (`write_home_vector`).
    pub home_vector: bool,
    pub ed_map_cells: usize,
    pub ed_map_cell_m: f64,
    /// Arrival radius of the CS and the longest feasible step (m), for the time slack.
    pub arrival_radius_m: f64,
    pub max_step_m: f64,
}

impl ObservationLayout {
    /// The layout of a scenario.
    pub fn new(sc: &Scenario) -> Self {
        let max_step_m = crate::mobility::Mobility::new(sc).max_feasible_speed_mps() * sc.dt();
        let o = &sc.observation;
        let v2 = o.version >= 2;
        ObservationLayout {
            version: o.version,
            time_slack: v2 && o.time_slack,
            slack_scale_steps: o.slack_scale_steps,
            cs_vector: v2 && o.cs_vector,
            home_vector: v2 && o.cs_vector && o.home_vector,
            ed_map_cells: if v2 { o.ed_map_cells } else { 0 },
            ed_map_cell_m: o.ed_map_cell_m,
            arrival_radius_m: sc.uav.arrival_radius_m,
            max_step_m,
            n_uavs: sc.uav.count,
            ed_slots: sc.association.quota,
            mission_clock: sc.observation.mission_clock,
            area: [sc.area.x_max_m, sc.area.y_max_m],
            cs: sc.uav.cs,
            p_max_w: sc.propulsion.p_max_w,
            gain_db_center: sc.observation.gain_db_center,
            gain_db_scale: sc.observation.gain_db_scale,
            sensing_radius_m: sc.observation.sensing_radius_m,
            steps: sc.time.steps,
            gain_noise_std: if sc.observation.noisy_gains {
                sc.observation.gain_noise_var.sqrt()
            } else {
                0.0
            },
        }
    }

    /// Offset of the first ED slot.
    pub const ED_OFFSET: usize = 5;

    /// Offset of the first neighbour slot.
    pub fn neighbour_offset(&self) -> usize {
        Self::ED_OFFSET + ED_SLOT * self.ed_slots
    }

    /// Offset of the mission clock feature (when on).
    pub fn clock_offset(&self) -> usize {
        self.neighbour_offset() + NEIGHBOUR_SLOT * (self.n_uavs - 1)
    }

    /// Offset of the time slack feature (v2, when on).
    pub fn slack_offset(&self) -> usize {
        self.clock_offset() + usize::from(self.mission_clock)
    }

    /// Offset of the CS vector block (v2, when on).
    pub fn cs_vector_offset(&self) -> usize {
        self.slack_offset() + usize::from(self.time_slack)
    }

    /// Offset of the ED map block (v2, when on).
    pub fn ed_map_offset(&self) -> usize {
        self.cs_vector_offset() + 3 * usize::from(self.cs_vector)
    }

    /// Whether the neighbour slots hold offsets from the UAV (v2) or absolute positions (v1).
    pub fn relative_neighbours(&self) -> bool {
        self.version >= 2
    }

    /// Length of o_u: 5 + 4 Lambda_max + 3 (U - 1) (+ 1 with the mission clock), and under v2
    /// (+ 1 time slack) (+ 3 CS vector) (+ N^2 ED map cells).
    pub fn dim(&self) -> usize {
        self.ed_map_offset() + self.ed_map_cells * self.ed_map_cells
    }

    /// Time slack of a UAV at `pos` at step t, in steps: T - t minus the steps it needs to
    /// reach the arrival radius of the CS at the fastest feasible speed (reading 17).
    pub fn time_slack_steps(&self, pos: &Vector2<f64>, t: usize) -> f64 {
        let d = (pos - Vector2::new(self.cs[0], self.cs[1])).norm();
        let need = crate::mobility::steps_to_cover(d - self.arrival_radius_m, self.max_step_m)
            .min(self.steps as f64);
        self.steps as f64 - t as f64 - need
    }

    /// Rewrites the CS vector block of `out` towards the UAV's landing slot `home` (reading 19)
    /// when the layout has `home_vector`; otherwise leaves `out` as it is.
    pub fn write_home_vector(&self, out: &mut [f32], pos: &Vector2<f64>, home: &Vector2<f64>) {
        if self.home_vector {
            self.write_target_vector(out, pos, home);
        }
    }

    /// The CS vector block towards `target`: the unit vector from `pos` and the distance over
    /// the area diagonal ([0, 0, 0] on it).
    fn write_target_vector(&self, out: &mut [f32], pos: &Vector2<f64>, target: &Vector2<f64>) {
        let d = target - pos;
        let n = d.norm();
        let o = self.cs_vector_offset();
        out[o] = 0.0;
        out[o + 1] = 0.0;
        if n > 1e-9 {
            out[o] = (d.x / n) as f32;
            out[o + 1] = (d.y / n) as f32;
        }
        out[o + 2] = (n / self.area[0].hypot(self.area[1])) as f32;
    }

    /// Writes the time slack feature (v2, when on) of `slack_steps` steps into an observation:
    /// slack / slack_scale_steps, clipped to [-1, 1]. (`write` fills it for ideal vehicles;
    /// with dynamics the caller puts `Model::time_slack_steps` there.)
    pub fn write_time_slack(&self, out: &mut [f32], slack_steps: f64) {
        if self.time_slack {
            let s = slack_steps / self.slack_scale_steps;
            out[self.slack_offset()] = s.clamp(-1.0, 1.0) as f32;
        }
    }

    /// The named blocks, for model cards and for anyone decoding an observation.
    pub fn fields(&self) -> Vec<Field> {
        let f = |name: &str, offset, len, norm: &str| Field {
            name: name.into(),
            offset,
            len,
            normalisation: norm.into(),
        };
        let mut v = vec![
            f("own_position", 0, 2, "2 q / area - 1"),
            f("propulsion_power", 2, 1, "P_prop / P_max"),
            f("cs_position", 3, 2, "2 q_cs / area - 1"),
            f(
                "associated_eds",
                Self::ED_OFFSET,
                ED_SLOT * self.ed_slots,
                "per slot [2 x / area - 1, 2 y / area - 1, (G_dB - gain_db_center) / gain_db_scale (+ noise), present], ED index order, zero-padded",
            ),
            if self.relative_neighbours() {
                f(
                    "neighbours",
                    self.neighbour_offset(),
                    NEIGHBOUR_SLOT * (self.n_uavs - 1),
                    "per slot [(x - x_u) / sensing_radius_m, (y - y_u) / sensing_radius_m, present] for other UAVs within sensing_radius_m, UAV index order, zero-padded",
                )
            } else {
                f(
                    "neighbours",
                    self.neighbour_offset(),
                    NEIGHBOUR_SLOT * (self.n_uavs - 1),
                    "per slot [2 x / area - 1, 2 y / area - 1, present] for other UAVs within sensing_radius_m, UAV index order, zero-padded",
                )
            },
        ];
        if self.mission_clock {
            v.push(f("remaining_time", self.clock_offset(), 1, "(T - t) / T"));
        }
        if self.time_slack {
            v.push(f(
                "time_slack",
                self.slack_offset(),
                1,
                "(T - t - ceil(max(0, d_cs - arrival_radius) / max_step)) / slack_scale_steps, clipped to [-1, 1]",
            ));
        }
        if self.home_vector {
            v.push(f(
                "home_vector",
                self.cs_vector_offset(),
                3,
                "[(x_h - x) / d_h, (y_h - y) / d_h, d_h / area diagonal] to the UAV's landing slot h ([0, 0, 0] on it)",
            ));
        } else if self.cs_vector {
            v.push(f(
                "cs_vector",
                self.cs_vector_offset(),
                3,
                "[(x_cs - x) / d_cs, (y_cs - y) / d_cs, d_cs / area diagonal] ([0, 0, 0] at the CS)",
            ));
        }
        if self.ed_map_cells > 0 {
            v.push(f(
                "ed_map",
                self.ed_map_offset(),
                self.ed_map_cells * self.ed_map_cells,
                "EDs per cell / quota, N x N cells of ed_map_cell_m centred on the UAV, row-major from the south-west cell (east fastest)",
            ));
        }
        v
    }

    /// Normalised coordinate: 2 x / x_max - 1.
    #[inline]
    pub fn norm_x(&self, x: f64) -> f32 {
        (2.0 * x / self.area[0] - 1.0) as f32
    }

    /// Normalised coordinate: 2 y / y_max - 1.
    #[inline]
    pub fn norm_y(&self, y: f64) -> f32 {
        (2.0 * y / self.area[1] - 1.0) as f32
    }

    /// Normalised gain: (G_dB - center) / scale.
    #[inline]
    pub fn norm_gain_db(&self, gain_db: f64) -> f32 {
        ((gain_db - self.gain_db_center) / self.gain_db_scale) as f32
    }

    /// The gain in dB of a normalised gain feature (inverse of `norm_gain_db`).
    #[inline]
    pub fn denorm_gain_db(&self, feature: f32) -> f64 {
        feature as f64 * self.gain_db_scale + self.gain_db_center
    }

    /// The position of a pair of normalised coordinates (inverse of `norm_x`, `norm_y`).
    #[inline]
    pub fn denorm_position(&self, fx: f32, fy: f32) -> Vector2<f64> {
        Vector2::new(
            (fx as f64 + 1.0) * self.area[0] / 2.0,
            (fy as f64 + 1.0) * self.area[1] / 2.0,
        )
    }

    /// Whether a UAV at `pos` senses one at `q`: within the sensing radius plus `margin_m`
    /// (eq. 25's neighbour block, margin 0; the sim's `/uavN/neighbours` adds one step of flight).
    pub fn senses(&self, pos: &Vector2<f64>, q: &Vector2<f64>, margin_m: f64) -> bool {
        let r = self.sensing_radius_m + margin_m;
        (q - pos).norm_squared() <= r * r
    }

    /// Writes o_u[t] (eq. 25) into `out` (length `dim()`): own position, propulsion power kappa_u,
    /// CS, up to Lambda_max associated EDs `(position, gain in dB)`, the other UAVs
    /// (`others`, all of them: those beyond the sensing radius are left out here), and the
    /// remaining time; under v2 also the time slack, the CS vector and the map of the ED layout
    /// `ed_layout` (reading 17). With `noise`, N(0, sigma_G^2) is added to each present gain
    /// feature.
    #[allow(clippy::too_many_arguments)]
    pub fn write<R: Rng>(
        &self,
        out: &mut [f32],
        pos: &Vector2<f64>,
        p_prop_w: f64,
        t: usize,
        eds: impl Iterator<Item = (Vector2<f64>, f64)>,
        others: impl Iterator<Item = Vector2<f64>>,
        ed_layout: &[Vector2<f64>],
        noise: Option<&mut R>,
    ) {
        debug_assert_eq!(out.len(), self.dim());
        out.fill(0.0);
        out[0] = self.norm_x(pos.x);
        out[1] = self.norm_y(pos.y);
        out[2] = (p_prop_w / self.p_max_w) as f32;
        out[3] = self.norm_x(self.cs[0]);
        out[4] = self.norm_y(self.cs[1]);
        let mut n_eds = 0;
        for (g, gain_db) in eds.take(self.ed_slots) {
            let o = Self::ED_OFFSET + ED_SLOT * n_eds;
            out[o] = self.norm_x(g.x);
            out[o + 1] = self.norm_y(g.y);
            out[o + 2] = self.norm_gain_db(gain_db);
            out[o + 3] = 1.0;
            n_eds += 1;
        }
        if let Some(rng) = noise {
            if self.gain_noise_std > 0.0 {
                let normal = Normal::new(0.0, self.gain_noise_std).expect("std is finite and >= 0");
                for k in 0..n_eds {
                    out[Self::ED_OFFSET + ED_SLOT * k + 2] += normal.sample(rng) as f32;
                }
            }
        }
        let base = self.neighbour_offset();
        let mut k = 0;
        for q in others {
            if k + 1 >= self.n_uavs {
                break;
            }
            if self.senses(pos, &q, 0.0) {
                let o = base + NEIGHBOUR_SLOT * k;
                if self.relative_neighbours() {
                    out[o] = ((q.x - pos.x) / self.sensing_radius_m) as f32;
                    out[o + 1] = ((q.y - pos.y) / self.sensing_radius_m) as f32;
                } else {
                    out[o] = self.norm_x(q.x);
                    out[o + 1] = self.norm_y(q.y);
                }
                out[o + 2] = 1.0;
                k += 1;
            }
        }
        if self.mission_clock {
            out[self.clock_offset()] = (self.steps.saturating_sub(t)) as f32 / self.steps as f32;
        }
        if self.time_slack {
            self.write_time_slack(out, self.time_slack_steps(pos, t));
        }
        if self.cs_vector {
            self.write_target_vector(out, pos, &Vector2::new(self.cs[0], self.cs[1]));
        }
        if self.ed_map_cells > 0 {
            self.write_ed_map(&mut out[self.ed_map_offset()..], pos, ed_layout);
        }
    }

    /// The ED map block: counts of `ed_layout` in N x N cells of `ed_map_cell_m` centred on
    /// `pos`, each over the quota Lambda_max (row-major from the south-west cell).
    fn write_ed_map(&self, out: &mut [f32], pos: &Vector2<f64>, ed_layout: &[Vector2<f64>]) {
        let n = self.ed_map_cells;
        let c = self.ed_map_cell_m;
        let half = n as f64 * c / 2.0;
        let w = 1.0 / self.ed_slots.max(1) as f32;
        let cells = n as f64;
        for g in ed_layout {
            // Cell (floor(fx), floor(fy)); for fx >= 0, floor(fx) < n exactly when fx < n,
            // and the cast truncates as floor does (no libm call per ED).
            let fx = (g.x - pos.x + half) / c;
            let fy = (g.y - pos.y + half) / c;
            if fx >= 0.0 && fy >= 0.0 && fx < cells && fy < cells {
                out[fy as usize * n + fx as usize] += w;
            }
        }
    }

    /// Own position of an observation (decoded).
    pub fn own_position(&self, obs: &[f32]) -> Vector2<f64> {
        self.denorm_position(obs[0], obs[1])
    }

    /// The (position, gain dB) of each present ED slot of an observation (decoded).
    pub fn observed_eds<'a>(
        &'a self,
        obs: &'a [f32],
    ) -> impl Iterator<Item = (Vector2<f64>, f64)> + 'a {
        (0..self.ed_slots).filter_map(move |k| {
            let o = Self::ED_OFFSET + ED_SLOT * k;
            (obs[o + 3] > 0.5).then(|| {
                (
                    self.denorm_position(obs[o], obs[o + 1]),
                    self.denorm_gain_db(obs[o + 2]),
                )
            })
        })
    }
}

/// Layout of the global state s[t] (reading 11).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StateLayout {
    pub n_uavs: usize,
    pub n_eds: usize,
}

impl StateLayout {
    /// Length of s[t]: 2U + 2V + U + UV + 2 + 1.
    pub fn dim(&self) -> usize {
        let (u, v) = (self.n_uavs, self.n_eds);
        2 * u + 2 * v + u + u * v + 3
    }

    /// Writes s[t]: all UAV positions, all ED positions, all propulsion powers, the gain matrix
    /// (normalised dB, row-major U x V, G_{u,v} in dB from `gain_db(u, v)`), the CS and t / T,
    /// normalised as in `ObservationLayout`.
    #[allow(clippy::too_many_arguments)]
    pub fn write(
        &self,
        obs: &ObservationLayout,
        out: &mut [f32],
        uavs: &[Vector2<f64>],
        eds: &[Vector2<f64>],
        p_prop_w: &[f64],
        gain_db: impl Fn(usize, usize) -> f64,
        t: usize,
    ) {
        debug_assert_eq!(out.len(), self.dim());
        let mut i = 0;
        for q in uavs.iter().chain(eds.iter()) {
            out[i] = obs.norm_x(q.x);
            out[i + 1] = obs.norm_y(q.y);
            i += 2;
        }
        for &p in p_prop_w {
            out[i] = (p / obs.p_max_w) as f32;
            i += 1;
        }
        for u in 0..self.n_uavs {
            for v in 0..self.n_eds {
                out[i] = obs.norm_gain_db(gain_db(u, v));
                i += 1;
            }
        }
        out[i] = obs.norm_x(obs.cs[0]);
        out[i + 1] = obs.norm_y(obs.cs[1]);
        out[i + 2] = t as f32 / obs.steps as f32;
    }
}
