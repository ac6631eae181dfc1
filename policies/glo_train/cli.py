"""The ``glo-train`` command: train a learner, export a checkpoint to ONNX, plot a run.

    glo-train mappo [--uavs U] [--eds V] [--steps 2e6] [--seed S] [--set key=value ...] --out DIR
    glo-train export DIR/checkpoint.pt --out policies/NAME.onnx
    glo-train plot DIR [DIR ...] --out training.png

Every hyperparameter of ``mappo.Config`` is a flag (``glo-train mappo --help``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path


def _config_flags(p: argparse.ArgumentParser, cls) -> None:
    """One flag per Config field, with the field's help line and default."""
    for f in dataclasses.fields(cls):
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        doc = f.metadata.get("help", "")
        if f.name == "total_steps":
            p.add_argument("--steps", "--total-steps", dest=f.name, type=lambda s: int(float(s)), default=default,
                           help=f"{doc} (default {default:.0e})")
        elif f.name == "sets":
            p.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                           help=f"{doc}, e.g. --set lora.interference=same_gateway (repeatable)")
        elif f.name == "eval_seeds":
            p.add_argument("--eval-seeds", dest=f.name, type=lambda s: [int(x) for x in s.split(",")], default=default,
                           help=f"{doc} (default {','.join(map(str, default))})")
        elif isinstance(default, bool):
            p.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=default, help=f"{doc} (default {default})")
        else:
            p.add_argument(flag, dest=f.name, type=type(default), default=default, help=f"{doc} (default {default})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="glo-train", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    from .mappo import Config

    m = sub.add_parser("mappo", help="train GLo-MAPPO (Sec. VI, Algorithm 2)")
    _config_flags(m, Config)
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
    args = ap.parse_args(argv)

    if args.command == "mappo":
        from .mappo import train

        fields = {f.name for f in dataclasses.fields(Config)}
        cfg = Config(**{k: v for k, v in vars(args).items() if k in fields})
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=2) + "\n")
        (Path(args.out) / "command.txt").write_text("glo-train " + " ".join(sys.argv[1:] if argv is None else argv) + "\n")
        r = train(cfg, args.out, resume=args.resume)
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


def export_cmd(args) -> int:
    import numpy as np
    import onnxruntime as ort

    import glo_env

    from .export import export_onnx, model_card, torch_reference, write_card
    from .mappo import Config, load_actors
    from .runner import evaluate, scenario_sets

    actors, ck = load_actors(args.checkpoint)
    cfg = Config(**ck["config"])
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    name = args.name or out.stem
    scenario = glo_env.make_scenario(seed=cfg.seed, sets=scenario_sets(cfg))
    export_onnx(actors, scenario.obs_dim, out)
    # Sanity check through onnxruntime; the full parity suite is tests/python/test_onnx_parity.py.
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(7, scenario.obs_dim)).astype(np.float32)
    h = rng.normal(size=(7, actors.hidden)).astype(np.float32)
    agent = (np.arange(7) % actors.n_agents).astype(np.int64)
    ref = torch_reference(actors, obs, h, agent)
    got = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"]).run(None, {"obs": obs, "h": h, "agent": agent})
    err = max(float(np.abs(a - b).max()) for a, b in zip(ref, got))
    if err > 1e-5:
        raise SystemExit(f"export: onnxruntime differs from PyTorch by {err:.3g} (> 1e-5); refusing to write the card")
    t = time.time()
    ev = evaluate(actors, cfg, cfg.eval_seeds)
    training = {
        "algorithm": "GLo-MAPPO",
        "preset": cfg.preset,
        "training_seeds": [cfg.seed],
        "command": args.train_command or (Path(args.checkpoint).parent / "command.txt").read_text().strip()
        if (Path(args.checkpoint).parent / "command.txt").exists() else args.train_command,
        "config": ck["config"],
        "seed": cfg.seed,
        "training_layouts": [cfg.seed + k for k in range(cfg.layouts)] if cfg.layouts
        else f"fresh per episode: scenario seeds {1_000_000 * cfg.seed} + k",
        "env_steps": ck["env_steps"],
        "updates": ck["update"],
        "wall_time_s": ck["wall_s"],
        "steps_per_s": ck["env_steps"] / max(ck["wall_s"], 1e-9),
        "commit": ck["commit"],
        "torch_version": ck["torch_version"],
        "evaluations": ck.get("evaluations", []),
    }
    evaluation = {
        "method": "greedy, one episode per held-out scenario seed (glo_env, PyTorch actors)",
        "seeds": cfg.eval_seeds,
        "per_seed": {str(k): v for k, v in ev["per_seed"].items()},
        "mean": ev["mean"],
        "onnxruntime_max_abs_diff": err,
        "eval_wall_s": time.time() - t,
    }
    card = model_card(name, out, scenario, actors, training, evaluation)
    card_path = out.with_suffix(".json")
    write_card(card, card_path)
    print(json.dumps({"onnx": str(out), "card": str(card_path), "sha256": card["onnx"]["sha256"], "eval": ev["mean"]}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
