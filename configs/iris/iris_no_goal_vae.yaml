# IRIS with a deterministic goal regressor s_t -> s_{t+T} instead of the cVAE, and no value. Everything
# else is IRIS's (iris.yaml): the regressor reads goal.hidden, goal.lr and goal.residual; the cVAE's and
# the value's settings (goal.latent_dim, beta, num_samples; action_vae, critic) are there and unused.
derive: iris
