//! The scenario configuration: every constant of the model, with the paper's values (Tables IV and
//! V) as defaults and our readings of its open points (docs/READINGS.md) for the rest.
//!
//! A scenario is TOML. Loading merges, in order: the defaults, a file, and `--set key=value`
//! overrides; unknown keys and out-of-range values are errors that name the key.

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// The whole scenario: one source for every constant of the model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// Seed of the scenario: ED placement, and the streams of every random choice of an episode.
    pub seed: u64,
    pub area: AreaCfg,
    pub time: TimeCfg,
    pub uav: UavCfg,
    pub ed: EdCfg,
    pub mobility: MobilityCfg,
    pub channel: ChannelCfg,
    pub lora: LoraCfg,
    pub propulsion: PropulsionCfg,
    pub association: AssociationCfg,
    pub observation: ObservationCfg,
    pub reward: RewardCfg,
    pub ablation: AblationCfg,
    /// How the vehicles fly their moves (reading 18): `ideal` (the default) is the paper's
    /// kinematics, bit for bit; `multicopter` flies each move as a position setpoint through
    /// `dynamics::Multicopter` (lag, speed and acceleration bounds, wind, gusts, noise).
    pub dynamics: crate::dynamics::DynamicsCfg,
    /// Robust training (reading 18): per-episode randomised vehicle dynamics.
    pub robust: RobustCfg,
}

/// Domain randomisation of the vehicle dynamics (reading 18). When on, every episode draws
/// its fleet's dynamics (one vehicle type per episode, each UAV its own noise) from these
/// ranges instead of `[dynamics]`; uniform within each range. The defaults cover the `mild`
/// (lag 0.3 s, 8 m/s², 0.5 m) and `rough` (lag 1 s, 4 m/s², 2 m, wind 3.6 m/s, gust 1.5 m/s)
/// presets with room on both sides.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobustCfg {
    /// Draw each episode's dynamics from the ranges below (off: `[dynamics]` as given).
    pub randomize_dynamics: bool,
    /// Share of episodes whose vehicles are ideal (the rest fly as multicopters).
    pub p_ideal: f64,
    /// First-order lag of the velocity response, s: [low, high].
    pub lag_s: [f64; 2],
    /// Horizontal acceleration bound, m/s²: [low, high] (low > 0).
    pub max_accel_mps2: [f64; 2],
    /// Std dev of the reported position's noise per axis, m: [low, high].
    pub position_noise_m: [f64; 2],
    /// Steady wind speed, m/s: [low, high], from a uniform direction.
    pub wind_mps: [f64; 2],
    /// Gust std dev per axis, m/s: [low, high].
    pub gust_mps: [f64; 2],
}

impl Default for RobustCfg {
    fn default() -> Self {
        RobustCfg {
            randomize_dynamics: false,
            p_ideal: 0.2,
            lag_s: [0.0, 1.2],
            max_accel_mps2: [3.0, 10.0],
            position_noise_m: [0.0, 2.5],
            wind_mps: [0.0, 4.0],
            gust_mps: [0.0, 2.0],
        }
    }
}

/// Target area (eqs. 4-5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AreaCfg {
    /// x^max in metres.
    pub x_max_m: f64,
    /// y^max in metres.
    pub y_max_m: f64,
}

/// Mission duration and its discretisation (Sec. III-A).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeCfg {
    /// T_total in seconds.
    pub t_total_s: f64,
    /// T, the number of time steps; dt = T_total / T.
    pub steps: usize,
}

/// The flying gateways.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UavCfg {
    /// U, the number of UAVs.
    pub count: usize,
    /// H, the fixed flying altitude in metres.
    pub altitude_m: f64,
    /// Horizontal position of the charging station q_cs (at the UAVs' altitude).
    pub cs: [f64; 2],
    /// Start positions q_u^init; empty: spread along the edges x = 0 and y = 0 (reading 13).
    pub start: Vec<[f64; 2]>,
    /// D_safe, the minimum separation in metres (eq. 6).
    pub d_safe_m: f64,
    /// S_max in m/s (eq. 3).
    pub s_max_mps: f64,
    /// A UAV within this distance of the CS at t = T has arrived (Xi_u, reading 12).
    pub arrival_radius_m: f64,
}

/// The LoRa end devices.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EdCfg {
    /// V, the number of EDs.
    pub count: usize,
    /// Explicit ED positions; empty: uniform in the area from the scenario seed (reading 13).
    pub positions: Vec<[f64; 2]>,
}

/// Cone-constrained mobility (eqs. 1-2, Sec. V action discretisation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MobilityCfg {
    /// beta, the cone's total angular width in degrees.
    pub cone_deg: f64,
    /// N: the cone is split into N intervals, giving N + 1 directions.
    pub direction_steps: usize,
    /// M: speeds 0, S_max/M, ..., S_max (M + 1 values).
    pub speed_steps: usize,
    /// Return-to-home failsafe (extension, off by default): once the remaining steps are no more
    /// than the flight to the UAV's end point near the CS plus `return_margin_steps`, the move of
    /// its action is replaced by the best move towards that point until T (SF and TP stay the
    /// policy's), as an autopilot's RTL would.
    pub return_to_home: bool,
    /// Spare steps of the return-to-home failsafe.
    pub return_margin_steps: usize,
}

/// Unit of the elevation angle in the LoS probability (eq. 8).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AngleUnit {
    Degrees,
    Radians,
}

/// Which distance a path loss or range test uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistanceKind {
    /// sqrt(horizontal^2 + H^2).
    #[serde(rename = "3d")]
    ThreeD,
    /// Ground distance only.
    Horizontal,
}

