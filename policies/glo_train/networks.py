"""The networks the learners share beside the actors of ``actor.py``: the centralised critic
V(s) with one value per agent's reward stream, and value normalisation (MAPPO's ValueNorm)."""

from __future__ import annotations

import torch
from torch import nn

from .actor import orthogonal_init


class ValueNorm(nn.Module):
    """Running mean and variance of the value targets, per output (MAPPO's ValueNorm)."""

    def __init__(self, n: int, beta: float = 0.99999, eps: float = 1e-5):
        super().__init__()
        self.beta, self.eps = beta, eps
        self.register_buffer("mean", torch.zeros(n))
        self.register_buffer("mean_sq", torch.zeros(n))
        self.register_buffer("debias", torch.zeros(1))

    def stats(self):
        """The debiased running mean and variance (variance floored at 1e-2)."""
        m = self.mean / self.debias.clamp(min=self.eps)
        v = (self.mean_sq / self.debias.clamp(min=self.eps) - m * m).clamp(min=1e-2)
        return m, v

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Folds the targets x [..., n] into the running statistics."""
        x = x.reshape(-1, x.shape[-1])
        self.mean.mul_(self.beta).add_(x.mean(0) * (1 - self.beta))
        self.mean_sq.mul_(self.beta).add_((x * x).mean(0) * (1 - self.beta))
        self.debias.mul_(self.beta).add_(1 - self.beta)

    def normalize(self, x):
        """(x - mean) / std."""
        m, v = self.stats()
        return (x - m) / v.sqrt()

    def denormalize(self, x):
        """x * std + mean."""
        m, v = self.stats()
        return x * v.sqrt() + m


class Critic(nn.Module):
    """V_mu(s): global state -> one value per output (per agent for MAPPO/MAA2C; the input may be
    the agent's own observation for IPPO's decentralised critic)."""

    def __init__(self, state_dim: int, n_out: int, hidden: int = 128):
        super().__init__()
        self.net = nn.Sequential(
            nn.LayerNorm(state_dim),
            orthogonal_init(nn.Linear(state_dim, hidden)),
            nn.ReLU(),
            orthogonal_init(nn.Linear(hidden, hidden)),
            nn.ReLU(),
            orthogonal_init(nn.Linear(hidden, n_out), gain=1.0),
        )

    def forward(self, s):
        return self.net(s)


class RunningMeanStd(nn.Module):
    """Running mean and variance over batches (Chan's parallel update; EPyMARL's RunningMeanStd,
    used to standardise rewards)."""

    def __init__(self, n: int, eps: float = 1e-4):
        super().__init__()
        self.register_buffer("mean", torch.zeros(n))
        self.register_buffer("var", torch.ones(n))
        self.register_buffer("count", torch.tensor(eps))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Folds x [..., n] into the statistics."""
        x = x.reshape(-1, x.shape[-1])
        bm, bv, bc = x.mean(0), x.var(0, unbiased=False), x.shape[0]
        delta, tot = bm - self.mean, self.count + bc
        self.mean.add_(delta * bc / tot)
        m2 = self.var * self.count + bv * bc + delta**2 * self.count * bc / tot
        self.var.copy_(m2 / tot)
        self.count.copy_(tot)


