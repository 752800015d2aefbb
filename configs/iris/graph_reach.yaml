# Graph Reach (2-D state, demos ~4200 steps): small networks, and a value that can cross a demo.
#   python scripts/train_iris.py --dataset data/graph_reach.hdf5 --algo iris --config configs/iris/graph_reach.yaml --out runs/gr/iris
train:
  max_steps: 12000
  ckpt_every: 2000
data:
  pad_end: false          # as the reported Graph Reach runs were trained (windows start at 0..N-T only)
rollout:                  # over base.yaml's
  horizon: 10000          # the slowest demo takes ~9100 steps
  num_envs: 20
algos:
  bc:
    actor: {hidden: [256, 256], lr: 1.0e-3}
  bc_rnn:
    actor: {lstm_hidden: 128, lstm_layers: 2, lr: 1.0e-3}
  bcq:
    actor: {hidden: [256, 256]}
    action_vae: {hidden: [256, 256]}
    critic: &critic
      hidden: [256, 256]
      gamma: 0.999        # 0.99^1400 ~ 1e-6: at 0.99 no value survives the >= 1400 steps to the goal
      tau: 0.05
      n_step: 50          # 50-step backups: ~30 of them cross the fastest route (1-step ones did not converge in 8k steps)
  iris:
    actor: &small_actor {lstm_hidden: 128, lstm_layers: 2, mlp: [], lr: 1.0e-3}  # mlp []: the linear head, as trained
    # beta 0.05: at beta 1 the cVAE's goals collapsed to the mean speed (spread +-0.05 of full speed),
    # leaving the value nothing faster to choose
    goal:
      <<: &goal {latent_dim: 4, hidden: [256, 256], beta: 0.05, lr: 1.0e-3, residual: true}
      num_samples: 100
    action_vae: {hidden: [256, 256]}
    critic:
      <<: *critic
      value_action_samples: 20
  iris_no_q:
    actor: *small_actor
    goal: *goal           # the same cVAE as IRIS; only the value selection is gone
  iris_no_goal_vae:
    actor: *small_actor
    goal: {hidden: [256, 256], lr: 1.0e-3, residual: true}
