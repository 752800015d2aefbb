# Can (PickPlaceCan) from low-dim state (eef pose, gripper, object-state): lift_lowdim's networks and
# steps, 3 seeds, the Table I state row for Can (docs/results.md). No rendering in rollouts.
#   python scripts/collect_demos.py --task can --num-demos 100 --out data/can.hdf5
#   python scripts/run_experiment.py --config configs/experiments/can_lowdim.yaml
name: can_lowdim
dataset: data/can.hdf5
obs: low_dim
algos: [iris, bc_rnn]
seeds: [0, 1, 2]
subsets: [train]
train_config: [configs/experiments/lift_small_train.yaml]
train_overrides: [train.max_steps=12000, train.ckpt_every=3000]
eval_every: 0
select: final                         # the protocol's one rule for every row
train_eval: {episodes: 10, num_envs: 10, workers: 1, horizon: 700}   # seeds 5000-5009 (the default), not the test's
final_eval: {episodes: 50, num_envs: 25, workers: 2, horizon: 700, video: 0}   # seeds 1000-1049
