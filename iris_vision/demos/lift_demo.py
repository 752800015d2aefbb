"""A scripted, deliberately suboptimal and multimodal demonstrator for robosuite Lift.

The optimal core: reach above the cube, descend, close, lift. Around it, per demo, drawn at
random: detours away from the cube and back, pauses, side-to-side drift near the cube, fumbled
grasps that open and retry, a speed factor and action noise. Two strategies are drawn per demo:
the approach side (left or right of the cube) and the grasp yaw (0 or 90 degrees to the cube's
faces). Everything injected is recorded in the demo's attrs.
"""

from __future__ import annotations

import numpy as np

from iris_vision.data.robomimic_hdf5 import Demo
from iris_vision.demos.recorder import Recorder, Succeeded, TimedOut
from iris_vision.envs.robosuite_env import RobosuiteEnv

OPEN, CLOSE = -1.0, 1.0
POS_GAIN = 10.0  # action per metre of position error (full speed beyond 10 cm)
YAW_GAIN = 2.0


def _quat_xyzw_to_mat(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _yaw(q: np.ndarray) -> float:
    m = _quat_xyzw_to_mat(q)
    return float(np.arctan2(m[1, 0], m[0, 0]))


def _wrap(angle: float, period: float = 2 * np.pi) -> float:
    return (angle + period / 2) % period - period / 2


class LiftDemonstrator:
    def __init__(self, env: RobosuiteEnv, rng: np.random.Generator, max_steps: int = 2000):
        self.env, self.rng = env, rng
        self.rec = Recorder(env, max_steps)
        self.speed = rng.uniform(0.4, 1.0)
        self.noise = rng.uniform(0.0, 0.3)
        self.side = rng.choice(["left", "right"])
        self.yaw_offset = float(rng.choice([0.0, np.pi / 2]))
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
            yaw_err = 0.0 if yaw is None else _wrap(yaw - _yaw(obs["robot0_eef_quat"]), np.pi)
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

    # --- the task --------------------------------------------------------------------------------
    def run(self, seed: int) -> Demo | None:
        obs = self.env.reset(seed=seed)
        self.rec.start(obs)
        cube = self.rec.last_obs["cube_pos"].copy()
        cube_yaw = _yaw(self.rec.last_obs["cube_quat"])
        # Cube faces repeat every 90 deg and the gripper every 180: align to a face, then offset.
        grasp_yaw = _wrap(_wrap(cube_yaw, np.pi / 2) + self.yaw_offset, np.pi)
        side = 0.15 if self.side == "left" else -0.15
        above = cube + np.array([0, 0, 0.08])
        try:
            self.move_to(cube + np.array([-0.05, side, 0.15]), OPEN, tol=0.03)  # approach from one side
            for _ in range(int(self.rng.poisson(1.5))):
                self.counts["detours"] += 1
                away = cube + np.array([*self.rng.uniform(-0.2, 0.2, 2), self.rng.uniform(0.1, 0.25)])
                self.move_to(away, OPEN, tol=0.03)
                self.maybe_pause(OPEN)
            if self.rng.random() < 0.5:
                self.move_to(above, OPEN, tol=0.02, drift=0.04, max_steps=int(self.rng.integers(20, 80)))
            self.move_to(above, OPEN, yaw=grasp_yaw)
            self.maybe_pause(OPEN)
            for attempt in range(4):
                self.move_to(cube + np.array([0, 0, -0.005]), OPEN, tol=0.008, yaw=grasp_yaw)
                self.hold(12, CLOSE)
                if attempt < 3 and self.rng.random() < 0.3:  # fumble: let go and try again
                    self.counts["regrasps"] += 1
                    self.hold(8, OPEN)
                    self.move_to(above, OPEN, tol=0.02)
                    continue
                break
            self.maybe_pause(CLOSE, p=0.2)
            self.move_to(cube + np.array([0, 0, 0.25]), CLOSE, tol=0.01)
            self.hold(50, CLOSE)
        except Succeeded:
            return self.rec.demo(self.env.model_xml(), self.attrs(seed))
        except TimedOut:
            return None
        return None

    def attrs(self, seed: int) -> dict:
        return {"strategy": f"{self.side}/yaw{int(round(np.degrees(self.yaw_offset)))}", "seed": seed,
                "speed": self.speed, "noise_scale": self.noise, **self.counts}


def lift_demo(env: RobosuiteEnv, seed: int) -> Demo | None:
    """One scripted Lift demonstration from seed `seed`, or None if the demonstrator failed."""
    return LiftDemonstrator(env, np.random.default_rng(seed)).run(seed)
