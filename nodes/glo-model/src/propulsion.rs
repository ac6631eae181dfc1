//! Rotary-wing propulsion power (Sec. III-E, eqs. 23-24; Zeng, Xu, Zhang 2019, eq. 12).

use crate::config::PropulsionCfg;

/// Propulsion power P_prop(V) in W at forward speed `speed_mps` (eq. 24 with Zeng's square
/// root on the induced term kept, reading 7):
/// P0 (1 + 3V^2/U_tip^2) + P_i kappa (sqrt(kappa^2 + V^4/(4 v0^4)) - V^2/(2 v0^2))^(1/2)
/// + d0 rho s A V^3 / 2.
pub fn power(cfg: &PropulsionCfg, speed_mps: f64) -> f64 {
    let v2 = speed_mps * speed_mps;
    let blade = cfg.p0_w * (1.0 + 3.0 * v2 / (cfg.u_tip_mps * cfg.u_tip_mps));
    let v0_2 = cfg.v0_mps * cfg.v0_mps;
    let k = cfg.kappa;
    // sqrt(k^2 + x^2) - x with x = V^2/(2 v0^2), written as k^2 / (sqrt(k^2 + x^2) + x) to avoid
    // cancellation at high speed.
    let x = v2 / (2.0 * v0_2);
    let inner = k * k / ((k * k + x * x).sqrt() + x);
    let induced = cfg.pi_w
        * k
        * if cfg.induced_sqrt {
            inner.sqrt()
        } else {
            inner
        };
    let parasite =
        0.5 * cfg.d0 * cfg.air_density * cfg.solidity * cfg.rotor_area_m2 * v2 * speed_mps;
    blade + induced + parasite
}

/// Hover power P_prop(0) = P0 + P_i kappa^(3/2) in W (eq. 23 with V = 0).
pub fn hover_power(cfg: &PropulsionCfg) -> f64 {
    power(cfg, 0.0)
}
