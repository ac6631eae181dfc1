//! Non-learning policies, as decentralised agents: each UAV decides from its own observation
//! (eq. 25) and the static scenario a deployment knows in advance (ED positions, CS, area,
//! quota, start positions), so a gateway node can fly them exactly as the episode runner does.

use std::f64::consts::PI;

use nalgebra::Vector2;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rstar::primitives::GeomWithData;
use rstar::RTree;

use crate::action::Action;
use crate::config::DistanceKind;
use crate::env::Model;
use crate::mobility;
use crate::rng::{self, Purpose};

/// One UAV's decision maker.
pub trait AgentPolicy: Send {
    /// Short name, for logs and summaries.
    fn name(&self) -> &'static str;
    /// Clears the agent's memory at the start of episode `episode`.
    fn reset(&mut self, episode: u64);
    /// This UAV's action from its own observation o_u[t].
    fn act(&mut self, obs: &[f32]) -> Action;
}

/// The built-in policies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BuiltinPolicy {
    Random,
    Heuristic,
}

impl std::str::FromStr for BuiltinPolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "random" => Ok(BuiltinPolicy::Random),
            "heuristic" => Ok(BuiltinPolicy::Heuristic),
            other => Err(format!(
                "unknown built-in policy `{other}` (random, heuristic)"
            )),
        }
    }
}

/// One agent of a built-in policy for UAV `uav` of environment `env_index`.
pub fn builtin_agent(
    kind: BuiltinPolicy,
    model: &Model,
    env_index: u64,
    uav: usize,
) -> Box<dyn AgentPolicy> {
    match kind {
        BuiltinPolicy::Random => Box::new(RandomAgent::new(model, env_index, uav)),
        BuiltinPolicy::Heuristic => Box::new(HeuristicAgent::new(model, uav)),
    }
}

/// The agents of a built-in policy for every UAV of environment `env_index` (the heuristic's
/// plan computed once for all of them).
pub fn builtin_agents(
    kind: BuiltinPolicy,
    model: &Model,
    env_index: u64,
) -> Vec<Box<dyn AgentPolicy>> {
    let n = model.n_uavs();
    match kind {
        BuiltinPolicy::Random => (0..n)
            .map(|u| Box::new(RandomAgent::new(model, env_index, u)) as Box<dyn AgentPolicy>)
            .collect(),
        BuiltinPolicy::Heuristic => {
            let plan = HeuristicPlan::new(model);
            (0..n)
                .map(|u| {
                    Box::new(HeuristicAgent::with_plan(model, &plan, u)) as Box<dyn AgentPolicy>
                })
                .collect()
        }
    }
}

/// Uniformly random actions from the UAV's own stream (scenario seed, environment, episode, UAV).
#[derive(Debug, Clone)]
pub struct RandomAgent {
    nvec: [usize; 4],
    seed: u64,
    env_index: u64,
    uav: usize,
    rng: ChaCha8Rng,
}

impl RandomAgent {
    /// The random agent of UAV `uav`.
    pub fn new(model: &Model, env_index: u64, uav: usize) -> Self {
        let seed = model.scenario.seed;
        RandomAgent {
            nvec: model.actions.nvec,
            seed,
            env_index,
            uav,
            rng: rng::stream(seed, Purpose::RandomPolicy, env_index, 0, uav as u64),
        }
    }
}

impl AgentPolicy for RandomAgent {
    fn name(&self) -> &'static str {
        "random"
    }
    fn reset(&mut self, episode: u64) {
        self.rng = rng::stream(
            self.seed,
            Purpose::RandomPolicy,
            self.env_index,
            episode,
            self.uav as u64,
        );
    }
    fn act(&mut self, _obs: &[f32]) -> Action {
        let [a, b, c, d] = self.nvec;
        Action {
            direction: self.rng.gen_range(0..a),
            speed: self.rng.gen_range(0..b),
            sf: self.rng.gen_range(0..c),
            tp: self.rng.gen_range(0..d),
        }
    }
}

/// The plan every heuristic agent computes alike from the static scenario: where each UAV
/// hovers, when it leaves, and where near the CS it ends.
/// An ED in the heuristic's spatial index: its position and index.
type EdPoint = GeomWithData<[f64; 2], usize>;

