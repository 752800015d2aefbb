# IRIS with a deterministic goal regressor s_t -> s_{t+T} instead of the cVAE (no value).
algo:
  horizon: 10
  actor:
    lstm_hidden: 400
    lstm_layers: 2
    mlp: [1024, 1024]     # the same low level as iris.yaml (robomimic's RNN actor)
    lr: 1.0e-4
  goal:
    hidden: [300, 400]    # as iris.yaml (robomimic's goal networks: vae layer dims / ae.planner_layer_dims)
    residual: false
    lr: 1.0e-4
