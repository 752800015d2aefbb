# Graph Reach (2-D state, demos ~4200 steps): small networks, a long horizon for the value.
#   python scripts/train_iris.py --dataset data/graph_reach.hdf5 --algo iris --config configs/iris/graph_reach.yaml --out runs/gr_iris
train:
  max_steps: 8000
  ckpt_every: 2000
rollout:
  episodes: 20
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
    critic:
      hidden: [256, 256]
      gamma: 0.999        # 0.99^1400 ~ 1e-6: at 0.99 no value survives the ~1400+ steps to the goal
      tau: 0.02
      n_step: 10          # as IRIS below
  iris:
    actor: {lstm_hidden: 128, lstm_layers: 2, lr: 1.0e-3}
    goal: {latent_dim: 4, hidden: [256, 256], lr: 1.0e-3, num_samples: 50, residual: true}
    action_vae: {hidden: [256, 256]}
    critic:
      hidden: [256, 256]
      gamma: 0.999
      tau: 0.02
      n_step: 10          # back the value up over the whole window: ~10x fewer backups to cross a demo
      value_action_samples: 20
  iris_no_q:
    actor: {lstm_hidden: 128, lstm_layers: 2, lr: 1.0e-3}
    goal: {latent_dim: 4, hidden: [256, 256], lr: 1.0e-3, residual: true}
  iris_no_goal_vae:
    actor: {lstm_hidden: 128, lstm_layers: 2, lr: 1.0e-3}
    goal: {hidden: [256, 256], lr: 1.0e-3, residual: true}
