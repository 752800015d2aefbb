# Evaluation protocol (docs/design.md): a fixed horizon per task; episode i uses seed + i.
#   python scripts/evaluate.py --ckpt policy.ckpt [--episodes 100] [--horizon H] [--set num_envs=5]
# The one file of evaluation defaults; their schema is EvalConfig (iris_vision/eval/config.py). Other
# places hold overrides of its fields only: evaluate.py --config/--set, an experiment's train_eval and
# final_eval, a training config's rollout:.
episodes: 100
seed: 1000
workers: 1
num_envs: 10          # episodes stepped in lockstep per group (one batched policy call per step); image
                      # policies render in every env: ~0.4 GB each, so keep num_envs x workers within memory
video: 0
fast_render: null     # null: as the training frames were made (the checkpoint's render_spec); true/false to force
max_error_mm: null
goal_samples: null    # IRIS: goals proposed per re-plan, the value picking one (M); null: the policy's trained
                      # algo.goal.num_samples. Acting only (training never reads it), so a sweep needs no retraining;
                      # choose it on the selection seeds, never on the test's
precision: "32"       # "bf16": landmark encoder and policy under bf16 autocast (~2x faster encoding, faster IRIS re-planning on AMX CPUs; refused on CPUs without native bf16; benchmarks/bench_eval.py)
hang_timeout_s: 600    # seconds a worker may go without progress before it is killed (its episodes: errors)
selection:            # training-time evaluations that score checkpoints (an experiment's train_eval, a training
                      # config's rollout:) start from the settings above with these changed:
  seed: 5000          # their instances, 5000 + i, far from the test's 1000 + i: no test of up to 4000 episodes
                      # reaches them, and an experiment whose ranges overlap is refused (experiment/runner.py)
horizons:             # by robosuite env_name; scripted demos: Lift 82-682 steps (mean 221), Graph Reach 1823-9138
  Lift: 500
  PickPlaceCan: 700
  GraphReach: 10000
