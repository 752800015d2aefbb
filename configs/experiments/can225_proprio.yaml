# Table I's Can row from landmarks + proprioception (docs/results.md, Table I: Can): IRIS and BC-RNN on
# 225 scripted demos (the paper's Can size), 108,000 steps, 3 seeds, final checkpoint, IRIS proposing
# 10 goals per re-plan (M, chosen on the selection seeds). The same settings as the row's seeds, which
# ran one command each; about 95 min per IRIS seed and 60 per BC-RNN seed on the 2-core CPU.
#   python scripts/collect_demos.py --task can --num-demos 225 --workers 2 --out data/can225.hdf5                  # 8-15 min
#   python scripts/render_images.py --dataset data/can225.hdf5 --out data/can225_framed.hdf5 --landmark-ckpt results/landmarks/can.ckpt --workers 2   # 28-44 min
#   python scripts/encode_landmarks.py --ckpt results/landmarks/can.ckpt --dataset data/can225_framed.hdf5 --out data/can225_framed_landmarks.hdf5   # 7-12 min
#   python scripts/run_experiment.py --config configs/experiments/can225_proprio.yaml
name: can225_proprio
dataset: data/can225_framed_landmarks.hdf5
obs: image_proprio
landmark_ckpt: results/landmarks/can.ckpt
algos: [iris, bc_rnn]
seeds: [0, 1, 2]
subsets: [train]
train_config: [configs/experiments/lift_small_train.yaml]
train_overrides: [train.max_steps=108000, train.ckpt_every=3000]
eval_every: 0
select: final                         # the protocol's one rule for every row
final_eval: {episodes: 50, num_envs: 5, workers: 2, horizon: 700}   # seeds 1000-1049; ~0.4 GB per rendering env
algo_eval: {iris: {goal_samples: 10}} # IRIS's M when acting, in selection and test alike; BC-RNN has none
