//! UAV-ED association (Sec. III-C, Algorithm 1) and the ablation schemes.

use nalgebra::Vector2;
use rand::Rng;

use crate::channel::GainMatrix;
use crate::config::{AssociationCfg, AssociationScheme, DistanceKind, Scenario};
use crate::error::ModelError;
use crate::rng::{self, Purpose};
use rand_chacha::ChaCha8Rng;

/// Marks an ED that no UAV serves.
pub const UNASSOCIATED: i32 = -1;

/// The range test of Algorithm 1, line 5: ||q_u - g_v|| <= R_comm (3-D by default, reading 9).
#[inline]
pub fn in_range(
    cfg: &AssociationCfg,
    altitude_m: f64,
    uav: &Vector2<f64>,
    ed: &Vector2<f64>,
) -> bool {
    in_range_sq(cfg, altitude_m, (uav - ed).norm_squared())
}

/// The range test of Algorithm 1 on the squared horizontal distance `h2` = ||q_u - g_v||^2.
#[inline]
pub fn in_range_sq(cfg: &AssociationCfg, altitude_m: f64, h2: f64) -> bool {
    let d2 = match cfg.range_distance {
        DistanceKind::ThreeD => h2 + altitude_m * altitude_m,
        DistanceKind::Horizontal => h2,
    };
    d2 <= cfg.r_comm_m * cfg.r_comm_m
}

/// Gain-based association (Algorithm 1): EDs in index order each join the in-range UAV with
/// spare quota and the highest gain (ties: lowest index). Writes `out[v]` = UAV or -1 and
/// refuses a gain that is not finite and positive.
pub fn gain_based(
    cfg: &AssociationCfg,
    altitude_m: f64,
    gains: &GainMatrix,
    uavs: &[Vector2<f64>],
    eds: &[Vector2<f64>],
    load: &mut [usize],
    out: &mut [i32],
) -> Result<(), ModelError> {
    gain_based_among(cfg, altitude_m, gains, uavs, eds, None, load, out)
}

/// Algorithm 1 over the UAVs whose gateway is up (`up[u]`; `None`: all): the others take no
/// ED, and their EDs go to the remaining UAVs (re-association after a gateway loss).
#[allow(clippy::too_many_arguments)]
pub fn gain_based_among(
    cfg: &AssociationCfg,
    altitude_m: f64,
    gains: &GainMatrix,
    uavs: &[Vector2<f64>],
    eds: &[Vector2<f64>],
    up: Option<&[bool]>,
    load: &mut [usize],
    out: &mut [i32],
) -> Result<(), ModelError> {
    check_gains(gains, uavs.len(), eds.len())?;
    gain_based_with(
        cfg,
        altitude_m,
        uavs,
        eds,
        up,
        load,
        out,
        Ranking::Gains,
        |u, v| gains.get_db(u, v),
    );
    Ok(())
}

/// Refuses a gain matrix that is not `n_uavs` x `n_eds`, or with an entry that is not finite
/// (G not finite and positive), naming the first in Algorithm 1's order (EDs outer, UAVs
/// inner), wherever it is.
pub fn check_gains(gains: &GainMatrix, n_uavs: usize, n_eds: usize) -> Result<(), ModelError> {
    if gains.n_uavs != n_uavs || gains.n_eds != n_eds || gains.db.len() != n_uavs * n_eds {
        return Err(ModelError::Shape {
            what: "gain matrix (UAVs x EDs)",
            expected: n_uavs * n_eds,
            got: gains.db.len(),
        });
    }
    for v in 0..gains.n_eds {
        for u in 0..gains.n_uavs {
            if !gains.get_db(u, v).is_finite() {
                return Err(ModelError::BadGain {
                    uav: u,
                    ed: v,
                    value: gains.get(u, v),
                });
            }
        }
    }
    Ok(())
}

/// How Algorithm 1 ranks the eligible UAVs of an ED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ranking {
    /// By G_{u,v}, every eligible UAV's gain asked for.
    Gains,
    /// By distance first: the gain falls strictly with the 3-D distance at this altitude
    /// (`channel::gain_falls_with_distance`), so only UAVs within a relative 1e-6 of the
    /// nearest one's squared distance can have the highest gain, and their gains are asked for
    /// only when there are several (the exact comparison, ties to the lowest index). A factor
    /// 1 + 1e-6 in squared distance is >= 4e-6 dB of path loss (eq. 10's log term alone),
    /// millions of times the rounding of a computed gain, so the result is the same bit for
    /// bit as ranking by gains.
    Distance { altitude_m: f64 },
}

