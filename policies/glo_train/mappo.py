"""Compatibility path: GLo-MAPPO lives in ``glo_train.learners.mappo``."""

from .learners.mappo import ALGORITHM, Config, load_actors, load_policy, train  # noqa: F401
from .returns import gae  # noqa: F401
