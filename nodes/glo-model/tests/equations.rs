//! The model's equations checked against values worked out independently.
//!
//! Every expected number below was computed by hand with python3 (plain `math`) from the paper's
//! equation as written plus the readings of docs/READINGS.md, never by calling this crate; the
//! comment next to each literal gives the formula and the inputs so that a reader can redo it.
//!
//! Tolerance: f64 results are compared with a relative tolerance of 1e-9 (`REL`); f32
//! observation features with an absolute tolerance of 1e-6 (`F32_ABS`). An expected value of
//! exactly 0 must come out as exactly 0.
//!
//! Equation numbers follow docs/READINGS.md: eqs. 1-7 mobility, 8-10 channel, 18-22 link and EE,
//! 24 propulsion, 25 observation, 28-29 reward; Algorithm 1 association.

use glo_model::action::{Action, ActionSpace};
use glo_model::association::{self, UNASSOCIATED};
use glo_model::channel::{self, GainMatrix};
use glo_model::config::{
    AngleUnit, AssociationCfg, AssociationReward, AssociationScheme, ChannelCfg, DistanceKind,
    DistanceNorm, Interference, RewardCfg, Scenario,
};
use glo_model::energy;
use glo_model::lora::{self, LinkMetrics, LinkParams};
use glo_model::mobility::{self, Mobility};
use glo_model::observation::{ObservationLayout, StateLayout};
use glo_model::propulsion;
use glo_model::reward::{self, RewardInputs};
use glo_model::{ConfigError, ModelError};
use nalgebra::Vector2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Relative tolerance for f64 results.
const REL: f64 = 1e-9;
/// Absolute tolerance for f32 observation features (all of order 1).
const F32_ABS: f32 = 1e-6;

#[track_caller]
fn close(actual: f64, expected: f64) {
    let tol = REL * expected.abs();
    assert!(
        (actual - expected).abs() <= tol,
        "got {actual:e}, expected {expected:e} (relative tolerance {REL:e})"
    );
}

#[track_caller]
fn close_all(actual: &[f64], expected: &[f64]) {
    assert_eq!(actual.len(), expected.len(), "lengths differ");
    for (a, e) in actual.iter().zip(expected) {
        close(*a, *e);
    }
}

#[track_caller]
fn close_f32(actual: f32, expected: f32) {
    assert!(
        (actual - expected).abs() <= F32_ABS,
        "got {actual}, expected {expected} (absolute tolerance {F32_ABS})"
    );
}

