//! The reward (Sec. V: eq. 28 per agent, eq. 29 for the team), reading 12, and the extension
//! terms of the `mission` preset (reading 16): ED power, time slack and soft separation.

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
    /// Total transmit power of u's associated EDs over quota x the highest TP (in [0, 1]).
    pub ed_power_frac: f64,
    /// Steps by which u's time slack after the move falls short of the margin
    /// `slack_margin_steps` (max(0, margin - slack); with margin 0, the steps by which it can no
    /// longer reach the arrival radius of the CS by T).
    pub slack_deficit_steps: f64,
    /// Distance to the nearest other UAV after the move, m (infinite for a single UAV).
    pub nearest_uav_m: f64,
    /// Progress towards the CS of this step's move over the longest feasible step (d_cs before
    /// minus after, in [0, 1]) when u's slack before the move was below the margin; else 0.
    pub urgent_progress: f64,
}

/// R_u = w1 hat a_u + w2 EE - w3 D_safe,u - w4 d_cs,u - I[t = T] w5 (1 - Xi_u) (eq. 28);
/// d_cs is divided by `diagonal_m` under the default normalisation; minus the extension terms
/// w_p P_ED,u - w_s deficit_u - w_sep max(0, 1 - d_nearest / separation_m) + w_g progress_u
/// (0 in eq. 28).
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
    let mut r = cfg.w_association * assoc + cfg.w_ee * x.ee_bit_per_j
        - cfg.w_collision * f64::from(u8::from(x.collision))
        - cfg.w_distance * d
        - terminal;
    if cfg.w_ed_power != 0.0 {
        r -= cfg.w_ed_power * x.ed_power_frac;
    }
    if cfg.w_slack != 0.0 {
        r -= cfg.w_slack * x.slack_deficit_steps;
    }
    if cfg.w_progress != 0.0 {
        r += cfg.w_progress * x.urgent_progress;
    }
    if cfg.w_separation != 0.0 && x.nearest_uav_m < cfg.separation_m {
        r -= cfg.w_separation * (1.0 - x.nearest_uav_m / cfg.separation_m);
    }
    r
}

/// Team reward r[t] = sum_u R_u (eq. 29).
pub fn team_reward(agent_rewards: &[f64]) -> f64 {
    agent_rewards.iter().sum()
}
