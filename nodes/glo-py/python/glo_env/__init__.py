"""glo_env: the GLo-MAPPO system model as a reinforcement-learning environment.

Every number comes from the Rust model crate (glo-model) through PyO3; nothing here computes an
equation of the paper.

- ``VecEnv``: many episodes stepped together, numpy in and out (for training).
- ``ParallelEnv``: a PettingZoo ParallelEnv (agents ``uav_0`` ...) with ``state()``.
- ``glo/UavLora-v0``: a Gymnasium registration in the form EPyMARL's ``gymma`` wrapper takes.
- ``glo_env.model``: the model's primitives (LoS probability, path loss, gains, association,
  link metrics, propulsion power) on numpy arrays.
"""

from ._core import OBSERVATION_VERSION, Scenario, preset_names, preset_overrides
from .scenario import make_scenario
from .vec_env import VecEnv
from .pettingzoo_env import ParallelEnv
from . import model
from .gym_env import UavLoraEnv, register_envs

register_envs()

__all__ = [
    "OBSERVATION_VERSION",
    "Scenario",
    "preset_names",
    "preset_overrides",
    "make_scenario",
    "VecEnv",
    "ParallelEnv",
    "UavLoraEnv",
    "model",
]
