# Can (PickPlaceCan) from images (Table I, docs/results.md), small enough for this 2-core CPU: IRIS,
# BC-RNN and IRIS-no-Q on 16 landmarks (32-D) of live-rendered 128x128 frontview_framed frames, 3 seeds,
# lift_small's networks and steps. Needs the landmarks stored in the data (the shipped encoder
# results/landmarks/can.ckpt):
#   python scripts/collect_demos.py --task can --num-demos 100 --out data/can.hdf5
#   python scripts/render_images.py --dataset data/can.hdf5 --out data/can_framed.hdf5 --landmark-ckpt results/landmarks/can.ckpt
#   python scripts/encode_landmarks.py --ckpt results/landmarks/can.ckpt --dataset data/can_framed.hdf5 --out data/can_framed_landmarks.hdf5
#   python scripts/run_experiment.py --config configs/experiments/can_small.yaml
# With proprioception: --set obs=image_proprio --set "algos=[iris,bc_rnn]" --out runs/experiments/can_small_proprio
name: can_small
dataset: data/can_framed_landmarks.hdf5
obs: image                            # landmarks only; image_proprio adds eef pose and gripper (41-D); image_relative the offsets (73-D)
landmark_ckpt: results/landmarks/can.ckpt
algos: [iris, bc_rnn, iris_no_q]
seeds: [0, 1, 2]
subsets: [train]
train_config: [configs/experiments/lift_small_train.yaml]
train_overrides: [train.max_steps=12000, train.ckpt_every=3000]
eval_every: 0
select: final                         # the protocol's one rule for every row
train_eval: {episodes: 10, num_envs: 10, workers: 2, horizon: 700}   # seeds 5000-5009 (the default), not the test's
final_eval: {episodes: 50, num_envs: 5, workers: 2, horizon: 700, video: 2}   # seeds 1000-1049; ~0.4 GB per rendering env