/// The G2A channel (eqs. 8-10) and noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ChannelCfg {
    /// f, carrier frequency in Hz.
    pub frequency_hz: f64,
    /// c, speed of light in m/s.
    pub speed_of_light_mps: f64,
    /// W, bandwidth in Hz.
    pub bandwidth_hz: f64,
    /// lambda of eq. 8 (suburban).
    pub los_lambda: f64,
    /// vartheta of eq. 8 (suburban).
    pub los_vartheta: f64,
    /// Unit of phi in eq. 8 (reading 1: degrees, as in Al-Hourani).
    pub elevation_unit: AngleUnit,
    /// Distance used in the free-space term of eq. 10 (reading 2: 3-D).
    pub path_loss_distance: DistanceKind,
    /// eta_LoS in dB.
    pub eta_los_db: f64,
    /// eta_NLoS in dB.
    pub eta_nlos_db: f64,
    /// sigma^2, noise power in dBm.
    pub noise_dbm: f64,
}

/// Which co-SF transmissions interfere in eq. 19.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Interference {
    /// Every other associated ED in the network on the same SF (eq. 19 as written, reading 4).
    Network,
    /// Only EDs of the same UAV (orthogonal per-UAV channels).
    SameGateway,
    /// No interference: SINR = SNR.
    None,
}

/// The LoRa link (eqs. 18-21, Table III).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoraCfg {
    /// Psi, the spreading factors.
    pub spreading_factors: Vec<u8>,
    /// SNR threshold in dB for each spreading factor (Table III), same order.
    pub snr_threshold_db: Vec<f64>,
    /// P, the transmit power levels in dBm.
    pub tp_dbm: Vec<f64>,
    /// Interference model of eq. 19.
    pub interference: Interference,
    /// P_circuit per associated ED in watts (reading 6: not given by the paper).
    pub p_circuit_w: f64,
}

/// How far, in dBm, a transmit power may lie from an entry of `lora.tp_dbm` and still be that
/// entry: absorbs the rounding of a dBm value that crossed a text or wire format, far below any
/// step a TP table has.
pub const TP_DBM_TOLERANCE: f64 = 1e-9;

/// Index of the spreading factor `sf` in the table `spreading_factors` (exact match), or `None`.
pub fn sf_index(spreading_factors: &[u8], sf: u8) -> Option<usize> {
    spreading_factors.iter().position(|&s| s == sf)
}

/// Index of the first entry of `tp_dbm` within [`TP_DBM_TOLERANCE`] of `tp` dBm, or `None`.
pub fn tp_index(tp_dbm: &[f64], tp: f64) -> Option<usize> {
    tp_dbm
        .iter()
        .position(|&p| (p - tp).abs() <= TP_DBM_TOLERANCE)
}

/// Rotary-wing propulsion power (eq. 24, Zeng, Xu, Zhang 2019, Table I; reading 7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PropulsionCfg {
    /// P_0, blade profile power in hover, W.
    pub p0_w: f64,
    /// P_i, induced power in hover, W.
    pub pi_w: f64,
    /// U_tip = Omega R, rotor tip speed, m/s.
    pub u_tip_mps: f64,
    /// v_0, mean rotor induced velocity in hover, m/s.
    pub v0_mps: f64,
    /// d_0, fuselage drag ratio.
    pub d0: f64,
    /// rho, air density, kg/m^3.
    pub air_density: f64,
    /// s, rotor solidity.
    pub solidity: f64,
    /// A, rotor disc area, m^2.
    pub rotor_area_m2: f64,
    /// kappa, thrust-to-weight ratio.
    pub kappa: f64,
    /// Keep the square root of Zeng's induced-power term (reading 7), which eq. 24 drops.
    pub induced_sqrt: bool,
    /// P_max in W (the constraint below eq. 24); a speed needing more is clamped.
    pub p_max_w: f64,
}

/// UAV-ED association scheme (Algorithm 1 and the ablations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AssociationScheme {
    /// Algorithm 1 every step.
    Gain,
    /// Each ED picks a uniformly random eligible UAV every step.
    Random,
    /// Algorithm 1 once at t = 0, kept for the whole episode.
    Fixed,
}

/// Association (Algorithm 1, reading 9).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AssociationCfg {
    pub scheme: AssociationScheme,
    /// R_comm in metres.
    pub r_comm_m: f64,
    /// Distance of the range test.
    pub range_distance: DistanceKind,
    /// Lambda_max, the quota of EDs per UAV.
    pub quota: usize,
}

/// The per-agent observation (eq. 25, reading 10).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObservationCfg {
    /// Other UAVs closer than this are observed. The paper's value is D_safe (3 m, the `paper`
    /// preset); the default 100 m lets a UAV see another before it is on top of it (reading 17).
    pub sensing_radius_m: f64,
    /// Gains in dB are normalised as (G_dB - center) / scale.
    pub gain_db_center: f64,
    pub gain_db_scale: f64,
    /// Noisy CSI: add N(0, gain_noise_var) to the normalised observed gain features.
    pub noisy_gains: bool,
    /// sigma_G^2.
    pub gain_noise_var: f64,
    /// Append the normalised remaining mission time (T - t) / T (extension, reading 10).
    pub mission_clock: bool,
    /// Layout version of o_u: 1 is eq. 25 (plus the mission clock) as the first policies saw
    /// it; 2 (default) makes the neighbour slots relative and adds the extension blocks below,
    /// each switchable (reading 17). The v2-only keys are ignored under version 1.
    pub version: u32,
    /// v2: append the time slack to the CS, (T - t - steps to arrive) / slack_scale_steps,
    /// clipped to [-1, 1].
    pub time_slack: bool,
    /// v2: the slack (in steps) that maps to 1: the feature resolves the last minutes of the
    /// mission, where the decision to leave is taken, and saturates earlier.
    pub slack_scale_steps: f64,
    /// v2: append the unit vector towards the CS and d_cs over the area diagonal.
    pub cs_vector: bool,
    /// v2 with cs_vector: the vector points to the UAV's own landing slot near the CS
    /// (reading 19) instead of the CS, and the urgent-progress reward (w_progress) counts
    /// progress towards the slot: two UAVs that each head for their slot do not push into one
    /// point (default false, as every earlier policy saw it).
    pub home_vector: bool,
    /// v2: append a map of ED counts in an N x N grid of cells centred on the UAV (counts over
    /// the quota; 0 switches it off). A deployment knows its ED layout in advance.
    pub ed_map_cells: usize,
    /// v2: side of one ED map cell in metres.
    pub ed_map_cell_m: f64,
}

