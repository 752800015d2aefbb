# Lift from images, small: IRIS and BC-RNN on landmarks, 1 seed, the dataset-size study, on this 2-core CPU.
# Needs frames (scripts/render_images.py) and a landmark encoder (scripts/pretrain_landmarks.py).
#   python scripts/run_experiment.py --config configs/experiments/lift_small.yaml
name: lift_small
dataset: data/lift_images.hdf5
obs: image
landmark_ckpt: runs/landmarks/lift/landmarks.ckpt
algos: [iris, bc_rnn]
seeds: [0]
subsets: [train, best_50, best_10]
train_config: []
train_overrides: [train.max_steps=6000, train.ckpt_every=2000]
eval_every: 2000
train_eval: {episodes: 10, num_envs: 10, workers: 1, horizon: 500}
final_eval: {episodes: 50, num_envs: 10, workers: 2, horizon: 500, video: 2}