fn ed_point(eds: &[Vector2<f64>], v: usize) -> EdPoint {
    GeomWithData::new([eds[v].x, eds[v].y], v)
}

/// An R*-tree of the EDs, for nearest-first searches.
fn ed_tree(eds: &[Vector2<f64>]) -> RTree<EdPoint> {
    RTree::bulk_load((0..eds.len()).map(|v| ed_point(eds, v)).collect())
}

/// The (at most) `k` EDs of `tree` nearest to `p` within the horizontal `radius`, as
/// (distance, index), nearest first and ties by index: exactly what sorting a scan of them by
/// distance gives, distances computed as `(ed - p).norm()`. The tree only proposes candidates,
/// nearest first; candidates within a relative 1e-9 of the k-th are all taken, so that a
/// rounding difference in the tree's squared distances cannot change the set.
fn nearest_unclaimed(
    tree: &RTree<EdPoint>,
    eds: &[Vector2<f64>],
    p: &Vector2<f64>,
    radius: f64,
    k: usize,
    out: &mut Vec<(f64, usize)>,
) {
    out.clear();
    if k == 0 {
        return;
    }
    let stop_2 = radius * radius * (1.0 + 1e-9);
    let mut kth_2 = f64::INFINITY;
    for (ed, d_2) in tree.nearest_neighbor_iter_with_distance_2(&[p.x, p.y]) {
        if d_2 > stop_2 || d_2 > kth_2 * (1.0 + 1e-9) {
            break;
        }
        let v = ed.data;
        let d = (eds[v] - p).norm();
        if d <= radius {
            out.push((d, v));
            if out.len() == k {
                kth_2 = d_2;
            }
        }
    }
    out.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    out.truncate(k);
}

#[derive(Debug, Clone, PartialEq)]
pub struct HeuristicPlan {
    pub hover: Vec<Vector2<f64>>,
    /// Step at which each UAV leaves its hover point for the CS.
    pub leave_at: Vec<usize>,
    /// End point of each UAV: within the arrival radius, at least D_safe from the others.
    pub home: Vec<Vector2<f64>>,
}

/// Angle between two directions, in [0, pi].
fn angle_between(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    let d = (a.y.atan2(a.x) - b.y.atan2(b.x)).rem_euclid(2.0 * PI);
    d.min(2.0 * PI - d)
}

