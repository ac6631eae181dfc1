"""Small PyTorch policies of the two card-v2 shapes that the GRU MAPPO actor is not, for the export
tests (tests/python/test_onnx_parity.py, tests/cli_policy_v2.rs): a value-based policy with one
flat Q head over the 3,060 joint actions, and a feed-forward factorised actor. Each UAV has its own
parameters; each row is answered by its own UAV's network (one-hot select, plain ONNX ops, as
``glo_train.actor.ExportedActors``). Random weights: the tests check the interface and the
decoding, not what a policy learned.

``export(kind, scenario, path, seed)`` writes ``path`` and its card; ``python policy_nets.py KIND
PATH [SEED]`` does so for ``glo_env.make_scenario()``.
"""

from __future__ import annotations

import sys

import torch
from torch import nn


def _select(per_agent: torch.Tensor, agent: torch.Tensor) -> torch.Tensor:
    """[B, U, n] -> [B, n]: each row's own UAV's values."""
    n = per_agent.shape[1]
    sel = (agent.unsqueeze(1) == torch.arange(n, dtype=agent.dtype).unsqueeze(0)).to(per_agent.dtype)
    return (per_agent * sel.unsqueeze(-1)).sum(dim=1)


class FlatQ(nn.Module):
    """Q(o_u, a) for every flat joint action a: obs -> Linear -> ReLU -> Linear(n_actions)."""

    def __init__(self, n_agents: int, obs_dim: int, n_actions: int, width: int = 32):
        super().__init__()
        self.nets = nn.ModuleList(
            nn.Sequential(nn.Linear(obs_dim, width), nn.ReLU(), nn.Linear(width, n_actions)) for _ in range(n_agents)
        )

    def forward(self, obs: torch.Tensor, agent: torch.Tensor) -> torch.Tensor:
        return _select(torch.stack([net(obs) for net in self.nets], dim=1), agent)


class FeedForwardActor(nn.Module):
    """pi(o_u): obs -> Linear -> tanh -> the four component heads (direction, speed, SF, TP)."""

    def __init__(self, n_agents: int, obs_dim: int, nvec, width: int = 32):
        super().__init__()
        self.nvec = [int(n) for n in nvec]
        self.base = nn.ModuleList(nn.Sequential(nn.Linear(obs_dim, width), nn.Tanh()) for _ in range(n_agents))
        self.heads = nn.ModuleList(
            nn.ModuleList(nn.Linear(width, n) for n in self.nvec) for _ in range(n_agents)
        )

    def forward(self, obs: torch.Tensor, agent: torch.Tensor):
        z = [base(obs) for base in self.base]
        return tuple(
            _select(torch.stack([heads[k](z[u]) for u, heads in enumerate(self.heads)], dim=1), agent)
            for k in range(len(self.nvec))
        )


def export(kind: str, scenario, path, seed: int = 0):
    """Exports a randomly initialised (torch seed `seed`) `flat_q` or `feedforward` policy for
    `scenario` to `path` with its version-2 card; returns the module."""
    from glo_train.export import (
        FACTORISED_ARGMAX,
        FLAT_ARGMAX,
        FLAT_HEAD,
        export_feedforward,
        export_flat_q,
        policy_card,
        write_card,
    )
    from pathlib import Path

    torch.manual_seed(seed)
    path = Path(path)
    u, d, nvec = scenario.n_agents, scenario.obs_dim, scenario.action_nvec
    note = {"note": f"random weights, torch seed {seed}"}
    if kind == "flat_q":
        module = FlatQ(u, d, scenario.flat_action_len)
        export_flat_q(module, d, u, scenario.flat_action_len, path)
        card = policy_card(path.stem, path, scenario, heads=[(FLAT_HEAD, scenario.flat_action_len)],
                           decoding=FLAT_ARGMAX, hidden=None, training=note)
    elif kind == "feedforward":
        module = FeedForwardActor(u, d, nvec)
        export_feedforward(module, d, u, nvec, path)
        card = policy_card(path.stem, path, scenario, heads=list(zip(("direction", "speed", "sf", "tp"), nvec)),
                           decoding=FACTORISED_ARGMAX, hidden=None, training=note)
    else:
        raise ValueError(f"unknown kind {kind!r} (flat_q, feedforward)")
    write_card(card, path.with_suffix(".json"))
    return module.eval()


if __name__ == "__main__":
    import glo_env

    export(sys.argv[1], glo_env.make_scenario(), sys.argv[2], int(sys.argv[3]) if len(sys.argv) > 3 else 0)
