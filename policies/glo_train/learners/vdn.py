"""VDN (value decomposition networks, Sunehag et al. 2018; EPyMARL's ``vdn``): QMIX's learner
(``learners/qmix.py``) with the sum mixer Q_tot = sum_u Q_u. Same agents, replay, targets and
EPyMARL defaults; only the mixer differs."""

from __future__ import annotations

from dataclasses import dataclass

from ..config import hp
from . import qmix

ALGORITHM = "VDN"
SUMMARY = "train VDN (EPyMARL's vdn): flat-Q agents over 3,060 actions, summed, replay"


@dataclass
class Config(qmix.Config):
    mixer: str = hp("vdn", "value mixer (always vdn for glo-train vdn)")


def train(cfg: Config, out, resume=None, log=print, learner: str = "vdn") -> dict:
    """Trains VDN (``qmix.train`` with the sum mixer)."""
    if cfg.mixer != "vdn":
        raise ValueError("vdn: the mixer is the sum; use glo-train qmix for --mixer qmix")
    return qmix.train(cfg, out, resume=resume, log=log, learner=learner)


load_policy = qmix.load_policy
greedy_policy = qmix.greedy_policy
