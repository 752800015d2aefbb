"""A scripted, deliberately suboptimal and multimodal demonstrator for robosuite PickPlaceCan.

The optimal core: reach above the can in its bin, descend, grasp, lift clear of the bin walls,
carry to the target bin, lower, release, and move the gripper away (robosuite counts the can as
placed only once the gripper is more than ~4 cm from it). Strategies drawn per demo: the carrying
arc (high or low) and the grasp yaw (0 or 90 degrees). Suboptimality as for Lift: detours,
pauses, drift above the can, fumbled grasps, speed factor, action noise.
"""

from __future__ import annotations

import numpy as np

from iris_vision.data.robomimic_hdf5 import Demo
from iris_vision.demos.scripted import CLOSE, OPEN, ScriptedDemonstrator
from iris_vision.envs.robosuite_env import RobosuiteEnv

ARCS = {"low": 0.12, "high": 0.25}  # carrying height above the can's resting height


class CanDemonstrator(ScriptedDemonstrator):
    def __init__(self, env: RobosuiteEnv, rng: np.random.Generator, max_steps: int = 2500):
        super().__init__(env, rng, max_steps)
        self.arc = str(rng.choice(list(ARCS)))
        self.yaw = float(rng.choice([0.0, np.pi / 2]))

    @property
    def strategy(self) -> str:
        return f"{self.arc}/yaw{int(round(np.degrees(self.yaw)))}"

    def script(self, obs: dict[str, np.ndarray]) -> None:
        env = self.env.env
        can = obs["Can_pos"].copy()
        target = np.array(env.target_bin_placements[env.object_to_id["can"]], dtype=np.float64)
        above = can + np.array([0, 0, 0.10])
        carry_z = can[2] + ARCS[self.arc]
        self.move_to(above + np.array([0, 0, 0.05]), OPEN, tol=0.03)
        self.detours(can, OPEN, rate=1.0)
        if self.rng.random() < 0.5:
            self.move_to(above, OPEN, tol=0.02, drift=0.03, max_steps=int(self.rng.integers(20, 60)))
        self.move_to(above, OPEN, yaw=self.yaw)
        self.maybe_pause(OPEN)
        self.grasp(can + np.array([0, 0, 0.0]), above, self.yaw)
        self.move_to(np.array([can[0], can[1], carry_z]), CLOSE, tol=0.02)  # straight up, clear of the walls
        self.maybe_pause(CLOSE, p=0.2)
        self.move_to(np.array([target[0], target[1], carry_z]), CLOSE, tol=0.02)
        self.move_to(np.array([target[0], target[1], can[2] + 0.04]), CLOSE, tol=0.015)
        self.hold(10, OPEN)
        self.move_to(np.array([target[0], target[1], carry_z]), OPEN, tol=0.01)
        self.hold(30, OPEN)


def can_demo(env: RobosuiteEnv, seed: int) -> Demo | None:
    """One scripted Can demonstration from seed `seed`, or None if the demonstrator failed."""
    return CanDemonstrator(env, np.random.default_rng(seed)).run(seed)