impl HeuristicPlan {
    /// Greedy plan: UAV by UAV, hover over the grid point that covers the most EDs not yet
    /// claimed (up to the quota), reachable inside the cone and with time to reach the CS;
    /// claim its nearest EDs; leave just in time to reach the CS.
    pub fn new(model: &Model) -> Self {
        let sc = &model.scenario;
        let n = model.n_uavs();
        let cs = model.mobility.cs;
        let h = sc.uav.altitude_m;
        let r = sc.association.r_comm_m;
        let radius = match sc.association.range_distance {
            DistanceKind::ThreeD => (r * r - h * h).max(0.0).sqrt(),
            DistanceKind::Horizontal => r,
        };
        let v_max = model.mobility.max_feasible_speed_mps();
        let half_cone = sc.mobility.cone_deg.to_radians() / 2.0;
        let total_s = sc.time.t_total_s;
        // For the time budget: the end points seen from the starts (the model's own).
        let home = &model.home;
        // The unclaimed EDs, for the nearest-first searches.
        let mut unclaimed = ed_tree(&model.eds);
        let quota = sc.association.quota;
        let mut near: Vec<(f64, usize)> = Vec::with_capacity(quota);
        let grid = 40usize;
        let mut hover = Vec::with_capacity(n);
        let mut leave_at = Vec::with_capacity(n);
        for u in 0..n {
            let s = model.starts[u];
            let mut best: Option<(usize, f64, Vector2<f64>)> = None;
            for i in 0..=grid {
                for j in 0..=grid {
                    let p = Vector2::new(
                        sc.area.x_max_m * i as f64 / grid as f64,
                        sc.area.y_max_m * j as f64 / grid as f64,
                    );
                    let go = p - s;
                    if go.norm() > 1e-9 {
                        if angle_between(&go, &(cs - s)) > half_cone {
                            continue;
                        }
                        if (cs - p).norm() > 1e-9 && angle_between(&go, &(cs - p)) > half_cone {
                            continue;
                        }
                    }
                    let flight = (go.norm() + (home[u] - p).norm()) / v_max.max(1e-9);
                    if flight + 10.0 * model.mobility.dt_s > total_s {
                        continue;
                    }
                    nearest_unclaimed(&unclaimed, &model.eds, &p, radius, quota, &mut near);
                    let count = near.len();
                    let cost = near.iter().map(|x| x.0).sum::<f64>() + 1e-3 * (cs - p).norm();
                    let better = match &best {
                        None => true,
                        Some((c, k, _)) => count > *c || (count == *c && cost < *k),
                    };
                    if better {
                        best = Some((count, cost, p));
                    }
                }
            }
            let p = best.map_or(s, |b| b.2);
            nearest_unclaimed(&unclaimed, &model.eds, &p, radius, quota, &mut near);
            for &(_, v) in &near {
                unclaimed.remove(&ed_point(&model.eds, v));
            }
            hover.push(p);
        }
        // The CS's landing slots (the model's end points, which the return guard flies to as
        // well), and the return guard's rule for when to leave: the steps the vehicle needs
        // from the hover point (at rest) with the scenario's dynamics, its margin, and 8 more.
        let home = model.home.clone();
        for (u, p) in hover.iter().enumerate() {
            let need = model.steps_home(u, p, &Vector2::zeros(), &sc.dynamics);
            let margin =
                crate::env::guard_margin_steps(sc.mobility.return_margin_steps, need, &sc.dynamics)
                    .max(8);
            leave_at.push(sc.time.steps.saturating_sub(need.saturating_add(margin)));
        }
        HeuristicPlan {
            hover,
            leave_at,
            home,
        }
    }
}

/// A heuristic a competent engineer would write: fly to the planned hover point over the densest
/// unclaimed EDs, hover there serving, leave in time to reach the CS; per gateway, a spreading
/// factor offset by the UAV index (gateways on distinct SFs do not interfere, eq. 19) raised
/// until every associated ED decodes, and the lowest transmit power at which they all decode.
#[derive(Debug, Clone)]
pub struct HeuristicAgent {
    uav: usize,
    t: usize,
    hover: Vector2<f64>,
    home: Vector2<f64>,
    leave_at: usize,
    mobility: mobility::Mobility,
    obs: crate::observation::ObservationLayout,
    thresholds_db: Vec<f64>,
    tp_dbm: Vec<f64>,
    noise_dbm: f64,
    /// The vehicle's dynamics, for the speed it can still stop from (reading 18).
    dynamics: crate::dynamics::DynamicsCfg,
}

impl HeuristicAgent {
    /// The heuristic agent of UAV `uav`.
    pub fn new(model: &Model, uav: usize) -> Self {
        Self::with_plan(model, &HeuristicPlan::new(model), uav)
    }

    /// The agent of UAV `uav` following `plan` (the plan of `model`).
    pub fn with_plan(model: &Model, plan: &HeuristicPlan, uav: usize) -> Self {
        let sc = &model.scenario;
        HeuristicAgent {
            uav,
            t: 0,
            hover: plan.hover[uav],
            home: plan.home[uav],
            leave_at: plan.leave_at[uav],
            mobility: model.mobility.clone(),
            obs: model.obs.clone(),
            thresholds_db: sc.lora.snr_threshold_db.clone(),
            tp_dbm: sc.lora.tp_dbm.clone(),
            noise_dbm: sc.channel.noise_dbm,
            dynamics: sc.dynamics.clone(),
        }
    }

