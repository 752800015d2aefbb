"""Records a scripted demonstrator's steps in robomimic's layout and stops it at the first success."""

from __future__ import annotations

import numpy as np

from iris_vision.data.robomimic_hdf5 import Demo
from iris_vision.demos.random_policy import low_dim_obs, stack_obs


class Succeeded(Exception):
    """Raised by `Recorder.step` on the step the task is solved: demos end at first success."""


class TimedOut(Exception):
    pass


class Recorder:
    def __init__(self, env, max_steps: int):
        self.env = env
        self.max_steps = max_steps
        self.states, self.actions, self.obs = [], [], []
        self.last_obs = None

    def start(self, obs: dict[str, np.ndarray]) -> None:
        self.last_obs = low_dim_obs(obs)

    def step(self, action: np.ndarray) -> dict[str, np.ndarray]:
        if len(self.actions) >= self.max_steps:
            raise TimedOut
        action = np.clip(np.asarray(action, np.float64), -1, 1)
        self.states.append(self.env.get_state())
        self.obs.append(self.last_obs)
        obs, _, success, _ = self.env.step(action)
        self.actions.append(action)
        self.start(obs)
        if success:
            raise Succeeded
        return self.last_obs

    def demo(self, model_file: str | None, attrs: dict) -> Demo:
        """The recorded demo. Call right after `Succeeded`: robomimic's `states` are the states
        *before* each action, so the successful state itself is kept in attrs['final_state'].
        next_obs[t] is obs[t+1], and the last one is the observation of that final state, as
        robomimic's readers expect (SequenceDataset's load_next_obs=True)."""
        n = len(self.actions)
        rewards = np.zeros(n)
        rewards[-1] = 1.0  # sparse: 1 on the success step, which is the last
        return Demo(
            actions=np.asarray(self.actions), rewards=rewards, dones=rewards.astype(np.int64),
            states=np.asarray(self.states), obs=stack_obs(self.obs), next_obs=stack_obs(self.obs[1:] + [self.last_obs]),
            model_file=model_file, attrs={**attrs, "final_state": self.env.get_state()},
        )
