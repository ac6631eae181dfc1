"""IPPO (independent PPO, de Witt et al. 2020; EPyMARL's ``ippo``): GLo-MAPPO's learner with
decentralised critics, each agent's value V_u(o_u) computed from its own observation instead of
the global state. Everything else (GRU actors, GAE, clipped surrogate and value loss, value
normalisation, whole-episode rollouts) is ``learners/mappo.py``; so is every hyperparameter,
with the same defaults, so that the two differ in the critic's input alone."""

from __future__ import annotations

from dataclasses import dataclass

from ..config import hp
from . import mappo

ALGORITHM = "IPPO"
SUMMARY = "train IPPO: GLo-MAPPO's PPO with decentralised critics V(o_u)"


@dataclass
class Config(mappo.Config):
    independent: bool = hp(True, "IPPO: each agent's critic sees only its own observation (always on for ippo)")


def train(cfg: Config, out, resume=None, log=print, learner: str = "ippo") -> dict:
    """Trains IPPO (``mappo.train`` with decentralised critics)."""
    if not cfg.independent:
        raise ValueError("ippo: --no-independent is MAPPO; use glo-train mappo")
    return mappo.train(cfg, out, resume=resume, log=log, learner=learner)


load_policy = mappo.load_policy
