"""Building a scenario from a file, TOML text or an existing one, plus keyword overrides."""

from __future__ import annotations

import json
import os
from typing import Any

from ._core import Scenario

#: Keyword shortcuts for the scenario keys people change most.
SHORTCUTS = {"uavs": "uav.count", "eds": "ed.count"}


def _toml_literal(key: str, value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_literal(key, v) for v in value) + "]"
    raise ValueError(f"scenario override {key}: cannot express {value!r} ({type(value).__name__}) in TOML")


def overrides_to_sets(seed: int | None = None, **overrides: Any) -> list[str]:
    """``key=value`` strings for glo-model: ``uavs``/``eds`` shortcuts, ``section__key`` for
    ``section.key`` (e.g. ``lora__interference="none"``), and ``sets=["k=v", ...]`` verbatim."""
    sets: list[str] = []
    if seed is not None:
        sets.append(f"seed={int(seed)}")
    extra = overrides.pop("sets", None) or []
    for name, value in overrides.items():
        key = SHORTCUTS.get(name, name.replace("__", "."))
        sets.append(f"{key}={_toml_literal(key, value)}")
    sets.extend(extra)
    return sets


def make_scenario(scenario: Scenario | str | os.PathLike | None = None, seed: int | None = None, **overrides: Any) -> Scenario:
    """A validated ``Scenario``: ``scenario`` is None (the paper's defaults), a ``Scenario``, or a
    TOML file path; ``seed`` sets the scenario seed (ED layout and every random stream)."""
    sets = overrides_to_sets(seed, **overrides)
    if scenario is None:
        return Scenario(sets=sets)
    if isinstance(scenario, Scenario):
        return Scenario(toml=scenario.toml, sets=sets) if sets else scenario
    if isinstance(scenario, (str, os.PathLike)):
        return Scenario(path=os.fspath(scenario), sets=sets)
    raise ValueError(f"scenario: expected None, a Scenario or a TOML file path, got {type(scenario).__name__}")