/// The EE term of the reward and the headline objective (reading 15).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EeObjective {
    /// EE_sys[t] = sum_u lambda_u zeta_u[t] (eq. 22 as written).
    WeightedSum,
    /// Total decoded rate over total ED power across all UAVs.
    Global,
}

/// The omega_1 term of eq. 28 (reading 12).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AssociationReward {
    /// hat a_u = 1 when at least one link of u is decoded (eq. 28).
    AnyDecoded,
    /// The number of decoded links of u.
    DecodedCount,
}

/// How d_cs is scaled in eq. 28.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistanceNorm {
    /// Divided by the area diagonal (reading 12).
    Diagonal,
    /// In metres.
    Metres,
}

/// The reward (eqs. 28-29).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardCfg {
    /// omega_1: association term.
    pub w_association: f64,
    /// omega_2: EE term (EE in bit/J).
    pub w_ee: f64,
    /// omega_3: collision penalty.
    pub w_collision: f64,
    /// omega_4: distance-to-CS penalty.
    pub w_distance: f64,
    /// omega_5: terminal penalty for not reaching the CS.
    pub w_terminal: f64,
    pub ee_objective: EeObjective,
    pub association_reward: AssociationReward,
    pub distance_norm: DistanceNorm,
    /// Extension: cost per UAV on its EDs' total transmit power, over quota x the highest TP
    /// (0 in eq. 28).
    pub w_ed_power: f64,
    /// Extension: dense time-slack cost, per step and UAV, on the steps by which it can no
    /// longer reach the arrival radius of the CS by T (0 in eq. 28).
    pub w_slack: f64,
    /// Spare steps the time-slack cost asks for: it charges max(0, margin - slack) steps, so a
    /// UAV is told to leave before it is too late, not once it is.
    pub slack_margin_steps: f64,
    /// Extension: reward per step for the progress towards the CS (metres over the longest
    /// feasible step, in [0, 1]) of a UAV whose slack before the move is below the margin: the
    /// immediate credit for flying home once it is time to (0 in eq. 28).
    pub w_progress: f64,
    /// Extension: soft separation cost w (1 - d / separation_m) for the nearest other UAV
    /// closer than `separation_m` (0 in eq. 28).
    pub w_separation: f64,
    pub separation_m: f64,
}

/// Ablation switches (Sec. VII-D).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AblationCfg {
    /// Use `fixed_sf` whatever the action says.
    pub fix_sf: bool,
    pub fixed_sf: u8,
    /// Use `fixed_tp_dbm` whatever the action says.
    pub fix_tp: bool,
    pub fixed_tp_dbm: f64,
    /// UAVs never move.
    pub static_uavs: bool,
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            seed: 7,
            area: AreaCfg::default(),
            time: TimeCfg::default(),
            uav: UavCfg::default(),
            ed: EdCfg::default(),
            mobility: MobilityCfg::default(),
            channel: ChannelCfg::default(),
            lora: LoraCfg::default(),
            propulsion: PropulsionCfg::default(),
            association: AssociationCfg::default(),
            observation: ObservationCfg::default(),
            reward: RewardCfg::default(),
            ablation: AblationCfg::default(),
            dynamics: crate::dynamics::DynamicsCfg::default(),
            robust: RobustCfg::default(),
        }
    }
}

impl Default for AreaCfg {
    fn default() -> Self {
        AreaCfg {
            x_max_m: 1000.0,
            y_max_m: 1000.0,
        }
    }
}

impl Default for TimeCfg {
    fn default() -> Self {
        TimeCfg {
            t_total_s: 200.0,
            steps: 400,
        }
    }
}

impl Default for UavCfg {
    fn default() -> Self {
        UavCfg {
            count: 2,
            altitude_m: 150.0,
            cs: [900.0, 900.0],
            start: Vec::new(),
            d_safe_m: 3.0,
            s_max_mps: 30.0,
            arrival_radius_m: 15.0,
        }
    }
}

impl Default for EdCfg {
    fn default() -> Self {
        EdCfg {
            count: 50,
            positions: Vec::new(),
        }
    }
}

impl Default for MobilityCfg {
    fn default() -> Self {
        MobilityCfg {
            cone_deg: 120.0,
            direction_steps: 16,
            speed_steps: 5,
            return_to_home: false,
            return_margin_steps: 4,
        }
    }
}

impl Default for ChannelCfg {
    fn default() -> Self {
        ChannelCfg {
            frequency_hz: 868e6,
            speed_of_light_mps: 299_792_458.0,
            bandwidth_hz: 125e3,
            los_lambda: 0.43,
            los_vartheta: 4.88,
            elevation_unit: AngleUnit::Degrees,
            path_loss_distance: DistanceKind::ThreeD,
            eta_los_db: 0.1,
            eta_nlos_db: 21.0,
            noise_dbm: -120.0,
        }
    }
}

impl Default for LoraCfg {
    fn default() -> Self {
        LoraCfg {
            spreading_factors: vec![7, 8, 9, 10, 11, 12],
            snr_threshold_db: vec![-7.5, -10.0, -12.5, -15.0, -17.5, -20.0],
            tp_dbm: vec![2.0, 5.0, 8.0, 11.0, 14.0],
            interference: Interference::Network,
            p_circuit_w: 1e-4,
        }
    }
}

