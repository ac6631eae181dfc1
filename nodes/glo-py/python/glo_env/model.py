"""The model's primitives on numpy arrays; each calls the Rust function the environment uses.

Every function takes ``scenario=None`` (the paper's defaults) or a ``Scenario``.
"""

from __future__ import annotations

import numpy as np

from . import _core
from .scenario import make_scenario

_DEFAULT = None


def _sc(scenario):
    global _DEFAULT
    if scenario is None:
        if _DEFAULT is None:
            _DEFAULT = make_scenario()
        return _DEFAULT
    return make_scenario(scenario)


def _xy(name: str, a) -> tuple[np.ndarray, bool]:
    x = np.asarray(a, dtype=np.float64)
    single = x.ndim == 1
    x = np.atleast_2d(x)
    if x.ndim != 2 or x.shape[1] != 2:
        raise ValueError(f"{name}: expected shape [2] or [N, 2], got {np.shape(a)}")
    return np.ascontiguousarray(x), single


def _squeeze(out: np.ndarray, single_u: bool, single_v: bool):
    if single_u and single_v:
        return float(out[0, 0])
    if single_u:
        return out[0]
    if single_v:
        return out[:, 0]
    return out


def los_probability(elevation_deg, scenario=None):
    """P^LoS (eq. 8) for elevation angles in degrees."""
    e = np.asarray(elevation_deg, dtype=np.float64)
    return _core.los_probability(_sc(scenario), np.ascontiguousarray(e.reshape(-1))).reshape(e.shape)


def path_loss_db(uav_xy, ed_xy, scenario=None):
    """L^G2A in dB (eq. 10) between UAV(s) [2] or [U, 2] and ED(s) [2] or [V, 2]."""
    u, su = _xy("uav_xy", uav_xy)
    v, sv = _xy("ed_xy", ed_xy)
    return _squeeze(_core.path_loss_db(_sc(scenario), u, v), su, sv)


def gain_matrix(uav_xy, ed_xy, scenario=None):
    """G [U, V], linear (eqs. 8-10, 27)."""
    u, _ = _xy("uav_xy", uav_xy)
    v, _ = _xy("ed_xy", ed_xy)
    return _core.gain_matrix(_sc(scenario), u, v)


def associate(gains, uav_xy, ed_xy, scenario=None):
    """Algorithm 1: the UAV of each ED, -1 where none [V]."""
    g = np.asarray(gains, dtype=np.float64)
    if g.ndim != 2:
        raise ValueError(f"gains: expected shape [U, V], got {g.shape}")
    u, _ = _xy("uav_xy", uav_xy)
    v, _ = _xy("ed_xy", ed_xy)
    return _core.associate(_sc(scenario), np.ascontiguousarray(g), u, v)


def link_metrics(gains, assoc, sf, tp_dbm, scenario=None):
    """One step's links (eqs. 18-22): dict(rate_bps[U], ed_power_w[U], ed_tx_power_w[U],
    zeta[U], associated[U], decoded[U], ee_sys, ee_global); ``sf`` are SF values (7..12) and
    ``tp_dbm`` powers in dBm, one per UAV."""
    g = np.asarray(gains, dtype=np.float64)
    if g.ndim != 2:
        raise ValueError(f"gains: expected shape [U, V], got {g.shape}")
    a = np.asarray(assoc)
    if a.dtype.kind not in "iu":
        raise ValueError(f"assoc: expected integers (-1 or a UAV index), got dtype {a.dtype}")
    s = np.asarray(sf)
    if s.dtype.kind not in "iu":
        raise ValueError(f"sf: expected integer spreading factors, got dtype {s.dtype}")
    return _core.link_metrics(
        _sc(scenario),
        np.ascontiguousarray(g),
        np.ascontiguousarray(a.reshape(-1), dtype=np.int64),
        np.ascontiguousarray(s.reshape(-1), dtype=np.int64),
        np.ascontiguousarray(np.asarray(tp_dbm, dtype=np.float64).reshape(-1)),
    )


def propulsion_power(speed_mps, scenario=None):
    """P_prop in W (eq. 24 with Zeng's square root, reading 7) at speeds in m/s."""
    s = np.asarray(speed_mps, dtype=np.float64)
    return _core.propulsion_power(_sc(scenario), np.ascontiguousarray(s.reshape(-1))).reshape(s.shape)
