"""glo_env: the GLo-MAPPO system model as a reinforcement-learning environment.

Every number comes from the Rust model crate (glo-model) through PyO3; nothing here computes an
equation of the paper.

- ``VecEnv``: many episodes stepped together, numpy in and out (for training).
- ``ParallelEnv``: a PettingZoo ParallelEnv (agents ``uav_0`` ...) with ``state()``.
- ``glo/UavLora-v0``: a Gymnasium registration in the form EPyMARL's ``gymma`` wrapper takes.
- ``glo_env.model``: the model's primitives (LoS probability, path loss, gains, association,
  link metrics, propulsion power) on numpy arrays.
- ``EPISODE_METRICS``: the figures of a finished episode, ``(name, info key, doc)`` each, in
  order (glo-model's list); a step that ends an episode carries ``info[key]`` for each, and
  ``info[EPISODES_DONE]``, the number of episodes finished.
"""

from ._core import EPISODE_METRICS, EPISODES_DONE, OBSERVATION_VERSION, Scenario, ablation_names, ablation_overrides, preset_names, preset_overrides
from .scenario import make_scenario
from .vec_env import VecEnv
from .pettingzoo_env import ParallelEnv
from . import model
from .gym_env import UavLoraEnv, register_envs

register_envs()

__all__ = [
    "EPISODE_METRICS",
    "EPISODES_DONE",
    "OBSERVATION_VERSION",
    "Scenario",
    "ablation_names",
    "ablation_overrides",
    "preset_names",
    "preset_overrides",
    "make_scenario",
    "VecEnv",
    "ParallelEnv",
    "UavLoraEnv",
    "model",
]