impl Default for PropulsionCfg {
    fn default() -> Self {
        PropulsionCfg {
            p0_w: 79.86,
            pi_w: 88.63,
            u_tip_mps: 120.0,
            v0_mps: 4.03,
            d0: 0.6,
            air_density: 1.225,
            solidity: 0.05,
            rotor_area_m2: 0.503,
            kappa: 1.0,
            induced_sqrt: true,
            p_max_w: 300.0,
        }
    }
}

impl Default for AssociationCfg {
    fn default() -> Self {
        AssociationCfg {
            scheme: AssociationScheme::Gain,
            r_comm_m: 500.0,
            range_distance: DistanceKind::ThreeD,
            quota: 16,
        }
    }
}

impl Default for ObservationCfg {
    fn default() -> Self {
        ObservationCfg {
            sensing_radius_m: 100.0,
            gain_db_center: -95.0,
            gain_db_scale: 25.0,
            noisy_gains: false,
            gain_noise_var: 0.03,
            mission_clock: true,
            version: 2,
            time_slack: true,
            slack_scale_steps: 50.0,
            cs_vector: true,
            home_vector: false,
            ed_map_cells: 5,
            ed_map_cell_m: 200.0,
        }
    }
}

impl Default for RewardCfg {
    fn default() -> Self {
        RewardCfg {
            w_association: 10.0,
            w_ee: 1e-5,
            w_collision: 200.0,
            w_distance: 2.0,
            w_terminal: 400.0,
            ee_objective: EeObjective::WeightedSum,
            association_reward: AssociationReward::AnyDecoded,
            distance_norm: DistanceNorm::Diagonal,
            w_ed_power: 0.0,
            w_slack: 0.0,
            slack_margin_steps: 0.0,
            w_progress: 0.0,
            w_separation: 0.0,
            separation_m: 10.0,
        }
    }
}

impl Default for AblationCfg {
    fn default() -> Self {
        AblationCfg {
            fix_sf: false,
            fixed_sf: 9,
            fix_tp: false,
            fixed_tp_dbm: 8.0,
            static_uavs: false,
        }
    }
}

/// Named ablation presets of Sec. VII-D.
pub const ABLATIONS: &[(&str, &[&str])] = &[
    ("fixed-sf", &["ablation.fix_sf=true"]),
    ("fixed-tp", &["ablation.fix_tp=true"]),
    ("static", &["ablation.static_uavs=true"]),
    (
        "all-fixed",
        &[
            "ablation.fix_sf=true",
            "ablation.fix_tp=true",
            "ablation.static_uavs=true",
        ],
    ),
    ("random-association", &["association.scheme=\"random\""]),
    ("return-to-home", &["mobility.return_to_home=true"]),
    ("fixed-association", &["association.scheme=\"fixed\""]),
];

/// Named presets of the reward and the observation (reading 16, 17): `paper` is eq. 28 with
/// the paper's weights and eq. 25's observation (sensing radius D_safe); `mission` is the
/// reward designed to rank the mission above every degenerate behaviour, with observation v2
/// (docs/training.md, "The mission preset").
pub const PRESETS: &[(&str, &[&str])] = &[
    (
        "paper",
        &[
            "reward.w_association=10.0",
            "reward.w_ee=1e-5",
            "reward.w_collision=200.0",
            "reward.w_distance=2.0",
            "reward.w_terminal=400.0",
            "reward.ee_objective=\"weighted_sum\"",
            "reward.association_reward=\"any_decoded\"",
            "reward.distance_norm=\"diagonal\"",
            "reward.w_ed_power=0.0",
            "reward.w_slack=0.0",
            "reward.slack_margin_steps=0.0",
            "reward.w_progress=0.0",
            "reward.w_separation=0.0",
            "observation.version=1",
            "observation.sensing_radius_m=3.0",
        ],
    ),
    (
        "mission",
        &[
            "reward.w_association=1.0",
            "reward.association_reward=\"decoded_count\"",
            "reward.ee_objective=\"global\"",
            "reward.w_ee=2e-7",
            "reward.w_ed_power=8.0",
            "reward.w_collision=50.0",
            "reward.w_separation=5.0",
            "reward.separation_m=10.0",
            "reward.w_distance=0.0",
            "reward.w_slack=2.0",
            "reward.slack_margin_steps=20.0",
            "reward.w_progress=20.0",
            "reward.w_terminal=500.0",
            "reward.distance_norm=\"diagonal\"",
            "observation.version=2",
            "observation.sensing_radius_m=100.0",
            "observation.time_slack=true",
            "observation.slack_scale_steps=50.0",
            "observation.cs_vector=true",
            "observation.ed_map_cells=5",
            "observation.ed_map_cell_m=200.0",
        ],
    ),
];

/// The overrides of a named preset (`PRESETS`), or an error listing the names.
pub fn preset(name: &str) -> Result<&'static [&'static str], ConfigError> {
    PRESETS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, keys)| *keys)
        .ok_or_else(|| {
            let names: Vec<_> = PRESETS.iter().map(|(n, _)| *n).collect();
            ConfigError::invalid(
                "preset",
                format!("unknown preset `{name}` ({})", names.join(", ")),
            )
        })
}

/// The overrides of a named ablation (`ABLATIONS`, Sec. VII-D), or an error listing the names.
pub fn ablation(name: &str) -> Result<&'static [&'static str], ConfigError> {
    ABLATIONS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, keys)| *keys)
        .ok_or_else(|| {
            let names: Vec<_> = ABLATIONS.iter().map(|(n, _)| *n).collect();
            ConfigError::invalid(
                "ablation",
                format!("unknown ablation `{name}` ({})", names.join(", ")),
            )
        })
}

