"""The learners, one file each (CleanRL), sharing the package's env batch, runner, storage,
networks, returns and export (EPyMARL's split). ``REGISTRY`` maps the ``glo-train NAME``
subcommand to its module; a learner module defines:

- ``ALGORITHM``: the name written into the model card; ``SUMMARY``: one line for ``--help``;
- ``Config``: a dataclass (a ``glo_train.config.BaseConfig``) whose every field has a help line;
- ``train(cfg, out, resume=None) -> {"last": row, "evaluations": [...]}``;
- ``load_policy(checkpoint) -> (policy, ck)``: the trained decentralised policy for export and
  evaluation.
"""

from __future__ import annotations

import importlib
from types import ModuleType

REGISTRY: dict[str, str] = {
    "mappo": "glo_train.learners.mappo",
    "ippo": "glo_train.learners.ippo",
    "maa2c": "glo_train.learners.maa2c",
    "vdn": "glo_train.learners.vdn",
    "qmix": "glo_train.learners.qmix",
    "coma": "glo_train.learners.coma",
}


def learner(name: str) -> ModuleType:
    """The learner module registered under ``name``."""
    try:
        return importlib.import_module(REGISTRY[name])
    except KeyError:
        raise ValueError(f"unknown learner {name!r}; known: {', '.join(REGISTRY)}") from None
