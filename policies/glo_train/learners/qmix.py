"""QMIX (Rashid et al. 2018; EPyMARL's ``qmix`` / ``q_learner``), CleanRL style: one file, every
hyperparameter in ``Config`` with its help line. ``mixer = "vdn"`` is VDN (``glo-train vdn``).

- one feed-forward Q network shared by the agents, [o_u, one_hot(u)] -> Q_u over the flat 3,060
  actions (``networks.QAgent``; EPyMARL's qmix/vdn use ``use_rnn: False``), epsilon-greedy
  exploration annealed linearly;
- a replay buffer of whole episodes that stores action indices (int16) and no availability masks
  (every action is always available here), so it costs obs + state per step, not 3,060 floats;
- the mixer (QMIX's monotonic hypernetwork mixer or VDN's sum) on the team reward (eq. 29, the sum
  of the agents' R_u, standardised with running statistics), 1-step double-Q targets from a target
  network copied every ``target_update_episodes`` episodes, Adam, gradient clipping;
- EPyMARL's parallel runner: ``num_envs`` episodes (its ``batch_size_run``) are collected in
  parallel, then ``grad_steps`` gradient steps (EPyMARL: 1) are taken, each on ``batch_size``
  sampled episodes, whose Q-values and targets are computed for the whole batch of sequences in
  one call. Only the taken action's Q (online) and the double-Q action's Q (target) go through
  the output layer's weights row by row; the online argmax over all 3,060 actions is computed
  without a graph. (``grad_steps = num_envs`` is EPyMARL's episode runner, one step an episode.)

Deviations from EPyMARL, and why: ``buffer_size`` 500 episodes (EPyMARL 5,000 episodes of up to
100 steps; ours are T = 400 steps, so 500 episodes already hold 200,000 transitions, ~0.7 GB at
U = 2, V = 50); gradient steps start with the first rollout, on the min(batch_size, stored)
episodes there are (EPyMARL waits until a whole batch is stored).
"""

from __future__ import annotations

import copy
import os
import time
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from .. import checkpoint
from ..config import BaseConfig, hp
from ..flat import flat_len, from_flat, to_flat
from ..loop import Progress, buffer_spec, setup
from ..networks import QAgent, QmixMixer, RunningMeanStd, VdnMixer
from ..runner import run_episodes
from ..storage import EpisodeBuffer

ALGORITHM = "QMIX"
SUMMARY = "train QMIX (EPyMARL's qmix): flat-Q agents over 3,060 actions, monotonic mixer, replay"


@dataclass
class Config(BaseConfig):
    num_envs: int = hp(8, "episodes collected in parallel per rollout (EPyMARL's parallel runner batch_size_run: 8)")
    grad_steps: int = hp(1, "gradient steps after each rollout of num_envs episodes (EPyMARL's parallel runner: 1; num_envs = its episode runner)")
    mixer: str = hp("qmix", "value mixer: qmix (monotonic hypernetwork) or vdn (sum)")
    lr: float = hp(5e-4, "learning rate (EPyMARL: 5e-4)")
    gamma: float = hp(0.99, "discount factor (EPyMARL: 0.99)")
    batch_size: int = hp(32, "episodes per gradient step (EPyMARL: 32)")
    buffer_size: int = hp(500, "replay buffer size in episodes (EPyMARL: 5000 shorter episodes; see the module doc)")
    epsilon_start: float = hp(1.0, "initial exploration rate (EPyMARL: 1.0)")
    epsilon_finish: float = hp(0.05, "final exploration rate (EPyMARL: 0.05)")
    epsilon_anneal_time: int = hp(50_000, "environment steps over which epsilon falls linearly (EPyMARL: 50000)")
    target_update_episodes: int = hp(200, "episodes between target network copies (EPyMARL target_update_interval_or_tau: 200)")
    double_q: bool = hp(True, "double Q-learning: the online network picks the next action (EPyMARL: True)")
    standardise_rewards: bool = hp(True, "standardise the team reward with running mean and variance (EPyMARL: True)")
    max_grad_norm: float = hp(10.0, "gradient norm clip (EPyMARL grad_norm_clip: 10)")
    hidden: int = hp(64, "hidden width of the agent network (EPyMARL hidden_dim: 64)")
    mixing_embed: int = hp(32, "QMIX mixing embedding width (EPyMARL mixing_embed_dim: 32)")
    hypernet_embed: int = hp(64, "QMIX hypernetwork hidden width (EPyMARL hypernet_embed: 64)")


