"""Demonstrations from a random, temporally smoothed policy: real robosuite trajectories with
states, actions, low-dim observations and the model XML, for tests and a quick pipeline check.
(Goal-reaching scripted demonstrators are separate; these do not solve the task.)"""

from __future__ import annotations

import numpy as np

from iris_vision.data.robomimic_hdf5 import Demo
from iris_vision.envs.robosuite_env import RobosuiteEnv


def low_dim_obs(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The observations a demo stores: robosuite's low-dim keys, plus "object-state" again under
    robomimic's name for it, "object", which robomimic's default observation keys ask for."""
    out = {k: np.asarray(v) for k, v in obs.items() if not k.endswith("_image")}
    if "object-state" in out:
        out["object"] = out["object-state"].copy()
    return out


def stack_obs(steps: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Per-step observation dicts -> one (N, ...) array per key."""
    return {k: np.stack([o[k] for o in steps]) for k in steps[0]}


def random_demo(env: RobosuiteEnv, steps: int, seed: int, smoothing: float = 0.8) -> Demo:
    rng = np.random.default_rng(seed)
    obs = low_dim_obs(env.reset(seed=seed))
    xml = env.model_xml()
    states, actions, rewards, dones, observations = [], [], [], [], []
    action = np.zeros(env.action_dim)
    for t in range(steps):
        # Smoothed noise moves the arm visibly instead of jittering in place.
        action = np.clip(smoothing * action + (1 - smoothing) * rng.uniform(-1, 1, env.action_dim) * 3, -1, 1)
        states.append(env.get_state())
        observations.append(obs)
        next_obs, reward, success, _ = env.step(action)
        actions.append(action.copy())
        rewards.append(reward)
        dones.append(int(success or t == steps - 1))
        obs = low_dim_obs(next_obs)
    return Demo(
        actions=np.asarray(actions, np.float64),
        rewards=np.asarray(rewards, np.float64),
        dones=np.asarray(dones, np.int64),
        states=np.asarray(states),
        obs=stack_obs(observations),
        # next_obs[t] = obs[t+1]; the last is the observation after the final action (robomimic's layout)
        next_obs=stack_obs(observations[1:] + [obs]),
        model_file=xml,
        attrs={"policy": "random", "seed": seed, "final_state": env.get_state()},  # as the scripted demos keep it
    )
