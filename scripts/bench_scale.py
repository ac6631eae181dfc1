"""One step of the GLo model (default scenario) in numpy, and a benchmark of it against Rust.

`NumpyStep` is an independent, vectorised numpy implementation of `glo_model::Env::step` for the
default scenario (docs/READINGS.md, "Paper values and our readings"), written from the equations, not by
calling `glo_env.model` (which calls Rust). Only the layouts come from the Rust side: the ED
positions g_v and the UAV start positions q_u^init of `glo_env.make_scenario(seed, uavs, eds)`.
One step t, as env.rs does it:

1. the links of step t at q[t] with G[t] and A[t] (eqs. 18-22): per-UAV SF and TP, SNR, SINR with
   same-SF interference over every associated ED of the network, Shannon rate of the decoded
   links, ED powers, zeta_u, EE_sys and EE_global;
2. the move (eqs. 1-7, 24): P_max speed clamp, cone heading, area clipping, the D_safe slow-down
   in UAV index order, propulsion power, collision flags, d_cs and arrival;
3. G[t+1] (eqs. 8-10, elevation in degrees, 3-D path-loss distance) and A[t+1] (Algorithm 1:
   EDs in index order, 3-D range R_comm, quota Lambda_max, best gain, lowest index on ties).

The benchmark times that step (mean seconds per step over --steps random joint actions, median of
--repeats runs) beside the Rust step, `<glo> bench-step --uavs U --eds V --steps N --step-only --json`, and
prints a markdown table. Run from the repository root:

    .venv/bin/python scripts/bench_scale.py
    .venv/bin/python scripts/bench_scale.py --sizes 2x50,5x400 --steps 200 --json out.json
    .venv/bin/python scripts/bench_scale.py --no-rust          # numpy only

tests/python/test_bench_scale.py checks NumpyStep against the Rust environment step by step.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_GLO = ROOT / "target" / "release" / "glo"
DEFAULT_SIZES = "2x50,5x400,20x5000,50x10000"
LN10_10 = math.log(10.0) / 10.0

#: The constants of the default scenario (nodes/glo-model/src/config.rs, Tables III-V and the
#: readings), by their scenario keys. The test checks them against the Rust scenario's TOML.
DEFAULTS = {
    "area.x_max_m": 1000.0,
    "area.y_max_m": 1000.0,
    "time.t_total_s": 200.0,
    "time.steps": 400,
    "uav.altitude_m": 150.0,
    "uav.cs": [900.0, 900.0],
    "uav.d_safe_m": 3.0,
    "uav.s_max_mps": 30.0,
    "uav.arrival_radius_m": 15.0,
    "mobility.cone_deg": 120.0,
    "mobility.direction_steps": 16,
    "mobility.speed_steps": 5,
    "channel.frequency_hz": 868e6,
    "channel.speed_of_light_mps": 299_792_458.0,
    "channel.bandwidth_hz": 125e3,
    "channel.los_lambda": 0.43,
    "channel.los_vartheta": 4.88,
    "channel.eta_los_db": 0.1,
    "channel.eta_nlos_db": 21.0,
    "channel.noise_dbm": -120.0,
    "lora.spreading_factors": [7, 8, 9, 10, 11, 12],
    "lora.snr_threshold_db": [-7.5, -10.0, -12.5, -15.0, -17.5, -20.0],
    "lora.tp_dbm": [2.0, 5.0, 8.0, 11.0, 14.0],
    "lora.p_circuit_w": 1e-4,
    "propulsion.p0_w": 79.86,
    "propulsion.pi_w": 88.63,
    "propulsion.u_tip_mps": 120.0,
    "propulsion.v0_mps": 4.03,
    "propulsion.d0": 0.6,
    "propulsion.air_density": 1.225,
    "propulsion.solidity": 0.05,
    "propulsion.rotor_area_m2": 0.503,
    "propulsion.kappa": 1.0,
    "propulsion.p_max_w": 300.0,
    "association.r_comm_m": 500.0,
    "association.quota": 16,
}

#: The readings NumpyStep implements (the default ones); the test checks the Rust scenario has them.
READINGS = {
    "channel.elevation_unit": "degrees",
    "channel.path_loss_distance": "3d",
    "lora.interference": "network",
    "propulsion.induced_sqrt": True,
    "association.scheme": "gain",
    "association.range_distance": "3d",
    "mobility.return_to_home": False,
    "ablation.fix_sf": False,
    "ablation.fix_tp": False,
    "ablation.static_uavs": False,
}


def db_to_linear(db):
    """10^(x/10), as exp(x ln10 / 10) (the conversion below eq. 18)."""
    return np.exp(np.asarray(db, dtype=np.float64) * LN10_10)


def propulsion_power(c: dict, v):
    """Eq. 24 with Zeng's square root on the induced term (reading 7), W at speed v m/s."""
    v = np.asarray(v, dtype=np.float64)
    v2 = v * v
    blade = c["propulsion.p0_w"] * (1.0 + 3.0 * v2 / (c["propulsion.u_tip_mps"] ** 2))
    k = c["propulsion.kappa"]
    x = v2 / (2.0 * c["propulsion.v0_mps"] ** 2)
    inner = k * k / (np.sqrt(k * k + x * x) + x)  # sqrt(k^2 + x^2) - x without cancellation
    induced = c["propulsion.pi_w"] * k * np.sqrt(inner)
    parasite = 0.5 * c["propulsion.d0"] * c["propulsion.air_density"] * c["propulsion.solidity"] \
        * c["propulsion.rotor_area_m2"] * v2 * v
    return blade + induced + parasite