    /// SF and TP indices: SF tried from the UAV's own offset upwards, the first at which every
    /// observed ED decodes at some TP, with the lowest such TP.
    fn lora(&self, obs: &[f32]) -> (usize, usize) {
        let gains: Vec<f64> = self.obs.observed_eds(obs).map(|(_, g)| g).collect();
        let n_sf = self.thresholds_db.len();
        let worst = gains.iter().copied().fold(f64::INFINITY, f64::min);
        let start = self.uav % n_sf;
        let order = (start..n_sf).chain(0..start);
        for sf in order {
            for (tp, &p) in self.tp_dbm.iter().enumerate() {
                if gains.is_empty() || p + worst - self.noise_dbm >= self.thresholds_db[sf] {
                    return (sf, tp);
                }
            }
        }
        // Nothing decodes every ED: the most robust setting.
        let most_robust_sf = (0..n_sf)
            .min_by(|&a, &b| self.thresholds_db[a].total_cmp(&self.thresholds_db[b]))
            .unwrap_or(0);
        let loudest = (0..self.tp_dbm.len())
            .max_by(|&a, &b| self.tp_dbm[a].total_cmp(&self.tp_dbm[b]))
            .unwrap_or(0);
        (most_robust_sf, loudest)
    }
}

impl AgentPolicy for HeuristicAgent {
    fn name(&self) -> &'static str {
        "heuristic"
    }
    fn reset(&mut self, _episode: u64) {
        self.t = 0;
    }
    fn act(&mut self, obs: &[f32]) -> Action {
        let pos = self.obs.own_position(obs);
        let target = if self.t >= self.leave_at {
            self.home
        } else {
            self.hover
        };
        // No faster than the vehicle can stop from before the target (with the flown step's
        // velocity feed-forward a full-speed last move would overshoot by v² / 2a); any speed
        // for an ideal vehicle.
        let cap = crate::dynamics::stopping_speed(
            &self.dynamics,
            (target - pos).norm(),
            self.mobility.dt_s,
        );
        let (direction, speed) = self.mobility.best_move_within(&pos, &target, cap);
        let (sf, tp) = self.lora(obs);
        self.t += 1;
        Action {
            direction,
            speed,
            sf,
            tp,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The scan the spatial index replaces: every unclaimed ED within `radius`, sorted by
    /// distance (stable: ties by index), the first `k`.
    fn scan(
        eds: &[Vector2<f64>],
        claimed: &[bool],
        p: &Vector2<f64>,
        radius: f64,
        k: usize,
    ) -> Vec<(f64, usize)> {
        let mut near: Vec<(f64, usize)> = eds
            .iter()
            .enumerate()
            .filter(|(v, g)| !claimed[*v] && (*g - p).norm() <= radius)
            .map(|(v, g)| ((g - p).norm(), v))
            .collect();
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        near.truncate(k);
        near
    }

    proptest! {
        /// EDs on a coarse lattice (so that many distances tie exactly, some EDs coincide),
        /// claimed in random order: the index gives the scan's (distance, index) list, bit for
        /// bit, at lattice and off-lattice points, for radii at and around lattice distances.
        #[test]
        fn nearest_unclaimed_equals_the_scan(
            cells in prop::collection::vec((0u32..12, 0u32..12), 0..150),
            queries in prop::collection::vec((0u32..48, 0u32..48, 0u32..40), 1..20),
            k in 0usize..20,
            claim_every in 1usize..5,
        ) {
            let eds: Vec<Vector2<f64>> = cells
                .iter()
                .map(|&(i, j)| Vector2::new(f64::from(i) * 25.0, f64::from(j) * 25.0))
                .collect();
            let mut tree = ed_tree(&eds);
            let mut claimed = vec![false; eds.len()];
            let mut out = Vec::new();
            for (n, &(x, y, r)) in queries.iter().enumerate() {
                let p = Vector2::new(f64::from(x) * 6.25, f64::from(y) * 6.25);
                let radius = f64::from(r) * 12.5;
                nearest_unclaimed(&tree, &eds, &p, radius, k, &mut out);
                let want = scan(&eds, &claimed, &p, radius, k);
                let bits = |l: &[(f64, usize)]| -> Vec<(u64, usize)> {
                    l.iter().map(|&(d, v)| (d.to_bits(), v)).collect()
                };
                prop_assert_eq!(bits(&out), bits(&want), "query {} at {:?} r {}", n, p, radius);
                if n % claim_every == 0 {
                    for &(_, v) in &want {
                        claimed[v] = true;
                        tree.remove(&ed_point(&eds, v));
                    }
                }
            }
        }
    }
}
