//! The reward (Sec. V: eq. 28 per agent, eq. 29 for the team), note 12.

use crate::config::{AssociationReward, DistanceNorm, RewardCfg};

/// What one agent's reward depends on at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardInputs {
    /// Number of u's links that decoded.
    pub decoded: u32,
    /// The step's EE term in bit/J (EE_sys[t], or the global EE, as configured).
    pub ee_bit_per_j: f64,
    /// D_safe,u[t]: u was involved in a safety-distance violation.
    pub collision: bool,
    /// d_cs,u[t] in metres, after the move.
    pub d_cs_m: f64,
    /// Whether this is the last step (t = T).
    pub last_step: bool,
    /// Xi_u: u is within the arrival radius of the CS.
    pub arrived: bool,
}

/// R_u = w1 hat a_u + w2 EE - w3 D_safe,u - w4 d_cs,u - I[t = T] w5 (1 - Xi_u) (eq. 28);
/// d_cs is divided by `diagonal_m` under the default normalisation.
pub fn agent_reward(cfg: &RewardCfg, diagonal_m: f64, x: &RewardInputs) -> f64 {
    let assoc = match cfg.association_reward {
        AssociationReward::AnyDecoded => f64::from(u8::from(x.decoded > 0)),
        AssociationReward::DecodedCount => f64::from(x.decoded),
    };
    let d = match cfg.distance_norm {
        DistanceNorm::Diagonal => x.d_cs_m / diagonal_m,
        DistanceNorm::Metres => x.d_cs_m,
    };
    let terminal = if x.last_step && !x.arrived {
        cfg.w_terminal
    } else {
        0.0
    };
    cfg.w_association * assoc + cfg.w_ee * x.ee_bit_per_j
        - cfg.w_collision * f64::from(u8::from(x.collision))
        - cfg.w_distance * d
        - terminal
}

/// Team reward r[t] = sum_u R_u (eq. 29).
pub fn team_reward(agent_rewards: &[f64]) -> f64 {
    agent_rewards.iter().sum()
}
