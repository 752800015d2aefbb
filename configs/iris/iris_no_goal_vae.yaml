# IRIS with a deterministic goal regressor s_t -> s_{t+T} instead of the cVAE (no value).
algo:
  horizon: 10
  actor:
    lstm_hidden: 400
    lstm_layers: 2
    lr: 1.0e-4
  goal:
    hidden: [1024, 1024]
    residual: false
    lr: 1.0e-4
