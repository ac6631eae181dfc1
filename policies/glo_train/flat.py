"""The flat Discrete action index of value-based learners and COMA's critic: row-major over
[direction, speed, SF, TP], TP fastest, the order of glo-model's ``ActionSpace::flatten`` (the
model's one definition; ``glo_env.VecEnv.step`` takes [n, U] flat indices too)."""

from __future__ import annotations

import numpy as np
import torch


def flat_len(nvec) -> int:
    """Number of flat actions, the product of nvec (default 17 x 6 x 6 x 5 = 3060)."""
    return int(np.prod(nvec))


def to_flat(actions: torch.Tensor, nvec) -> torch.Tensor:
    """[..., 4] component indices -> [...] flat indices (TP fastest)."""
    idx = torch.zeros(actions.shape[:-1], dtype=torch.long)
    for k, n in enumerate(nvec):
        idx = idx * int(n) + actions[..., k]
    return idx


def from_flat(index: torch.Tensor, nvec) -> torch.Tensor:
    """[...] flat indices -> [..., 4] component indices (the inverse of ``to_flat``)."""
    comps, rest = [], index.clone()
    for n in reversed([int(x) for x in nvec]):
        comps.append(rest % n)
        rest = rest // n
    return torch.stack(comps[::-1], -1)


def joint_log_probs(logits: list[torch.Tensor]) -> torch.Tensor:
    """log pi(a) over every flat action of a factorised policy, pi(a) = prod_k pi_k(a_k):
    [..., n_0], ..., [..., n_3] -> [..., prod n_k] in ``to_flat``'s order."""
    out = torch.log_softmax(logits[0], -1)
    for l in logits[1:]:
        lp = torch.log_softmax(l, -1)
        out = (out.unsqueeze(-1) + lp.unsqueeze(-2)).flatten(-2)
    return out
