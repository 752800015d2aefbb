# Lift from images (Table I, docs/results.md), small enough for this 2-core CPU: IRIS, BC-RNN and
# IRIS-no-Q on 16 landmarks (32-D) of live-rendered 128x128 frontview_framed frames, 3 seeds. Needs the
# landmarks stored in the data (the shipped encoder results/landmarks/lift.ckpt):
#   python scripts/render_images.py --dataset data/lift.hdf5 --out data/lift_framed.hdf5 --landmark-ckpt results/landmarks/lift.ckpt
#   python scripts/encode_landmarks.py --ckpt results/landmarks/lift.ckpt --dataset data/lift_framed.hdf5 --out data/lift_framed_landmarks.hdf5
#   python scripts/run_experiment.py --config configs/experiments/lift_small.yaml
# With proprioception: --set obs=image_proprio --set "algos=[iris,bc_rnn]" --out runs/experiments/lift_small_proprio
# 12k steps (~10 min per algorithm on one thread), then 50 rollouts rendered live per seed.
# Dataset-size study: --set "subsets=[train,best_50,best_10]".
name: lift_small
dataset: data/lift_framed_landmarks.hdf5
obs: image                            # landmarks only; image_proprio adds eef pose and gripper (41-D); image_relative the offsets (73-D); low_dim
landmark_ckpt: results/landmarks/lift.ckpt
algos: [iris, bc_rnn, iris_no_q]
seeds: [0, 1, 2]
subsets: [train]
train_config: [configs/experiments/lift_small_train.yaml]
train_overrides: [train.max_steps=12000, train.ckpt_every=3000]
eval_every: 0                         # > 0: training-time evaluations (train_eval, seeds 5000+i) every so many steps
select: final                         # the last checkpoint is tested; best (needs eval_every > 0): the best of those
train_eval: {episodes: 10, num_envs: 10, workers: 2, horizon: 500}
final_eval: {episodes: 50, num_envs: 5, workers: 2, horizon: 500, video: 2}   # ~0.4 GB per rendering env: 25 per worker OOM-killed one