def gain_db(c: dict, uavs: np.ndarray, eds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """G[t] in dB, U x V, and the squared ground distances (eqs. 8-10, degrees, 3-D distance)."""
    h = c["uav.altitude_m"]
    dx = uavs[:, 0:1] - eds[None, :, 0]
    dy = uavs[:, 1:2] - eds[None, :, 1]
    h2 = dx * dx + dy * dy
    phi = np.degrees(np.arctan2(h, np.sqrt(h2)))  # eq. 9
    lam, th = c["channel.los_lambda"], c["channel.los_vartheta"]
    p_los = 1.0 / (1.0 + th * np.exp(-lam * (phi - th)))  # eq. 8
    f, light = c["channel.frequency_hz"], c["channel.speed_of_light_mps"]
    fspl_1m = 20.0 * math.log10(4.0 * math.pi * f * 1.0 / light)  # 20 log10(4 pi f d / c) at d = 1 m
    loss = fspl_1m + 10.0 * np.log10(h2 + h * h) + c["channel.eta_los_db"] * p_los \
        + c["channel.eta_nlos_db"] * (1.0 - p_los)  # eq. 10
    return -loss, h2


def associate(c: dict, gdb: np.ndarray, h2: np.ndarray) -> np.ndarray:
    """Algorithm 1 (gain-based association): the UAV of each ED, -1 for none."""
    # Exact and vectorised by events, over windows of EDs: with the set of UAVs that still have
    # quota fixed, an ED's choice is the argmax of its in-range gains among them (first index on
    # ties, as the strict > of the Rust loop); the choices hold up to the first ED that fills a
    # UAV's quota, so that prefix is final, and the window moves on behind it. A later ED whose
    # choice became full chooses again among the others when a window reaches it (removing a
    # UAV it did not choose leaves its argmax as it is). At most U fill events; once every UAV
    # is full the remaining EDs stay unassociated, unseen.
    n_u, n_v = gdb.shape
    out = np.full(n_v, -1, dtype=np.int64)
    quota = int(c["association.quota"])
    reach2 = c["association.r_comm_m"] ** 2
    alt2 = c["uav.altitude_m"] * c["uav.altitude_m"]
    choice = np.full(n_v, -1, dtype=np.int64)
    load = np.zeros(n_u, dtype=np.int64)
    # avail[u]: UAV u has quota left; the extra last entry (index -1, no UAV) is never full.
    avail = np.ones(n_u + 1, dtype=bool)
    units = np.arange(n_u)[:, None]

    def choose(eds: np.ndarray | slice) -> np.ndarray:
        g = np.where((h2[:, eds] + alt2 <= reach2) & avail[:n_u, None], gdb[:, eds], -np.inf)
        best = np.argmax(g, axis=0)
        return np.where(g[best, np.arange(g.shape[1])] > -np.inf, best, -1)

    start = seen = 0
    width = 2 * quota * n_u
    while start < n_v and avail[:n_u].any():
        # A window sized to hold the next fill event (twice the last advance); a window without
        # one is final as it is.
        end = min(n_v, start + width)
        if end > seen:
            choice[seen:end] = choose(slice(seen, end))
            seen = end
        ch = choice[start:end]  # a view: the re-choices land in `choice`
        stale = np.flatnonzero(~avail[ch])
        if stale.size:
            ch[stale] = choose(start + stale)
        hit = ch == units  # U x window
        count = hit.cumsum(axis=1)  # each UAV's EDs in the window so far
        fill = (hit & (count + load[:, None] == quota)).any(axis=0)
        k = int(fill.argmax())
        filled = bool(fill[k])
        if not filled:
            k = ch.size - 1
        out[start:start + k + 1] = ch[: k + 1]
        load += count[:, k]
        if filled:
            avail[ch[k]] = False
            width = max(32, 2 * (k + 1))
        else:
            width *= 2
        start += k + 1
    return out


def link_metrics(c: dict, tables: dict, gdb: np.ndarray, assoc: np.ndarray, sf_idx: np.ndarray,
                 tp_idx: np.ndarray) -> dict:
    """Eqs. 18-22: SNR, network-wide same-SF SINR, decoded rates, ED powers, zeta_u, EE_sys, EE_global."""
    n_u = gdb.shape[0]
    ed = np.flatnonzero(assoc >= 0)
    u_of = assoc[ed]
    gain = db_to_linear(gdb[u_of, ed])
    rho = tables["tp_w"][tp_idx[u_of]] * gain / tables["noise_w"]  # eq. 18
    snr_sum = np.bincount(u_of, weights=rho, minlength=n_u)
    associated = np.bincount(u_of, minlength=n_u)
    same_sf = sf_idx[:, None] == sf_idx[None, :]
    pool = np.where(same_sf, snr_sum[None, :], 0.0).sum(axis=1)
    dec = rho >= tables["threshold"][sf_idx[u_of]]  # 26g, reading 5
    interference = np.maximum(pool[u_of] - rho, 0.0)
    rate_ed = c["channel.bandwidth_hz"] * np.log2(1.0 + rho / (interference + 1.0))  # eqs. 19-20
    rate = np.bincount(u_of[dec], weights=rate_ed[dec], minlength=n_u)
    decoded = np.bincount(u_of[dec], minlength=n_u)
    ed_tx = associated * tables["tp_w"][tp_idx]
    ed_power = ed_tx + associated * c["lora.p_circuit_w"]
    zeta = np.divide(rate, ed_power, out=np.zeros(n_u), where=ed_power > 0)  # eq. 21
    total_p = ed_power.sum()
    return {
        "snr": rho, "rate_bps": rate, "ed_tx_power_w": ed_tx, "ed_power_w": ed_power, "zeta": zeta,
        "associated": associated, "decoded": decoded,
        "ee_sys": zeta.sum() / n_u if n_u else 0.0,  # eq. 22, lambda_u = 1/U
        "ee_global": rate.sum() / total_p if total_p > 0 else 0.0,
    }


def move_uavs(c: dict, tables: dict, pos: np.ndarray, dir_idx: np.ndarray, speed_idx: np.ndarray):
    """Eqs. 1-7 with Algorithm 2's handling (P_max clamp, area clip, D_safe slow-down): q[t+1]."""
    # In UAV index order: a move closer than D_safe to another UAV (the ones moved before at
    # their new position, the others where they are) is slowed one feasible speed at a time, down
    # to hovering; returns the new positions, the speed indices flown and the collision flags.
    n = pos.shape[0]
    area = np.array([c["area.x_max_m"], c["area.y_max_m"]])
    dt, d_safe, speeds = tables["dt"], c["uav.d_safe_m"], tables["speeds"]
    s = tables["clamp"][speed_idx].copy()
    to_cs = tables["cs"] - pos
    head = np.arctan2(to_cs[:, 1], to_cs[:, 0]) - tables["directions"][dir_idx]  # eq. 1
    unit = np.stack([np.cos(head), np.sin(head)], axis=1)
    cand = np.clip(pos + unit * (speeds[s] * dt)[:, None], 0.0, area)  # eqs. 2-5
    violated = np.zeros(n, dtype=bool)
    # Everyone's first move against the others as the sequential loop sees them (eq. 6): lower
    # indices already moved, higher ones not yet. Exact up to the first UAV that is not safe.
    moved_before = np.arange(n)[None, :] < np.arange(n)[:, None]  # [u, w]: w < u
    ref = np.where(moved_before[:, :, None], cand[None, :, :], pos[None, :, :])
    dd = cand[:, None, :] - ref
    dist = np.sqrt(dd[..., 0] * dd[..., 0] + dd[..., 1] * dd[..., 1])
    np.fill_diagonal(dist, np.inf)
    unsafe = (dist < d_safe).any(axis=1)
    u0 = int(np.argmax(unsafe)) if unsafe.any() else n
    new = pos.copy()
    new[:u0] = cand[:u0]
    for u in range(u0, n):
        here = pos[u].copy()
        su = int(s[u])
        while True:
            p = np.clip(here + unit[u] * (speeds[su] * dt), 0.0, area)
            d = p[None, :] - np.delete(new, u, axis=0)
            safe = bool((np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) >= d_safe).all())
            if safe or su == 0:
                violated[u] |= not safe
                new[u] = p if safe else here
                break
            violated[u] = True
            su = int(tables["lower"][su])
        s[u] = su
    dd = new[:, None, :] - new[None, :, :]
    dist = np.sqrt(dd[..., 0] * dd[..., 0] + dd[..., 1] * dd[..., 1])  # eq. 7
    np.fill_diagonal(dist, np.inf)
    collision = violated | (dist < d_safe).any(axis=1)
    return new, s, collision


