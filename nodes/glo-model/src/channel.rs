//! The ground-to-air channel (Sec. III-B): LoS probability, path loss and the gain matrix.

use nalgebra::Vector2;

use crate::config::{AngleUnit, ChannelCfg, DistanceKind};

/// Converts decibels to a linear ratio: 10^(x/10).
#[inline]
pub fn db_to_linear(db: f64) -> f64 {
    (db * (std::f64::consts::LN_10 / 10.0)).exp()
}

/// Converts a linear ratio to decibels: 10 log10(x).
#[inline]
pub fn linear_to_db(x: f64) -> f64 {
    10.0 * x.log10()
}

/// Converts a power in dBm to watts: 10^((dBm - 30)/10).
pub fn dbm_to_watts(dbm: f64) -> f64 {
    db_to_linear(dbm - 30.0)
}

/// Elevation angle phi_{u,v} from UAV to ED in degrees (eq. 9): atan(H / horizontal distance).
#[inline]
pub fn elevation_deg(altitude_m: f64, horizontal_m: f64) -> f64 {
    altitude_m.atan2(horizontal_m).to_degrees()
}

/// LoS probability P^LoS(phi) = 1 / (1 + vartheta exp(-lambda (phi - vartheta))) (eq. 8);
/// `elevation_deg` is converted to the configured unit first (reading 1: degrees).
#[inline]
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

/// Eq. 10 for UAVs at one altitude, with the constant part of the free-space term computed once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathLoss<'a> {
    cfg: &'a ChannelCfg,
    altitude_m: f64,
    /// 20 log10(4 pi f / c).
    fspl_1m_db: f64,
}

impl<'a> PathLoss<'a> {
    /// The path-loss model of a channel for UAVs at `altitude_m`.
    pub fn new(cfg: &'a ChannelCfg, altitude_m: f64) -> Self {
        PathLoss {
            cfg,
            altitude_m,
            fspl_1m_db: free_space_db(cfg, 1.0),
        }
    }

    /// L^G2A in dB (eq. 10) at squared ground distance `horizontal_sq` (m^2): free space over
    /// the configured distance (20 log10(4 pi f d / c) = 20 log10(4 pi f / c) + 10 log10(d^2))
    /// plus eta_LoS P^LoS + eta_NLoS (1 - P^LoS), P^LoS from eqs. 8-9.
    #[inline]
    pub fn db(&self, horizontal_sq: f64) -> f64 {
        let h = self.altitude_m;
        let d2 = match self.cfg.path_loss_distance {
            DistanceKind::ThreeD => horizontal_sq + h * h,
            // The far-field formula diverges at d = 0: a ground distance is floored at 1 m.
            DistanceKind::Horizontal => horizontal_sq.max(1.0),
        };
        let p_los = los_probability(self.cfg, elevation_deg(h, horizontal_sq.sqrt()));
        self.fspl_1m_db
            + 10.0 * d2.log10()
            + self.cfg.eta_los_db * p_los
            + self.cfg.eta_nlos_db * (1.0 - p_los)
    }
}

/// Mean G2A path loss L^G2A in dB (eq. 10) for a UAV at `altitude_m` and a ground distance
/// `horizontal_m` (see `PathLoss::db`).
pub fn path_loss_db(cfg: &ChannelCfg, altitude_m: f64, horizontal_m: f64) -> f64 {
    PathLoss::new(cfg, altitude_m).db(horizontal_m * horizontal_m)
}

/// Channel gain G_{u,v} = 10^(-L/10) (Sec. III-D, below eq. 18).
pub fn gain_from_path_loss(path_loss_db: f64) -> f64 {
    db_to_linear(-path_loss_db)
}

/// G_{u,v} in dB of a UAV at `uav` and an ED at `ed`: minus the path loss of eq. 10 (what every
/// entry of the gain matrix holds, however it is computed).
#[inline]
pub fn gain_db(pl: &PathLoss<'_>, uav: &Vector2<f64>, ed: &Vector2<f64>) -> f64 {
    -pl.db((uav - ed).norm_squared())
}

/// The gain matrix G[t] (Sec. VI-A), row-major U x V, held in dB (that is, -L^G2A): the
/// association compares gains, observations and the state use dB, and only the links of
/// associated EDs need the linear value (`get`), so the model converts just those.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GainMatrix {
    pub n_uavs: usize,
    pub n_eds: usize,
    /// G_{u,v} in dB, at `u * n_eds + v`.
    pub db: Vec<f64>,
}

