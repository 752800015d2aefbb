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
from iris_vision.demos.scripted import CLOSE, OPEN, ScriptedDemonstrator, wrap_angle
from iris_vision.envs import robosuite_tasks
from iris_vision.envs.robosuite_env import RobosuiteEnv


class LiftDemonstrator(ScriptedDemonstrator):
    def __init__(self, env: RobosuiteEnv, rng: np.random.Generator, max_steps: int = 2000):
        super().__init__(env, rng, max_steps)
        self.side = rng.choice(["left", "right"])
        self.yaw_offset = float(rng.choice([0.0, np.pi / 2]))

    @property
    def strategy(self) -> str:
        return f"{self.side}/yaw{int(round(np.degrees(self.yaw_offset)))}"

    def script(self, obs: dict[str, np.ndarray]) -> None:
        cube = obs["cube_pos"].copy()
        # Cube faces repeat every 90 deg and the gripper every 180: align to a face, then offset.
        grasp_yaw = wrap_angle(wrap_angle(float(robosuite_tasks.yaw(obs["cube_quat"])), np.pi / 2) + self.yaw_offset, np.pi)
        side = 0.15 if self.side == "left" else -0.15
        above = cube + np.array([0, 0, 0.08])
        self.move_to(cube + np.array([-0.05, side, 0.15]), OPEN, tol=0.03)  # approach from one side
        self.detours(cube, OPEN)
        if self.rng.random() < 0.5:
            self.move_to(above, OPEN, tol=0.02, drift=0.04, max_steps=int(self.rng.integers(20, 80)))
        self.move_to(above, OPEN, yaw=grasp_yaw)
        self.maybe_pause(OPEN)
        self.grasp(cube + np.array([0, 0, -0.005]), above, grasp_yaw)
        self.maybe_pause(CLOSE, p=0.2)
        self.move_to(cube + np.array([0, 0, 0.25]), CLOSE, tol=0.01)
        self.hold(50, CLOSE)


def lift_demo(env: RobosuiteEnv, seed: int) -> Demo | None:
    """One scripted Lift demonstration from seed `seed`, or None if the demonstrator failed."""
    return LiftDemonstrator(env, np.random.default_rng(seed)).run(seed)
