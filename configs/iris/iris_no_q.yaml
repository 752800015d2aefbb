# IRIS without the value: one goal sampled from the cVAE per re-plan. Everything else is IRIS's
# (iris.yaml); the value's sections (action_vae, critic, goal.num_samples) are there and unused.
derive: iris