/// Relative margin in squared 3-D distance within which `Ranking::Distance` compares gains.
const DISTANCE_TIE: f64 = 1e-6;

/// Algorithm 1 with the gains G_{u,v} in dB taken from `gain_db(u, v)`, which is asked only
/// for UAVs that are eligible for ED v (gateway up, quota left, in R_comm) and, under
/// `Ranking::Distance`, only to break a near tie in distance; never once every gateway is
/// full. The same assignment as [`gain_based_among`] on the full matrix, bit for bit.
#[allow(clippy::too_many_arguments)]
pub fn gain_based_with(
    cfg: &AssociationCfg,
    altitude_m: f64,
    uavs: &[Vector2<f64>],
    eds: &[Vector2<f64>],
    up: Option<&[bool]>,
    load: &mut [usize],
    out: &mut [i32],
    ranking: Ranking,
    mut gain_db: impl FnMut(usize, usize) -> f64,
) {
    let is_up = |u: usize| up.map_or(true, |m| m.get(u).copied().unwrap_or(true));
    load.iter_mut().for_each(|l| *l = 0);
    // The UAVs that can still take an ED (gateway up, quota left), in index order, and their
    // positions side by side; once none is left, every remaining ED stays unassociated.
    let mut open: Vec<usize> = (0..uavs.len())
        .filter(|&u| is_up(u) && cfg.quota > 0)
        .collect();
    let mut open_at: Vec<Vector2<f64>> = open.iter().map(|&u| uavs[u]).collect();
    // Eligible UAVs of one ED (slots in `open`) with their squared 3-D distance.
    let mut near: Vec<(usize, f64)> = Vec::with_capacity(open.len());
    for (v, ed) in eds.iter().enumerate() {
        if open.is_empty() {
            out[v..].iter_mut().for_each(|a| *a = UNASSOCIATED);
            return;
        }
        // The slot in `open` of the UAV ED v joins.
        let mut best: Option<usize> = None;
        match ranking {
            Ranking::Gains => {
                let mut best_gain = f64::NEG_INFINITY;
                for (k, q) in open_at.iter().enumerate() {
                    if in_range(cfg, altitude_m, q, ed) {
                        // In dB: the same order as the linear gains.
                        let g = gain_db(open[k], v);
                        if g > best_gain {
                            best = Some(k);
                            best_gain = g;
                        }
                    }
                }
            }
            Ranking::Distance { altitude_m: h } => {
                near.clear();
                let mut nearest = f64::INFINITY;
                for (k, q) in open_at.iter().enumerate() {
                    let h2 = (q - ed).norm_squared();
                    if in_range_sq(cfg, altitude_m, h2) {
                        // As the gain sees it: horizontal squared distance plus H^2.
                        let d2 = h2 + h * h;
                        nearest = nearest.min(d2);
                        near.push((k, d2));
                    }
                }
                let band = nearest * (1.0 + DISTANCE_TIE);
                let mut within = near.iter().filter(|&&(_, d2)| d2 <= band);
                if let Some(&(first, _)) = within.next() {
                    best = Some(first);
                    let mut rest = within.peekable();
                    if rest.peek().is_some() {
                        let mut best_gain = gain_db(open[first], v);
                        for &(k, _) in rest {
                            let g = gain_db(open[k], v);
                            if g > best_gain {
                                best = Some(k);
                                best_gain = g;
                            }
                        }
                    }
                }
            }
        }
        out[v] = match best {
            Some(k) => {
                let u = open[k];
                load[u] += 1;
                if load[u] == cfg.quota {
                    open.remove(k);
                    open_at.remove(k);
                }
                u as i32
            }
            None => UNASSOCIATED,
        };
    }
}

/// Random association (ablation): EDs in index order each join a uniformly drawn UAV among the
/// in-range ones with spare quota.
pub fn random<R: Rng>(
    cfg: &AssociationCfg,
    altitude_m: f64,
    uavs: &[Vector2<f64>],
    eds: &[Vector2<f64>],
    rng: &mut R,
    load: &mut [usize],
    out: &mut [i32],
) {
    random_among(cfg, altitude_m, uavs, eds, None, rng, load, out)
}

