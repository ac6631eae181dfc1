"""The experiment budgets: how long each run trains, on how many training seeds, how many held-out
layouts it is flown on, and what each figure sweeps at that budget."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

PAPER_SEEDS = [7, 41, 233, 490, 688]
TEST_SEED_BASE = 2001  # held-out layouts 2001, 2002, ...: disjoint from training (1e6 x seed + k) and evaluation (1001-1005)


@dataclass(frozen=True)
class Budget:
    name: str
    steps: int  # environment steps per training run
    seeds: list[int]  # training seeds
    test_layouts: int  # held-out layouts each policy is flown on (scenario seeds 2001, ...)
    scenario: list[str] = field(default_factory=list)  # extra scenario keys of every run (smoke: short episodes)
    learner: dict = field(default_factory=dict)  # learner Config overrides of every run, per learner name ("*": all)
    v_sweep: list[int] = field(default_factory=lambda: [10, 20, 30, 40, 50, 60, 70])  # Fig. 7 (b, c)
    v_large: list[int] = field(default_factory=lambda: [100, 200, 300, 400])  # Fig. 11
    note: str = ""

    def test_seeds(self) -> list[int]:
        """The held-out scenario seeds."""
        return list(range(TEST_SEED_BASE, TEST_SEED_BASE + self.test_layouts))

    def overrides(self, learner: str) -> dict:
        """Config overrides of a learner at this budget."""
        return {**self.learner.get("*", {}), **self.learner.get(learner, {})}


BUDGETS = {
    # A pipeline check for CI: 40-step episodes, one update per run, two layouts. Its numbers
    # say nothing about the algorithms.
    "smoke": Budget(
        "smoke", steps=160, seeds=[7], test_layouts=2,
        scenario=["time.steps=40", "time.t_total_s=20.0"],
        learner={"*": {"num_envs": 4, "eval_every": 10**9, "eval_seeds": [1001], "chunk_len": 10},
                 "qmix": {"batch_size": 4, "buffer_size": 8}, "vdn": {"batch_size": 4, "buffer_size": 8}},
        v_sweep=[10, 70], v_large=[100, 400],
        note="smoke: 40-step episodes, 160 steps, 1 seed, 2 layouts (a pipeline check, not a result)"),
    # What this machine (2 cores) runs in about two hours a figure.
    "medium": Budget(
        "medium", steps=100_000, seeds=[7, 41, 233], test_layouts=10,
        learner={"*": {"eval_every": 10**9, "eval_seeds": [1001, 1002]}, "qmix": {"batch_size": 8}, "vdn": {"batch_size": 8}},
        v_sweep=[10, 40, 70], v_large=[100, 400],
        note="medium: 1e5 steps, 3 training seeds, 10 held-out layouts"),
    # The paper's budget, unchanged, for a cluster (glo-experiments ... --address ray://HEAD:10001).
    "paper": Budget(
        "paper", steps=2_000_000, seeds=PAPER_SEEDS, test_layouts=20,
        learner={"*": {"eval_every": 100_000}},
        note="paper: 2e6 steps, 5 training seeds, 20 held-out layouts"),
}


def budget(name: str, seeds: int | None = None) -> Budget:
    """The named budget, with its first ``seeds`` training seeds (or the paper's first ones)."""
    b = BUDGETS[name]
    if seeds is None:
        return b
    pool = b.seeds if seeds <= len(b.seeds) else PAPER_SEEDS + list(range(1000, 1000 + seeds))
    return dataclasses.replace(b, seeds=pool[:seeds])
