"""glo_train: the learners of GLo on glo_env, exported to ONNX plus a model card.

EPyMARL's split with CleanRL's one-file learners (docs/training.md, "The learner package"):

- ``learners``: one file per learner (mappo, ippo, maa2c, coma, vdn, qmix) and the registry
  behind ``glo-train NAME``;
- ``config``, ``envs``, ``runner``, ``storage``, ``loop``: what the learners share (the fields and
  flags every Config has, the batch of training environments, rollouts and greedy evaluation of
  any policy, rollout storage, the training loop's rows, evaluations and checkpoints);
- ``actor``, ``networks``, ``heads``, ``flat``, ``returns``: the networks, the action heads and
  the flat joint index, GAE and n-step targets;
- ``export``, ``checkpoint``, ``logger``, ``plot``: ONNX + card v2, checkpoints, progress logs,
  training-curve plots;
- ``experiments``: ``glo-experiments``, the paper's figures as Ray sweeps;
- ``cli``: the ``glo-train`` command.
"""
