"""The ``glo-train`` command: train a learner, export a checkpoint to ONNX, plot a run.

    glo-train LEARNER [--uavs U] [--eds V] [--steps 2e6] [--seed S] [--set key=value ...] --out DIR
    glo-train export DIR/checkpoint.pt --out policies/NAME.onnx
    glo-train plot DIR [DIR ...] --out training.png
    glo-train bench [--learner NAME|all] [--uavs U] [--eds V] [--threads N] --out results/bench

LEARNER is one of the registry's learners (``glo_train.learners.REGISTRY``: mappo, ippo, ...);
every hyperparameter of its ``Config`` is a flag with its help line (``glo-train mappo --help``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from .config import config_flags, from_args
    from .learners import REGISTRY, learner

    ap = argparse.ArgumentParser(prog="glo-train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    for name in REGISTRY:
        mod = learner(name)
        m = sub.add_parser(name, help=mod.SUMMARY, description=(mod.__doc__ or "").split("\n\n")[0])
        config_flags(m, mod.Config)
        m.add_argument("--out", required=True, help="run directory: progress.csv, progress.jsonl, checkpoint.pt")
        m.add_argument("--resume", help="checkpoint to continue from (same config)")

    e = sub.add_parser("export", help="export a checkpoint's actors to ONNX plus the model card")
    e.add_argument("checkpoint")
    e.add_argument("--out", required=True, help="policies/NAME.onnx (the card is written beside it as NAME.json)")
    e.add_argument("--name", help="policy name (default: the file stem)")
    e.add_argument("--command", dest="train_command", help="the training command line, recorded in the card")

    pl = sub.add_parser("plot", help="plot the training curves of one run, or of several on shared axes, to PNG")
    pl.add_argument("run", nargs="+", help="run directories (progress.jsonl in each)")
    pl.add_argument("--out", required=True)
    from .bench import add_parser as add_bench

    add_bench(sub)
    args = ap.parse_args(argv)

    if args.command == "bench":
        from .bench import main as bench_main

        args.argv = list(sys.argv[1:] if argv is None else argv)[1:]
        return bench_main(args)
    if args.command in REGISTRY:
        mod = learner(args.command)
        cfg = from_args(mod.Config, args)
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=2) + "\n")
        (Path(args.out) / "command.txt").write_text("glo-train " + " ".join(sys.argv[1:] if argv is None else argv) + "\n")
        r = mod.train(cfg, args.out, resume=args.resume, learner=args.command)
        print(json.dumps(r["last"], indent=2))
        return 0
    if args.command == "export":
        return export_cmd(args)
    if args.command == "plot":
        from .plot import plot_run

        plot_run(args.run if len(args.run) > 1 else args.run[0], args.out)
        print(args.out)
        return 0
    return 2


class ExportError(RuntimeError):
    """An export that would not fly as trained (ONNX and PyTorch disagree)."""


def export_cmd(args) -> int:
    try:
        r = export_checkpoint(args.checkpoint, args.out, name=args.name, command=args.train_command)
    except ExportError as e:
        print(e, file=sys.stderr)
        return 1
    print(json.dumps(r, indent=2))
    return 0


def export_checkpoint(checkpoint_path, out, name: str | None = None, command: str | None = None, quiet: bool = False) -> dict:
    """Exports any learner's checkpoint: its decentralised policy to ONNX (GRU actors with four
    factorised heads, or a feed-forward flat-Q network decoded by flat_argmax) and the model card
    beside it, after checking onnxruntime against PyTorch and evaluating greedily on the config's
    evaluation seeds. Returns the paths, the hash and the evaluation."""
    import numpy as np
    import onnxruntime as ort
    import torch

    import glo_env

    from . import checkpoint
    from .actor import Actors
    from .envs import LAYOUT_SEED_BASE, scenario_sets
    from .export import FLAT_ARGMAX, FLAT_HEAD, export_flat_q, export_onnx, model_card, policy_card, torch_reference, write_card
    from .learners import learner
    from .runner import evaluate

    mod = learner(checkpoint.load(checkpoint_path)["learner"])
    policy, ck = mod.load_policy(checkpoint_path)
    cfg = mod.Config(**ck["config"])
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    name = name or out.stem
    scenario = glo_env.make_scenario(seed=cfg.seed, sets=scenario_sets(cfg))
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(7, scenario.obs_dim)).astype(np.float32)
    agent = (np.arange(7) % ck["n_agents"]).astype(np.int64)
    sess_inputs = {"obs": obs, "agent": agent}
    if isinstance(policy, Actors):
        export_onnx(policy, scenario.obs_dim, out)
        h = rng.normal(size=(7, policy.hidden)).astype(np.float32)
        sess_inputs["h"] = h
        ref = torch_reference(policy, obs, h, agent)
    else:
        export_flat_q(policy, scenario.obs_dim, ck["n_agents"], policy.n_actions, out)
        with torch.no_grad():
            ref = [policy(torch.from_numpy(obs), torch.from_numpy(agent)).numpy()]
    # Sanity check through onnxruntime; the full parity suite is tests/python/test_onnx_parity.py.
    got = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).run(None, sess_inputs)
    err = max(float(np.abs(a - b).max()) for a, b in zip(ref, got))
    # float32 round-off grows with the values: allow 1e-5 absolute plus 1e-5 relative.
    if not all(np.all(np.abs(a - b) <= 1e-5 + 1e-5 * np.abs(a)) for a, b in zip(ref, got)):
        raise ExportError(f"export: onnxruntime differs from PyTorch by {err:.3g} (> 1e-5 + 1e-5 |x|); refusing to write the card")
    t = time.time()
    greedy = mod.greedy_policy(policy, ck) if hasattr(mod, "greedy_policy") else policy
    ev = evaluate(greedy, cfg, cfg.eval_seeds)
    run_dir = Path(checkpoint_path).parent
    recorded = (run_dir / "command.txt").read_text().strip() if (run_dir / "command.txt").exists() else None
    training = {
        "algorithm": mod.ALGORITHM,
        "learner": ck["learner"],
        "preset": cfg.preset,
        "training_seeds": [cfg.seed],
        "command": command or recorded,
        "config": ck["config"],
        "seed": cfg.seed,
        "training_layouts": [cfg.seed + k for k in range(cfg.layouts)] if cfg.layouts
        else f"fresh per episode: scenario seeds {LAYOUT_SEED_BASE * cfg.seed} + k",
        "env_steps": ck["env_steps"],
        "updates": ck["update"],
        "wall_time_s": ck["wall_s"],
        "steps_per_s": ck["env_steps"] / max(ck["wall_s"], 1e-9),
        "commit": ck["commit"],
        "torch_version": ck["torch_version"],
        "evaluations": ck.get("evaluations", []),
    }
    evaluation = {
        "method": "greedy, one episode per held-out scenario seed (glo_env, PyTorch policy)",
        "seeds": cfg.eval_seeds,
        "per_seed": {str(k): v for k, v in ev["per_seed"].items()},
        "mean": ev["mean"],
        "onnxruntime_max_abs_diff": err,
        "eval_wall_s": time.time() - t,
    }
    if isinstance(policy, Actors):
        card = model_card(name, out, scenario, policy, training, evaluation)
    else:
        card = policy_card(name, out, scenario, heads=[(FLAT_HEAD, policy.n_actions)], decoding=FLAT_ARGMAX, hidden=None,
                           parameter_sharing=True, training=training, evaluation=evaluation)
    card_path = out.with_suffix(".json")
    write_card(card, card_path)
    return {"onnx": str(out), "card": str(card_path), "sha256": card["onnx"]["sha256"], "eval": ev["mean"]}


if __name__ == "__main__":
    sys.exit(main())
