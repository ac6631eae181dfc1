"""The runner (EPyMARL's split): training episodes from the batch of environments into rollout
storage, and greedy evaluation of any policy on held-out scenario seeds (each seed is an ED
layout). ``FIELDS`` maps the figures a learner logs to the environment's episode metrics."""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch

import glo_env

from .actor import Actors
from .envs import scenario_sets
from .heads import greedy

# The episode figures reported by evaluation and the training log: metric name -> the ``info``
# key that holds it once an episode ends, in glo-model's order (its one list, EPISODE_METRICS).
FIELDS = {name: key for name, key, _doc in glo_env.EPISODE_METRICS}


def run_episodes(envs, buf, update: int, act: Callable) -> dict:
    """Flies one whole episode in each environment of ``envs`` (update ``update``'s layouts) and
    fills ``buf`` (obs, state, act, rew, done at every step, plus what ``act`` returns);
    ``act(t, obs [E, U, D], state [E, S])`` returns (actions [E, U, 4] long, dict of tensors to
    store at t) and is called under no_grad. Returns the episode figures of FIELDS, averaged over
    the environments."""
    obs, state = envs.reset(update)
    T = buf.T
    final: dict = {}
    for t in range(T):
        o = torch.from_numpy(obs)
        s = torch.from_numpy(state)
        with torch.no_grad():
            a, extra = act(t, o, s)
        buf.put(t, obs=o, state=s, act=a, **extra)
        obs, state, reward, done, info = envs.step(a.numpy())
        buf.put(t, rew=torch.from_numpy(reward), done=torch.from_numpy(done.astype(np.float32)))
        if t == T - 1:
            if not done.all():
                raise RuntimeError("an episode did not end at T")
            final = {k: float(np.mean(info[v])) for k, v in FIELDS.items()}
    return final


class GreedyActors:
    """A greedy policy over ``Actors`` (GRU, factorised heads) for ``evaluate``."""

    def __init__(self, actors: Actors):
        self.actors = actors

    def initial_state(self, batch: int, n_agents: int) -> torch.Tensor:
        """The zero hidden state [batch, U, hidden]."""
        return torch.zeros(batch, n_agents, self.actors.hidden)

    def act(self, obs: torch.Tensor, state):
        """Greedy actions [S, U, 4] for obs [S, U, D], and the next state."""
        logits, h = self.actors(obs.unsqueeze(0), state)
        return greedy([l.squeeze(0) for l in logits]), h


@torch.no_grad()
def evaluate(policy, cfg, seeds: list[int]) -> dict:
    """One greedy episode per seed (glo_env env 0, episode 0: what `glo episode --seed S` flies)
    of ``policy`` (``Actors``, or any object with ``initial_state(S, U)`` and ``act(obs, state)
    -> (actions [S, U, 4], state)``); returns {"per_seed": {seed: figures}, "mean": figures}."""
    if isinstance(policy, Actors):
        policy = GreedyActors(policy)
    envs = [glo_env.VecEnv(1, seed=s, sets=scenario_sets(cfg)) for s in seeds]
    obs = np.concatenate([e.reset()[0] for e in envs])  # [S, U, D]
    S, U = obs.shape[0], obs.shape[1]
    h = policy.initial_state(S, U)
    done = np.zeros(S, dtype=bool)
    per_seed = {}
    while not done.all():
        a, h = policy.act(torch.from_numpy(obs), h)
        a = a.numpy()
        outs = [e.step(a[i : i + 1]) for i, e in enumerate(envs)]
        obs = np.concatenate([o[0] for o in outs])
        for i, o in enumerate(outs):
            if o[3][0] and not done[i]:
                done[i] = True
                per_seed[seeds[i]] = {k: float(o[4][v][0]) for k, v in FIELDS.items()}
    mean = {k: float(np.mean([r[k] for r in per_seed.values()])) for k in FIELDS}
    return {"per_seed": per_seed, "mean": mean}
