# Can (PickPlaceCan) from images, small enough for this 2-core CPU: IRIS on 16 landmarks of live-rendered
# 128x128 frames, 1 seed, lift_small's networks. Needs the frames and a landmark encoder:
#   python scripts/collect_demos.py --task can --num-demos 60 --out data/can.hdf5
#   python scripts/render_images.py --dataset data/can.hdf5 --out data/can_images.hdf5
#   python scripts/pretrain_landmarks.py --dataset data/can_images.hdf5 --config configs/landmark/can.yaml --out runs/landmarks/can
#   python scripts/run_experiment.py --config configs/experiments/can_small.yaml
name: can_small
dataset: data/can_images.hdf5
obs: image
landmark_ckpt: runs/landmarks/can/landmarks.ckpt
algos: [iris]
seeds: [0]
subsets: [train]
train_config: [configs/experiments/lift_small_train.yaml]
train_overrides: [train.max_steps=12000, train.ckpt_every=3000]
eval_every: 0
select: final                         # the last checkpoint is tested (best needs eval_every > 0)
train_eval: {}
final_eval: {episodes: 20, num_envs: 5, workers: 2, horizon: 700, video: 2}    # ~0.4 GB per rendering env; 20: CPU time
