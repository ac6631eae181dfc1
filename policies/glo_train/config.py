"""What every learner's ``Config`` shares: the scenario, the budget, evaluation and logging, each
field with its ``--help`` line; and the flags built from a ``Config`` dataclass.

A learner's file subclasses ``BaseConfig`` with its own hyperparameters (CleanRL's ``Args``), so
``glo-train NAME --help`` lists every field of that learner with its help line and default."""

from __future__ import annotations

import argparse
import dataclasses
import subprocess
from dataclasses import dataclass, field
from pathlib import Path


def hp(default, help: str, **kw):
    """A Config field with its --help line (lists get a fresh copy per instance)."""
    if isinstance(default, list):
        return field(default_factory=lambda d=default: list(d), metadata={"help": help, **kw})
    return field(default=default, metadata={"help": help, **kw})


@dataclass
class BaseConfig:
    # scenario
    uavs: int = hp(2, "U, the number of UAVs (uav.count)")
    eds: int = hp(50, "V, the number of EDs (ed.count)")
    seed: int = hp(7, "training seed: torch, numpy and the training layouts (paper seeds: 7, 41, 233, 490, 688)")
    preset: str = hp("mission", "reward/observation preset of the scenario: mission, paper, or none (docs/training.md)")
    sets: list[str] = hp([], "extra scenario overrides KEY=VALUE, applied after the preset")
    layouts: int = hp(0, "training ED layouts: 0 = a fresh layout per environment and episode; K = seeds seed..seed+K-1")
    # budget and rollouts
    total_steps: int = hp(2_000_000, "environment steps to train for (one step of n envs counts n)")
    num_envs: int = hp(16, "environments per update, each flying one whole episode")
    rollout: int = hp(0, "steps per environment and update: 0 = the episode length T (rollouts are whole episodes)")
    # evaluation, logging
    eval_every: int = hp(100_000, "environment steps between greedy evaluations")
    eval_seeds: list[int] = hp([1001, 1002, 1003, 1004, 1005], "held-out scenario seeds of the greedy evaluations")
    checkpoint_every: int = hp(20, "updates between checkpoints")
    threads: int = hp(1, "torch threads, and threads of the batched Rust step (results/bench: 2 on an idle 2-core machine; 1 a run when runs share the cores)")
    progress: bool = hp(True, "show a progress bar")


def config_flags(p: argparse.ArgumentParser, cls) -> None:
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
        elif isinstance(default, list):
            p.add_argument(flag, dest=f.name, type=lambda s: [int(x) for x in s.split(",")], default=default,
                           help=f"{doc} (default {','.join(map(str, default))})")
        elif isinstance(default, bool):
            p.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction, default=default, help=f"{doc} (default {default})")
        else:
            p.add_argument(flag, dest=f.name, type=type(default), default=default, help=f"{doc} (default {default})")


def from_args(cls, args: argparse.Namespace):
    """The Config of parsed flags (fields only)."""
    fields = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in vars(args).items() if k in fields})


def git_commit() -> str:
    """The repository's HEAD commit, or "unknown"."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent)
        return out.stdout.strip() or "unknown"
    except OSError:
        return "unknown"
