"""``torch.onnx.export`` of a decentralised policy and the model card beside it.

The ONNX file ``NAME.onnx`` holds every UAV's policy behind one interface: inputs ``obs`` [B,
obs_dim] (float32), ``h`` [B, hidden] (float32, recurrent policies only) and ``agent`` [B] (int64,
the UAV of each row); outputs the declared heads [B, n] and, for a recurrent policy, ``h_next`` [B,
hidden]. ``NAME.json`` is the model card (version 2) that the Rust runtime (``nodes/glo-policy``)
checks before it flies the file (observation layout and version, U, action tables, the heads,
the decoding, the state) and that records where the policy came from. The card's schema is
defined by ``nodes/glo-policy/src/card.rs``; this module writes it, and
``tests/python/test_onnx_parity.py`` checks that ``glo policy check`` accepts what it writes.

- ``export_onnx(actors, ...)``: the GRU MAPPO actors (``actor.ExportedActors``), four factorised
  heads, recurrent; its card: ``model_card``.
- ``export_flat_q(module, ...)``: a value-based policy, one head of Q-values over the flat joint
  action (3,060 by default), decoded by ``flat_argmax``.
- ``export_feedforward(module, ...)``: a feed-forward actor, four factorised heads, no state.
- ``export_policy(module, ...)`` and ``policy_card(...)``: the general form of the three.
"""

from __future__ import annotations

import hashlib
import json
import os
import tomllib
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import torch
from torch import nn

import glo_env

from .actor import HEADS, Actors, ExportedActors
from .flat import from_flat

CARD_FORMAT = "glo-policy"
CARD_VERSION = 2
# Card versions the Rust runtime reads (1: the first learner's cards, upgraded on read).
CARD_VERSIONS = (1, 2)
OPSET = 17
# `decoding`: argmax of each of the four component heads, or argmax of one head over the flat
# joint action index (row-major over [direction, speed, SF, TP], TP fastest: glo-model's
# ActionSpace::flatten).
FACTORISED_ARGMAX = "factorised_argmax"
FLAT_ARGMAX = "flat_argmax"
DECODINGS = (FACTORISED_ARGMAX, FLAT_ARGMAX)
# The conventional name of a flat policy's head.
FLAT_HEAD = "q"


def sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _heads(heads: Iterable) -> list[tuple[str, int]]:
    """(name, n) pairs from (name, n) pairs or {"name", "n"} dicts."""
    out = []
    for h in heads:
        name, n = (h["name"], h["n"]) if isinstance(h, dict) else h
        out.append((str(name), int(n)))
    return out


def export_policy(
    module: nn.Module,
    path: str | os.PathLike,
    *,
    obs_dim: int,
    n_agents: int,
    heads: Sequence,
    hidden: int | None,
) -> None:
    """Writes the ONNX file of any decentralised policy: ``module(obs, agent)`` (feed-forward,
    ``hidden=None``) or ``module(obs, h, agent)`` (recurrent) returns the heads' values [B, n] in
    the order of ``heads`` ((name, n) pairs), then ``h_next`` [B, hidden] if recurrent. Example
    batch of 2, dynamic batch axis, TorchScript exporter (``dynamo=False``: the dynamo exporter
    with onnxscript 0.7.0 writes nn.GRU with the wrong ``linear_before_reset``; the parity tests
    would catch a regression either way)."""
    names = [n for n, _ in _heads(heads)]
    b = 2
    agent = torch.arange(b, dtype=torch.int64) % n_agents
    if hidden is None:
        example = (torch.zeros(b, obs_dim), agent)
        inputs, outputs = ["obs", "agent"], names
    else:
        example = (torch.zeros(b, obs_dim), torch.zeros(b, hidden), agent)
        inputs, outputs = ["obs", "h", "agent"], [*names, "h_next"]
    torch.onnx.export(
        module.eval(),
        example,
        str(path),
        input_names=inputs,
        output_names=outputs,
        dynamic_axes={name: {0: "batch"} for name in [*inputs, *outputs]},
        opset_version=OPSET,
        dynamo=False,
    )


def export_onnx(actors: Actors, obs_dim: int, path: str | os.PathLike) -> None:
    """Writes the ONNX file of the GRU MAPPO actors (``actor.ExportedActors``): heads direction,
    speed, sf, tp, recurrent state ``actors.hidden``."""
    export_policy(
        ExportedActors(actors),
        path,
        obs_dim=obs_dim,
        n_agents=actors.n_agents,
        heads=list(zip(HEADS, actors.nvec)),
        hidden=actors.hidden,
    )


def export_flat_q(
    module: nn.Module,
    obs_dim: int,
    n_agents: int,
    n_actions: int,
    path: str | os.PathLike,
    *,
    hidden: int | None = None,
    head: str = FLAT_HEAD,
) -> None:
    """Writes the ONNX file of a value-based policy: ``module(obs, agent)`` (or ``module(obs, h,
    agent)`` with ``hidden``) returns Q-values [B, n_actions] over the flat joint action (then
    ``h_next``); its card: ``policy_card(..., decoding="flat_argmax", heads=[(head, n_actions)])``."""
    export_policy(module, path, obs_dim=obs_dim, n_agents=n_agents, heads=[(head, n_actions)], hidden=hidden)


