algo:
  horizon: 10             # T: window length, goal s_{t+T}, goal held for T steps when acting
  actor:                  # goal-conditioned low level
    lstm_hidden: 400
    lstm_layers: 2
    lr: 1.0e-4
  goal:                   # goal cVAE E(s_g, s_t), D(z, s_t)
    latent_dim: 16
    hidden: [1024, 1024]
    beta: 1.0             # beta_g
    lr: 1.0e-4
    num_samples: 100      # M goals proposed per re-plan
    residual: false       # true: goals relative to s_t, scaled by the T-step displacement spread (iris.py)
  action_vae:             # p(a | s) for the value target and V(s)
    latent_dim: null      # null = 2 x action dim
    hidden: [1024, 1024]
    beta: 0.5
    lr: 1.0e-3
  critic:
    hidden: [1024, 1024]
    num: 2
    ensemble_lambda: 0.75
    gamma: 0.99
    tau: 0.005
    n_step: 1             # 1 = Algorithm 1's (s_{t+T-1}, a_{t+T-1}, r, s_{t+T}) transition
    target_action_samples: 10
    value_action_samples: 100  # actions sampled for V(s_g) when choosing a goal
    lr: 1.0e-3
