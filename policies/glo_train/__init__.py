"""glo_train: GLo-MAPPO (and the learners that share its parts) on glo_env, exported to ONNX.

- ``actor``: the decentralised GRU actors (one per UAV) and their ONNX-exportable wrapper;
- ``mappo``: the GLo-MAPPO learner (Sec. VI, Algorithm 2), CleanRL style: one file, every
  hyperparameter visible;
- ``runner``: rollouts from ``glo_env.VecEnv`` and greedy evaluation;
- ``export``: ``torch.onnx.export`` of the actors plus the model card;
- ``cli``: the ``glo-train`` command.
"""
