"""Compatibility path: GLo-MAPPO lives in ``glo_train.learners.mappo``."""

from .learners.mappo import ALGORITHM, Config, load_actors, load_policy, train
from .returns import gae

__all__ = ["ALGORITHM", "Config", "gae", "load_actors", "load_policy", "train"]