/// Random association over the UAVs whose gateway is up (`up[u]`; `None`: all).
#[allow(clippy::too_many_arguments)]
pub fn random_among<R: Rng>(
    cfg: &AssociationCfg,
    altitude_m: f64,
    uavs: &[Vector2<f64>],
    eds: &[Vector2<f64>],
    up: Option<&[bool]>,
    rng: &mut R,
    load: &mut [usize],
    out: &mut [i32],
) {
    let is_up = |u: usize| up.map_or(true, |m| m.get(u).copied().unwrap_or(true));
    load.iter_mut().for_each(|l| *l = 0);
    let mut open = (0..uavs.len())
        .filter(|&u| is_up(u) && cfg.quota > 0)
        .count();
    for (v, ed) in eds.iter().enumerate() {
        // No UAV can take an ED: none is drawn for (no random number is used up).
        if open == 0 {
            out[v..].iter_mut().for_each(|a| *a = UNASSOCIATED);
            return;
        }
        let eligible =
            |u: usize| is_up(u) && load[u] < cfg.quota && in_range(cfg, altitude_m, &uavs[u], ed);
        let n = (0..uavs.len()).filter(|&u| eligible(u)).count();
        out[v] = if n == 0 {
            UNASSOCIATED
        } else {
            let k = rng.gen_range(0..n);
            let u = (0..uavs.len())
                .filter(|&u| eligible(u))
                .nth(k)
                .expect("k < n");
            load[u] += 1;
            if load[u] == cfg.quota {
                open -= 1;
            }
            u as i32
        };
    }
}

/// The scenario's association scheme, run once per step: Algorithm 1 (gain), or the random and
/// fixed ablations. The environment and the association node both step one of these, so they
/// draw the same random stream (scenario seed, environment, episode) in the same order.
#[derive(Debug, Clone)]
pub struct Associator {
    cfg: AssociationCfg,
    altitude_m: f64,
    seed: u64,
    env_index: u64,
    rng: ChaCha8Rng,
    load: Vec<usize>,
    /// Per UAV: whether its gateway is up (all, unless `set_up` said otherwise).
    up: Vec<bool>,
    /// The fixed scheme recomputes when the set of gateways that are up changes.
    up_changed: bool,
}

impl Associator {
    /// The associator of environment `env_index` of a scenario, at its episode 0.
    pub fn new(sc: &Scenario, env_index: u64) -> Self {
        Associator {
            cfg: sc.association.clone(),
            altitude_m: sc.uav.altitude_m,
            seed: sc.seed,
            env_index,
            rng: rng::stream(sc.seed, Purpose::Association, env_index, 0, 0),
            load: vec![0; sc.uav.count],
            up: vec![true; sc.uav.count],
            up_changed: false,
        }
    }

    /// Which UAVs' gateways are up from now on (`up[u]`); the others take no ED, and the
    /// fixed scheme assigns anew over the UAVs that remain.
    pub fn set_up(&mut self, up: &[bool]) {
        let up: Vec<bool> = (0..self.up.len())
            .map(|u| up.get(u).copied().unwrap_or(true))
            .collect();
        if up != self.up {
            self.up = up;
            self.up_changed = true;
        }
    }

    /// Per UAV: whether its gateway is up.
    pub fn up(&self) -> &[bool] {
        &self.up
    }

    /// Restarts the random stream for episode `episode`.
    pub fn reset(&mut self, episode: u64) {
        self.rng = rng::stream(self.seed, Purpose::Association, self.env_index, episode, 0);
    }

    /// Writes A[t] into `out` (the UAV of each ED, -1 for none) for UAVs at `uavs`: the fixed
    /// scheme computes Algorithm 1 at t = 0 and leaves `out` as it is afterwards. Refuses a gain
    /// that is not finite and positive.
    pub fn assign(
        &mut self,
        t: usize,
        gains: &GainMatrix,
        uavs: &[Vector2<f64>],
        eds: &[Vector2<f64>],
        out: &mut [i32],
    ) -> Result<(), ModelError> {
        if self.computes_gain_based(t) {
            check_gains(gains, uavs.len(), eds.len())?;
        }
        self.assign_with(t, uavs, eds, out, Ranking::Gains, |u, v| gains.get_db(u, v));
        Ok(())
    }

