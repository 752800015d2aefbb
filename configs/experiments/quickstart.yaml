# The README's main command (./run.sh): IRIS from landmarks on a small Lift set, one seed, on a 2-core CPU.
# run.sh fills in dataset and landmark_ckpt (--set dataset=... --set landmark_ckpt=...).
name: quickstart
dataset: runs/quickstart/encoded.hdf5
obs: image
landmark_ckpt: runs/quickstart/landmarks/landmarks.ckpt
algos: [iris]
seeds: [0]
subsets: [train]
train_config: [configs/experiments/lift_small_train.yaml]   # networks sized for a 2-core CPU (re-planning ~10x cheaper)
train_overrides: [train.max_steps=3000, train.ckpt_every=1000]
eval_every: 0
select: final                         # the last checkpoint is tested (best needs eval_every > 0)
train_eval: {}
final_eval: {episodes: 10, num_envs: 5, workers: 2, horizon: 500, video: 2}   # two groups of 5: one per worker
