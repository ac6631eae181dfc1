//! The LoRa uplink (Sec. III-D): SNR, SINR with same-SF interference, Shannon rate, decoding.

use crate::channel::{db_to_linear, dbm_to_watts, GainMatrix};
use crate::config::{Interference, Scenario};
use crate::energy;

/// SNR rho_{u,v} = P_v G_{u,v} / sigma^2 (eq. 18), all linear (W, W).
#[inline]
pub fn snr(tx_power_w: f64, gain: f64, noise_w: f64) -> f64 {
    tx_power_w * gain / noise_w
}

/// SINR = rho / (sum of co-SF interferers' SNRs + 1) (eq. 19, noise-normalised).
#[inline]
pub fn sinr(snr: f64, interference_snr_sum: f64) -> f64 {
    snr / (interference_snr_sum + 1.0)
}

/// Achievable rate W log2(1 + SINR) in bit/s (eq. 20).
#[inline]
pub fn shannon_rate(bandwidth_hz: f64, sinr: f64) -> f64 {
    bandwidth_hz * (1.0 + sinr).log2()
}

/// Whether a link decodes: its SNR meets the SF's threshold (constraint 26g, Table III, reading 5).
#[inline]
pub fn decodes(snr: f64, threshold_linear: f64) -> bool {
    snr >= threshold_linear
}

/// The link constants of a scenario, converted once to linear units.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkParams {
    pub bandwidth_hz: f64,
    pub noise_w: f64,
    /// Spreading factors, in action order.
    pub spreading_factors: Vec<u8>,
    /// SNR thresholds (linear), one per spreading factor.
    pub threshold_linear: Vec<f64>,
    /// Transmit powers in dBm, in action order.
    pub tp_dbm: Vec<f64>,
    /// Transmit powers in watts.
    pub tp_w: Vec<f64>,
    pub p_circuit_w: f64,
    pub interference: Interference,
}

impl LinkParams {
    /// Link constants of a scenario (Table III, Table IV).
    pub fn new(sc: &Scenario) -> Self {
        LinkParams {
            bandwidth_hz: sc.channel.bandwidth_hz,
            noise_w: dbm_to_watts(sc.channel.noise_dbm),
            spreading_factors: sc.lora.spreading_factors.clone(),
            threshold_linear: sc
                .lora
                .snr_threshold_db
                .iter()
                .map(|&d| db_to_linear(d))
                .collect(),
            tp_dbm: sc.lora.tp_dbm.clone(),
            tp_w: sc.lora.tp_dbm.iter().map(|&d| dbm_to_watts(d)).collect(),
            p_circuit_w: sc.lora.p_circuit_w,
            interference: sc.lora.interference,
        }
    }
}

/// What each gateway's links achieved in one step, per UAV (buffers reused across steps).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LinkMetrics {
    /// Sum of decoded rates of u's EDs, bit/s (numerator of eq. 21).
    pub rate_bps: Vec<f64>,
    /// P_T: total transmit power of u's associated EDs, W.
    pub ed_tx_power_w: Vec<f64>,
    /// P_T + P_c: transmit plus circuit power of u's associated EDs, W (denominator of eq. 21).
    pub ed_power_w: Vec<f64>,
    /// zeta_u, bit/J (eq. 21); 0 for a UAV with no associated ED.
    pub zeta: Vec<f64>,
    /// Number of EDs associated with u.
    pub associated: Vec<u32>,
    /// Number of u's links that decode.
    pub decoded: Vec<u32>,
    /// Scratch: per-UAV sum of associated SNRs; per-ED SNR.
    snr_sum: Vec<f64>,
    pool: Vec<f64>,
    snr_ed: Vec<f64>,
}

impl LinkMetrics {
    /// Buffers for `n_uavs` gateways and `n_eds` EDs.
    pub fn new(n_uavs: usize, n_eds: usize) -> Self {
        LinkMetrics {
            rate_bps: vec![0.0; n_uavs],
            ed_tx_power_w: vec![0.0; n_uavs],
            ed_power_w: vec![0.0; n_uavs],
            zeta: vec![0.0; n_uavs],
            associated: vec![0; n_uavs],
            decoded: vec![0; n_uavs],
            snr_sum: vec![0.0; n_uavs],
            pool: vec![0.0; n_uavs],
            snr_ed: vec![0.0; n_eds],
        }
    }

    /// Computes every gateway's links for one step (eqs. 18-21): ED v, associated with
    /// `assoc[v]` (negative: none), transmits at the TP and SF of its UAV (reading 3); co-SF EDs
    /// interfere as `params.interference` says (reading 4); undecoded links carry no rate but
    /// still spend power (reading 5).
    pub fn compute(
        &mut self,
        params: &LinkParams,
        gains: &GainMatrix,
        assoc: &[i32],
        sf_idx: &[usize],
        tp_idx: &[usize],
    ) {
        let n_uavs = gains.n_uavs;
        for u in 0..n_uavs {
            self.rate_bps[u] = 0.0;
            self.snr_sum[u] = 0.0;
            self.associated[u] = 0;
            self.decoded[u] = 0;
        }
        for (v, &a) in assoc.iter().enumerate() {
            if a < 0 {
                continue;
            }
            let u = a as usize;
            let rho = snr(params.tp_w[tp_idx[u]], gains.get(u, v), params.noise_w);
            self.snr_ed[v] = rho;
            self.snr_sum[u] += rho;
            self.associated[u] += 1;
        }
        for u in 0..n_uavs {
            self.pool[u] = match params.interference {
                Interference::Network => (0..n_uavs)
                    .filter(|&w| sf_idx[w] == sf_idx[u])
                    .map(|w| self.snr_sum[w])
                    .sum(),
                Interference::SameGateway => self.snr_sum[u],
                Interference::None => 0.0,
            };
        }
        for (v, &a) in assoc.iter().enumerate() {
            if a < 0 {
                continue;
            }
            let u = a as usize;
            let rho = self.snr_ed[v];
            if decodes(rho, params.threshold_linear[sf_idx[u]]) {
                let interference = match params.interference {
                    Interference::None => 0.0,
                    _ => (self.pool[u] - rho).max(0.0),
                };
                self.rate_bps[u] += shannon_rate(params.bandwidth_hz, sinr(rho, interference));
                self.decoded[u] += 1;
            }
        }
        for u in 0..n_uavs {
            let n = self.associated[u] as f64;
            self.ed_tx_power_w[u] = n * params.tp_w[tp_idx[u]];
            self.ed_power_w[u] = self.ed_tx_power_w[u] + n * params.p_circuit_w;
            self.zeta[u] = energy::uav_energy_efficiency(self.rate_bps[u], self.ed_power_w[u]);
        }
    }
}