impl GainMatrix {
    /// An all-zero matrix of the given shape (buffers for `fill`).
    pub fn new(n_uavs: usize, n_eds: usize) -> Self {
        GainMatrix {
            n_uavs,
            n_eds,
            db: vec![0.0; n_uavs * n_eds],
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
        Ok(GainMatrix {
            n_uavs,
            n_eds,
            db: linear.iter().map(|&g| linear_to_db(g)).collect(),
        })
    }

    /// Fills the matrix for UAVs at `uavs` (altitude `altitude_m`) and EDs at `eds` (eqs. 8-10
    /// and the gain matrix of Sec. VI-A).
    pub fn fill(
        &mut self,
        cfg: &ChannelCfg,
        altitude_m: f64,
        uavs: &[Vector2<f64>],
        eds: &[Vector2<f64>],
    ) {
        debug_assert_eq!(uavs.len(), self.n_uavs);
        debug_assert_eq!(eds.len(), self.n_eds);
        let pl = PathLoss::new(cfg, altitude_m);
        for (u, q) in uavs.iter().enumerate() {
            let row = u * self.n_eds;
            for (slot, g) in self.db[row..row + self.n_eds].iter_mut().zip(eds) {
                *slot = gain_db(&pl, q, g);
            }
        }
    }

    /// G_{u,v} linear: `gain_from_path_loss` of L = -G_dB, that is 10^(G_dB / 10).
    #[inline]
    pub fn get(&self, u: usize, v: usize) -> f64 {
        gain_from_path_loss(-self.db[u * self.n_eds + v])
    }

    /// The whole matrix linear, row-major (each entry as `get`).
    pub fn linear(&self) -> Vec<f64> {
        self.db.iter().map(|&d| gain_from_path_loss(-d)).collect()
    }

    /// G_{u,v} in dB.
    #[inline]
    pub fn get_db(&self, u: usize, v: usize) -> f64 {
        self.db[u * self.n_eds + v]
    }
}

/// Whether the computed G_{u,v} falls strictly with the UAV-ED distance whatever the
/// positions, so that Algorithm 1 may rank UAVs by distance and compute gains only to break
/// near ties: eq. 10 on the 3-D distance (its log term grows strictly with it) and a LoS term
/// that does not fall with it ((eta_NLoS - eta_LoS) vartheta lambda >= 0, eq. 8), at an
/// altitude >= 0.
pub fn gain_falls_with_distance(cfg: &ChannelCfg, altitude_m: f64) -> bool {
    cfg.path_loss_distance == DistanceKind::ThreeD
        && altitude_m >= 0.0
        && (cfg.eta_nlos_db - cfg.eta_los_db) * cfg.los_vartheta * cfg.los_lambda >= 0.0
}

/// The gain matrix G[t] of a moving fleet, computed entry by entry when an entry is asked for
/// and kept until its UAV moves: the model's step computes only the gains it uses, and a
/// hovering UAV's gains are computed once. Every entry is `gain_db` of its UAV's position, so
/// the matrix is the same bit for bit however its entries were reached.
#[derive(Debug, Clone)]
pub struct LazyGains {
    matrix: GainMatrix,
    /// Entry (u, v) is known when `stamp[u V + v] == generation[u]`.
    stamp: Vec<u32>,
    generation: Vec<u32>,
    /// Where each UAV was when its known entries were computed.
    at: Vec<Vector2<f64>>,
    known: Vec<usize>,
}

impl LazyGains {
    /// An empty matrix for `n_uavs` x `n_eds` (nothing known until `move_to`).
    pub fn new(n_uavs: usize, n_eds: usize) -> Self {
        LazyGains {
            matrix: GainMatrix::new(n_uavs, n_eds),
            stamp: vec![0; n_uavs * n_eds],
            generation: vec![1; n_uavs],
            at: vec![Vector2::new(f64::NAN, f64::NAN); n_uavs],
            known: vec![0; n_uavs],
        }
    }

    /// Puts the UAVs at `uavs`: forgets the entries of every UAV that moved.
    pub fn move_to(&mut self, uavs: &[Vector2<f64>]) {
        let n = self.matrix.n_eds;
        for (u, q) in uavs.iter().enumerate() {
            if *q != self.at[u] {
                self.at[u] = *q;
                self.known[u] = 0;
                self.generation[u] = self.generation[u].wrapping_add(1);
                if self.generation[u] == 0 {
                    // After 2^32 moves: clear the row's stamps rather than reuse one.
                    self.stamp[u * n..(u + 1) * n].fill(0);
                    self.generation[u] = 1;
                }
            }
        }
    }

    /// G_{u,v} in dB (eq. 10), computed now if it is not known.
    #[inline]
    pub fn get_db(&mut self, pl: &PathLoss<'_>, eds: &[Vector2<f64>], u: usize, v: usize) -> f64 {
        let k = u * self.matrix.n_eds + v;
        if self.stamp[k] != self.generation[u] {
            self.matrix.db[k] = gain_db(pl, &self.at[u], &eds[v]);
            self.stamp[k] = self.generation[u];
            self.known[u] += 1;
        }
        self.matrix.db[k]
    }

    /// G_{u,v} in dB if it is known.
    #[inline]
    pub fn known_db(&self, u: usize, v: usize) -> Option<f64> {
        let k = u * self.matrix.n_eds + v;
        (self.stamp[k] == self.generation[u]).then(|| self.matrix.db[k])
    }

    /// The whole matrix, computing every entry not known.
    pub fn complete(&mut self, pl: &PathLoss<'_>, eds: &[Vector2<f64>]) -> &GainMatrix {
        for u in 0..self.matrix.n_uavs {
            if self.known[u] < self.matrix.n_eds {
                for v in 0..self.matrix.n_eds {
                    self.get_db(pl, eds, u, v);
                }
            }
        }
        &self.matrix
    }

    /// The matrix as it is: only the known entries are G[t] (the caller knows which).
    pub fn partial(&self) -> &GainMatrix {
        &self.matrix
    }

    /// How many entries are known.
    pub fn known(&self) -> usize {
        self.known.iter().sum()
    }
}
