"""``torch.onnx.export`` of the actors and the model card beside it.

The ONNX file ``NAME.onnx`` holds every UAV's actor behind one interface (see
``actor.ExportedActors``); ``NAME.json`` is the model card that the Rust nodes check before they
fly it (observation layout and version, U, action tables) and that records where it came from.
"""

from __future__ import annotations

import hashlib
import json
import os
import tomllib
from pathlib import Path

import numpy as np
import torch

import glo_env

from .actor import HEADS, Actors, ExportedActors

CARD_FORMAT = "glo-policy"
CARD_VERSION = 1
OPSET = 17


def sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def export_onnx(actors: Actors, obs_dim: int, path: str | os.PathLike) -> None:
    """Writes the ONNX file: example batch of 2, dynamic batch axis, TorchScript exporter
    (``dynamo=False``: the dynamo exporter with onnxscript 0.7.0 writes nn.GRU with the wrong
    ``linear_before_reset``; the parity tests would catch a regression either way)."""
    model = ExportedActors(actors).eval()
    b = 2
    example = (
        torch.zeros(b, obs_dim),
        torch.zeros(b, actors.hidden),
        torch.arange(b, dtype=torch.int64) % actors.n_agents,
    )
    outputs = [*HEADS, "h_next"]
    torch.onnx.export(
        model,
        example,
        str(path),
        input_names=["obs", "h", "agent"],
        output_names=outputs,
        dynamic_axes={name: {0: "batch"} for name in ["obs", "h", "agent", *outputs]},
        opset_version=OPSET,
        dynamo=False,
    )


def model_card(
    name: str,
    onnx_path: str | os.PathLike,
    scenario: glo_env.Scenario,
    actors: Actors,
    training: dict,
    evaluation: dict | None = None,
) -> dict:
    """The model card of an exported policy."""
    tables = scenario.action_tables
    return {
        "format": CARD_FORMAT,
        "format_version": CARD_VERSION,
        "name": name,
        "onnx": {
            "file": Path(onnx_path).name,
            "sha256": sha256(onnx_path),
            "opset": OPSET,
            "inputs": {"obs": ["batch", scenario.obs_dim], "h": ["batch", actors.hidden], "agent": ["batch"]},
            "outputs": {**{k: ["batch", int(n)] for k, n in zip(HEADS, actors.nvec)}, "h_next": ["batch", actors.hidden]},
            "decoding": "greedy: argmax of each logit vector gives the action index of that component",
        },
        "n_agents": scenario.n_agents,
        "hidden": actors.hidden,
        "parameter_sharing": actors.share,
        "observation": {
            "version": scenario.obs_version,
            "dim": scenario.obs_dim,
            "fields": [
                {"name": n, "offset": o, "len": l, "normalisation": d} for (n, o, l, d) in scenario.obs_fields
            ],
        },
        "actions": {
            "nvec": [int(n) for n in actors.nvec],
            "direction_deg": [float(x) for x in tables["direction_deg"]],
            "speed_mps": [float(x) for x in tables["speed_mps"]],
            "sf": [int(x) for x in tables["sf"]],
            "tp_dbm": [float(x) for x in tables["tp_dbm"]],
        },
        "scenario": tomllib.loads(scenario.toml),
        "training": training,
        "evaluation": evaluation or {},
    }


def write_card(card: dict, path: str | os.PathLike) -> None:
    with open(path, "w") as f:
        json.dump(card, f, indent=2, sort_keys=False)
        f.write("\n")


def load_card(path: str | os.PathLike) -> dict:
    with open(path) as f:
        card = json.load(f)
    if card.get("format") != CARD_FORMAT:
        raise ValueError(f"{path}: not a GLo model card (format {card.get('format')!r})")
    return card


def torch_reference(actors: Actors, obs: np.ndarray, h: np.ndarray, agent: np.ndarray) -> list[np.ndarray]:
    """The PyTorch outputs of the exported interface, for parity checks."""
    with torch.no_grad():
        out = ExportedActors(actors).eval()(torch.from_numpy(obs), torch.from_numpy(h), torch.from_numpy(agent))
    return [o.numpy() for o in out]