class NumpyStep:
    """Env::step of the default scenario in numpy (eqs. 1-10, 18-24, Algorithm 1), U UAVs, V EDs."""
    # The layouts are those of glo_env.make_scenario(seed=seed, uavs=uavs, eds=eds), unless
    # eds_xy and starts_xy are given.

    def __init__(self, uavs: int, eds: int, seed: int = 7, eds_xy=None, starts_xy=None):
        c = dict(DEFAULTS)
        self.c = c
        if eds_xy is None or starts_xy is None:
            import glo_env  # only for the layouts

            sc = glo_env.make_scenario(seed=seed, uavs=uavs, eds=eds)
            eds_xy = sc.ed_positions if eds_xy is None else eds_xy
            starts_xy = sc.start_positions if starts_xy is None else starts_xy
        self.eds = np.asarray(eds_xy, dtype=np.float64).reshape(eds, 2)
        self.starts = np.asarray(starts_xy, dtype=np.float64).reshape(uavs, 2)
        self.n_uavs, self.n_eds = uavs, eds
        beta = math.radians(c["mobility.cone_deg"])
        n_dir, n_spd = c["mobility.direction_steps"], c["mobility.speed_steps"]
        speeds = c["uav.s_max_mps"] * np.arange(n_spd + 1) / n_spd
        power = propulsion_power(c, speeds)
        feasible = power <= c["propulsion.p_max_w"]
        clamp = np.array([max([i for i in range(s + 1) if feasible[i]], default=0) for s in range(n_spd + 1)])
        lower = np.array([max([i for i in range(s) if feasible[i]], default=0) for s in range(n_spd + 1)])
        self.tables = {
            "directions": -beta / 2.0 + beta * np.arange(n_dir + 1) / n_dir,
            "speeds": speeds, "power_w": power, "feasible": feasible, "clamp": clamp, "lower": lower,
            "dt": c["time.t_total_s"] / c["time.steps"],
            "cs": np.asarray(c["uav.cs"], dtype=np.float64),
            "tp_w": db_to_linear(np.asarray(c["lora.tp_dbm"]) - 30.0),
            "noise_w": float(db_to_linear(c["channel.noise_dbm"] - 30.0)),
            "threshold": db_to_linear(c["lora.snr_threshold_db"]),
        }
        self.nvec = np.array([n_dir + 1, n_spd + 1, len(c["lora.spreading_factors"]), len(c["lora.tp_dbm"])])
        self.reset()

    def reset(self) -> None:
        """Back to q^init at t = 0, with G[0] and A[0] (eqs. 8-10, Algorithm 1)."""
        self.t = 0
        self.pos = self.starts.copy()
        self._update_channel()

    def _update_channel(self) -> None:
        self.gains_db, h2 = gain_db(self.c, self.pos, self.eds)
        self.assoc = associate(self.c, self.gains_db, h2)

    def sample_actions(self, rng: np.random.Generator) -> np.ndarray:
        """Uniformly random joint action, U x [direction, speed, SF, TP] indices (Sec. V)."""
        return rng.integers(0, self.nvec, size=(self.n_uavs, 4))

    def step(self, actions) -> dict:
        """One Env::step: links of step t (eqs. 18-22), the move (eqs. 1-7, 24), G[t+1], A[t+1]."""
        a = np.asarray(actions, dtype=np.int64).reshape(self.n_uavs, 4)
        if ((a < 0) | (a >= self.nvec)).any():
            raise ValueError(f"actions out of range of the action space {self.nvec.tolist()}")
        out = {"t": self.t, "pos": self.pos, "gains_db": self.gains_db, "assoc": self.assoc}
        out.update(link_metrics(self.c, self.tables, self.gains_db, self.assoc, a[:, 2], a[:, 3]))
        new, s, collision = move_uavs(self.c, self.tables, self.pos, a[:, 0], a[:, 1])
        d_cs = np.sqrt(((new - self.tables["cs"]) ** 2).sum(axis=1))
        out.update({
            "speed_idx": s, "speed_mps": self.tables["speeds"][s], "p_prop_w": self.tables["power_w"][s],
            "collision": collision, "new_pos": new, "d_cs_m": d_cs,
            "arrived": d_cs <= self.c["uav.arrival_radius_m"],
        })
        self.t += 1
        self.pos = new
        self._update_channel()
        out["next_assoc"] = self.assoc
        out["done"] = self.t == self.c["time.steps"]
        return out


