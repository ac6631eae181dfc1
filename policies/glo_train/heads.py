"""Factorised categorical action heads over [direction, speed, SF, TP]: sampling, log-probabilities
and entropies, greedy decoding. (The flat joint index of value-based learners: ``flat.py``.)"""

from __future__ import annotations

import torch


def sample(logits: list[torch.Tensor]):
    """Samples each factorised head (Gumbel-max); returns actions [..., 4] and the summed
    log-probability."""
    acts, logp = [], 0.0
    for l in logits:
        lp = torch.log_softmax(l, -1)
        g = -torch.log(-torch.log(torch.rand_like(lp).clamp_(1e-20, 1.0)))
        a = (lp + g).argmax(-1)
        acts.append(a)
        logp = logp + lp.gather(-1, a.unsqueeze(-1)).squeeze(-1)
    return torch.stack(acts, -1), logp


def evaluate_actions(logits: list[torch.Tensor], actions: torch.Tensor):
    """Summed log-probability of the taken actions, summed entropy of the heads, and the entropy
    of each head."""
    logp, ent, per_head = 0.0, 0.0, []
    for k, l in enumerate(logits):
        lp = torch.log_softmax(l, -1)
        logp = logp + lp.gather(-1, actions[..., k].unsqueeze(-1)).squeeze(-1)
        e = -(lp.exp() * lp).sum(-1)
        ent = ent + e
        per_head.append(e)
    return logp, ent, per_head


def greedy(logits: list[torch.Tensor]) -> torch.Tensor:
    """Argmax of each head (ties: lowest index), stacked as [..., 4] action indices."""
    return torch.stack([l.argmax(-1) for l in logits], -1)
