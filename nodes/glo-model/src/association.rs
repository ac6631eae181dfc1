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
    let h2 = (uav - ed).norm_squared();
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
    load.iter_mut().for_each(|l| *l = 0);
    for (v, ed) in eds.iter().enumerate() {
        let mut best = UNASSOCIATED;
        let mut best_gain = f64::NEG_INFINITY;
        for (u, q) in uavs.iter().enumerate() {
            // In dB: the same order as the linear gains, finite exactly when G is finite and > 0.
            let g = gains.get_db(u, v);
            if !g.is_finite() {
                return Err(ModelError::BadGain {
                    uav: u,
                    ed: v,
                    value: gains.get(u, v),
                });
            }
            if load[u] < cfg.quota && in_range(cfg, altitude_m, q, ed) && g > best_gain {
                best = u as i32;
                best_gain = g;
            }
        }
        if best >= 0 {
            load[best as usize] += 1;
        }
        out[v] = best;
    }
    Ok(())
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
    load.iter_mut().for_each(|l| *l = 0);
    for (v, ed) in eds.iter().enumerate() {
        let eligible = |u: usize| load[u] < cfg.quota && in_range(cfg, altitude_m, &uavs[u], ed);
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
        }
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
        let h = self.altitude_m;
        match self.cfg.scheme {
            AssociationScheme::Fixed if t > 0 => Ok(()),
            AssociationScheme::Gain | AssociationScheme::Fixed => {
                gain_based(&self.cfg, h, gains, uavs, eds, &mut self.load, out)
            }
            AssociationScheme::Random => {
                random(&self.cfg, h, uavs, eds, &mut self.rng, &mut self.load, out);
                Ok(())
            }
        }
    }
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