def parse_sizes(text: str) -> list[tuple[int, int]]:
    """`UxV,UxV,...` as (U, V) pairs."""
    sizes = []
    for part in text.split(","):
        try:
            u, v = (int(x) for x in part.lower().strip().split("x"))
        except ValueError:
            raise argparse.ArgumentTypeError(f"size {part!r}: expected UxV, e.g. 5x400") from None
        if u < 1 or v < 0:
            raise argparse.ArgumentTypeError(f"size {part!r}: need U >= 1 and V >= 0")
        sizes.append((u, v))
    return sizes


def time_numpy(u: int, v: int, steps: int, repeats: int, seed: int) -> float:
    """Median over repeats of the mean wall time of NumpyStep.step, s (eqs. 1-22, 24, Alg. 1)."""
    env = NumpyStep(u, v, seed)
    rng = np.random.default_rng(seed)
    acts = [env.sample_actions(rng) for _ in range(steps)]
    env.step(acts[0])  # warm-up
    runs = []
    for _ in range(repeats):
        env.reset()
        t0 = time.perf_counter()
        for a in acts:
            env.step(a)
        runs.append((time.perf_counter() - t0) / steps)
    return statistics.median(runs)


class RustBenchError(RuntimeError):
    """`glo bench-step` is missing, failed or printed something else than its JSON object."""