    /// [`Associator::assign`] with G_{u,v} in dB from `gain_db(u, v)`, asked only for the
    /// pairs Algorithm 1 compares under `ranking` (see [`gain_based_with`]); the caller vouches
    /// for the gains (and, for `Ranking::Distance`, that they are the model's).
    pub fn assign_with(
        &mut self,
        t: usize,
        uavs: &[Vector2<f64>],
        eds: &[Vector2<f64>],
        out: &mut [i32],
        ranking: Ranking,
        gain_db: impl FnMut(usize, usize) -> f64,
    ) {
        let h = self.altitude_m;
        let gain_based = self.computes_gain_based(t);
        self.up_changed = false;
        let up = Some(self.up.as_slice());
        match self.cfg.scheme {
            AssociationScheme::Random => random_among(
                &self.cfg,
                h,
                uavs,
                eds,
                up,
                &mut self.rng,
                &mut self.load,
                out,
            ),
            _ if gain_based => gain_based_with(
                &self.cfg,
                h,
                uavs,
                eds,
                up,
                &mut self.load,
                out,
                ranking,
                gain_db,
            ),
            // The fixed scheme after t = 0, with the same gateways up: A[t] = A[0].
            _ => {}
        }
    }

    /// Whether step `t` runs Algorithm 1 on gains: the gain scheme always, the fixed scheme at
    /// t = 0 and after a gateway came or went.
    fn computes_gain_based(&self, t: usize) -> bool {
        match self.cfg.scheme {
            AssociationScheme::Gain => true,
            AssociationScheme::Fixed => t == 0 || self.up_changed,
            AssociationScheme::Random => false,
        }
    }
}

/// The first constraint of Algorithm 1 that an assignment A[t] of step `t` breaks, if any:
/// an index out of range, an ED on a UAV whose gateway is down (`up[u]` false), a UAV over its
/// quota Lambda_max, or (for the schemes that test the
/// range every step: gain-based and random, and the fixed scheme at t = 0) an ED out of R_comm
/// of its UAV. What the sim checks of an association it did not compute.
pub fn violation(
    cfg: &AssociationCfg,
    altitude_m: f64,
    t: usize,
    uavs: &[Vector2<f64>],
    eds: &[Vector2<f64>],
    up: &[bool],
    uav_of_ed: &[i32],
) -> Option<String> {
    if uav_of_ed.len() != eds.len() {
        return Some(format!("{} entries for {} EDs", uav_of_ed.len(), eds.len()));
    }
    let n = uavs.len();
    if let Some(v) = uav_of_ed
        .iter()
        .position(|&a| a < UNASSOCIATED || a >= n as i32)
    {
        return Some(format!(
            "ED {v} is given UAV {}, not one of -1..{n}",
            uav_of_ed[v]
        ));
    }
    if let Some(v) = uav_of_ed
        .iter()
        .position(|&a| a >= 0 && !up.get(a as usize).copied().unwrap_or(true))
    {
        return Some(format!(
            "ED {v} is given UAV {}, whose gateway is down",
            uav_of_ed[v]
        ));
    }
    let load = loads(uav_of_ed, n);
    if let Some(u) = load.iter().position(|&l| l as usize > cfg.quota) {
        return Some(format!(
            "UAV {u} serves {} EDs, over the quota Lambda_max = {}",
            load[u], cfg.quota
        ));
    }
    let ranged = match cfg.scheme {
        AssociationScheme::Gain | AssociationScheme::Random => true,
        AssociationScheme::Fixed => t == 0,
    };
    if ranged {
        for (v, &a) in uav_of_ed.iter().enumerate() {
            if a >= 0 && !in_range(cfg, altitude_m, &uavs[a as usize], &eds[v]) {
                return Some(format!(
                    "ED {v} is given UAV {a}, out of its range R_comm = {} m",
                    cfg.r_comm_m
                ));
            }
        }
    }
    None
}

