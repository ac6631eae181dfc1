"""Rollout storage: one update's whole episodes as episode-major tensors [T, E, ...], and their
cut into recurrent chunks for minibatch training."""

from __future__ import annotations

import torch


class EpisodeBuffer:
    """Named tensors of shape [T, E, *shape] (``spec``: name -> (shape, dtype)), filled one step
    at a time by the runner: ``buf.put(t, name=value, ...)``; read as attributes."""

    def __init__(self, T: int, E: int, spec: dict[str, tuple[tuple[int, ...], torch.dtype]]):
        self.T, self.E = T, E
        self.data = {k: torch.zeros(T, E, *shape, dtype=dtype) for k, (shape, dtype) in spec.items()}

    def put(self, t: int, **values) -> None:
        """Stores each named value at step t."""
        for k, v in values.items():
            self.data[k][t] = v

    def __getattr__(self, name: str) -> torch.Tensor:
        try:
            return self.__dict__["data"][name]
        except KeyError as e:
            raise AttributeError(name) from e


def chunks(x: torch.Tensor, L: int) -> torch.Tensor:
    """[T, E, ...] -> [L, (T / L) * E, ...]: each episode cut into T / L chunks of L steps
    (MAPPO's data chunks), chunk-major along the batch axis."""
    T, E = x.shape[0], x.shape[1]
    n = T // L
    return x.reshape(n, L, E, *x.shape[2:]).transpose(0, 1).reshape(L, n * E, *x.shape[2:])
