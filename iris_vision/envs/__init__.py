"""The environments: built in one place, make_env, from robomimic-style `env_args`, and the keys each observes.

As robomimic's env_utils does, `env_args["type"]` picks the environment: robomimic's robosuite
type, or this project's Graph Reach. Each environment's module owns its observation keys:
LOW_DIM_KEYS (a low-dim policy's default inputs) and TRACE_KEY (the position kept per step for path
plots); object_key names a robosuite task's object position (kept per step beside it); the robot's
proprioception beside the landmarks (--obs image_proprio) is robosuite_tasks' PROPRIO_KEYS.
Importing this package loads neither robosuite nor mujoco.
"""

from __future__ import annotations

from collections.abc import Collection
from types import ModuleType
from typing import TYPE_CHECKING

from iris_vision.envs import graph_reach, robosuite_tasks

if TYPE_CHECKING:
    from iris_vision.render.renderer import RenderSpec


def task_module(env_args: dict) -> ModuleType:
    """The module that describes the environment `env_args` name (its keys, its env_args maker)."""
    return graph_reach if is_graph_reach(env_args) else robosuite_tasks


def is_graph_reach(env_args: dict) -> bool:
    return env_args.get("type") == graph_reach.ENV_TYPE


def low_dim_keys(env_args: dict) -> list[str]:
    return list(task_module(env_args).LOW_DIM_KEYS)


def trace_key(env_args: dict) -> str:
    return task_module(env_args).TRACE_KEY


def object_key(env_args: dict) -> str | None:
    """The observation that holds the task's object's position (None: no object, as in Graph Reach)."""
    return None if is_graph_reach(env_args) else robosuite_tasks.OBJECT_POS_KEYS.get(env_args.get("env_name"))


def make_env(env_args: dict, render: RenderSpec | None = None, keys: Collection[str] | None = None):
    """The environment `env_args` describe; `render` sets how its frames are drawn (None: it never
    renders); `keys`, the observations the caller reads (None: all), lets a robosuite task compute
    only those (Graph Reach's observation is its position alone)."""
    if is_graph_reach(env_args):
        size = {"image_size": render.size} if render is not None else {}
        return graph_reach.GraphReachEnv(**env_args.get("env_kwargs", {}), **size)
    # Imported here: robosuite and mujoco load only when a robosuite task is built (and robosuite_env
    # picks the GL backend first, which must happen before mujoco loads).
    from iris_vision.envs.robosuite_env import RobosuiteEnv

    return RobosuiteEnv(env_args, render=render, keys=keys)
