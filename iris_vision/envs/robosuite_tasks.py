"""robosuite tasks by name, the robomimic `env_args` that describe them, and the heading of robosuite's
quaternions (without importing robosuite or mujoco)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

TASKS = {"lift": "Lift", "can": "PickPlaceCan"}
ROBOSUITE_ENV_TYPE = 1  # robomimic's EnvType.ROBOSUITE_TYPE
CONTROL_FREQ = 20
LOW_DIM_KEYS = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object-state")
# The robot's own state beside the landmarks, as robomimic's image policies observe it (no object
# state: where the object is must still come from the pixels).
PROPRIO_KEYS = ("robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")
TRACE_KEY = "robot0_eef_pos"  # the end effector
OBJECT_POS_KEYS = {"Lift": "cube_pos", "PickPlaceCan": "Can_pos"}  # each task's object: its centre, m


def yaw(quat_xyzw) -> np.ndarray:
    """Heading about world z (the angle of the body's x axis) of robosuite quaternions (x, y, z, w):
    (4,) -> (), (N, 4) -> (N,)."""
    x, y, z, w = np.asarray(quat_xyzw, np.float64).T
    return np.arctan2(2 * (x * y + z * w), 1 - 2 * (y * y + z * z))


def make_env_args(
    task: str = "lift",
    robot: str = "Panda",
    camera: str = "frontview",
    size: int = 128,
    control_freq: int = CONTROL_FREQ,
) -> dict[str, Any]:
    """robomimic-style env_args for a task: enough to rebuild the environment from a dataset alone."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; choose one of {sorted(TASKS)}")
    from iris_vision.gl_backend import ensure_backend

    ensure_backend()  # robosuite imports mujoco, which reads the GL backend once, at import
    from robosuite.controllers import load_composite_controller_config

    return {
        "env_name": TASKS[task],
        "type": ROBOSUITE_ENV_TYPE,
        "env_kwargs": {
            "robots": [robot],
            "controller_configs": load_composite_controller_config(controller="BASIC", robot=robot),
            "control_freq": control_freq,
            "reward_shaping": False,
            "ignore_done": True,
            "hard_reset": False,
            "has_renderer": False,
            "has_offscreen_renderer": False,
            "use_object_obs": True,
            "use_camera_obs": False,
            "camera_names": [camera],
            "camera_heights": size,
            "camera_widths": size,
        },
    }


def env_args_to_json(env_args: dict) -> str:
    return json.dumps(env_args, sort_keys=True)


def env_args_from_json(text: str) -> dict:
    env_args = json.loads(text)
    if not isinstance(env_args, dict) or "env_name" not in env_args:
        raise ValueError("env_args must be a JSON object with at least 'env_name'")
    env_args.setdefault("type", ROBOSUITE_ENV_TYPE)
    env_args.setdefault("env_kwargs", {})
    return env_args
