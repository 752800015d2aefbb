# robomimic 0.3.0's IRIS defaults (robomimic/config/{iris,hbc,gl,bcq,bc}_config.py, read from the
# installed 0.3.0 source), with the deliberate differences marked "robomimic:" beside them. Batch 100
# is in base.yaml (robomimic's train.batch_size); T = 10 is its seq_length and subgoal_horizon.
algo:
  horizon: 10             # T: window length, goal s_{t+T}, goal held for T steps when acting (robomimic: 10)
  actor:                  # goal-conditioned low level: LSTM, then an MLP, then a linear output (robomimic's RNN actor)
    lstm_hidden: 400      # robomimic: rnn.hidden_dim 400
    lstm_layers: 2        # robomimic: rnn.num_layers 2
    mlp: [1024, 1024]     # robomimic: actor_layer_dims (1024, 1024); [] = the linear head alone
    lr: 1.0e-4            # robomimic: 1e-4
    # robomimic: tanh on the output; here unsquashed, clamped to [-1, 1] when acting
  goal:                   # goal cVAE E(s_g, s_t), D(z, s_t), prior N(0, I)
    latent_dim: 16        # robomimic: 16
    hidden: [300, 400]    # robomimic: vae.encoder_layer_dims, decoder_layer_dims (300, 400)
    beta: 1.0             # beta_g (robomimic: kl_weight 1)
    lr: 1.0e-4            # robomimic: 1e-4
    num_samples: 100      # M goals proposed per re-plan (robomimic: 100)
    residual: false       # true: goals relative to s_t, scaled by the T-step displacement spread (iris.py); robomimic: absolute
  action_vae:             # p(a | s) for the value target and V(s)
    latent_dim: null      # null = 2 x action dim (robomimic: 14 for its 7-D actions)
    hidden: [300, 400]    # robomimic: action_sampler.vae.encoder_layer_dims, decoder_layer_dims (300, 400)
    beta: 0.5             # robomimic: kl_weight 1.0; 0.5 is what this project's task configs were tuned with
    lr: 1.0e-3            # robomimic: 1e-3
  critic:
    hidden: [300, 400]    # robomimic: critic.layer_dims (300, 400)
    num: 2                # robomimic: ensemble.n 2
    ensemble_lambda: 0.75 # robomimic: ensemble.weight 0.75
    gamma: 0.99           # robomimic: discount 0.99
    tau: 0.005            # robomimic: target_tau 0.005
    n_step: 1             # 1 = Algorithm 1's (s_{t+T-1}, a_{t+T-1}, r, s_{t+T}) transition (robomimic: 1)
    target_action_samples: 10  # robomimic: num_action_samples 10
    value_action_samples: 100  # actions sampled for V(s_g) when choosing a goal (robomimic: num_action_samples_rollout 100)
    lr: 1.0e-3            # robomimic: 1e-3
# Both cVAEs sum the squared reconstruction error over dimensions; robomimic averages it
# (reconstruction_sum_across_elements: false), which weighs the KL term D times more. Kept: the
# task configs (configs/experiments/, graph_reach.yaml) were tuned with the sum.
