# Lift from low-dim state (eef pose, gripper, object-state, and the cube's yaw relative to the
# gripper's mod 90 degrees, cube_yaw_to_eef: chosen on the selection seeds, docs/results.md): the same
# networks and steps as lift_small, so the gap between the two is what the landmarks cost. No
# rendering in rollouts.
#   python scripts/run_experiment.py --config configs/experiments/lift_lowdim.yaml
name: lift_lowdim
dataset: data/lift.hdf5               # scripts/collect_demos.py --task lift (137 scripted demos)
obs: low_dim
algos: [iris, bc_rnn, bcq]
seeds: [0, 1, 2]
subsets: [train]
train_config: [configs/experiments/lift_small_train.yaml]
train_overrides: [train.max_steps=12000, train.ckpt_every=3000,
                  'data.obs_keys=[robot0_eef_pos,robot0_eef_quat,robot0_gripper_qpos,object-state,cube_yaw_to_eef]']
eval_every: 0                         # > 0: training-time evaluations (train_eval, seeds 5000+i) every so many steps
select: final                         # the protocol's one rule for every row (docs/results.md): the last checkpoint is tested
train_eval: {episodes: 10, num_envs: 10, workers: 1, horizon: 500}   # seeds 5000-5009 (the default), not the test's
final_eval: {episodes: 50, num_envs: 25, workers: 2, horizon: 500, video: 0}   # seeds 1000-1049
