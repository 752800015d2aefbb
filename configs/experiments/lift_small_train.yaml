# Training settings for configs/experiments/lift_small.yaml: networks small enough for this 2-core
# CPU (training minutes, not hours, and IRIS re-planning ~10x cheaper at rollout than the defaults).
train:
  max_steps: 3000
  ckpt_every: 1000
  batch_size: 100
algos:
  iris:
    actor: {lstm_hidden: 128, lstm_layers: 2, lr: 1.0e-3}
    goal: {latent_dim: 8, hidden: [256, 256], lr: 1.0e-3, num_samples: 50, residual: true}
    action_vae: {hidden: [256, 256]}
    critic: {hidden: [256, 256], value_action_samples: 20}
  bc_rnn:
    actor: {lstm_hidden: 128, lstm_layers: 2, lr: 1.0e-3}
