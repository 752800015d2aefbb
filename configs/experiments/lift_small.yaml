# Lift from images, small enough for this 2-core CPU: IRIS and BC-RNN on 16 landmarks (32-D) of
# live-rendered 128x128 frames, 1 seed. Needs the frames (scripts/render_images.py) and a landmark
# encoder (scripts/pretrain_landmarks.py). 12k steps (~10 min per algorithm on one thread), then 50
# rollouts rendered live.
#   python scripts/run_experiment.py --config configs/experiments/lift_small.yaml [--set seeds=[0,1,2]]
# Dataset-size study: --set "subsets=[train,best_50,best_10]".
name: lift_small
dataset: data/lift_images.hdf5
obs: image                            # landmarks only; image_proprio adds eef pose and gripper (41-D); low_dim
landmark_ckpt: runs/landmarks/lift/landmarks.ckpt
algos: [iris, bc_rnn]
seeds: [0]
subsets: [train]
train_config: [configs/experiments/lift_small_train.yaml]
train_overrides: [train.max_steps=12000, train.ckpt_every=3000]
eval_every: 0                         # > 0: training-time evaluations (train_eval, seeds 5000+i) every so many steps
select: final                         # the last checkpoint is tested; best (needs eval_every > 0): the best of those
train_eval: {episodes: 10, num_envs: 10, workers: 2, horizon: 500}
final_eval: {episodes: 50, num_envs: 5, workers: 2, horizon: 500, video: 2}   # ~0.4 GB per rendering env: 25 per worker OOM-killed one
