"""Environment steps per second of glo_env.VecEnv with random actions.

    .venv/bin/python scripts/bench_vec_env.py

For each size and batch it times `VecEnv.step` (the whole call: actions in, numpy results out)
and `_core.BatchEnv.step_only` (the same Rust step with no results built), and prints the
Python-side overhead per batched step (the difference).
"""

import argparse
import time

import numpy as np

import glo_env


def bench(u: int, v: int, n: int, seconds: float, threads: int = 1) -> dict:
    env = glo_env.VecEnv(n, uavs=u, eds=v, threads=threads)
    env.reset()
    rng = np.random.default_rng(0)
    acts = [env.sample_actions(rng) for _ in range(64)]
    flat = [np.ascontiguousarray(a.reshape(-1), dtype=np.int64) for a in acts]

    def timed(fn):
        k, t0 = 0, time.perf_counter()
        while True:
            for a in range(8):
                fn(k % 64)
                k += 1
            dt = time.perf_counter() - t0
            if dt >= seconds:
                return dt / k

    full = timed(lambda i: env.step(acts[i]))
    rust = timed(lambda i: env._core.step_only(flat[i]))
    return {"u": u, "v": v, "n": n, "full_s": full, "rust_s": rust}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    ap.add_argument("--threads", type=int, nargs="+", default=[1],
                    help="threads stepping the batch (VecEnv(threads=...)); one table row per value")
    args = ap.parse_args()
    print(f"{'U':>3} {'V':>4} {'n':>3} {'thr':>3} {'env steps/s':>12} {'batched step':>13} {'Rust step':>10} {'Python overhead':>16}")
    for u, v in [(2, 50), (5, 400)]:
        for n in [1, 16, 64]:
            for threads in args.threads:
                r = bench(u, v, n, args.seconds, threads)
                over = r["full_s"] - r["rust_s"]
                print(
                    f"{u:>3} {v:>4} {n:>3} {threads:>3} {n / r['full_s']:>12,.0f} {r['full_s'] * 1e6:>10.1f} us"
                    f" {r['rust_s'] * 1e6:>7.1f} us {over * 1e6:>10.1f} us ({over / r['rust_s']:.0%})"
                )


if __name__ == "__main__":
    main()
