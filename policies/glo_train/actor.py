"""The decentralised actors: per UAV, obs -> Linear+ReLU -> GRU -> four categorical heads
(direction, speed, SF, TP), as in the MAPPO reference implementation (Yu et al. 2022)."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

HEADS = ("direction", "speed", "sf", "tp")


def orthogonal_init(layer: nn.Module, gain: float = float(np.sqrt(2))) -> nn.Module:
    """Orthogonal weights, zero biases (the MAPPO reference initialisation)."""
    for name, p in layer.named_parameters():
        if "weight" in name:
            nn.init.orthogonal_(p, gain)
        elif "bias" in name:
            nn.init.zeros_(p)
    return layer


class GruActor(nn.Module):
    """One UAV's policy pi_{phi_u}: o_u[t], h[t] -> logits of each action component, h[t+1]."""

    def __init__(self, obs_dim: int, nvec: list[int], hidden: int = 128):
        super().__init__()
        self.hidden = hidden
        self.base = nn.Sequential(orthogonal_init(nn.Linear(obs_dim, hidden)), nn.ReLU())
        self.gru = orthogonal_init(nn.GRU(hidden, hidden), gain=1.0)
        self.norm = nn.LayerNorm(hidden)
        self.heads = nn.ModuleList(orthogonal_init(nn.Linear(hidden, n), gain=0.01) for n in nvec)

    def forward(self, obs: torch.Tensor, h: torch.Tensor, reset: torch.Tensor | None = None):
        """obs [T, B, obs_dim], h [B, hidden], reset [T, B] (1 where an episode starts at t: the
        hidden state is zeroed before that step) -> (list of logits [T, B, n], h_next [B, hidden])."""
        x = self.base(obs)
        if reset is not None:
            # A reset at the first step is the zeroed initial state; later ones need stepping.
            h = h * (1.0 - reset[0]).unsqueeze(-1)
            if not bool(reset[1:].any()):
                reset = None
        if reset is None:
            out, h_next = self.gru(x, h.unsqueeze(0))
            h_next = h_next.squeeze(0)
        else:
            outs = []
            for t in range(x.shape[0]):
                h = h * (1.0 - reset[t]).unsqueeze(-1)
                o, hn = self.gru(x[t : t + 1], h.unsqueeze(0))
                h = hn.squeeze(0)
                outs.append(o)
            out, h_next = torch.cat(outs), h
        z = self.norm(out)
        return [head(z) for head in self.heads], h_next


class Actors(nn.Module):
    """All UAVs' actors, individual parameters (the paper), or one shared actor."""

    def __init__(self, n_agents: int, obs_dim: int, nvec: list[int], hidden: int = 128, share: bool = False):
        super().__init__()
        self.n_agents, self.share, self.hidden, self.nvec = n_agents, share, hidden, list(nvec)
        self.actors = nn.ModuleList(GruActor(obs_dim, nvec, hidden) for _ in range(1 if share else n_agents))

    def actor(self, u: int) -> GruActor:
        return self.actors[0 if self.share else u]

    def forward(self, obs: torch.Tensor, h: torch.Tensor, reset: torch.Tensor | None = None):
        """obs [T, B, U, obs_dim], h [B, U, hidden] -> (logits list of [T, B, U, n], h_next)."""
        logits, hs = [[] for _ in self.nvec], []
        for u in range(self.n_agents):
            lu, hu = self.actor(u)(obs[:, :, u], h[:, u], None if reset is None else reset)
            for k, l in enumerate(lu):
                logits[k].append(l)
            hs.append(hu)
        return [torch.stack(l, dim=2) for l in logits], torch.stack(hs, dim=1)


class ExportedActors(nn.Module):
    """The ONNX interface: inputs obs [B, obs_dim] (float32), h [B, hidden] (float32) and agent [B]
    (int64, the UAV index of each row); outputs the logits direction [B, 17], speed [B, 6],
    sf [B, 6], tp [B, 5] and h_next [B, hidden]. Rows may mix UAVs; every UAV's actor is in the
    file, each row is answered by its own UAV's actor (one-hot select, plain ONNX ops)."""

    def __init__(self, actors: Actors):
        super().__init__()
        self.actors = actors

    def forward(self, obs: torch.Tensor, h: torch.Tensor, agent: torch.Tensor):
        n = self.actors.n_agents
        sel = (agent.unsqueeze(1) == torch.arange(n, dtype=agent.dtype).unsqueeze(0)).to(obs.dtype)  # [B, U]
        outs = [self.actors.actor(u)(obs.unsqueeze(0), h) for u in range(n)]
        logits = []
        for k in range(len(self.actors.nvec)):
            stacked = torch.stack([o[0][k].squeeze(0) for o in outs], dim=1)  # [B, U, n_k]
            logits.append((stacked * sel.unsqueeze(-1)).sum(dim=1))
        h_all = torch.stack([o[1] for o in outs], dim=1)  # [B, U, hidden]
        h_next = (h_all * sel.unsqueeze(-1)).sum(dim=1)
        return (*logits, h_next)