impl Scenario {
    /// Checks the keys of the observation and reward extensions (readings 16, 17).
    fn validate_extensions(&self) -> Result<(), ConfigError> {
        let o = &self.observation;
        if !(1..=2).contains(&o.version) {
            return Err(ConfigError::invalid(
                "observation.version",
                format!("must be 1 or 2 (got {})", o.version),
            ));
        }
        if o.ed_map_cells > 16 {
            return Err(ConfigError::invalid(
                "observation.ed_map_cells",
                format!("must be at most 16 (got {})", o.ed_map_cells),
            ));
        }
        if !(o.slack_scale_steps.is_finite() && o.slack_scale_steps > 0.0) {
            return Err(ConfigError::invalid(
                "observation.slack_scale_steps",
                format!("must be a finite number > 0 (got {})", o.slack_scale_steps),
            ));
        }
        if !(o.ed_map_cell_m.is_finite() && o.ed_map_cell_m > 0.0) {
            return Err(ConfigError::invalid(
                "observation.ed_map_cell_m",
                format!("must be a finite number > 0 (got {})", o.ed_map_cell_m),
            ));
        }
        self.dynamics.validate().map_err(|e| match e {
            crate::dynamics::DynamicsError::Field { field, value, must } => ConfigError::invalid(
                format!("dynamics.{field}"),
                format!("must be {must} (got {value})"),
            ),
            other => ConfigError::invalid("dynamics", other.to_string()),
        })?;
        let rb = &self.robust;
        if !(rb.p_ideal.is_finite() && (0.0..=1.0).contains(&rb.p_ideal)) {
            return Err(ConfigError::invalid(
                "robust.p_ideal",
                format!("must be in [0, 1] (got {})", rb.p_ideal),
            ));
        }
        for (key, [lo, hi], min) in [
            ("robust.lag_s", rb.lag_s, 0.0),
            (
                "robust.max_accel_mps2",
                rb.max_accel_mps2,
                f64::MIN_POSITIVE,
            ),
            ("robust.position_noise_m", rb.position_noise_m, 0.0),
            ("robust.wind_mps", rb.wind_mps, 0.0),
            ("robust.gust_mps", rb.gust_mps, 0.0),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo >= min && lo <= hi) {
                return Err(ConfigError::invalid(
                    key,
                    format!(
                        "must be [low, high], finite, low <= high, low {} 0 (got [{lo}, {hi}])",
                        if min > 0.0 { ">" } else { ">=" }
                    ),
                ));
            }
        }
        let r = &self.reward;
        for (key, v) in [
            ("reward.w_ed_power", r.w_ed_power),
            ("reward.w_slack", r.w_slack),
            ("reward.w_separation", r.w_separation),
            ("reward.slack_margin_steps", r.slack_margin_steps),
            ("reward.w_progress", r.w_progress),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ConfigError::invalid(
                    key,
                    format!("must be a finite number >= 0 (got {v})"),
                ));
            }
        }
        if !(r.separation_m.is_finite() && r.separation_m > 0.0) {
            return Err(ConfigError::invalid(
                "reward.separation_m",
                format!("must be a finite number > 0 (got {})", r.separation_m),
            ));
        }
        Ok(())
    }

    /// Parses a scenario from TOML text over the defaults; `origin` names the source in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Scenario, ConfigError> {
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            ConfigError::Parse {
                message: e.to_string(),
                origin: String::new(),
            }
            .with_origin(origin)
        })?;
        let mut merged = Scenario::default().to_table();
        merge_checked(&mut merged, table, "").map_err(|e| e.with_origin(origin))?;
        // Typed parse of the text itself, so type errors carry line and column.
        let sc: Scenario = toml::from_str(text).map_err(|e: toml::de::Error| {
            ConfigError::Parse {
                message: e.to_string(),
                origin: String::new(),
            }
            .with_origin(origin)
        })?;
        sc.validate().map_err(|e| e.with_origin(origin))?;
        Ok(sc)
    }

    /// Parses a scenario from any serde value of the TOML's shape (e.g. the JSON object a model
    /// card stores) over the defaults, exactly as `from_toml_str` parses its TOML text; a value
    /// TOML cannot hold (a JSON `null`, an integer beyond i64) is an error naming `origin`.
    pub fn from_value<T: Serialize + ?Sized>(
        value: &T,
        origin: &str,
    ) -> Result<Scenario, ConfigError> {
        let parse_error = |message: String| {
            ConfigError::Parse {
                message,
                origin: String::new(),
            }
            .with_origin(origin)
        };
        let table = toml::Table::try_from(value)
            .map_err(|e| parse_error(format!("not a scenario table: {e}")))?;
        let text = toml::to_string(&table)
            .map_err(|e| parse_error(format!("not a scenario table: {e}")))?;
        Scenario::from_toml_str(&text, origin)
    }

    /// Applies `key=value` overrides (dotted keys, TOML values; bare words are strings).
    pub fn with_overrides<S: AsRef<str>>(&self, sets: &[S]) -> Result<Scenario, ConfigError> {
        let mut table = self.to_table();
        for set in sets {
            let set = set.as_ref();
            let (key, value) = set
                .split_once('=')
                .ok_or_else(|| ConfigError::BadOverride(set.to_string()))?;
            let key = key.trim();
            let value = parse_value(value.trim());
            let origin = format!("--set {set}");
            set_dotted(&mut table, key, value).map_err(|e| e.with_origin(&origin))?;
            // Type-check each override on its own, so the error names it.
            Scenario::from_table(table.clone()).map_err(|e| match e {
                ConfigError::Parse { message, .. } => {
                    ConfigError::invalid(key, message).with_origin(&origin)
                }
                other => other.with_origin(&origin),
            })?;
        }
        let sc = Scenario::from_table(table)?;
        sc.validate().map_err(|e| e.with_origin("--set"))?;
        Ok(sc)
    }

    /// The scenario as a TOML table (every key, defaults included).
    pub fn to_table(&self) -> toml::Table {
        toml::Table::try_from(self).expect("a scenario always serialises to TOML")
    }

    /// The scenario as TOML text.
    pub fn to_toml_string(&self) -> String {
        toml::to_string_pretty(self).expect("a scenario always serialises to TOML")
    }

    fn from_table(table: toml::Table) -> Result<Scenario, ConfigError> {
        let sc: Scenario = toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Parse {
                message: e.message().to_string(),
                origin: String::new(),
            })?;
        Ok(sc)
    }

    /// dt = T_total / T in seconds.
    pub fn dt(&self) -> f64 {
        self.time.t_total_s / self.time.steps as f64
    }

    /// Checks every value against its allowed range; the error names the key.
    ///
    /// Besides each key's own range, sizes have documented upper bounds, so that no scenario
    /// runs unbounded or allocates without limit: `time.steps` <= 100,000, `uav.count` <= 1,000,
    /// `ed.count` <= 100,000 with `uav.count` x `ed.count` <= 10,000,000 (the gain matrix), and
    /// `mobility.direction_steps`, `mobility.speed_steps` <= 1,000 each. `seed` is at most
    /// i64::MAX (2^63 - 1), the largest integer TOML holds. Then the quantities the model
    /// derives must be finite: dt = T_total / T > 0, the longest move S_max dt, the area's
    /// diagonal squared (with H^2), the path loss of eq. 10 over the UAV and at the area's far
    /// corner, the noise power in watts 10^((sigma^2 - 30) / 10) > 0, each TP in watts > 0,
    /// and on the best link (highest TP, highest gain) the SNR, the Shannon rate and an ED's EE,
    /// times U T (the bound of eq. 22's sum over time).
    pub fn validate(&self) -> Result<(), ConfigError> {
        // The documented upper bounds (see above).
        const MAX_STEPS: usize = 100_000;
        const MAX_UAVS: usize = 1_000;
        const MAX_EDS: usize = 100_000;
        const MAX_LINKS: usize = 10_000_000;
        const MAX_TABLE: usize = 1_000;
        fn at_most(key: &str, v: usize, max: usize) -> Result<(), ConfigError> {
            if v <= max {
                Ok(())
            } else {
                Err(ConfigError::invalid(
                    key,
                    format!("must be at most {max} (got {v})"),
                ))
            }
        }
        fn pos(key: &str, v: f64) -> Result<(), ConfigError> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(ConfigError::invalid(
                    key,
                    format!("must be a finite number > 0 (got {v})"),
                ))
            }
        }
        fn nonneg(key: &str, v: f64) -> Result<(), ConfigError> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(ConfigError::invalid(
                    key,
                    format!("must be a finite number >= 0 (got {v})"),
                ))
            }
        }
        fn finite(key: &str, v: f64) -> Result<(), ConfigError> {
            if v.is_finite() {
                Ok(())
            } else {
                Err(ConfigError::invalid(
                    key,
                    format!("must be finite (got {v})"),
                ))
            }
        }
        fn at_least(key: &str, v: usize, min: usize) -> Result<(), ConfigError> {
            if v >= min {
                Ok(())
            } else {
                Err(ConfigError::invalid(
                    key,
                    format!("must be at least {min} (got {v})"),
                ))
            }
        }
        let inside = |key: &str, p: [f64; 2]| -> Result<(), ConfigError> {
            if p[0].is_finite()
                && p[1].is_finite()
                && (0.0..=self.area.x_max_m).contains(&p[0])
                && (0.0..=self.area.y_max_m).contains(&p[1])
            {
                Ok(())
            } else {
                Err(ConfigError::invalid(
                    key,
                    format!(
                        "position [{}, {}] is outside the area [0, {}] x [0, {}]",
                        p[0], p[1], self.area.x_max_m, self.area.y_max_m
                    ),
                ))
            }
        };
        if self.seed > i64::MAX as u64 {
            return Err(ConfigError::invalid(
                "seed",
                format!(
                    "must be at most {} (TOML integers are signed 64-bit; got {})",
                    i64::MAX,
                    self.seed
                ),
            ));
        }
        self.validate_extensions()?;
        pos("area.x_max_m", self.area.x_max_m)?;
        pos("area.y_max_m", self.area.y_max_m)?;
        pos("time.t_total_s", self.time.t_total_s)?;
        at_least("time.steps", self.time.steps, 1)?;
        at_most("time.steps", self.time.steps, MAX_STEPS)?;
        at_least("uav.count", self.uav.count, 1)?;
        at_most("uav.count", self.uav.count, MAX_UAVS)?;
        at_most("ed.count", self.ed.count, MAX_EDS)?;
        if self.uav.count * self.ed.count > MAX_LINKS {
            return Err(ConfigError::invalid(
                "ed.count",
                format!(
                    "{} EDs with {} UAVs make {} links, more than the {MAX_LINKS} of the largest \
                     gain matrix (uav.count x ed.count)",
                    self.ed.count,
                    self.uav.count,
                    self.uav.count * self.ed.count
                ),
            ));
        }
        pos("uav.altitude_m", self.uav.altitude_m)?;
        inside("uav.cs", self.uav.cs)?;
        if !self.uav.start.is_empty() && self.uav.start.len() != self.uav.count {
            return Err(ConfigError::invalid(
                "uav.start",
                format!(
                    "has {} positions but uav.count is {} (leave it empty for the default spread)",
                    self.uav.start.len(),
                    self.uav.count
                ),
            ));
        }
        for (i, p) in self.uav.start.iter().enumerate() {
            inside(&format!("uav.start[{i}]"), *p)?;
        }
        nonneg("uav.d_safe_m", self.uav.d_safe_m)?;
        pos("uav.s_max_mps", self.uav.s_max_mps)?;
        nonneg("uav.arrival_radius_m", self.uav.arrival_radius_m)?;
        if !self.ed.positions.is_empty() && self.ed.positions.len() != self.ed.count {
            return Err(ConfigError::invalid(
                "ed.positions",
                format!(
                    "has {} positions but ed.count is {} (leave it empty to draw them from the seed)",
                    self.ed.positions.len(),
                    self.ed.count
                ),
            ));
        }
        for (i, p) in self.ed.positions.iter().enumerate() {
            inside(&format!("ed.positions[{i}]"), *p)?;
        }
        let cone = self.mobility.cone_deg;
        if !(cone.is_finite() && (0.0..=360.0).contains(&cone)) {
            return Err(ConfigError::invalid(
                "mobility.cone_deg",
                format!("must be in [0, 360] degrees (got {cone})"),
            ));
        }
        at_least("mobility.direction_steps", self.mobility.direction_steps, 1)?;
        at_most(
            "mobility.direction_steps",
            self.mobility.direction_steps,
            MAX_TABLE,
        )?;
        at_least("mobility.speed_steps", self.mobility.speed_steps, 1)?;
        at_most("mobility.speed_steps", self.mobility.speed_steps, MAX_TABLE)?;
        let ch = &self.channel;
        pos("channel.frequency_hz", ch.frequency_hz)?;
        pos("channel.speed_of_light_mps", ch.speed_of_light_mps)?;
        pos("channel.bandwidth_hz", ch.bandwidth_hz)?;
        pos("channel.los_lambda", ch.los_lambda)?;
        pos("channel.los_vartheta", ch.los_vartheta)?;
        nonneg("channel.eta_los_db", ch.eta_los_db)?;
        nonneg("channel.eta_nlos_db", ch.eta_nlos_db)?;
        finite("channel.noise_dbm", ch.noise_dbm)?;
        let lo = &self.lora;
        if lo.spreading_factors.is_empty() {
            return Err(ConfigError::invalid(
                "lora.spreading_factors",
                "must not be empty",
            ));
        }
        for (i, &sf) in lo.spreading_factors.iter().enumerate() {
            if !(5..=12).contains(&sf) {
                return Err(ConfigError::invalid(
                    format!("lora.spreading_factors[{i}]"),
                    format!("LoRa spreading factors are 5..=12 (got {sf})"),
                ));
            }
        }
        if lo.snr_threshold_db.len() != lo.spreading_factors.len() {
            return Err(ConfigError::invalid(
                "lora.snr_threshold_db",
                format!(
                    "needs one threshold per spreading factor ({} given, {} spreading factors)",
                    lo.snr_threshold_db.len(),
                    lo.spreading_factors.len()
                ),
            ));
        }
        for (i, &t) in lo.snr_threshold_db.iter().enumerate() {
            finite(&format!("lora.snr_threshold_db[{i}]"), t)?;
        }
        if lo.tp_dbm.is_empty() {
            return Err(ConfigError::invalid("lora.tp_dbm", "must not be empty"));
        }
        for (i, &t) in lo.tp_dbm.iter().enumerate() {
            finite(&format!("lora.tp_dbm[{i}]"), t)?;
        }
        nonneg("lora.p_circuit_w", lo.p_circuit_w)?;
        let pr = &self.propulsion;
        pos("propulsion.p0_w", pr.p0_w)?;
        nonneg("propulsion.pi_w", pr.pi_w)?;
        pos("propulsion.u_tip_mps", pr.u_tip_mps)?;
        pos("propulsion.v0_mps", pr.v0_mps)?;
        nonneg("propulsion.d0", pr.d0)?;
        pos("propulsion.air_density", pr.air_density)?;
        nonneg("propulsion.solidity", pr.solidity)?;
        nonneg("propulsion.rotor_area_m2", pr.rotor_area_m2)?;
        pos("propulsion.kappa", pr.kappa)?;
        pos("propulsion.p_max_w", pr.p_max_w)?;
        let hover = crate::propulsion::hover_power(pr);
        if pr.p_max_w < hover {
            return Err(ConfigError::invalid(
                "propulsion.p_max_w",
                format!(
                    "{} W is below the hover power {hover:.2} W: no speed is feasible",
                    pr.p_max_w
                ),
            ));
        }
        pos("association.r_comm_m", self.association.r_comm_m)?;
        at_least("association.quota", self.association.quota, 1)?;
        let ob = &self.observation;
        nonneg("observation.sensing_radius_m", ob.sensing_radius_m)?;
        finite("observation.gain_db_center", ob.gain_db_center)?;
        pos("observation.gain_db_scale", ob.gain_db_scale)?;
        nonneg("observation.gain_noise_var", ob.gain_noise_var)?;
        let rw = &self.reward;
        finite("reward.w_association", rw.w_association)?;
        finite("reward.w_ee", rw.w_ee)?;
        finite("reward.w_collision", rw.w_collision)?;
        finite("reward.w_distance", rw.w_distance)?;
        finite("reward.w_terminal", rw.w_terminal)?;
        if sf_index(&lo.spreading_factors, self.ablation.fixed_sf).is_none() {
            return Err(ConfigError::invalid(
                "ablation.fixed_sf",
                format!(
                    "{} is not one of lora.spreading_factors {:?}",
                    self.ablation.fixed_sf, lo.spreading_factors
                ),
            ));
        }
        if tp_index(&lo.tp_dbm, self.ablation.fixed_tp_dbm).is_none() {
            return Err(ConfigError::invalid(
                "ablation.fixed_tp_dbm",
                format!(
                    "{} is not one of lora.tp_dbm {:?}",
                    self.ablation.fixed_tp_dbm, lo.tp_dbm
                ),
            ));
        }
        // What the model derives from the values above must be finite too.
        let not_finite = |key: &str, what: String| Err(ConfigError::invalid(key, what));
        // A number in a message: plain when short, else in exponent form.
        let n = |v: f64| {
            if v == 0.0 || !v.is_finite() || (1e-4..1e15).contains(&v.abs()) {
                format!("{v}")
            } else {
                format!("{v:e}")
            }
        };
        let dt = self.dt();
        if !(dt.is_finite() && dt > 0.0) {
            return not_finite(
                "time.t_total_s",
                format!("dt = T_total / T = {} s must be a finite number > 0", n(dt)),
            );
        }
        let move_m = self.uav.s_max_mps * dt;
        if !move_m.is_finite() {
            return not_finite(
                "uav.s_max_mps",
                format!("the longest move S_max dt = {} m is not finite", n(move_m)),
            );
        }
        let (x, y, h) = (self.area.x_max_m, self.area.y_max_m, self.uav.altitude_m);
        if !(x * x + y * y + h * h).is_finite() {
            let key = if h >= x.max(y) {
                "uav.altitude_m"
            } else if x >= y {
                "area.x_max_m"
            } else {
                "area.y_max_m"
            };
            return not_finite(
                key,
                format!(
                    "the squared distances of the model overflow (x_max^2 + y_max^2 + H^2 with \
                     x_max = {}, y_max = {}, H = {} m)",
                    n(x),
                    n(y),
                    n(h)
                ),
            );
        }
        let near = crate::channel::path_loss_db(ch, h, 0.0);
        let far = crate::channel::path_loss_db(ch, h, x.hypot(y));
        if !(near.is_finite() && far.is_finite()) {
            return not_finite(
                "channel.frequency_hz",
                format!(
                    "the path loss of eq. 10 is {} dB below the UAV and {} dB at the area's far \
                     corner: 4 pi f / c (channel.frequency_hz over channel.speed_of_light_mps) \
                     must keep it finite",
                    n(near),
                    n(far)
                ),
            );
        }
        let noise_w = crate::channel::dbm_to_watts(ch.noise_dbm);
        if !(noise_w.is_finite() && noise_w > 0.0) {
            return not_finite(
                "channel.noise_dbm",
                format!(
                    "{} dBm is {} W: the noise power must be a finite number of watts > 0",
                    n(ch.noise_dbm),
                    n(noise_w)
                ),
            );
        }
        let mut tp_w = Vec::with_capacity(lo.tp_dbm.len());
        for (i, &t) in lo.tp_dbm.iter().enumerate() {
            let w = crate::channel::dbm_to_watts(t);
            if !(w.is_finite() && w > 0.0) {
                return not_finite(
                    &format!("lora.tp_dbm[{i}]"),
                    format!(
                        "{} dBm is {} W: a transmit power must be a finite number of watts > 0",
                        n(t),
                        n(w)
                    ),
                );
            }
            tp_w.push(w);
        }
        let tp_max = tp_w.iter().copied().fold(0.0, f64::max);
        let tp_min = tp_w.iter().copied().fold(f64::INFINITY, f64::min);
        let gain = crate::channel::gain_from_path_loss(near);
        let snr = tp_max * gain / noise_w;
        let rate = ch.bandwidth_hz * (1.0 + snr).log2();
        let ee = rate / (tp_min + lo.p_circuit_w);
        let ee_sum = ee * (self.uav.count as f64) * (self.time.steps as f64);
        let best = format!(
            "on the best link (TP {} W, gain {:.1} dB, noise {} W) the SNR is {}, the rate {} \
             bit/s, an ED's EE {} bit/J and U T times it {}",
            n(tp_max),
            -near,
            n(noise_w),
            n(snr),
            n(rate),
            n(ee),
            n(ee_sum)
        );
        if !snr.is_finite() {
            return not_finite(
                "channel.noise_dbm",
                format!("{best}: the SNR must be finite"),
            );
        }
        if !rate.is_finite() {
            return not_finite(
                "channel.bandwidth_hz",
                format!("{best}: the rate must be finite"),
            );
        }
        if !ee_sum.is_finite() {
            return not_finite("lora.tp_dbm", format!("{best}: the EE must be finite"));
        }
        Ok(())
    }
}