fn v2(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

// ---------------------------------------------------------------------------------------------
// Channel: eqs. 8-10 and the gain matrix.
// ---------------------------------------------------------------------------------------------

// eq. 9: phi = atan(H / horizontal) in degrees, H = 150 m.
#[test]
fn eq9_elevation_angle_degrees() {
    // atan2(150, 0) = 90 deg (UAV right above the ED).
    close(channel::elevation_deg(150.0, 0.0), 90.0);
    // atan(150/150) = 45 deg.
    close(channel::elevation_deg(150.0, 150.0), 45.0);
    // degrees(atan(150/477)) = 17.456558133666885
    close(channel::elevation_deg(150.0, 477.0), 17.456558133666885);
    // degrees(atan(150/500)) = 16.69924423399362
    close(channel::elevation_deg(150.0, 500.0), 16.69924423399362);
}

// eq. 8: P_LoS = 1 / (1 + vartheta exp(-lambda (phi - vartheta))), phi in degrees (reading 1),
// suburban lambda = 0.43, vartheta = 4.88.
#[test]
fn eq8_los_probability_degrees() {
    let cfg = ChannelCfg::default();
    assert_eq!(cfg.elevation_unit, AngleUnit::Degrees);
    // 1/(1 + 4.88 exp(-0.43 (90 - 4.88))) = 0.9999999999999993
    close(channel::los_probability(&cfg, 90.0), 0.9999999999999993);
    // 1/(1 + 4.88 exp(-0.43 (45 - 4.88))) = 0.9999998429112551
    close(channel::los_probability(&cfg, 45.0), 0.9999998429112551);
    // 1/(1 + 4.88 exp(-0.43 (30 - 4.88))) = 0.9999006194527955
    close(channel::los_probability(&cfg, 30.0), 0.9999006194527955);
    // 1/(1 + 4.88 exp(-0.43 (10 - 4.88))) = 0.6494118148773322
    close(channel::los_probability(&cfg, 10.0), 0.6494118148773322);
    // phi = vartheta: 1/(1 + 4.88) = 0.17006802721088435
    close(channel::los_probability(&cfg, 4.88), 0.17006802721088435);
}

// eq. 8 with the `radians` option: phi = radians(elevation) is put into the same formula.
#[test]
fn eq8_los_probability_radians_option() {
    let cfg = ChannelCfg {
        elevation_unit: AngleUnit::Radians,
        ..ChannelCfg::default()
    };
    // phi = pi/2: 1/(1 + 4.88 exp(-0.43 (1.5707963267948966 - 4.88))) = 0.047061155227757744
    close(channel::los_probability(&cfg, 90.0), 0.047061155227757744);
    // phi = pi/4: 1/(1 + 4.88 exp(-0.43 (0.7853981633974483 - 4.88))) = 0.03403217881129493
    close(channel::los_probability(&cfg, 45.0), 0.03403217881129493);
    // phi = pi/6: 1/(1 + 4.88 exp(-0.43 (0.5235987755982988 - 4.88))) = 0.030519405054422348
    close(channel::los_probability(&cfg, 30.0), 0.030519405054422348);
}

// eq. 10: L = 20 log10(4 pi f d / c) + eta_LoS P_LoS + eta_NLoS (1 - P_LoS),
// d = sqrt(h^2 + H^2) (reading 2), f = 868e6, c = 299792458, eta_LoS = 0.1, eta_NLoS = 21, H = 150,
// phi = degrees(atan2(H, h)). Gain G = 10^(-L/10).
#[test]
fn eq10_path_loss_and_gain_3d() {
    let cfg = ChannelCfg::default();
    // h = 0: d = 150, phi = 90, P_LoS = 0.9999999999999993,
    // free space 20 log10(4 pi 868e6 150 / c) = 74.74000290652684; L = 74.84000290652685
    close(channel::free_space_db(&cfg, 150.0), 74.74000290652684);
    close(channel::path_loss_db(&cfg, 150.0, 0.0), 74.84000290652685);
    // h = 100: d = 180.27756377319946, phi = 56.309932474020215, P_LoS = 0.9999999987864621,
    // free space 76.33701133520195; L = 76.4370113605649
    close(channel::path_loss_db(&cfg, 150.0, 100.0), 76.4370113605649);
    // h = 477: d = 500.0289991590488, phi = 17.456558133666885, P_LoS = 0.9786008946420853,
    // free space 85.19808156451552; L = 85.74532286649594
    close(channel::path_loss_db(&cfg, 150.0, 477.0), 85.74532286649594);
    // G = 10^(-L/10)
    close(
        channel::gain_from_path_loss(74.84000290652685),
        3.280950735345843e-08,
    );
    close(
        channel::gain_from_path_loss(76.4370113605649),
        2.2714274188973023e-08,
    );
    close(
        channel::gain_from_path_loss(85.74532286649594),
        2.663592070625303e-09,
    );
}

// eq. 10 with the `horizontal` distance option: free space over d = h (P_LoS still from
// phi = atan2(H, h) in degrees).
#[test]
fn eq10_path_loss_horizontal_option() {
    let cfg = ChannelCfg {
        path_loss_distance: DistanceKind::Horizontal,
        ..ChannelCfg::default()
    };
    // 20 log10(4 pi 868e6 100 / c) + 0.1 P + 21 (1 - P), P = 0.9999999987864621: 71.31817775077616
    close(channel::path_loss_db(&cfg, 150.0, 100.0), 71.31817775077616);
    // d = 477, P = 0.9786008946420853: 85.3357866081959
    close(channel::path_loss_db(&cfg, 150.0, 477.0), 85.3357866081959);
}

// eqs. 8 + 10 with the radians option at h = 100: P_LoS(radians(56.3099...)) instead.
#[test]
fn eq10_path_loss_radians_option() {
    let cfg = ChannelCfg {
        elevation_unit: AngleUnit::Radians,
        ..ChannelCfg::default()
    };
    // 76.33701133520195 + 0.1 P + 21 (1 - P), P = P_LoS(0.98279372324732...) : 96.56505691646204
    close(channel::path_loss_db(&cfg, 150.0, 100.0), 96.56505691646204);
}

// Gain matrix (eqs. 8-10, 27) for 2 UAVs x 3 EDs: UAVs at (0,0), (300,400); EDs at (0,0),
// (100,0), (300,0); H = 150. Entry in dB = -L(h), linear = 10^(-L/10), h the ground distance.
#[test]
fn gain_matrix_fill_2x3() {
    let cfg = ChannelCfg::default();
    let uavs = [v2(0.0, 0.0), v2(300.0, 400.0)];
    let eds = [v2(0.0, 0.0), v2(100.0, 0.0), v2(300.0, 0.0)];
    let mut g = GainMatrix::new(2, 3);
    g.fill(&cfg, 150.0, &uavs, &eds);
    assert_eq!((g.n_uavs, g.n_eds), (2, 3));
    // h: U0 -> 0, 100, 300; U1 -> 500, 447.21359549995793, 400.
    let db = [
        -74.84000290652685,
        -76.4370113605649,
        -81.83879720061171,
        -86.28617753825888,
        -85.07417627192898,
        -84.05065144407726,
    ];
    let lin = [
        3.280950735345843e-08,
        2.2714274188973023e-08,
        6.548175038030074e-09,
        2.351701770742587e-09,
        3.108725480023176e-09,
        3.934910471583566e-09,
    ];
    close_all(&g.db, &db);
    close_all(&g.linear(), &lin);
    // Row-major accessors: G_{1,2} is entry 1 * 3 + 2.
    close(g.get(1, 2), 3.934910471583566e-09);
    close(g.get_db(0, 1), -76.4370113605649);
}

#[test]
fn db_and_dbm_conversions() {
    // 10^((14 - 30)/10) = 0.025118864315095794 W
    close(channel::dbm_to_watts(14.0), 0.025118864315095794);
    // -120 dBm = 10^(-15) W
    close(channel::dbm_to_watts(-120.0), 1e-15);
    // 10^(-7.5/10) = 0.1778279410038923
    close(channel::db_to_linear(-7.5), 0.1778279410038923);
    close(channel::linear_to_db(0.01), -20.0);
}

// ---------------------------------------------------------------------------------------------
// LoRa link and energy efficiency: eqs. 18-22.
// ---------------------------------------------------------------------------------------------

/// Link constants of the default scenario: W = 125 kHz, sigma^2 = 1e-15 W, TP {2..14} dBm,
/// thresholds of Table III, P_circuit = 1e-4 W, interference = network.
fn default_link() -> LinkParams {
    LinkParams::new(&Scenario::default())
}

// eq. 18: rho = P_v G / sigma^2 with P_v and sigma^2 converted from dBm to W; eq. 19; eq. 20.
#[test]
fn eq18_19_20_snr_sinr_rate_functions() {
    let p = channel::dbm_to_watts(14.0);
    let n = channel::dbm_to_watts(-120.0);
    // 0.025118864315095794 * 1e-12 / 1e-15 = 25.11886431509579
    close(lora::snr(p, 1e-12, n), 25.11886431509579);
    // eq. 19: 10 / (4 + 1) = 2
    close(lora::sinr(10.0, 4.0), 2.0);
    close(lora::sinr(10.0, 0.0), 10.0);
    // eq. 20: 125e3 log2(1 + 3) = 250e3
    close(lora::shannon_rate(125e3, 3.0), 250e3);
    // 125e3 log2(1 + 1.584893192461114) = 171263.08371887327
    close(
        lora::shannon_rate(125e3, 1.584893192461114),
        171263.08371887327,
    );
}

// Table III thresholds converted to linear: 10^(dB/10).
#[test]
fn table3_thresholds_and_link_params() {
    let lp = default_link();
    close(lp.noise_w, 1e-15);
    close_all(
        &lp.threshold_linear,
        &[
            0.1778279410038923,
            0.1,
            0.05623413251903491,
            0.03162277660168379,
            0.01778279410038923,
            0.01,
        ],
    );
    close_all(
        &lp.tp_w,
        &[
            0.001584893192461114,
            0.0031622776601683794,
            0.00630957344480193,
            0.012589254117941675,
            0.025118864315095794,
        ],
    );
    assert_eq!(lp.spreading_factors, vec![7, 8, 9, 10, 11, 12]);
    close(lp.bandwidth_hz, 125e3);
    close(lp.p_circuit_w, 1e-4);
    assert_eq!(lp.interference, Interference::Network);
    // Decoding is SNR >= threshold (constraint 26g).
    assert!(lora::decodes(0.01, 0.01));
    assert!(!lora::decodes(0.0099, 0.01));
}

// eqs. 18-21, one ED: G = 1e-12, TP 2 dBm (idx 0), SF7 (idx 0).
#[test]
fn eq18_21_link_metrics_one_ed() {
    let lp = default_link();
    let g = GainMatrix::from_linear(1, 1, vec![1e-12]).unwrap();
    let mut m = LinkMetrics::new(1, 1);
    m.compute(&lp, &g, &[0], &[0], &[0]);
    // rho = 0.001584893192461114 * 1e-12 / 1e-15 = 1.584893192461114 >= 0.1778 (decodes)
    // rate = 125e3 log2(1 + rho / (0 + 1)) = 171263.08371887327
    close_all(&m.rate_bps, &[171263.08371887327]);
    assert_eq!(m.associated, vec![1]);
    assert_eq!(m.decoded, vec![1]);
    // P_T = 0.001584893192461114; P_T + P_c = 0.001584893192461114 + 1e-4
    close_all(&m.ed_tx_power_w, &[0.001584893192461114]);
    close_all(&m.ed_power_w, &[0.0016848931924611141]);
    // eq. 21: zeta = 171263.08371887327 / 0.0016848931924611141 = 101646255.37403367 bit/J
    close_all(&m.zeta, &[101646255.37403367]);
}

// eqs. 18-21, two co-channel EDs on the same UAV (and one unassociated ED that must not count):
// G = [1e-12, 7e-12 (unassociated), 4e-12], TP 8 dBm (idx 2), SF8 (idx 1).
#[test]
fn eq19_link_metrics_two_eds_same_uav() {
    let lp = default_link();
    let g = GainMatrix::from_linear(1, 3, vec![1e-12, 7e-12, 4e-12]).unwrap();
    let mut m = LinkMetrics::new(1, 3);
    m.compute(&lp, &g, &[0, UNASSOCIATED, 0], &[1], &[2]);
    // rho0 = 0.00630957344480193 * 1e-12 / 1e-15 = 6.30957344480193
    // rho2 = 0.00630957344480193 * 4e-12 / 1e-15 = 25.23829377920772
    // rate = 125e3 [log2(1 + rho0/(rho2 + 1)) + log2(1 + rho2/(rho0 + 1))] = 308199.12363578635
    close_all(&m.rate_bps, &[308199.12363578635]);
    assert_eq!(m.associated, vec![2]);
    assert_eq!(m.decoded, vec![2]);
    // P_T = 2 * 0.00630957344480193; + 2 * 1e-4
    close_all(&m.ed_tx_power_w, &[0.01261914688960386]);
    close_all(&m.ed_power_w, &[0.012819146889603861]);
    // zeta = 308199.12363578635 / 0.012819146889603861 = 24042093.150967114
    close_all(&m.zeta, &[24042093.150967114]);
}

// eqs. 18-21, fifteen co-channel EDs on one UAV: G_k = 1e-13 (k + 1), k = 0..14, TP 14 dBm
// (idx 4), SF12 (idx 5): rho_k = 2.5118864315095792 (k + 1), S = sum rho = 301.4263717811495;
// rate = sum_k 125e3 log2(1 + rho_k / (S - rho_k + 1)).
#[test]
fn eq19_link_metrics_fifteen_eds_same_uav() {
    let lp = default_link();
    let gains: Vec<f64> = (0..15).map(|k| 1e-13 * (k + 1) as f64).collect();
    let g = GainMatrix::from_linear(1, 15, gains).unwrap();
    let mut m = LinkMetrics::new(1, 15);
    m.compute(&lp, &g, &[0; 15], &[5], &[4]);
    close_all(&m.rate_bps, &[187991.673654473]);
    assert_eq!(m.associated, vec![15]);
    assert_eq!(m.decoded, vec![15]);
    // P_T = 15 * 0.025118864315095794 = 0.3767829647264369; + 15e-4
    close_all(&m.ed_tx_power_w, &[0.3767829647264369]);
    close_all(&m.ed_power_w, &[0.3782829647264369]);
    // zeta = 187991.673654473 / 0.3782829647264369 = 496960.45337495714
    close_all(&m.zeta, &[496960.45337495714]);
}

/// Two UAVs, four EDs: ED0, ED1 on UAV 0 (TP 5 dBm, idx 1), ED2, ED3 on UAV 1 (TP 11 dBm,
/// idx 3). Gains (row = UAV): [2e-12, 1e-12, 5e-13, 3e-13], [1e-13, 2e-13, 3e-12, 1.5e-12].
/// SNRs at the own UAV: rho = [6.324555320336758, 3.162277660168379, 37.76776235382503,
/// 18.883881176912514]. All meet SF9 (0.0562) and SF10 (0.0316).
fn two_uav_case(interference: Interference, sf: [usize; 2]) -> LinkMetrics {
    let mut lp = default_link();
    lp.interference = interference;
    let g = GainMatrix::from_linear(
        2,
        4,
        vec![2e-12, 1e-12, 5e-13, 3e-13, 1e-13, 2e-13, 3e-12, 1.5e-12],
    )
    .unwrap();
    let mut m = LinkMetrics::new(2, 4);
    m.compute(&lp, &g, &[0, 0, 1, 1], &sf, &[1, 3]);
    m
}

const TWO_UAV_TX_W: [f64; 2] = [0.006324555320336759, 0.02517850823588335];
const TWO_UAV_POWER_W: [f64; 2] = [0.0065245553203367584, 0.02537850823588335];

// eq. 19 as written (interference = network, reading 4): both UAVs on SF9, so every ED is
// interfered by the other three: SINR_v = rho_v / (sum_{v' != v} rho_v' + 1).
#[test]
fn eq19_two_uavs_same_sf_interfere_network() {
    let m = two_uav_case(Interference::Network, [2, 2]);
    // R0 = 125e3 [log2(1 + 6.3246/(3.1623 + 37.7678 + 18.8839 + 1))
    //            + log2(1 + 3.1623/(6.3246 + 37.7678 + 18.8839 + 1))] = 26542.838467831272
    // R1 = 125e3 [log2(1 + 37.7678/(6.3246 + 3.1623 + 18.8839 + 1))
    //            + log2(1 + 18.8839/(6.3246 + 3.1623 + 37.7678 + 1))] = 208654.3645520406
    close_all(&m.rate_bps, &[26542.838467831272, 208654.3645520406]);
    assert_eq!(m.decoded, vec![2, 2]);
    close_all(&m.ed_tx_power_w, &TWO_UAV_TX_W);
    close_all(&m.ed_power_w, &TWO_UAV_POWER_W);
    // zeta_u = R_u / (P_T + P_c)
    close_all(&m.zeta, &[4068145.209083964, 8221695.40513097]);
    // eq. 22 step term, lambda = 1/2: (4068145.209083964 + 8221695.40513097) / 2
    close(energy::system_energy_efficiency(&m.zeta), 6144920.307107467);
    // global: (R0 + R1) / (P0 + P1) = 7372245.069988451
    close(
        energy::global_energy_efficiency(&m.rate_bps, &m.ed_power_w),
        7372245.069988451,
    );
}

// eq. 19, network interference, UAV 0 on SF9 and UAV 1 on SF10: only co-gateway EDs interfere.
#[test]
fn eq19_two_uavs_different_sf_do_not_interfere() {
    let m = two_uav_case(Interference::Network, [2, 3]);
    // R0 = 125e3 [log2(1 + 6.3246/(3.1623 + 1)) + log2(1 + 3.1623/(6.3246 + 1))]
    //    = 231362.4883564116
    // R1 = 125e3 [log2(1 + 37.7678/(18.8839 + 1)) + log2(1 + 18.8839/(37.7678 + 1))]
    //    = 263533.3275256172
    close_all(&m.rate_bps, &[231362.4883564116, 263533.3275256172]);
    close_all(&m.zeta, &[35460269.24398429, 10384114.191274663]);
    close(
        energy::system_energy_efficiency(&m.zeta),
        22922191.717629477,
    );
    close(
        energy::global_energy_efficiency(&m.rate_bps, &m.ed_power_w),
        15512485.658623824,
    );
}

// eq. 19 with `interference = "same_gateway"`: same SF on both UAVs, yet only co-gateway EDs
// interfere, so the numbers equal the different-SF case above.
#[test]
fn eq19_same_gateway_option() {
    let m = two_uav_case(Interference::SameGateway, [2, 2]);
    close_all(&m.rate_bps, &[231362.4883564116, 263533.3275256172]);
    close_all(&m.zeta, &[35460269.24398429, 10384114.191274663]);
}

// eq. 19 with `interference = "none"`: SINR = SNR, rate = W log2(1 + rho).
#[test]
fn eq19_no_interference_option() {
    let m = two_uav_case(Interference::None, [2, 2]);
    // R0 = 125e3 [log2(1 + 6.324555320336758) + log2(1 + 3.162277660168379)] = 616264.2979525451
    // R1 = 125e3 [log2(1 + 37.76776235382503) + log2(1 + 18.883881176912514)] = 1198789.1303851143
    close_all(&m.rate_bps, &[616264.2979525451, 1198789.1303851143]);
    close_all(&m.zeta, &[94453072.6916631, 47236390.69888727]);
    close(energy::system_energy_efficiency(&m.zeta), 70844731.69527519);
    close(
        energy::global_energy_efficiency(&m.rate_bps, &m.ed_power_w),
        56892762.826339304,
    );
}

// Constraint 26g / reading 5 with Table III: SF12 threshold -20 dB = 0.01, TP 2 dBm. The gain at
// threshold is 0.01 * 1e-15 / 0.001584893192461114 = 6.30957344480193e-15.
// ED0: G = 6.30e-15 -> rho = 0.009984827112505017 (just below: no rate, still spends power and,
// as a transmitter on SF12, still interferes, eq. 19). ED1: G = 6.32e-15 ->
// rho = 0.010016524976354241 (just above).
#[test]
fn table3_threshold_just_below_and_above() {
    let lp = default_link();
    let g = GainMatrix::from_linear(1, 2, vec![6.30e-15, 6.32e-15]).unwrap();
    let mut m = LinkMetrics::new(1, 2);
    m.compute(&lp, &g, &[0, 0], &[5], &[0]);
    assert_eq!(m.associated, vec![2]);
    assert_eq!(m.decoded, vec![1]);
    // rate = 125e3 log2(1 + 0.010016524976354241 / (0.009984827112505017 + 1)) = 1779.680612925743
    close_all(&m.rate_bps, &[1779.680612925743]);
    // P_T = 2 * 0.001584893192461114, P_T + P_c = 0.0033697863849222283
    close_all(&m.ed_tx_power_w, &[0.003169786384922228]);
    close_all(&m.ed_power_w, &[0.0033697863849222283]);
    // zeta = 1779.680612925743 / 0.0033697863849222283 = 528128.6139942715
    close_all(&m.zeta, &[528128.6139942715]);
}

// Reading 5 and eq. 21: a UAV whose only link is below threshold has rate 0 and zeta 0 but spends
// P_T + P_c = 0.001584893192461114 + 1e-4; a UAV with no ED has zeta 0 (reading 6) and no power.
#[test]
fn eq21_undecoded_link_spends_power_and_idle_uav_has_zero_zeta() {
    let lp = default_link();
    let g = GainMatrix::from_linear(2, 1, vec![6.30e-15, 1e-12]).unwrap();
    let mut m = LinkMetrics::new(2, 1);
    m.compute(&lp, &g, &[0], &[5, 0], &[0, 0]);
    assert_eq!(m.associated, vec![1, 0]);
    assert_eq!(m.decoded, vec![0, 0]);
    assert_eq!(m.rate_bps, vec![0.0, 0.0]);
    close(m.ed_tx_power_w[0], 0.001584893192461114);
    close(m.ed_power_w[0], 0.0016848931924611141);
    assert_eq!(m.ed_power_w[1], 0.0);
    assert_eq!(m.zeta, vec![0.0, 0.0]);
    assert_eq!(energy::system_energy_efficiency(&m.zeta), 0.0);
}

// eq. 22 step term with lambda_u = 1/U and an idle UAV: UAV 0 serves one ED as in the one-ED
// case (zeta = 101646255.37403367), UAV 1 serves none (zeta = 0):
// EE_sys[t] = (101646255.37403367 + 0) / 2 = 50823127.68701684; global EE = R / P of UAV 0.
#[test]
fn eq22_weighted_ee_counts_idle_uav_with_zero() {
    let lp = default_link();
    let g = GainMatrix::from_linear(2, 1, vec![1e-12, 1e-13]).unwrap();
    let mut m = LinkMetrics::new(2, 1);
    m.compute(&lp, &g, &[0], &[0, 0], &[0, 0]);
    close_all(&m.zeta, &[101646255.37403367, 0.0]);
    close(energy::system_energy_efficiency(&m.zeta), 50823127.68701684);
    close(
        energy::global_energy_efficiency(&m.rate_bps, &m.ed_power_w),
        101646255.37403367,
    );
}

#[test]
fn eq21_22_energy_functions() {
    // eq. 21: 1000 / 0.5 = 2000; no power -> 0.
    close(energy::uav_energy_efficiency(1000.0, 0.5), 2000.0);
    assert_eq!(energy::uav_energy_efficiency(1000.0, 0.0), 0.0);
    // eq. 22, lambda = 1/3: (3 + 6 + 0) / 3 = 3
    close(energy::system_energy_efficiency(&[3.0, 6.0, 0.0]), 3.0);
    assert_eq!(energy::system_energy_efficiency(&[]), 0.0);
    // global: (3 + 6 + 0) / (1 + 2 + 0) = 3 ; no power at all -> 0
    close(
        energy::global_energy_efficiency(&[3.0, 6.0, 0.0], &[1.0, 2.0, 0.0]),
        3.0,
    );
    assert_eq!(energy::global_energy_efficiency(&[0.0], &[0.0]), 0.0);
}

// ---------------------------------------------------------------------------------------------
// Propulsion: eq. 24 (Zeng, Xu, Zhang 2019 with the square root kept, reading 7).
// ---------------------------------------------------------------------------------------------

// P(V) = P0 (1 + 3 V^2 / U_tip^2) + P_i k (sqrt(k^2 + V^4/(4 v0^4)) - V^2/(2 v0^2))^(1/2)
//        + d0 rho s A V^3 / 2,
// P0 = 79.86, P_i = 88.63, U_tip = 120, v0 = 4.03, d0 = 0.6, rho = 1.225, s = 0.05, A = 0.503, k = 1.
#[test]
fn eq24_propulsion_power() {
    let cfg = Scenario::default().propulsion;
    assert!(cfg.induced_sqrt);
    // hover: P0 + P_i = 79.86 + 88.63 = 168.49
    close(propulsion::power(&cfg, 0.0), 168.49);
    close(propulsion::hover_power(&cfg), 168.49);
    // V = 10: 126.0336867737212
    close(propulsion::power(&cfg, 10.0), 126.0336867737212);
    // V = 30: 356.28865091975166
    close(propulsion::power(&cfg, 30.0), 356.28865091975166);
}

// eq. 24 as printed (no square root on the induced term): V = 10 -> 104.79980927445395,
// V = 30 -> 345.9834722650132; hover unchanged (168.49).
#[test]
fn eq24_propulsion_power_without_sqrt_option() {
    let cfg = glo_model::config::PropulsionCfg {
        induced_sqrt: false,
        ..Scenario::default().propulsion
    };
    close(propulsion::power(&cfg, 0.0), 168.49);
    close(propulsion::power(&cfg, 10.0), 104.79980927445395);
    close(propulsion::power(&cfg, 30.0), 345.9834722650132);
}

// eq. 24 at the speed set {0, 6, ..., 30} and the P_max = 300 W constraint:
// P = 168.49, 137.40992232448164, 127.80674791647446, 158.9719907016027, 232.08979449618818,
// 356.28865091975166: all feasible but 30 m/s.
#[test]
fn eq24_feasible_speeds_under_p_max() {
    let mob = Mobility::new(&Scenario::default());
    close_all(&mob.speeds_mps, &[0.0, 6.0, 12.0, 18.0, 24.0, 30.0]);
    close_all(
        &mob.power_w,
        &[
            168.49,
            137.40992232448164,
            127.80674791647446,
            158.9719907016027,
            232.08979449618818,
            356.28865091975166,
        ],
    );
    assert_eq!(mob.feasible, vec![true, true, true, true, true, false]);
    // Clamping to the fastest feasible speed not above the request (reading 7).
    assert_eq!(mob.clamp_speed(5), 4);
    assert_eq!(mob.clamp_speed(4), 4);
    assert_eq!(mob.clamp_speed(2), 2);
    assert_eq!(mob.clamp_speed(0), 0);
    close(mob.max_feasible_speed_mps(), 24.0);
}

// ---------------------------------------------------------------------------------------------
// Mobility: eqs. 1-7.
// ---------------------------------------------------------------------------------------------

// The cone: theta_i = -beta/2 + beta i / N, beta = 120 deg, N = 16; speeds S_max k / M.
#[test]
fn cone_directions_table() {
    let mob = Mobility::new(&Scenario::default());
    assert_eq!(mob.directions_rad.len(), 17);
    // -pi/3, 0, +pi/3, and -pi/3 + 3 (2 pi/3)/16 = -0.6544984694978735
    close(mob.directions_rad[0], -1.0471975511965976);
    assert!(mob.directions_rad[8].abs() < 1e-15);
    close(mob.directions_rad[16], 1.0471975511965976);
    close(mob.directions_rad[3], -0.6544984694978735);
    close(mob.dt_s, 0.5);
}

// eq. 1 (with atan2, reading 8) and eq. 2.
#[test]
fn eq1_eq2_heading_and_position_update() {
    let cs = v2(900.0, 900.0);
    // q = (100, 200), theta = -pi/3: atan2(700, 800) + pi/3 = 1.7660275508182222
    let h = mobility::heading(&v2(100.0, 200.0), &cs, -1.0471975511965976);
    close(h, 1.7660275508182222);
    // eq. 2 with s = 18, dt = 0.5: (100 + 9 cos h, 200 + 9 sin h)
    let p = mobility::advance(&v2(100.0, 200.0), h, 18.0, 0.5);
    close(p.x, 98.25405965587173);
    close(p.y, 208.82902555861887);
    // Outside the first quadrant: q = (950, 980), theta = pi/6 (FRAC_PI_6):
    // atan2(-80, -50) - pi/6 = -2.129395642138459 - 0.5235987755982989 = -2.6529944177367577
    // (the paper's arctan(|80/50|) = 1.0121970114513341 would point away from the CS).
    let h2 = mobility::heading(&v2(950.0, 980.0), &cs, std::f64::consts::FRAC_PI_6);
    close(h2, -2.6529944177367577);
    // eq. 2 with s = 30, dt = 0.5: (950 + 15 cos h2, 980 + 15 sin h2)
    let p2 = mobility::advance(&v2(950.0, 980.0), h2, 30.0, 0.5);
    close(p2.x, 936.7551245296381);
    close(p2.y, 972.959170945506);
}

// eqs. 4-5: positions clipped to [0, 1000] x [0, 1000]; eq. 7 horizontal UAV distance.
#[test]
fn eq4_5_clip_to_area_and_eq7_distance() {
    let c = mobility::clip_to_area(v2(1005.0, -3.0), [1000.0, 1000.0]);
    assert_eq!((c.x, c.y), (1000.0, 0.0));
    let c = mobility::clip_to_area(v2(12.5, 999.0), [1000.0, 1000.0]);
    assert_eq!((c.x, c.y), (12.5, 999.0));
    // sqrt(3^2 + 4^2) = 5
    close(mobility::uav_distance(&v2(1.0, 1.0), &v2(4.0, 5.0)), 5.0);
}

// move_uavs: P_max clamp (30 -> 24 m/s) and clipping (eqs. 2, 4-5). UAV at (2, 995), theta =
// -pi/3: h = atan2(-95, 898) + pi/3 = 0.9417989338677344; 12 m step ->
// (2 + 12 cos h, 995 + 12 sin h) = (9.060011934473792, 1004.7034133934965) -> y clipped to 1000.
#[test]
fn move_uavs_clamps_speed_and_clips_to_area() {
    let mob = Mobility::new(&Scenario::default());
    let mut pos = [v2(2.0, 995.0)];
    let mut speed = [5];
    let mut violated = [true];
    mob.move_uavs(&mut pos, &[0], &mut speed, &mut violated);
    assert_eq!(speed, [4]);
    assert_eq!(violated, [false]);
    close(pos[0].x, 9.060011934473792);
    assert_eq!(pos[0].y, 1000.0);
}

// eq. 6 handling in move_uavs: UAV 0 hovers at (500, 500); UAV 1 at (490, 490) flies towards
// the CS (theta = 0, heading 45 deg) asking for 30 m/s. Clamped to 24 m/s: (490 + 12/sqrt 2) x 2
// = 498.4852813742386, 2.142135623730934 m from UAV 0 < 3 -> slowed to 18 m/s:
// 490 + 9/sqrt 2 = 496.3639610306789, 5.142135623730958 m away >= 3. UAV 1 is flagged.
#[test]
fn eq6_move_uavs_safety_distance_slows_second_uav() {
    let mob = Mobility::new(&Scenario::default());
    let mut pos = [v2(500.0, 500.0), v2(490.0, 490.0)];
    let mut speed = [0, 5];
    let mut violated = [false, false];
    mob.move_uavs(&mut pos, &[8, 8], &mut speed, &mut violated);
    assert_eq!(speed, [0, 3]);
    assert_eq!(violated, [false, true]);
    assert_eq!((pos[0].x, pos[0].y), (500.0, 500.0));
    close(pos[1].x, 496.3639610306789);
    close(pos[1].y, 496.3639610306789);
    assert!(mobility::uav_distance(&pos[0], &pos[1]) >= 3.0);
}

// eq. 6: two hovering UAVs 2 m apart (< D_safe = 3): no speed is safe, both stay and are flagged.
#[test]
fn eq6_move_uavs_unsafe_hover_stays_and_flags() {
    let mob = Mobility::new(&Scenario::default());
    let mut pos = [v2(500.0, 500.0), v2(502.0, 500.0)];
    let mut speed = [0, 0];
    let mut violated = [false, false];
    mob.move_uavs(&mut pos, &[8, 8], &mut speed, &mut violated);
    assert_eq!(violated, [true, true]);
    assert_eq!(speed, [0, 0]);
    assert_eq!((pos[1].x, pos[1].y), (502.0, 500.0));
}

// ---------------------------------------------------------------------------------------------
// Association: Algorithm 1 and the random ablation.
// ---------------------------------------------------------------------------------------------

fn assoc_cfg(quota: usize) -> AssociationCfg {
    AssociationCfg {
        scheme: AssociationScheme::Gain,
        r_comm_m: 500.0,
        range_distance: DistanceKind::ThreeD,
        quota,
    }
}

// Algorithm 1 line 5, 3-D distance (reading 9), R_comm = 500, H = 150:
// h = 476 -> sqrt(476^2 + 150^2) = 499.0751 <= 500 (in); h = 477 -> 500.0290 > 500 (out);
// with the horizontal option h = 477 <= 500 (in).
#[test]
fn alg1_range_test_3d_and_horizontal() {
    let cfg = assoc_cfg(16);
    let uav = v2(0.0, 0.0);
    assert!(association::in_range(&cfg, 150.0, &uav, &v2(476.0, 0.0)));
    assert!(!association::in_range(&cfg, 150.0, &uav, &v2(477.0, 0.0)));
    assert!(!association::in_range(&cfg, 150.0, &uav, &v2(300.0, 400.0))); // 522 m
    let horiz = AssociationCfg {
        range_distance: DistanceKind::Horizontal,
        ..cfg
    };
    assert!(association::in_range(&horiz, 150.0, &uav, &v2(477.0, 0.0)));
    assert!(association::in_range(
        &horiz,
        150.0,
        &uav,
        &v2(300.0, 400.0)
    )); // exactly 500
}

// Algorithm 1 on a hand case, quota 2: UAVs at (300, 0), (500, 0); H = 150; hand gains.
// ED0 (300,0): both in range, G = [2e-10, 1e-10] -> UAV 0.
// ED1 (400,0): both in range, G tie [5e-11, 5e-11] -> lowest index, UAV 0 (now full).
// ED2 (350,0): G = [9e-10, 1e-10], UAV 0 full -> UAV 1 (index order: ED1 came first).
// ED3 (900,0): UAV 0 at 3-D sqrt(600^2 + 150^2) = 618 m is out of range despite the higher gain
//              G = [1e-9, 1e-12]; UAV 1 at sqrt(400^2 + 150^2) = 427 m -> UAV 1 (now full).
// ED4 (450,0): both in range, both full -> unassociated.
#[test]
fn alg1_gain_based_hand_case() {
    let cfg = assoc_cfg(2);
    let uavs = [v2(300.0, 0.0), v2(500.0, 0.0)];
    let eds = [
        v2(300.0, 0.0),
        v2(400.0, 0.0),
        v2(350.0, 0.0),
        v2(900.0, 0.0),
        v2(450.0, 0.0),
    ];
    #[rustfmt::skip]
    let g = GainMatrix::from_linear(2, 5, vec![
        2e-10, 5e-11, 9e-10, 1e-9, 1e-10,
        1e-10, 5e-11, 1e-10, 1e-12, 2e-10,
    ])
    .unwrap();
    let mut load = [7, 7];
    let mut out = [9; 5];
    association::gain_based(&cfg, 150.0, &g, &uavs, &eds, &mut load, &mut out).unwrap();
    assert_eq!(out, [0, 0, 1, 1, UNASSOCIATED]);
    assert_eq!(load, [2, 2]);
}

// Algorithm 1 on the eq. 10 gains of the 2x3 fill case (UAVs (0,0), (300,400); EDs (0,0),
// (100,0), (300,0)); G_dB rows [-74.84, -76.44, -81.84], [-86.29, -85.07, -84.05]. All EDs
// prefer UAV 0; with quota 2 the third (ED2, 3-D distance to UAV 1 sqrt(400^2+150^2) = 427 m)
// goes to UAV 1; with quota 16 all stay on UAV 0.
#[test]
fn alg1_gain_based_on_channel_gains_quota() {
    let ch = ChannelCfg::default();
    let uavs = [v2(0.0, 0.0), v2(300.0, 400.0)];
    let eds = [v2(0.0, 0.0), v2(100.0, 0.0), v2(300.0, 0.0)];
    let mut g = GainMatrix::new(2, 3);
    g.fill(&ch, 150.0, &uavs, &eds);
    let mut load = [0; 2];
    let mut out = [0; 3];
    association::gain_based(&assoc_cfg(2), 150.0, &g, &uavs, &eds, &mut load, &mut out).unwrap();
    assert_eq!(out, [0, 0, 1]);
    association::gain_based(&assoc_cfg(16), 150.0, &g, &uavs, &eds, &mut load, &mut out).unwrap();
    assert_eq!(out, [0, 0, 0]);
    assert_eq!(load, [3, 0]);
}

#[test]
fn alg1_refuses_bad_gain() {
    let g = GainMatrix {
        n_uavs: 1,
        n_eds: 1,
        db: vec![f64::NAN],
    };
    let mut load = [0];
    let mut out = [0];
    let err = association::gain_based(
        &assoc_cfg(2),
        150.0,
        &g,
        &[v2(0.0, 0.0)],
        &[v2(0.0, 0.0)],
        &mut load,
        &mut out,
    )
    .unwrap_err();
    assert!(matches!(err, ModelError::BadGain { uav: 0, ed: 0, .. }));
    assert!(GainMatrix::from_linear(1, 2, vec![1e-9, 0.0]).is_err());
    assert!(GainMatrix::from_linear(1, 2, vec![1e-9]).is_err());
}

// Random association (ablation): replaying the EDs in index order with an independent range
// test (dx^2 + dy^2 + 150^2 <= 500^2) and running loads, every ED joins one of the UAVs that
// were eligible at its turn, and is left out only when none was; loads never exceed the quota.
#[test]
fn random_association_respects_range_and_quota() {
    let cfg = assoc_cfg(16);
    let uavs = [v2(200.0, 200.0), v2(500.0, 500.0), v2(800.0, 200.0)];
    let eds: Vec<Vector2<f64>> = (0..100)
        .map(|k| v2(10.0 * (k % 10) as f64 * 11.0, 100.0 * (k / 10) as f64 + 5.0))
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let mut load = [0; 3];
    let mut out = vec![0; eds.len()];
    association::random(&cfg, 150.0, &uavs, &eds, &mut rng, &mut load, &mut out);
    let reach = |u: usize, v: usize| {
        let d = uavs[u] - eds[v];
        d.x * d.x + d.y * d.y + 150.0 * 150.0 <= 500.0 * 500.0
    };
    let mut running = [0usize; 3];
    let mut not_first = 0;
    for (v, &o) in out.iter().enumerate() {
        let eligible: Vec<usize> = (0..3).filter(|&u| running[u] < 16 && reach(u, v)).collect();
        if eligible.is_empty() {
            assert_eq!(o, UNASSOCIATED, "ED {v} had no eligible UAV");
        } else {
            let u = usize::try_from(o).expect("ED with an eligible UAV is associated");
            assert!(eligible.contains(&u), "ED {v} joined ineligible UAV {u}");
            not_first += usize::from(u != eligible[0]);
            running[u] += 1;
        }
    }
    assert_eq!(load, running);
    assert!(load.iter().all(|&l| l <= 16));
    // 44, 60 and 42 of the 100 EDs are in range of UAV 0, 1, 2 (13, 18, 13 of them of that UAV
    // only): with this seed every quota fills.
    assert_eq!(load, [16, 16, 16]);
    assert!(
        not_first > 0,
        "random association always picked the first eligible UAV"
    );
}

// ---------------------------------------------------------------------------------------------
// Reward: eqs. 28-29.
// ---------------------------------------------------------------------------------------------

// R_u = w1 hat a + w2 EE - w3 D_safe - w4 d_cs / diag - I[t = T] w5 (1 - Xi),
// w = (10, 1e-5, 200, 2, 400), diag = sqrt(1000^2 + 1000^2) = 1414.213562373095 (reading 12).
#[test]
fn eq28_29_agent_and_team_reward() {
    let cfg = RewardCfg::default();
    assert_eq!(cfg.association_reward, AssociationReward::AnyDecoded);
    let diag = 1414.213562373095;
    let a = RewardInputs {
        decoded: 3,
        ee_bit_per_j: 5e6,
        collision: false,
        d_cs_m: 500.0,
        last_step: false,
        arrived: false,
        ed_power_frac: 0.0,
        slack_deficit_steps: 0.0,
        nearest_uav_m: f64::INFINITY,
        urgent_progress: 0.0,
    };
    // 10 * 1 + 1e-5 * 5e6 - 0 - 2 * 500 / 1414.213562373095 = 59.29289321881346
    let ra = reward::agent_reward(&cfg, diag, &a);
    close(ra, 59.29289321881346);
    let b = RewardInputs {
        decoded: 0,
        ee_bit_per_j: 2e6,
        collision: true,
        d_cs_m: 1000.0,
        last_step: true,
        arrived: false,
        ed_power_frac: 0.0,
        slack_deficit_steps: 0.0,
        nearest_uav_m: f64::INFINITY,
        urgent_progress: 0.0,
    };
    // 0 + 20 - 200 - 2 * 1000 / 1414.213562373095 - 400 (terminal) = -581.4142135623731
    let rb = reward::agent_reward(&cfg, diag, &b);
    close(rb, -581.4142135623731);
    let c = RewardInputs {
        decoded: 1,
        ee_bit_per_j: 2e6,
        collision: false,
        d_cs_m: 10.0,
        last_step: true,
        arrived: true,
        ed_power_frac: 0.0,
        slack_deficit_steps: 0.0,
        nearest_uav_m: f64::INFINITY,
        urgent_progress: 0.0,
    };
    // 10 + 20 - 0 - 2 * 10 / 1414.213562373095 - 0 (arrived) = 29.985857864376268
    let rc = reward::agent_reward(&cfg, diag, &c);
    close(rc, 29.985857864376268);
    // eq. 29: 59.29289321881346 - 581.4142135623731 + 29.985857864376268 = -492.1354624791834
    close(reward::team_reward(&[ra, rb, rc]), -492.1354624791834);
}

// eq. 28 with `association_reward = "decoded_count"`: w1 times the number of decoded links;
// and `distance_norm = "metres"`.
#[test]
fn eq28_reward_options() {
    let diag = 1414.213562373095;
    let count = RewardCfg {
        association_reward: AssociationReward::DecodedCount,
        ..RewardCfg::default()
    };
    let a = RewardInputs {
        decoded: 3,
        ee_bit_per_j: 5e6,
        collision: false,
        d_cs_m: 500.0,
        last_step: false,
        arrived: false,
        ed_power_frac: 0.0,
        slack_deficit_steps: 0.0,
        nearest_uav_m: f64::INFINITY,
        urgent_progress: 0.0,
    };
    // 10 * 3 + 50 - 2 * 500 / 1414.213562373095 = 79.29289321881345
    close(reward::agent_reward(&count, diag, &a), 79.29289321881345);
    // no decoded link: 0 + 50 - 0.7071067811865476 = 49.29289321881346 under both options
    let none = RewardInputs { decoded: 0, ..a };
    close(reward::agent_reward(&count, diag, &none), 49.29289321881346);
    close(
        reward::agent_reward(&RewardCfg::default(), diag, &none),
        49.29289321881346,
    );
    let metres = RewardCfg {
        distance_norm: DistanceNorm::Metres,
        ..RewardCfg::default()
    };
    // 10 + 50 - 2 * 500 = -940
    close(reward::agent_reward(&metres, diag, &a), -940.0);
}

// ---------------------------------------------------------------------------------------------
// Actions: the discretised a_u and its flattening.
// ---------------------------------------------------------------------------------------------

#[test]
fn action_space_flattening() {
    let space = ActionSpace::new(&Scenario::default());
    assert_eq!(space.nvec, [17, 6, 6, 5]);
    // 17 * 6 * 6 * 5 = 3060
    assert_eq!(space.flat_len(), 3060);
    let a = Action {
        direction: 3,
        speed: 2,
        sf: 4,
        tp: 1,
    };
    // ((3 * 6 + 2) * 6 + 4) * 5 + 1 = 621
    assert_eq!(space.flatten(&a), 621);
    assert_eq!(space.unflatten(0, 621).unwrap(), a);
    // ((16 * 6 + 5) * 6 + 5) * 5 + 4 = 3059, the last one
    let last = Action {
        direction: 16,
        speed: 5,
        sf: 5,
        tp: 4,
    };
    assert_eq!(space.flatten(&last), 3059);
    for i in 0..space.flat_len() {
        let a = space.unflatten(0, i).unwrap();
        space.check(0, &a).unwrap();
        assert_eq!(space.flatten(&a), i);
    }
}

#[test]
fn action_out_of_range_errors_name_the_component() {
    let space = ActionSpace::new(&Scenario::default());
    let bad_speed = Action {
        direction: 0,
        speed: 6,
        sf: 0,
        tp: 0,
    };
    let e = space.check(1, &bad_speed).unwrap_err();
    assert!(matches!(
        e,
        ModelError::ActionOutOfRange {
            uav: 1,
            component: "speed",
            value: 6,
            len: 6
        }
    ));
    let msg = e.to_string();
    assert!(msg.contains("speed") && msg.contains("UAV 1"), "{msg}");
    for (a, name) in [
        (
            Action {
                direction: 17,
                ..Action::default()
            },
            "direction",
        ),
        (
            Action {
                sf: 6,
                ..Action::default()
            },
            "sf",
        ),
        (
            Action {
                tp: 5,
                ..Action::default()
            },
            "tp",
        ),
    ] {
        let msg = space.check(0, &a).unwrap_err().to_string();
        assert!(msg.contains(name), "{msg} should name {name}");
    }
    let e = space.unflatten(2, 3060).unwrap_err();
    assert!(matches!(
        e,
        ModelError::FlatActionOutOfRange {
            uav: 2,
            value: 3060,
            len: 3060
        }
    ));
}

// ---------------------------------------------------------------------------------------------
// Observation (eq. 25, reading 10) and global state (reading 11).
// ---------------------------------------------------------------------------------------------

// dim = 5 + 4 Lambda_max + 3 (U - 1) + 1 = 5 + 64 + 3 + 1 = 73 for U = 2, Lambda_max = 16.
/// The paper's observation (layout version 1, sensing radius D_safe).
fn paper() -> Scenario {
    Scenario::default()
        .with_overrides(glo_model::config::preset("paper").unwrap())
        .unwrap()
}

#[test]
fn eq25_observation_and_state_dims() {
    let sc = paper();
    let obs = ObservationLayout::new(&sc);
    assert_eq!(obs.dim(), 73);
    assert_eq!(obs.neighbour_offset(), 69);
    assert_eq!(obs.clock_offset(), 72);
    let no_clock = ObservationLayout::new(
        &sc.with_overrides(&["observation.mission_clock=false"])
            .unwrap(),
    );
    assert_eq!(no_clock.dim(), 72);
    // U = 3: 5 + 64 + 6 + 1 = 76
    let three = ObservationLayout::new(&sc.with_overrides(&["uav.count=3"]).unwrap());
    assert_eq!(three.dim(), 76);
    // state: 2U + 2V + U + UV + 2 + 1 = 4 + 100 + 2 + 100 + 3 = 209 for U = 2, V = 50
    let st = StateLayout {
        n_uavs: 2,
        n_eds: 50,
    };
    assert_eq!(st.dim(), 209);
    // the field table covers the vector exactly
    let fields = obs.fields();
    let covered: usize = fields.iter().map(|f| f.len).sum();
    assert_eq!(covered, 73);
}

// One hand-built o_u (eq. 25, reading 10) for the default scenario (area 1000 x 1000,
// P_max = 300, CS (900, 900), gain (G_dB + 95) / 25, sensing radius 3, T = 400):
// q = (250, 750) -> (2*250/1000 - 1, 2*750/1000 - 1) = (-0.5, 0.5); kappa = 168.49 / 300
// = 0.5616333333333333; CS -> (0.8, 0.8);
// ED slot 0: (100, 900), -90 dB -> (-0.8, 0.8, (-90 + 95)/25 = 0.2, 1);
// ED slot 1: (500, 500), -120 dB -> (0, 0, -1, 1); slots 2..15 zero;
// neighbour (251, 751), 1.414 m away <= 3 -> (-0.498, 0.502, 1); clock t = 100: 300/400 = 0.75.
#[test]
fn eq25_observation_write_hand_case() {
    let obs = ObservationLayout::new(&paper());
    let mut out = vec![9.0f32; obs.dim()];
    let eds = vec![(v2(100.0, 900.0), -90.0), (v2(500.0, 500.0), -120.0)];
    obs.write(
        &mut out,
        &v2(250.0, 750.0),
        168.49,
        100,
        eds.into_iter(),
        std::iter::once(v2(251.0, 751.0)),
        &[],
        None::<&mut ChaCha8Rng>,
    );
    let mut expected = vec![0.0f32; 73];
    expected[..5].copy_from_slice(&[-0.5, 0.5, 0.561_633_3, 0.8, 0.8]);
    expected[5..9].copy_from_slice(&[-0.8, 0.8, 0.2, 1.0]);
    expected[9..13].copy_from_slice(&[0.0, 0.0, -1.0, 1.0]);
    expected[69..72].copy_from_slice(&[-0.498, 0.502, 1.0]);
    expected[72] = 0.75;
    for (i, (a, e)) in out.iter().zip(&expected).enumerate() {
        assert!(
            (a - e).abs() <= F32_ABS,
            "feature {i}: got {a}, expected {e}"
        );
    }
    // A neighbour 5 m away (> sensing radius 3) is left out; clock at t = 400 is 0.
    obs.write(
        &mut out,
        &v2(250.0, 750.0),
        168.49,
        400,
        std::iter::empty(),
        std::iter::once(v2(253.0, 754.0)),
        &[],
        None::<&mut ChaCha8Rng>,
    );
    assert!(out[5..].iter().all(|&x| x == 0.0));
    close_f32(out[2], 0.561_633_3);
}

// Noisy CSI (reading 10): N(0, 0.03) is added to the present gain features only.
#[test]
fn eq25_noisy_gains_touch_only_gain_features() {
    let sc = Scenario::default()
        .with_overrides(&["observation.noisy_gains=true"])
        .unwrap();
    let obs = ObservationLayout::new(&sc);
    close(obs.gain_noise_std, 0.03f64.sqrt());
    let eds = || vec![(v2(100.0, 900.0), -90.0), (v2(500.0, 500.0), -120.0)].into_iter();
    let mut clean = vec![0.0f32; obs.dim()];
    let mut noisy = vec![0.0f32; obs.dim()];
    obs.write(
        &mut clean,
        &v2(250.0, 750.0),
        168.49,
        100,
        eds(),
        std::iter::empty(),
        &[],
        None::<&mut ChaCha8Rng>,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    obs.write(
        &mut noisy,
        &v2(250.0, 750.0),
        168.49,
        100,
        eds(),
        std::iter::empty(),
        &[],
        Some(&mut rng),
    );
    for i in 0..obs.dim() {
        if i == 7 || i == 11 {
            assert_ne!(clean[i], noisy[i], "gain feature {i} should be noisy");
        } else {
            assert_eq!(clean[i], noisy[i], "feature {i} should be clean");
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Scenario configuration.
// ---------------------------------------------------------------------------------------------

#[test]
fn config_unknown_key_in_toml_names_it() {
    let e = Scenario::from_toml_str("[uav]\nfoo = 1\n", "test.toml").unwrap_err();
    assert!(
        matches!(&e, ConfigError::UnknownKey { key, .. } if key == "uav.foo"),
        "{e:?}"
    );
    let msg = e.to_string();
    assert!(msg.contains("uav.foo"), "{msg}");
    assert!(msg.contains("test.toml"), "{msg}");
}

#[test]
fn config_unknown_key_in_override_names_it() {
    let e = Scenario::default()
        .with_overrides(&["uav.fooo=1"])
        .unwrap_err();
    assert!(
        matches!(&e, ConfigError::UnknownKey { key, .. } if key == "uav.fooo"),
        "{e:?}"
    );
    assert!(e.to_string().contains("uav.fooo"), "{e}");
    let e = Scenario::default()
        .with_overrides(&["nosuchsection.x=1"])
        .unwrap_err();
    assert!(e.to_string().contains("nosuchsection.x"), "{e}");
    let e = Scenario::default()
        .with_overrides(&["uav.count"])
        .unwrap_err();
    assert!(matches!(e, ConfigError::BadOverride(_)), "{e:?}");
}

#[test]
fn config_out_of_range_values_name_the_key() {
    for (set, key) in [
        ("uav.count=0", "uav.count"),
        ("propulsion.p_max_w=100", "propulsion.p_max_w"),
        ("association.quota=0", "association.quota"),
        ("channel.frequency_hz=-1", "channel.frequency_hz"),
    ] {
        let e = Scenario::default().with_overrides(&[set]).unwrap_err();
        assert!(
            matches!(&e, ConfigError::Invalid { key: k, .. } if k == key),
            "{set}: {e:?}"
        );
        assert!(e.to_string().contains(key), "{set}: {e}");
    }
    let e = Scenario::from_toml_str("[uav]\ncount = 0\n", "t.toml").unwrap_err();
    assert!(e.to_string().contains("uav.count"), "{e}");
    let e = Scenario::from_toml_str("[propulsion]\np_max_w = 100.0\n", "t.toml").unwrap_err();
    assert!(e.to_string().contains("propulsion.p_max_w"), "{e}");
    // A value of the wrong type names its key too.
    let e = Scenario::default()
        .with_overrides(&["uav.count=\"two\""])
        .unwrap_err();
    assert!(e.to_string().contains("uav.count"), "{e}");
}

#[test]
fn config_valid_overrides_and_toml() {
    let sc = Scenario::default()
        .with_overrides(&[
            "uav.count=3",
            "uav.altitude_m=120",
            "lora.interference=\"same_gateway\"",
            "channel.elevation_unit=radians",
        ])
        .unwrap();
    assert_eq!(sc.uav.count, 3);
    assert_eq!(sc.uav.altitude_m, 120.0);
    assert_eq!(sc.lora.interference, Interference::SameGateway);
    assert_eq!(sc.channel.elevation_unit, AngleUnit::Radians);
    // Everything else keeps its default.
    assert_eq!(sc.ed.count, 50);
    let sc = Scenario::from_toml_str("[uav]\naltitude_m = 100\ncount = 4\n", "t.toml").unwrap();
    assert_eq!((sc.uav.altitude_m, sc.uav.count), (100.0, 4));
    assert_eq!(sc.propulsion, Scenario::default().propulsion);
}

#[test]
fn config_defaults_round_trip_through_toml() {
    let d = Scenario::default();
    let text = d.to_toml_string();
    let back = Scenario::from_toml_str(&text, "defaults").unwrap();
    assert_eq!(back, d);
    // Defaults are the paper's values (Tables IV and V) and the readings (docs/READINGS.md).
    assert_eq!(d.time.steps, 400);
    close(d.dt(), 0.5);
    assert_eq!(d.association.quota, 16);
    close(d.association.r_comm_m, 500.0);
    close(d.propulsion.p_max_w, 300.0);
    close(d.uav.arrival_radius_m, 15.0);
}

// ---------------------------------------------------------------------------------------------
// Observation v2 (reading 17) and the mission reward's extension terms (reading 16).
// ---------------------------------------------------------------------------------------------

// Default scenario (v2): dim = 73 + 1 (slack) + 3 (CS vector) + 25 (5 x 5 ED map) = 102.
// UAV at (250, 750), t = 100, T = 400, CS (900, 900), arrival radius 15 m. Fastest feasible
// speed 24 m/s (30 m/s needs more than P_max = 300 W), dt 0.5 s: 12 m per step.
// d_cs = hypot(650, 150) = 667.0832032063167; need = ceil((667.0832 - 15) / 12) = ceil(54.34)
// = 55 steps; slack = 400 - 100 - 55 = 245 -> 245 / 50 (slack scale) = 4.9, clipped to 1.
// CS vector: (650, 150) / 667.0832 = (0.974391195694, 0.224859506699); d / diag(1414.2136)
// = 0.471699056603.
// Neighbour (260, 720), 31.62 m away (< 100): relative (10 / 100, -30 / 100, 1) = (0.1, -0.3, 1).
// ED map: 5 x 5 cells of 200 m centred on the UAV: x from -250, y from 250. EDs (0, 800):
// cell x floor((0 - 250 + 500) / 200) = 1, y floor((800 - 750 + 500) / 200) = 2 -> index 11;
// (300, 760): x floor(550 / 200) = 2, y floor(510 / 200) = 2 -> 12; (310, 790): 12 too;
// (900, 900): x floor(1150 / 200) = 5, outside. Counts / quota 16: [11] = 0.0625, [12] = 0.125.
#[test]
fn observation_v2_hand_case() {
    let obs = ObservationLayout::new(&Scenario::default());
    assert_eq!(obs.version, 2);
    assert_eq!(obs.dim(), 102);
    assert_eq!(
        (
            obs.slack_offset(),
            obs.cs_vector_offset(),
            obs.ed_map_offset()
        ),
        (73, 74, 77)
    );
    let covered: usize = obs.fields().iter().map(|f| f.len).sum();
    assert_eq!(covered, 102);
    let layout = [
        v2(0.0, 800.0),
        v2(300.0, 760.0),
        v2(310.0, 790.0),
        v2(900.0, 900.0),
    ];
    let mut out = vec![9.0f32; obs.dim()];
    obs.write(
        &mut out,
        &v2(250.0, 750.0),
        168.49,
        100,
        std::iter::empty(),
        std::iter::once(v2(260.0, 720.0)),
        &layout,
        None::<&mut ChaCha8Rng>,
    );
    let mut expected = vec![0.0f32; 102];
    expected[..5].copy_from_slice(&[-0.5, 0.5, 0.561_633_3, 0.8, 0.8]);
    expected[69..72].copy_from_slice(&[0.1, -0.3, 1.0]);
    expected[72] = 0.75;
    expected[73] = 1.0;
    expected[74..77].copy_from_slice(&[0.974_391_2, 0.224_859_5, 0.471_699_06]);
    expected[77 + 11] = 0.0625;
    expected[77 + 12] = 0.125;
    for (i, (a, e)) in out.iter().zip(&expected).enumerate() {
        assert!(
            (a - e).abs() <= F32_ABS,
            "feature {i}: got {a}, expected {e}"
        );
    }
    // Late in the mission the slack is negative: t = 380 -> 400 - 380 - 55 = -35 -> -35 / 50 = -0.7.
    obs.write(
        &mut out,
        &v2(250.0, 750.0),
        168.49,
        380,
        std::iter::empty(),
        std::iter::empty(),
        &layout,
        None::<&mut ChaCha8Rng>,
    );
    close_f32(out[73], -0.7);
    // Within the arrival radius nothing is needed: slack = T - t; the CS vector is zero at the CS.
    close(obs.time_slack_steps(&v2(905.0, 905.0), 10), 390.0);
    obs.write(
        &mut out,
        &v2(900.0, 900.0),
        168.49,
        10,
        std::iter::empty(),
        std::iter::empty(),
        &layout,
        None::<&mut ChaCha8Rng>,
    );
    assert_eq!(&out[74..77], &[0.0, 0.0, 0.0]);
}

// Each v2 block can be switched off, and version 1 ignores them all.
#[test]
fn observation_v2_blocks_switch_off() {
    let dim = |sets: &[&str]| {
        ObservationLayout::new(&Scenario::default().with_overrides(sets).unwrap()).dim()
    };
    assert_eq!(dim(&["observation.time_slack=false"]), 101);
    assert_eq!(dim(&["observation.cs_vector=false"]), 99);
    assert_eq!(dim(&["observation.ed_map_cells=0"]), 77);
    assert_eq!(dim(&["observation.ed_map_cells=3"]), 86);
    assert_eq!(dim(&["observation.version=1"]), 73);
    let e = Scenario::default()
        .with_overrides(&["observation.version=3"])
        .unwrap_err();
    assert!(e.to_string().contains("observation.version"), "{e}");
}

// The extension terms, worked out by hand: w_p = 1, w_s = 1, w_sep = 5, separation 10 m, the
// rest zero. ED power fraction 0.0625, deficit 3 steps, nearest UAV 4 m:
// -0.0625 - 3 - 5 * (1 - 4 / 10) = -6.0625. A UAV 12 m away (> 10 m) costs nothing.
#[test]
fn reward_extension_terms_hand_case() {
    let cfg = RewardCfg {
        w_association: 0.0,
        w_ee: 0.0,
        w_collision: 0.0,
        w_distance: 0.0,
        w_terminal: 0.0,
        w_ed_power: 1.0,
        w_slack: 1.0,
        w_separation: 5.0,
        separation_m: 10.0,
        ..RewardCfg::default()
    };
    let x = RewardInputs {
        decoded: 16,
        ee_bit_per_j: 7e6,
        collision: false,
        d_cs_m: 300.0,
        last_step: false,
        arrived: false,
        ed_power_frac: 0.0625,
        slack_deficit_steps: 3.0,
        nearest_uav_m: 4.0,
        urgent_progress: 0.0,
    };
    close(reward::agent_reward(&cfg, 1414.0, &x), -6.0625);
    let far = RewardInputs {
        nearest_uav_m: 12.0,
        ..x
    };
    close(reward::agent_reward(&cfg, 1414.0, &far), -3.0625);
    // w_g = 10 and a full step of progress while urgent: -3.0625 + 10 * 1 = 6.9375.
    let home = RewardInputs {
        urgent_progress: 1.0,
        ..far
    };
    let with_progress = RewardCfg {
        w_progress: 10.0,
        ..cfg.clone()
    };
    close(reward::agent_reward(&with_progress, 1414.0, &home), 6.9375);
    // The paper's weights ignore the extension inputs: eq. 28 as written.
    let paper = RewardCfg::default();
    let plain = RewardInputs {
        ed_power_frac: 0.0,
        slack_deficit_steps: 0.0,
        nearest_uav_m: f64::INFINITY,
        urgent_progress: 0.0,
        ..x
    };
    close(
        reward::agent_reward(&paper, 1414.0, &x),
        reward::agent_reward(&paper, 1414.0, &plain),
    );
}
