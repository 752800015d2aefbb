# Training settings for configs/experiments/lift_small.yaml: networks small enough for this 2-core
# CPU (training minutes, not hours, and IRIS re-planning ~10x cheaper at rollout than the defaults).
train:
  max_steps: 3000
  ckpt_every: 1000
  batch_size: 100
algos:
  iris:
    actor: {lstm_hidden: 128, lstm_layers: 2, mlp: [], lr: 1.0e-3}  # mlp []: the linear head after the LSTM, as before
    goal: {latent_dim: 8, hidden: [256, 256], lr: 1.0e-3, num_samples: 50, residual: true}
    action_vae: {hidden: [256, 256]}
    # 10-step backups and a faster target: with 1-step ones (tau 0.005) V(s) after 3000 steps was noise
    # beyond ~50 steps before success, and picking the best of 50 goals by it chose wanderers (0 % on Lift)
    critic: {hidden: [256, 256], value_action_samples: 20, n_step: 10, tau: 0.05}
  bc_rnn:
    actor: {lstm_hidden: 128, lstm_layers: 2, lr: 1.0e-3}
  iris_no_q:              # IRIS's goal cVAE and actor, without the value
    actor: {lstm_hidden: 128, lstm_layers: 2, mlp: [], lr: 1.0e-3}
    goal: {latent_dim: 8, hidden: [256, 256], lr: 1.0e-3, residual: true}
  bcq:                    # IRIS's critic settings, so the state rows compare the algorithms, not the backups
    actor: {hidden: [256, 256]}
    action_vae: {hidden: [256, 256]}
    critic: {hidden: [256, 256], n_step: 10, tau: 0.05}
