//! The ground-to-air channel (Sec. III-B): LoS probability, path loss and the gain matrix.

use nalgebra::Vector2;

use crate::config::{AngleUnit, ChannelCfg, DistanceKind};

/// Converts decibels to a linear ratio: 10^(x/10).
pub fn db_to_linear(db: f64) -> f64 {
    10f64.powf(db / 10.0)
}

/// Converts a linear ratio to decibels: 10 log10(x).
pub fn linear_to_db(x: f64) -> f64 {
    10.0 * x.log10()
}

/// Converts a power in dBm to watts: 10^((dBm - 30)/10).
pub fn dbm_to_watts(dbm: f64) -> f64 {
    db_to_linear(dbm - 30.0)
}

/// Elevation angle phi_{u,v} from UAV to ED in degrees (eq. 9): atan(H / horizontal distance).
pub fn elevation_deg(altitude_m: f64, horizontal_m: f64) -> f64 {
    altitude_m.atan2(horizontal_m).to_degrees()
}

/// LoS probability P^LoS(phi) = 1 / (1 + vartheta exp(-lambda (phi - vartheta))) (eq. 8);
/// `elevation_deg` is converted to the configured unit first (note 1: degrees).
pub fn los_probability(cfg: &ChannelCfg, elevation_deg: f64) -> f64 {
    let phi = match cfg.elevation_unit {
        AngleUnit::Degrees => elevation_deg,
        AngleUnit::Radians => elevation_deg.to_radians(),
    };
    1.0 / (1.0 + cfg.los_vartheta * (-cfg.los_lambda * (phi - cfg.los_vartheta)).exp())
}

/// Free-space term of eq. 10: 20 log10(4 pi f d / c), in dB.
pub fn free_space_db(cfg: &ChannelCfg, distance_m: f64) -> f64 {
    20.0 * (4.0 * std::f64::consts::PI * cfg.frequency_hz * distance_m / cfg.speed_of_light_mps)
        .log10()
}

/// Mean G2A path loss L^G2A in dB (eq. 10) for a UAV at `altitude_m` and a ground distance
/// `horizontal_m`: free space over the configured distance plus eta_LoS P^LoS + eta_NLoS P^NLoS.
pub fn path_loss_db(cfg: &ChannelCfg, altitude_m: f64, horizontal_m: f64) -> f64 {
    let d = match cfg.path_loss_distance {
        DistanceKind::ThreeD => altitude_m.hypot(horizontal_m),
        DistanceKind::Horizontal => horizontal_m,
    };
    let p_los = los_probability(cfg, elevation_deg(altitude_m, horizontal_m));
    free_space_db(cfg, d) + cfg.eta_los_db * p_los + cfg.eta_nlos_db * (1.0 - p_los)
}

/// Channel gain G_{u,v} = 10^(-L/10) (Sec. III-D, below eq. 18).
pub fn gain_from_path_loss(path_loss_db: f64) -> f64 {
    db_to_linear(-path_loss_db)
}

/// The gain matrix G[t] (eq. 27) in dB (that is, -L^G2A) and linear, row-major U x V.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GainMatrix {
    pub n_uavs: usize,
    pub n_eds: usize,
    /// G_{u,v} in dB, at `u * n_eds + v`.
    pub db: Vec<f64>,
    /// G_{u,v} linear, at `u * n_eds + v`.
    pub linear: Vec<f64>,
}

impl GainMatrix {
    /// An all-zero matrix of the given shape (buffers for `fill`).
    pub fn new(n_uavs: usize, n_eds: usize) -> Self {
        GainMatrix {
            n_uavs,
            n_eds,
            db: vec![0.0; n_uavs * n_eds],
            linear: vec![0.0; n_uavs * n_eds],
        }
    }

    /// Builds the matrix from given linear gains (e.g. received over DDS), refusing a bad entry.
    pub fn from_linear(
        n_uavs: usize,
        n_eds: usize,
        linear: Vec<f64>,
    ) -> Result<Self, crate::ModelError> {
        if linear.len() != n_uavs * n_eds {
            return Err(crate::ModelError::Shape {
                what: "gain matrix",
                expected: n_uavs * n_eds,
                got: linear.len(),
            });
        }
        for (i, &g) in linear.iter().enumerate() {
            if !(g.is_finite() && g > 0.0) {
                return Err(crate::ModelError::BadGain {
                    uav: i / n_eds.max(1),
                    ed: i % n_eds.max(1),
                    value: g,
                });
            }
        }
        let db = linear.iter().map(|&g| linear_to_db(g)).collect();
        Ok(GainMatrix {
            n_uavs,
            n_eds,
            db,
            linear,
        })
    }

    /// Fills the matrix for UAVs at `uavs` (altitude `altitude_m`) and EDs at `eds` (eqs. 8-10, 27).
    pub fn fill(
        &mut self,
        cfg: &ChannelCfg,
        altitude_m: f64,
        uavs: &[Vector2<f64>],
        eds: &[Vector2<f64>],
    ) {
        debug_assert_eq!(uavs.len(), self.n_uavs);
        debug_assert_eq!(eds.len(), self.n_eds);
        for (u, q) in uavs.iter().enumerate() {
            let row = u * self.n_eds;
            for (v, g) in eds.iter().enumerate() {
                let l = path_loss_db(cfg, altitude_m, (q - g).norm());
                self.db[row + v] = -l;
                self.linear[row + v] = gain_from_path_loss(l);
            }
        }
    }

    /// G_{u,v} linear.
    #[inline]
    pub fn get(&self, u: usize, v: usize) -> f64 {
        self.linear[u * self.n_eds + v]
    }

    /// G_{u,v} in dB.
    #[inline]
    pub fn get_db(&self, u: usize, v: usize) -> f64 {
        self.db[u * self.n_eds + v]
    }
}