class ReplayBuffer:
    """The last ``size`` whole episodes: obs float32 [T, U, D], state float32 [T, S], flat action
    indices int16 [T, U], team reward float32 [T] (standardised at sampling), done [T]."""

    def __init__(self, size: int, T: int, U: int, obs_dim: int, state_dim: int):
        self.size, self.n, self.pos = size, 0, 0
        self.obs = torch.zeros(size, T, U, obs_dim)
        self.state = torch.zeros(size, T, state_dim)
        self.act = torch.zeros(size, T, U, dtype=torch.int16)
        self.rew = torch.zeros(size, T)
        self.done = torch.zeros(size, T)

    def add(self, obs, state, act, rew, done) -> None:
        """Adds a batch of E episodes given as [T, E, ...] tensors."""
        for e in range(obs.shape[1]):
            i = self.pos
            self.obs[i], self.state[i], self.act[i] = obs[:, e], state[:, e], act[:, e].to(torch.int16)
            self.rew[i], self.done[i] = rew[:, e], done[:, e]
            self.pos, self.n = (self.pos + 1) % self.size, min(self.n + 1, self.size)

    def sample(self, k: int, rng: np.random.Generator):
        """k episodes drawn uniformly without replacement (all if fewer are stored)."""
        idx = torch.from_numpy(rng.choice(self.n, size=min(k, self.n), replace=False))
        return self.obs[idx], self.state[idx], self.act[idx].long(), self.rew[idx], self.done[idx]


class GreedyQ:
    """The greedy policy of a flat-Q agent for ``evaluate``: argmax_a Q_u(o_u, a), decoded."""

    def __init__(self, agent: QAgent, nvec):
        self.agent, self.nvec = agent, nvec

    def initial_state(self, batch: int, n_agents: int):
        """Feed-forward: no state."""
        return None

    def act(self, obs: torch.Tensor, state):
        """Greedy component actions [S, U, 4] for obs [S, U, D]."""
        return from_flat(self.agent.all_agents(obs).argmax(-1), self.nvec), None


def epsilon(cfg: Config, env_steps: int) -> float:
    """The exploration rate after ``env_steps`` steps (linear from start to finish)."""
    f = min(1.0, env_steps / max(1, cfg.epsilon_anneal_time))
    return cfg.epsilon_start + f * (cfg.epsilon_finish - cfg.epsilon_start)


