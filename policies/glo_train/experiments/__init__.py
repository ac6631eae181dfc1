"""glo-experiments: the paper's figures (and the objective study it lacks) as code.

- ``budgets``: smoke (CI, minutes), medium (this machine, about two hours a figure), paper
  (2e6 steps x 5 seeds, for a cluster);
- ``runs``: one run = one learner trained with one config, exported to ONNX + card and flown by
  ``glo episode`` on the held-out layouts (or a built-in baseline flown directly), keyed by its full
  spec so that a sweep resumes where it stopped and never re-runs a finished run;
- ``figures``: which runs each figure needs and how it is drawn (CSV + PNG, mean and 95 % bands
  over training seeds, heuristic and random in every figure);
- ``cli``: ``glo-experiments fig5|fig6|fig7|fig9|fig10|fig11|objective|all --budget ...
  [--seeds N] [--address RAY_ADDRESS]``, scheduling the runs with Ray.
"""
