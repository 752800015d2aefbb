# IRIS without the value: one goal sampled from the cVAE per re-plan.
algo:
  horizon: 10
  actor:
    lstm_hidden: 400
    lstm_layers: 2
    lr: 1.0e-4
  goal:
    latent_dim: 16
    hidden: [1024, 1024]
    beta: 1.0
    residual: false
    lr: 1.0e-4
