algo:
  horizon: 1
  actor:                  # the perturbation actor
    hidden: [1024, 1024]
    phi: 0.05             # largest perturbation of a decoded action
    lr: 1.0e-3
    action_samples: 100   # decoded actions compared by Q when acting
  action_vae:
    latent_dim: null      # null = 2 x action dim (Fujimoto's BCQ)
    hidden: [1024, 1024]
    beta: 0.5
    lr: 1.0e-3
  critic:
    hidden: [1024, 1024]
    num: 2
    ensemble_lambda: 0.75 # target mixes 0.75 min + 0.25 max over critics
    gamma: 0.99
    tau: 0.005
    n_step: 1             # transition length; 1 is the paper's update
    target_action_samples: 10
    lr: 1.0e-3