class QAgent(nn.Module):
    """A feed-forward Q network shared by all agents (EPyMARL's value-based agents with
    ``use_rnn: False`` and ``obs_agent_id: True``): [o_u, one_hot(u)] -> Q_u(o_u, a) over the
    flat actions. ``forward(obs [..., D], agent [...] int64)``; the agent index is one-hot encoded
    inside, so the exported ONNX takes the same (obs, agent) inputs as the actors."""

    def __init__(self, obs_dim: int, n_agents: int, n_actions: int, hidden: int = 64):
        super().__init__()
        self.n_agents, self.n_actions, self.hidden = n_agents, n_actions, hidden
        self.net = nn.Sequential(
            nn.Linear(obs_dim + n_agents, hidden), nn.ReLU(),
            nn.Linear(hidden, hidden), nn.ReLU(),
            nn.Linear(hidden, n_actions),
        )

    def forward(self, obs: torch.Tensor, agent: torch.Tensor) -> torch.Tensor:
        one_hot = (agent.unsqueeze(-1) == torch.arange(self.n_agents, dtype=agent.dtype)).to(obs.dtype)
        return self.net(torch.cat([obs, one_hot], -1))

    def all_agents(self, obs: torch.Tensor) -> torch.Tensor:
        """Q of every agent: obs [..., U, D] -> [..., U, n_actions]."""
        agent = torch.arange(self.n_agents).expand(obs.shape[:-1])
        return self(obs, agent)

    def features_all(self, obs: torch.Tensor) -> torch.Tensor:
        """The last hidden layer of every agent: obs [..., U, D] -> [..., U, hidden]."""
        agent = torch.arange(self.n_agents).expand(obs.shape[:-1])
        one_hot = (agent.unsqueeze(-1) == torch.arange(self.n_agents, dtype=agent.dtype)).to(obs.dtype)
        return self.net[:-1](torch.cat([obs, one_hot], -1))

    def head(self, z: torch.Tensor) -> torch.Tensor:
        """Q over every flat action from the last hidden layer: [..., hidden] -> [..., n_actions]."""
        return self.net[-1](z)

    @torch.no_grad()
    def greedy_of(self, z: torch.Tensor, chunk: int = 256) -> torch.Tensor:
        """argmax_a Q(a) from the last hidden layer, z [..., hidden] -> [...] flat actions, in
        row chunks that keep the [chunk, n_actions] values in cache (no graph)."""
        out = self.net[-1]
        rows = z.reshape(-1, z.shape[-1])
        best = torch.cat([torch.addmm(out.bias, c, out.weight.t()).argmax(-1) for c in rows.split(chunk)])
        return best.reshape(z.shape[:-1])

    def q_of(self, z: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q of one flat action per row, from the last hidden layer: z [..., hidden], action [...]
        -> [...]; equals ``head(z).gather(action)`` without forming (or differentiating) the
        other actions' values."""
        out = self.net[-1]
        return (z * out.weight[action]).sum(-1) + out.bias[action]


class VdnMixer(nn.Module):
    """VDN: Q_tot = sum_u Q_u (Sunehag et al. 2018)."""

    def forward(self, qs: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        return qs.sum(-1)


class QmixMixer(nn.Module):
    """QMIX's monotonic mixer (Rashid et al. 2018, EPyMARL's ``qmix`` with hypernet_layers 2):
    Q_tot = w2(s) . elu(W1(s) q + b1(s)) + V(s), with |W1|, |w2| from hypernetworks of the state."""

    def __init__(self, state_dim: int, n_agents: int, embed: int = 32, hypernet_embed: int = 64):
        super().__init__()
        self.n_agents, self.embed = n_agents, embed
        self.hyper_w1 = nn.Sequential(nn.Linear(state_dim, hypernet_embed), nn.ReLU(), nn.Linear(hypernet_embed, embed * n_agents))
        self.hyper_w2 = nn.Sequential(nn.Linear(state_dim, hypernet_embed), nn.ReLU(), nn.Linear(hypernet_embed, embed))
        self.hyper_b1 = nn.Linear(state_dim, embed)
        self.hyper_v = nn.Sequential(nn.Linear(state_dim, embed), nn.ReLU(), nn.Linear(embed, 1))

    def forward(self, qs: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """qs [..., U], state [..., S] -> Q_tot [...]."""
        w1 = self.hyper_w1(state).abs().view(*state.shape[:-1], self.n_agents, self.embed)
        hidden = nn.functional.elu((qs.unsqueeze(-2) @ w1).squeeze(-2) + self.hyper_b1(state))
        w2 = self.hyper_w2(state).abs()
        return (hidden * w2).sum(-1) + self.hyper_v(state).squeeze(-1)


class ComaCritic(nn.Module):
    """COMA's centralised critic (Foerster et al. 2018, EPyMARL's ``coma_critic``): for agent u,
    [s, o_u, the other agents' actions (one-hot per component), one_hot(u)] -> Q(s, (a_-u, a))
    over every flat action a of agent u."""

    def __init__(self, state_dim: int, obs_dim: int, n_agents: int, nvec, n_actions: int, hidden: int = 128):
        super().__init__()
        self.n_agents, self.nvec = n_agents, [int(n) for n in nvec]
        width = state_dim + obs_dim + n_agents * sum(self.nvec) + n_agents
        self.net = nn.Sequential(nn.Linear(width, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, n_actions))

    def inputs(self, state: torch.Tensor, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """state [..., S], obs [..., U, D], actions [..., U, 4] -> critic inputs [..., U, width]
        (agent u's own action is masked out)."""
        U = self.n_agents
        one_hot = torch.cat([nn.functional.one_hot(actions[..., k], n) for k, n in enumerate(self.nvec)], -1).float()  # [..., U, 34]
        others = one_hot.unsqueeze(-3).expand(*one_hot.shape[:-2], U, U, one_hot.shape[-1])  # [..., u, v, 34]
        mask = (1.0 - torch.eye(U)).unsqueeze(-1)
        others = (others * mask).flatten(-2)  # [..., U, U * 34]
        ids = torch.eye(U).expand(*obs.shape[:-2], U, U)
        s = state.unsqueeze(-2).expand(*state.shape[:-1], U, state.shape[-1])
        return torch.cat([s, obs, others, ids], -1)

    def forward(self, state, obs, actions):
        return self.net(self.inputs(state, obs, actions))

    def features(self, state, obs, actions) -> torch.Tensor:
        """The last hidden layer [..., U, hidden] of the critic's inputs."""
        return self.net[:-1](self.inputs(state, obs, actions))

    def q_of(self, z: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q of one flat action per row from the last hidden layer (``forward(..).gather``
        without the other actions' values): z [..., hidden], action [...] -> [...]."""
        out = self.net[-1]
        return (z * out.weight[action]).sum(-1) + out.bias[action]

    @torch.no_grad()
    def expected_q(self, z: torch.Tensor, pi: torch.Tensor, chunk: int = 256) -> torch.Tensor:
        """sum_a pi(a) Q(a) per row, COMA's counterfactual baseline: z [..., hidden], pi [...,
        n_actions] -> [...], as (pi W) . z + pi . b in row chunks (no graph, no Q table)."""
        out = self.net[-1]
        zr, pr = z.reshape(-1, z.shape[-1]), pi.reshape(-1, pi.shape[-1])
        parts = [((p @ out.weight) * zc).sum(-1) + p @ out.bias for zc, p in zip(zr.split(chunk), pr.split(chunk))]
        return torch.cat(parts).reshape(z.shape[:-1])
