"""Shared machinery of the scripted robosuite demonstrators: a P-controller on the end-effector
in OSC_POSE delta actions, with the suboptimality every demonstrator injects (speed factor,
action noise, pauses, side-to-side drift), counted for the demo's attrs."""

from __future__ import annotations

import numpy as np

from iris_vision.data.robomimic_hdf5 import Demo
from iris_vision.demos.recorder import Recorder, Succeeded, TimedOut
from iris_vision.envs import robosuite_tasks
from iris_vision.envs.robosuite_env import RobosuiteEnv

OPEN, CLOSE = -1.0, 1.0
POS_GAIN = 10.0  # action per metre of position error (full speed beyond 10 cm)
YAW_GAIN = 2.0


def wrap_angle(angle: float, period: float = 2 * np.pi) -> float:
    """`angle` wrapped into [-period/2, period/2)."""
    return (angle + period / 2) % period - period / 2


class ScriptedDemonstrator:
    """Subclasses implement `script(obs)`, the task as a sequence of primitives, and `strategy`."""

    def __init__(self, env: RobosuiteEnv, rng: np.random.Generator, max_steps: int = 2000):
        self.env, self.rng = env, rng
        self.rec = Recorder(env, max_steps)
        self.speed = rng.uniform(0.4, 1.0)
        self.noise = rng.uniform(0.0, 0.3)
        self.counts = {"detours": 0, "pause_steps": 0, "regrasps": 0, "drift_steps": 0}

    # --- primitives ----------------------------------------------------------------------------
    def _act(self, pos_err: np.ndarray, yaw_err: float, gripper: float) -> dict:
        action = np.zeros(7)
        action[:3] = np.clip(POS_GAIN * pos_err, -1, 1) * self.speed
        action[5] = np.clip(YAW_GAIN * yaw_err, -1, 1)
        action[:3] += self.rng.normal(0, self.noise, 3)
        action[6] = gripper
        return self.rec.step(action)

    def move_to(self, target: np.ndarray, gripper: float, tol: float = 0.01, yaw: float | None = None,
                drift: float = 0.0, max_steps: int = 300) -> None:
        for t in range(max_steps):
            obs = self.rec.last_obs
            offset = np.zeros(3)
            if drift:  # side-to-side sway across the approach direction
                offset[1] = drift * np.sin(t / 6.0)
                self.counts["drift_steps"] += 1
            err = target + offset - obs["robot0_eef_pos"]
            yaw_err = 0.0 if yaw is None else wrap_angle(yaw - float(robosuite_tasks.yaw(obs["robot0_eef_quat"])), np.pi)
            if np.linalg.norm(err) < tol and abs(yaw_err) < 0.05 and not drift:
                return
            self._act(err, yaw_err, gripper)

    def hold(self, steps: int, gripper: float) -> None:
        for _ in range(steps):
            self._act(np.zeros(3), 0.0, gripper)

    def maybe_pause(self, gripper: float, p: float = 0.4) -> None:
        if self.rng.random() < p:
            steps = int(self.rng.integers(5, 60))
            self.counts["pause_steps"] += steps
            self.hold(steps, gripper)

    def grasp(self, at: np.ndarray, retreat: np.ndarray, yaw: float, tries: int = 4) -> None:
        """Descend to `at` and close; sometimes fumble: open, back off to `retreat`, retry."""
        for attempt in range(tries):
            self.move_to(at, OPEN, tol=0.008, yaw=yaw)
            self.hold(12, CLOSE)
            if attempt < tries - 1 and self.rng.random() < 0.3:
                self.counts["regrasps"] += 1
                self.hold(8, OPEN)
                self.move_to(retreat, OPEN, tol=0.02)
                continue
            return

    def detours(self, around: np.ndarray, gripper: float, rate: float = 1.5) -> None:
        """Poisson(rate) excursions away from `around` and back, each maybe followed by a pause."""
        for _ in range(int(self.rng.poisson(rate))):
            self.counts["detours"] += 1
            away = around + np.array([*self.rng.uniform(-0.2, 0.2, 2), self.rng.uniform(0.1, 0.25)])
            self.move_to(away, gripper, tol=0.03)
            self.maybe_pause(gripper)

    def script(self, obs: dict[str, np.ndarray]) -> None:
        raise NotImplementedError

    @property
    def strategy(self) -> str:
        raise NotImplementedError

    def run(self, seed: int) -> Demo | None:
        """One attempt: the demo if the task was solved (ending at the first success), else None."""
        self.rec.start(self.env.reset(seed=seed))
        try:
            self.script(self.rec.last_obs)
        except Succeeded:
            attrs = {"strategy": self.strategy, "seed": seed, "speed": self.speed, "noise_scale": self.noise, **self.counts}
            return self.rec.demo(self.env.model_xml(), attrs)
        except TimedOut:
            pass
        return None