def train(cfg: Config, out: str | os.PathLike, resume: str | None = None, log=print, learner: str = "qmix") -> dict:
    """Trains QMIX (VDN with ``cfg.mixer = "vdn"``); writes out/progress.csv, out/progress.jsonl,
    out/checkpoint.pt."""
    if cfg.grad_steps < 1:
        raise ValueError(f"grad_steps ({cfg.grad_steps}): at least 1 gradient step per rollout")
    if cfg.mixer not in ("qmix", "vdn"):
        raise ValueError(f"mixer {cfg.mixer!r}: expected qmix or vdn")
    out, np_rng, envs, T = setup(cfg, out)
    E, U = envs.n, envs.u
    A = flat_len(envs.nvec)
    agent = QAgent(envs.obs_dim, U, A, cfg.hidden)
    mixer = QmixMixer(envs.state_dim, U, cfg.mixing_embed, cfg.hypernet_embed) if cfg.mixer == "qmix" else VdnMixer()
    target_agent, target_mixer = copy.deepcopy(agent), copy.deepcopy(mixer)
    params = list(agent.parameters()) + list(mixer.parameters())
    opt = torch.optim.Adam(params, lr=cfg.lr)
    rew_ms = RunningMeanStd(1)
    replay = ReplayBuffer(cfg.buffer_size, T, U, envs.obs_dim, envs.state_dim)
    steps_per_update = E * T
    n_updates = max(1, cfg.total_steps // steps_per_update)
    modules = {"agent": agent, "mixer": mixer, "target_agent": target_agent, "target_mixer": target_mixer, "opt": opt, "rew_ms": rew_ms}
    prog = Progress(cfg, out, envs, steps_per_update, n_updates, learner, np_rng, resume, modules, log)
    episodes, last_target = prog.extra.get("episodes", 0), prog.extra.get("last_target", 0)
    for update in range(prog.start_update, n_updates):
        buf = EpisodeBuffer(T, E, buffer_spec(envs, flat=((U,), torch.long)))
        t_rollout = time.time()

        def act(t, o, s):
            eps = epsilon(cfg, prog.env_steps + t * E)
            greedy = agent.all_agents(o).argmax(-1)  # [E, U]
            explore = torch.from_numpy(np_rng.random((E, U)) < eps)
            rand = torch.from_numpy(np_rng.integers(0, A, size=(E, U)))
            a = torch.where(explore, rand, greedy)
            return from_flat(a, envs.nvec), {"flat": a}

        final = run_episodes(envs, buf, update, act)
        eps_now = epsilon(cfg, prog.env_steps + steps_per_update)
        prog.env_steps += steps_per_update
        replay.add(buf.obs, buf.state, buf.flat, buf.rew.sum(-1), buf.done)
        t_update = time.time()
        losses, qs, gns = [], [], []
        episodes += E
        for _ in range(cfg.grad_steps):
            obs, state, a, r, d = replay.sample(cfg.batch_size, np_rng)
            if cfg.standardise_rewards:
                rew_ms.update(r.reshape(-1, 1))
                r = (r - rew_ms.mean) / rew_ms.var.sqrt()
            z = agent.features_all(obs)  # [B, T, U, hidden]
            q_taken = agent.q_of(z, a)  # Q_u(o_u, a_u) [B, T, U]
            with torch.no_grad():
                zt = target_agent.features_all(obs)
                if cfg.double_q:
                    a_next = agent.greedy_of(z.detach())  # the online network's choice
                    tq = target_agent.q_of(zt, a_next)
                else:
                    tq = target_agent.head(zt).max(-1).values
                tq_tot = target_mixer(tq, state)  # Q'_tot(s_t) [B, T]
                next_tot = torch.cat([tq_tot[:, 1:], torch.zeros_like(tq_tot[:, :1])], 1)
                y = r + cfg.gamma * (1.0 - d) * next_tot
            q_tot = mixer(q_taken, state)
            loss = ((q_tot - y) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            gns.append(float(nn.utils.clip_grad_norm_(params, cfg.max_grad_norm)))
            opt.step()
            losses.append(float(loss.detach()))
            qs.append(float(q_tot.detach().mean()))
        if episodes - last_target >= cfg.target_update_episodes:
            target_agent.load_state_dict(agent.state_dict())
            target_mixer.load_state_dict(mixer.state_dict())
            last_target = episodes
        row = prog.row(update, final, buf.rew)
        row.update({
            "td_loss": float(np.mean(losses)),
            "q_tot_mean": float(np.mean(qs)),
            "grad_norm": float(np.mean(gns)),
            "epsilon": eps_now,
            "buffer_episodes": replay.n,
            "lr": cfg.lr,
        })
        prog.finish(update, row, t_rollout, t_update, GreedyQ(agent, envs.nvec),
                    {**{k: m.state_dict() for k, m in modules.items()}, "episodes": episodes, "last_target": last_target})
    return prog.close()


def load_policy(path: str | os.PathLike) -> tuple[QAgent, dict]:
    """The shared Q agent of a checkpoint and the checkpoint itself."""
    ck = checkpoint.load(path)
    agent = QAgent(ck["obs_dim"], ck["n_agents"], flat_len(ck["nvec"]), ck["config"]["hidden"])
    agent.load_state_dict(ck["agent"])
    return agent.eval(), ck


def greedy_policy(agent: QAgent, ck: dict) -> GreedyQ:
    """The greedy policy of a loaded agent, for ``runner.evaluate``."""
    return GreedyQ(agent, ck["nvec"])


__all__ = ["ALGORITHM", "SUMMARY", "Config", "train", "load_policy", "greedy_policy", "to_flat"]