/// Parses an override value as TOML (numbers, booleans, arrays, quoted strings), else a string.
fn parse_value(text: &str) -> toml::Value {
    format!("v = {text}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

/// Merges `src` into `dst`, refusing keys that `dst` (the full default schema) lacks.
fn merge_checked(dst: &mut toml::Table, src: toml::Table, prefix: &str) -> Result<(), ConfigError> {
    for (k, v) in src {
        let key = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match (dst.get_mut(&k), v) {
            (None, _) => {
                return Err(ConfigError::UnknownKey {
                    key,
                    origin: String::new(),
                })
            }
            (Some(toml::Value::Table(d)), toml::Value::Table(s)) => merge_checked(d, s, &key)?,
            (Some(toml::Value::Table(_)), other) => {
                return Err(ConfigError::invalid(
                    key,
                    format!("is a section, not a value (got {other})"),
                ))
            }
            (Some(slot), v) => *slot = v,
        }
    }
    Ok(())
}

/// Sets a dotted key in a table, refusing keys the schema lacks.
fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), ConfigError> {
    let mut parts: Vec<&str> = key.split('.').collect();
    let last = parts.pop().unwrap_or_default();
    let mut cur = table;
    for p in &parts {
        cur = match cur.get_mut(*p) {
            Some(toml::Value::Table(t)) => t,
            _ => {
                return Err(ConfigError::UnknownKey {
                    key: key.to_string(),
                    origin: String::new(),
                })
            }
        };
    }
    match cur.get_mut(last) {
        None => Err(ConfigError::UnknownKey {
            key: key.to_string(),
            origin: String::new(),
        }),
        Some(toml::Value::Table(_)) => Err(ConfigError::invalid(key, "is a section, not a value")),
        Some(slot) => {
            *slot = value;
            Ok(())
        }
    }
}
