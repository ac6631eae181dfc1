//! Energy efficiency (Sec. III-D): per-UAV uplink EE and the system objective.

/// Uplink EE of UAV u, zeta_u = sum of rates / (P_T + P_c), in bit/J (eq. 21); 0 when u serves
/// no ED (reading 6).
#[inline]
pub fn uav_energy_efficiency(rate_bps: f64, ed_power_w: f64) -> f64 {
    if ed_power_w > 0.0 {
        rate_bps / ed_power_w
    } else {
        0.0
    }
}

/// One step's term of EE_sys, sum_u lambda_u zeta_u[t] with lambda_u = 1/U, in bit/J (eq. 22).
pub fn system_energy_efficiency(zeta: &[f64]) -> f64 {
    if zeta.is_empty() {
        return 0.0;
    }
    zeta.iter().sum::<f64>() / zeta.len() as f64
}

/// Global EE of one step: total decoded rate over total ED power across all UAVs, in bit/J
/// (the `ee_objective = "global"` option of reading 15); 0 when no ED is served.
pub fn global_energy_efficiency(rate_bps: &[f64], ed_power_w: &[f64]) -> f64 {
    uav_energy_efficiency(rate_bps.iter().sum(), ed_power_w.iter().sum())
}
