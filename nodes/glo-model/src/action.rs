//! The per-agent action a_u = {theta, s, psi, p} (Sec. V, action space), discretised, and its
//! flattening into one Discrete index for value-based learners.

use serde::{Deserialize, Serialize};

use crate::config::Scenario;
use crate::error::ModelError;

/// One UAV's action as indices into the action tables.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Action {
    /// Index into the cone directions theta (N + 1 values).
    pub direction: usize,
    /// Index into the speeds (M + 1 values).
    pub speed: usize,
    /// Index into the spreading factors.
    pub sf: usize,
    /// Index into the transmit powers.
    pub tp: usize,
}

/// Names of the action components, in MultiDiscrete order.
pub const ACTION_COMPONENTS: [&str; 4] = ["direction", "speed", "sf", "tp"];

/// The MultiDiscrete action space [N + 1, M + 1, |Psi|, |P|] (default [17, 6, 6, 5]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActionSpace {
    pub nvec: [usize; 4],
}

impl ActionSpace {
    /// The action space of a scenario.
    pub fn new(sc: &Scenario) -> Self {
        ActionSpace {
            nvec: [
                sc.mobility.direction_steps + 1,
                sc.mobility.speed_steps + 1,
                sc.lora.spreading_factors.len(),
                sc.lora.tp_dbm.len(),
            ],
        }
    }

    /// Number of flat actions, the product of `nvec` (default 3060).
    pub fn flat_len(&self) -> usize {
        self.nvec.iter().product()
    }

    /// Checks that every index of UAV `uav`'s action is in range.
    pub fn check(&self, uav: usize, a: &Action) -> Result<(), ModelError> {
        for (i, value) in [a.direction, a.speed, a.sf, a.tp].into_iter().enumerate() {
            if value >= self.nvec[i] {
                return Err(ModelError::ActionOutOfRange {
                    uav,
                    component: ACTION_COMPONENTS[i],
                    value,
                    len: self.nvec[i],
                });
            }
        }
        Ok(())
    }

    /// Flat index, row-major over [direction, speed, sf, tp] (tp varies fastest).
    pub fn flatten(&self, a: &Action) -> usize {
        let [_, ns, nf, nt] = self.nvec;
        ((a.direction * ns + a.speed) * nf + a.sf) * nt + a.tp
    }

    /// The action of a flat index; `uav` names the agent in the error.
    pub fn unflatten(&self, uav: usize, index: usize) -> Result<Action, ModelError> {
        if index >= self.flat_len() {
            return Err(ModelError::FlatActionOutOfRange {
                uav,
                value: index,
                len: self.flat_len(),
            });
        }
        let [_, ns, nf, nt] = self.nvec;
        Ok(Action {
            tp: index % nt,
            sf: (index / nt) % nf,
            speed: (index / (nt * nf)) % ns,
            direction: index / (nt * nf * ns),
        })
    }
}
