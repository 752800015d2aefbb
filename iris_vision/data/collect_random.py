"""Demonstrations from a random, temporally smoothed policy: real robosuite trajectories with
states, actions, low-dim observations and the model XML, for tests and a quick pipeline check.
(Goal-reaching scripted demonstrators are separate; these do not solve the task.)"""

from __future__ import annotations

import numpy as np

from iris_vision.data.robomimic_hdf5 import Demo
from iris_vision.envs.robosuite_env import RobosuiteEnv


def low_dim_obs(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: np.asarray(v) for k, v in obs.items() if not k.endswith("_image")}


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
        obs={k: np.stack([o[k] for o in observations]) for k in observations[0]},
        model_file=xml,
        attrs={"policy": "random", "seed": seed},
    )
