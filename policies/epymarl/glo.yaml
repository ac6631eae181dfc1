# GLo's environment config for EPyMARL (uoe-agents/epymarl, commit cbc38c0): --env-config=glo.
# Copy it to EPyMARL's src/config/envs/glo.yaml and register the environment in src/envs/__init__.py
# (scripts/epymarl_check.sh does both in a copy of EPyMARL; see docs/epymarl.md):
#
#   def glo_fn(**kwargs) -> MultiAgentEnv:
#       from glo_env.epymarl import GloEpymarlEnv
#       return GloEpymarlEnv(**kwargs)
#   REGISTRY["glo"] = glo_fn
#
#   python src/main.py --config=mappo --env-config=glo with seed=1 env_args.layout_seed=1 t_max=99999
#   python src/main.py --config=qmix --env-config=glo with seed=1 env_args.layout_seed=1 buffer_size=64 env_args.layout_stride=1
#
# The wrapper is nodes/glo-py/python/glo_env/epymarl.py (its docstring says what each key does).
# EPyMARL merges default.yaml, then this file, then the algorithm's file: an algorithm's t_max
# (mappo, ippo, maa2c, coma: 20,050,000) and buffer_size (qmix, vdn: 5,000 episodes; each
# episode's T + 1 = 401 slots hold a dense int32 availability mask and a float32 one-hot action
# over 3,060 actions per agent, 19.6 MB at U = 2, so 5,000 episodes are ~98 GB and 64 are 1.3 GB)
# win over this file, so give them on the command line (`with t_max=... buffer_size=64`).
env: "glo"

env_args:
  key: "glo"               # a label: EPyMARL writes its results to results/sacred/ALG/KEY/
  scenario: null           # a scenario TOML file, or null for glo-model's defaults
  preset: "mission"        # mission (glo-train's default), paper or none
  uavs: 2                  # U
  eds: 50                  # V
  sets: []                 # extra scenario overrides KEY=VALUE after the preset, e.g. ["time.steps=40"]
  time_limit: null         # null = the scenario's T (time.steps); any other value must equal T
  layout_seed: 7           # the training layouts' seed (glo-train --seed), never EPyMARL's seed
  layouts: 0               # 0: a fresh layout per episode (scenario seeds 1e6 x layout_seed + k); K: K fixed; or [seeds]
  layout_stride: null      # environments sharing the layout stream: null = 1 (episode runner) or 10 (parallel runner)
  end_at_t: "terminal"     # the end at T ends the task (no bootstrap); "time_limit" = gymma's truncation

test_greedy: True
test_nepisode: 10          # greedy test episodes (on the next layouts of the stream)
test_interval: 100000      # env steps between tests (each costs test_nepisode x T steps)
log_interval: 20000
runner_log_interval: 4000  # training return and episode figures, averaged over the episodes since the last log
learner_log_interval: 4000
t_max: 2000000             # the paper's budget (overridden by the algorithm configs that set t_max)