/// The number of EDs each of `n_uavs` UAVs serves under an assignment.
pub fn loads(uav_of_ed: &[i32], n_uavs: usize) -> Vec<u32> {
    let mut l = vec![0u32; n_uavs];
    for &a in uav_of_ed {
        if a >= 0 && (a as usize) < n_uavs {
            l[a as usize] += 1;
        }
    }
    l
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn violations_name_the_broken_constraint() {
        let cfg = AssociationCfg {
            quota: 2,
            r_comm_m: 500.0,
            ..AssociationCfg::default()
        };
        // Altitude 150 m: an ED 470 m away horizontally is 493 m away in 3-D (in range), one
        // 480 m away is 502.9 m away (out of range).
        let uavs = [Vector2::new(0.0, 0.0), Vector2::new(1000.0, 0.0)];
        let eds = [
            Vector2::new(470.0, 0.0),
            Vector2::new(480.0, 0.0),
            Vector2::new(1000.0, 10.0),
            Vector2::new(1000.0, 20.0),
            Vector2::new(1000.0, 30.0),
        ];
        let ok = [0, -1, 1, 1, -1];
        assert_eq!(
            violation(&cfg, 150.0, 3, &uavs, &eds, &[true, true], &ok),
            None
        );
        let short = violation(&cfg, 150.0, 3, &uavs, &eds, &[true, true], &ok[..4]).unwrap();
        assert!(short.contains("4 entries for 5 EDs"), "{short}");
        let idx = violation(
            &cfg,
            150.0,
            3,
            &uavs,
            &eds,
            &[true, true],
            &[0, -1, 2, 1, -1],
        )
        .unwrap();
        assert!(idx.contains("ED 2 is given UAV 2"), "{idx}");
        let quota = violation(
            &cfg,
            150.0,
            3,
            &uavs,
            &eds,
            &[true, true],
            &[0, -1, 1, 1, 1],
        )
        .unwrap();
        assert!(quota.contains("UAV 1 serves 3 EDs"), "{quota}");
        let range = violation(
            &cfg,
            150.0,
            3,
            &uavs,
            &eds,
            &[true, true],
            &[0, 0, 1, 1, -1],
        )
        .unwrap();
        assert!(
            range.contains("ED 1 is given UAV 0, out of its range"),
            "{range}"
        );
        // The fixed scheme tests the range at t = 0 only (its UAVs fly away from their EDs).
        let fixed = AssociationCfg {
            scheme: AssociationScheme::Fixed,
            ..cfg.clone()
        };
        assert!(violation(
            &fixed,
            150.0,
            0,
            &uavs,
            &eds,
            &[true, true],
            &[0, 0, 1, 1, -1]
        )
        .is_some());
        assert_eq!(
            violation(
                &fixed,
                150.0,
                1,
                &uavs,
                &eds,
                &[true, true],
                &[0, 0, 1, 1, -1]
            ),
            None
        );
        let down = violation(&cfg, 150.0, 3, &uavs, &eds, &[true, false], &ok).unwrap();
        assert!(
            down.contains("ED 2 is given UAV 1, whose gateway is down"),
            "{down}"
        );
    }

    #[test]
    fn a_lost_gateways_eds_go_to_the_uavs_that_remain() {
        let sc = Scenario::default();
        let m = crate::Model::new(sc.clone()).unwrap();
        let mut env = crate::Env::new(std::sync::Arc::new(m.clone()), 0);
        let g = &env.gains().clone();
        let pos = env.positions();
        let mut a = Associator::new(&sc, 0);
        let mut all = vec![0; m.n_eds()];
        a.assign(0, g, pos, &m.eds, &mut all).unwrap();
        a.set_up(&[true, false]);
        let mut one = vec![0; m.n_eds()];
        a.assign(1, g, pos, &m.eds, &mut one).unwrap();
        // Independently: each ED that UAV 0 can take (in range, quota left, in index order).
        let mut load = 0;
        for v in 0..m.n_eds() {
            let take = load < sc.association.quota
                && in_range(&sc.association, sc.uav.altitude_m, &pos[0], &m.eds[v]);
            assert_eq!(one[v], if take { 0 } else { UNASSOCIATED }, "ED {v}");
            load += usize::from(take);
        }
        assert!(all.contains(&1) && !one.contains(&1));
        assert_eq!(
            violation(&sc.association, 150.0, 1, pos, &m.eds, a.up(), &one),
            None
        );
    }
}