def time_rust(glo: Path, u: int, v: int, steps: int) -> dict:
    """`glo bench-step --uavs U --eds V --steps N --step-only --json`: the Rust Env::step timing
    object (the step alone, as the numpy step: no observations, no state)."""
    cmd = [str(glo), "bench-step", "--uavs", str(u), "--eds", str(v), "--steps", str(steps),
           "--step-only", "--json"]
    if not glo.is_file():
        raise RustBenchError(f"no glo binary at {glo}: build it (cargo build --release -p glo-cli), "
                             "pass --glo PATH, or --no-rust to time numpy alone")
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        hint = " (this glo has no bench-step subcommand yet)" if "bench-step" in r.stderr else ""
        raise RustBenchError(f"{' '.join(cmd)} exited {r.returncode}{hint}:\n{r.stderr.strip()[-2000:]}")
    try:
        obj = json.loads(r.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError) as e:
        raise RustBenchError(f"{' '.join(cmd)} did not print a JSON object: {e}: {r.stdout[-500:]!r}") from None
    missing = [k for k in ("uavs", "eds", "steps", "step_s", "obs_s", "state_s") if k not in obj]
    if missing:
        raise RustBenchError(f"{' '.join(cmd)}: JSON lacks {missing}: {obj}")
    if (obj["uavs"], obj["eds"]) != (u, v):
        raise RustBenchError(f"{' '.join(cmd)}: timed {obj['uavs']}x{obj['eds']}, not {u}x{v}")
    return obj


