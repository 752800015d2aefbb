# Table I's Can row from landmarks alone (`image`, the paper's Can-Image setting; docs/results.md,
# Table I: Can): IRIS, IRIS-no-Q and BC-RNN on the 225-demo file and 108,000 steps of
# can225_proprio.yaml, 3 seeds, final checkpoint, IRIS proposing 10 goals per re-plan (M, chosen on
# the selection seeds for image_proprio). Training a seed on the 2-core Zen 5 CPU (bf16): IRIS 42-53
# min, IRIS-no-Q about 21, BC-RNN 15-16; test 9-12 min. The data files are can225_proprio.yaml's (its
# header has the three commands).
#   python scripts/run_experiment.py --config configs/experiments/can225_image.yaml
name: can225_image
dataset: data/can225_framed_landmarks.hdf5
obs: image
landmark_ckpt: results/landmarks/can.ckpt
algos: [iris, iris_no_q, bc_rnn]
seeds: [0, 1, 2]
subsets: [train]
train_config: [configs/experiments/lift_small_train.yaml]
train_overrides: [train.max_steps=108000, train.ckpt_every=3000]
eval_every: 0
select: final                         # the protocol's one rule for every row
final_eval: {episodes: 50, num_envs: 5, workers: 2, horizon: 700}   # seeds 1000-1049; ~0.4 GB per rendering env
algo_eval: {iris: {goal_samples: 10}} # IRIS's M when acting, in selection and test alike; the others have none