def export_feedforward(
    module: nn.Module, obs_dim: int, n_agents: int, nvec: Sequence[int], path: str | os.PathLike
) -> None:
    """Writes the ONNX file of a feed-forward actor: ``module(obs, agent)`` returns the logits of
    direction, speed, sf, tp [B, nvec[k]]; its card: ``policy_card(..., hidden=None)``."""
    export_policy(module, path, obs_dim=obs_dim, n_agents=n_agents, heads=list(zip(HEADS, nvec)), hidden=None)


def policy_card(
    name: str,
    onnx_path: str | os.PathLike,
    scenario: glo_env.Scenario,
    *,
    heads: Sequence,
    decoding: str,
    hidden: int | None,
    parameter_sharing: bool = False,
    training: dict | None = None,
    evaluation: dict | None = None,
) -> dict:
    """The version-2 model card of an exported policy: ``heads`` ((name, n) pairs, in output
    order), ``decoding`` (``factorised_argmax`` or ``flat_argmax``), ``hidden`` (the recurrent
    state's length, or None for a feed-forward policy)."""
    if decoding not in DECODINGS:
        raise ValueError(f"decoding {decoding!r} is not one of {', '.join(DECODINGS)}")
    heads = _heads(heads)
    tables = scenario.action_tables
    inputs = {"obs": ["batch", scenario.obs_dim]}
    outputs = {k: ["batch", n] for k, n in heads}
    if hidden is not None:
        inputs["h"] = ["batch", int(hidden)]
        outputs["h_next"] = ["batch", int(hidden)]
    inputs["agent"] = ["batch"]
    return {
        "format": CARD_FORMAT,
        "format_version": CARD_VERSION,
        "name": name,
        "onnx": {
            "file": Path(onnx_path).name,
            "sha256": sha256(onnx_path),
            "opset": OPSET,
            "inputs": inputs,
            "outputs": outputs,
        },
        "heads": [{"name": k, "n": n} for k, n in heads],
        "decoding": decoding,
        "recurrent": None if hidden is None else {"hidden": int(hidden)},
        "n_agents": scenario.n_agents,
        "parameter_sharing": bool(parameter_sharing),
        "observation": {
            "version": scenario.obs_version,
            "dim": scenario.obs_dim,
            "fields": [
                {"name": n, "offset": o, "len": l, "normalisation": d} for (n, o, l, d) in scenario.obs_fields
            ],
        },
        "actions": {
            "nvec": [int(n) for n in scenario.action_nvec],
            "direction_deg": [float(x) for x in tables["direction_deg"]],
            "speed_mps": [float(x) for x in tables["speed_mps"]],
            "sf": [int(x) for x in tables["sf"]],
            "tp_dbm": [float(x) for x in tables["tp_dbm"]],
        },
        "scenario": tomllib.loads(scenario.toml),
        "training": training or {},
        "evaluation": evaluation or {},
    }


def model_card(
    name: str,
    onnx_path: str | os.PathLike,
    scenario: glo_env.Scenario,
    actors: Actors,
    training: dict,
    evaluation: dict | None = None,
) -> dict:
    """The model card of exported GRU MAPPO actors (``export_onnx``)."""
    return policy_card(
        name,
        onnx_path,
        scenario,
        heads=list(zip(HEADS, actors.nvec)),
        decoding=FACTORISED_ARGMAX,
        hidden=actors.hidden,
        parameter_sharing=actors.share,
        training=training,
        evaluation=evaluation,
    )


def write_card(card: dict, path: str | os.PathLike) -> None:
    with open(path, "w") as f:
        json.dump(card, f, indent=2, sort_keys=False)
        f.write("\n")


def load_card(path: str | os.PathLike) -> dict:
    """Reads a model card (any version the runtime reads), as written."""
    with open(path) as f:
        card = json.load(f)
    if card.get("format") != CARD_FORMAT:
        raise ValueError(f"{path}: not a GLo model card (format {card.get('format')!r})")
    if card.get("format_version") not in CARD_VERSIONS:
        raise ValueError(f"{path}: format_version {card.get('format_version')!r} is not one of {CARD_VERSIONS}")
    return card


def greedy_actions(outputs: Sequence[np.ndarray], decoding: str, nvec: Sequence[int]) -> np.ndarray:
    """Greedy [B, 4] action indices (direction, speed, SF, TP) from a policy's head outputs (in
    the card's order), as the Rust runtime decodes them: the argmax of each head, or the argmax of
    the one flat head unravelled row-major over nvec (TP fastest, glo-model's ActionSpace::
    unflatten). Ties take the lowest index (numpy's argmax does)."""
    if decoding == FACTORISED_ARGMAX:
        return np.stack([np.argmax(np.asarray(x), axis=1) for x in outputs[:4]], axis=1)
    if decoding == FLAT_ARGMAX:
        idx = np.argmax(np.asarray(outputs[0]), axis=1)
        return from_flat(torch.from_numpy(idx), nvec).numpy()
    raise ValueError(f"decoding {decoding!r} is not one of {', '.join(DECODINGS)}")


def torch_reference(actors: Actors, obs: np.ndarray, h: np.ndarray, agent: np.ndarray) -> list[np.ndarray]:
    """The PyTorch outputs of the exported interface, for parity checks."""
    with torch.no_grad():
        out = ExportedActors(actors).eval()(torch.from_numpy(obs), torch.from_numpy(h), torch.from_numpy(agent))
    return [o.numpy() for o in out]
