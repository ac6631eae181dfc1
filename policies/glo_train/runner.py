"""The runner (EPyMARL's split): training episodes from the batch of environments into rollout
storage, and greedy evaluation of any policy on held-out scenario seeds (each seed is an ED
layout). ``FIELDS`` maps the figures a learner logs to the environment's episode metrics.

A training rollout has no per-step Python beyond the policy: one Rust call steps every
environment and writes obs, state and reward straight into the rollout buffer's row t + 1
(numpy views of its tensors), and acting runs under ``torch.inference_mode``."""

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
    store at t) and is called under inference mode. Returns the episode figures of FIELDS,
    averaged over the environments."""
    T = buf.T
    obs_np, state_np, rew_np = buf.obs.numpy(), buf.state.numpy(), buf.rew.numpy()
    envs.start(update, obs_np[0], state_np[0])
    final = None
    for t in range(T):
        o, s = buf.obs[t], buf.state[t]
        with torch.inference_mode():
            a, extra = act(t, o, s)
        buf.put(t, act=a, **extra)
        last = t == T - 1
        done, finals = envs.step(a.numpy(), None if last else obs_np[t + 1], None if last else state_np[t + 1], rew_np[t])
        if last:
            if finals is None or not done.all():
                raise RuntimeError("an episode did not end at T")
            final = {k: float(np.mean(finals[v])) for k, v in FIELDS.items()}
        elif finals is not None:
            raise RuntimeError(f"an episode ended at step {t + 1} of T = {T}")
    buf.done[T - 1] = 1.0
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


@torch.inference_mode()
def evaluate(policy, cfg, seeds: list[int]) -> dict:
    """One greedy episode per seed (glo_env env 0, episode 0: what `glo episode --seed S` flies)
    of ``policy`` (``Actors``, or any object with ``initial_state(S, U)`` and ``act(obs, state)
    -> (actions [S, U, 4], state)``); returns {"per_seed": {seed: figures}, "mean": figures}."""
    if isinstance(policy, Actors):
        policy = GreedyActors(policy)
    seeds = [int(s) for s in seeds]
    vec = glo_env.VecEnv(len(seeds), sets=scenario_sets(cfg), layout_seeds=seeds)
    obs, state = vec.reset()
    S, U = obs.shape[0], obs.shape[1]
    reward, done = np.zeros((S, U), np.float32), np.zeros(S, bool)
    h = policy.initial_state(S, U)
    o = torch.from_numpy(obs)
    while True:
        a, h = policy.act(o, h)
        finals = vec.step_into(a.numpy(), obs, state, reward, done)
        if finals is not None:
            if not done.all():
                raise RuntimeError("the evaluation episodes did not end together")
            break
    per_seed = {s: {k: float(finals[v][i]) for k, v in FIELDS.items()} for i, s in enumerate(seeds)}
    mean = {k: float(np.mean([r[k] for r in per_seed.values()])) for k in FIELDS}
    return {"per_seed": per_seed, "mean": mean}
