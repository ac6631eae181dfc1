"""Returns and advantages shared by the learners, over [T, E, U] tensors (episode-major)."""

from __future__ import annotations

import torch


def gae(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor, last_value: torch.Tensor, gamma: float, lam: float):
    """Generalised advantage estimates (eqs. 30-31): delta_t = r_t + gamma V(s_t+1) (1 - d_t) -
    V(s_t), A_t = sum_l (gamma lambda)^l delta_t+l, over [T, E, U] tensors (dones [T, E]); returns
    (advantages, returns = advantages + values)."""
    T = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    acc = torch.zeros_like(rewards[0])
    for t in reversed(range(T)):
        nv = last_value if t == T - 1 else values[t + 1]
        nonterm = (1.0 - dones[t]).unsqueeze(-1)
        delta = rewards[t] + gamma * nv * nonterm - values[t]
        acc = delta + gamma * lam * nonterm * acc
        adv[t] = acc
    return adv, adv + values


def nstep_returns(rewards: torch.Tensor, dones: torch.Tensor, next_values: torch.Tensor, gamma: float, n: int):
    """n-step targets G_t = sum_{k<n} gamma^k r_t+k + gamma^n V'(s_t+n), the sum stopping at
    the episode's terminal step (no bootstrap past it); ``next_values[t]`` is V'(s_t+1) (the
    target critic on the state after step t), [T, E, ...] tensors, dones [T, E] (EPyMARL's
    nstep_returns, q_nstep = n)."""
    T = rewards.shape[0]
    nonterm = 1.0 - dones
    while nonterm.dim() < rewards.dim():
        nonterm = nonterm.unsqueeze(-1)
    out = torch.zeros_like(rewards)
    for t in range(T):
        g = torch.zeros_like(rewards[0])
        alive = torch.ones_like(nonterm[0])
        for k in range(n):
            s = t + k
            if s >= T:
                break
            g = g + alive * gamma**k * rewards[s]
            if k == n - 1 or s == T - 1:
                g = g + alive * nonterm[s] * gamma ** (k + 1) * next_values[s]
            alive = alive * nonterm[s]
        out[t] = g
    return out
