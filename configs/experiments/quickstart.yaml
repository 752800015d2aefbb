# The README's main command (./run.sh): IRIS from landmarks relative to the gripper + proprioception on a
# small Lift set, one seed, on a 2-core CPU: lift_small's networks and recipe (docs/results.md, Table I),
# fewer demos and steps. 8000 steps: on the selection seeds (5000-5019) the 6000-step checkpoint of this
# recipe solved 70 %, the 8000-step one 95 % (docs/results.md, Quickstart).
# run.sh fills in dataset, landmark_ckpt and obs (--set dataset=... --set landmark_ckpt=... --set obs=...).
name: quickstart
dataset: runs/quickstart/encoded.hdf5
obs: image_relative
landmark_ckpt: results/landmarks/lift.ckpt
algos: [iris]
seeds: [0]
subsets: [train]
train_config: [configs/experiments/lift_small_train.yaml]   # networks sized for a 2-core CPU (re-planning ~10x cheaper)
train_overrides: [train.max_steps=8000, train.ckpt_every=2000]
eval_every: 0
select: final                         # the last checkpoint is tested (best needs eval_every > 0)
train_eval: {}
final_eval: {episodes: 10, num_envs: 5, workers: 2, horizon: 500, video: 2}   # two groups of 5: one per worker