def fmt_s(x: float | None) -> str:
    """Seconds in the unit that reads best (ns, us, ms, s)."""
    if x is None or not math.isfinite(x):
        return "n/a"
    for unit, f in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6)):
        if x >= f:
            return f"{x / f:.3g} {unit}"
    return f"{x / 1e-9:.3g} ns"


def markdown(rows: list[dict]) -> str:
    """The results as a markdown table: U, V, Rust step, numpy step, numpy / Rust, Rust + rest of G."""
    # The last column where bench-step reports full_gains_s: the Rust step computes only the
    # gain columns Algorithm 1 and the links need, the numpy step the whole matrix.
    lines = ["| U | V | Rust step | numpy step | numpy / Rust | Rust step + rest of G |",
             "|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        ratio = f"{r['ratio']:.1f}x" if r["ratio"] is not None else "n/a"
        full = r["rust_step_s"] + r["rust_full_gains_s"] if r.get("rust_full_gains_s") is not None else None
        lines.append(f"| {r['uavs']} | {r['eds']} | {fmt_s(r['rust_step_s'])} | {fmt_s(r['numpy_step_s'])} "
                     f"| {ratio} | {fmt_s(full)} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=parse_sizes, default=parse_sizes(DEFAULT_SIZES),
                    help=f"comma-separated UAV x ED counts UxV to time (default {DEFAULT_SIZES})")
    ap.add_argument("--steps", type=int, default=100,
                    help="steps per timing run, random joint actions (default 100; passed to bench-step too)")
    ap.add_argument("--repeats", type=int, default=3,
                    help="numpy timing runs per size; the median of their per-step means is reported (default 3)")
    ap.add_argument("--seed", type=int, default=7, help="scenario seed (ED layout) and action seed (default 7)")
    ap.add_argument("--glo", type=Path, default=DEFAULT_GLO,
                    help="the glo binary whose `bench-step` times the Rust step (default target/release/glo)")
    ap.add_argument("--no-rust", action="store_true", help="time numpy alone (no glo needed)")
    ap.add_argument("--json", type=Path, metavar="OUT", help="also write the rows as a JSON list to OUT")
    ap.add_argument("--csv", type=Path, metavar="OUT", help="also write the rows as CSV to OUT")
    args = ap.parse_args(argv)
    if args.steps < 1 or args.repeats < 1:
        ap.error("--steps and --repeats must be at least 1")
    from tqdm import tqdm

    rows = []
    for u, v in tqdm(args.sizes, desc="sizes", unit="size", file=sys.stderr):
        rust = None
        if not args.no_rust:
            try:
                rust = time_rust(args.glo, u, v, args.steps)
            except RustBenchError as e:
                print(f"bench_scale: {e}", file=sys.stderr)
                return 2
        np_s = time_numpy(u, v, args.steps, args.repeats, args.seed)
        rust_s = rust["step_s"] if rust else None
        rows.append({
            "uavs": u, "eds": v, "steps": args.steps, "numpy_step_s": np_s, "rust_step_s": rust_s,
            "rust_obs_s": rust["obs_s"] if rust else None, "rust_state_s": rust["state_s"] if rust else None,
            "rust_full_gains_s": rust.get("full_gains_s") if rust else None,
            "ratio": np_s / rust_s if rust_s else None,
        })
    print(markdown(rows))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    if args.csv:
        with args.csv.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(rows[0]))
            w.writeheader()
            w.writerows(rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
