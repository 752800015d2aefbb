"""A dataset checked against the environment it names, before any work depends on the two agreeing.

robosuite and MuJoCo report a bad `env_args`, a model that does not compile or states of another
model as tracebacks from deep inside (KeyError 'Pandaa', "could not broadcast (13,) into (15,)");
these checks turn each into a DatasetError naming the file, the demo, the key and the fix. The
frame check compares stored frames with a render of their own first state, which is the only way
to tell frames stored upside down from upright ones.
"""

from __future__ import annotations

import concurrent.futures
import json
import multiprocessing
import os
from pathlib import Path

import h5py
import numpy as np

from iris_vision import envs
from iris_vision.data.robomimic_hdf5 import DatasetError, demo_names, read
from iris_vision.envs.robosuite_tasks import ROBOSUITE_ENV_TYPE

ENV_ARGS_KEY = "data.attrs/env_args"


def _first_line(e: BaseException) -> str:
    return f"{type(e).__name__}: {(str(e).strip().splitlines() or ['no message'])[0][:160]}"


def env_for_file(path: str | os.PathLike, env_args: dict, render=None):
    """The environment that `env_args` (of the file at `path`) describe (envs.make_env), or a
    DatasetError saying which environment or robot robosuite lacks, or what else it refused."""
    if envs.is_graph_reach(env_args):
        try:
            return envs.make_env(env_args, render)
        except TypeError as e:  # env_kwargs that GraphReachEnv does not take
            raise DatasetError(path, f"Graph Reach cannot be built from env_args ({_first_line(e)})",
                               "correct data.attrs['env_args'] env_kwargs to max_step and goal_radius",
                               key=ENV_ARGS_KEY) from None
    # robosuite_env first: importing it picks the GL backend, which must happen before mujoco loads.
    import iris_vision.envs.robosuite_env  # noqa: F401  # isort: skip
    import robosuite  # isort: skip
    from robosuite.environments.base import REGISTERED_ENVS  # isort: skip
    from robosuite.robots import ROBOT_CLASS_MAPPING  # isort: skip

    version = robosuite.__version__
    name = env_args.get("env_name")
    if name not in REGISTERED_ENVS:
        known = sorted(REGISTERED_ENVS)
        raise DatasetError(path, f"env_args names environment {name!r}, which robosuite {version} lacks",
                           f"name one it has ({', '.join(known[:8])}{', ...' if len(known) > 8 else ''})", key=ENV_ARGS_KEY)
    robots = env_args.get("env_kwargs", {}).get("robots", ["Panda"])
    for robot in [robots] if isinstance(robots, str) else robots:
        if robot not in ROBOT_CLASS_MAPPING:
            raise DatasetError(path, f"env_args names robot {robot!r}, which robosuite {version} lacks",
                               f"name one it has ({', '.join(sorted(ROBOT_CLASS_MAPPING))})", key=ENV_ARGS_KEY)
    try:
        return envs.make_env(env_args, render)
    # Broad on purpose: robosuite reports bad env_kwargs as whatever its code hit first.
    except Exception as e:  # noqa: BLE001
        raise DatasetError(path, f"robosuite {version} cannot build the environment env_args describe ({_first_line(e)})",
                           f"correct data.attrs['env_args'] (env_name, env_kwargs) to what robosuite {version} accepts",
                           key=ENV_ARGS_KEY) from None


def load_demo_model(env, path: str | os.PathLike, demo: str, model_file: str | None, states: np.ndarray) -> None:
    """Load a demo's model_file into a RobosuiteEnv and check that its states fit that model.
    Other environments (Graph Reach, whose state is the agent's position) have no model to load."""
    if not hasattr(env, "load_model"):
        return
    if model_file is not None:
        try:
            env.load_model(model_file)
        # Broad on purpose: XML that does not parse (ParseError), that MuJoCo will not compile
        # (ValueError), that robosuite cannot edit (KeyError, ...) all mean one thing here.
        except Exception as e:  # noqa: BLE001
            raise DatasetError(path, f"does not compile ({_first_line(e)})",
                               "store the MJCF XML of the scene the demo was recorded in (env.sim.model.get_xml())",
                               demo=demo, key="attrs/model_file") from None
    width = states.shape[1] if states.ndim == 2 else None
    if width != env.state_dim:
        raise DatasetError(path, f"rows are {width} wide, but the model's flattened state [time, qpos, qvel] has {env.state_dim}",
                           "these states belong to another model (robot, objects): store the model_file they were "
                           "recorded with, or re-collect the demo", demo=demo, key="states")


def action_dim(path: str | os.PathLike, env_args: dict) -> int:
    """Width of the action the environment `env_args` names takes (building it, for robosuite)."""
    env = env_for_file(path, env_args)
    try:
        return env.action_dim
    finally:
        env.close()


def check_action_width(path: str | os.PathLike, env_args: dict, width: int) -> None:
    """Refuse, when training starts, actions the environment cannot take: otherwise the mismatch
    shows only at evaluation, as an error in every episode."""
    expected = action_dim(path, env_args)
    if width != expected:
        robots = env_args.get("env_kwargs", {}).get("robots")
        raise DatasetError(path, f"actions are {width} wide, but the environment env_args names ({env_args['env_name']}"
                           f"{f', robots {robots}' if robots else ''}) takes {expected}",
                           "train on demos collected in that environment, or correct data.attrs['env_args'] to the "
                           "robot and controller the demos were collected with", key="actions")


def _render_state(path: str, env_args: dict, demo: str, model_file: str, states: np.ndarray, spec: dict) -> np.ndarray:
    """A frame of a demo's first state (in a worker process): errors in its env_args or model are DatasetErrors."""
    from iris_vision.render.renderer import RenderSpec

    env = env_for_file(path, env_args, render=RenderSpec.from_stored(spec))
    try:
        load_demo_model(env, path, demo, model_file, states)
        env.set_state(states[0])
        return env.render()
    finally:
        env.close()


def check_frames_upright(path: str | os.PathLike, camera: str) -> None:
    """Refuse frames stored upside down (or rotated by 180°), by comparing the first demo's first
    frame with a render of its own first state. Files without states and a model_file (or not of
    robosuite) give nothing to compare against and pass; so do non-uint8 frames, which the frame
    readers refuse with their own message."""
    path = Path(path)
    key = f"{camera}_image"
    try:
        f = h5py.File(path, "r")
    except OSError:
        return  # missing or unreadable: the readers that follow say so, with their fix
    with f:
        # Only what the comparison needs; a frames-only file (all that landmark training asks for) passes.
        data = f.get("data")
        if not isinstance(data, h5py.Group) or "env_args" not in data.attrs or not demo_names(f):
            return
        try:
            env_args = json.loads(data.attrs["env_args"])
        except (json.JSONDecodeError, TypeError):
            return
        name = demo_names(f)[0]
        g = data[name]
        if (not isinstance(env_args, dict) or env_args.get("type", ROBOSUITE_ENV_TYPE) != ROBOSUITE_ENV_TYPE
                or "model_file" not in g.attrs or "states" not in g or "obs" not in g or key not in g["obs"]
                or len(g["obs"][key]) == 0 or len(g["states"]) == 0):
            return
        stored = read(g["obs"][key], 0)
        states = read(g["states"], np.s_[:1])
        model_file = g.attrs["model_file"]
        made = json.loads(data.attrs.get("render_spec", "{}"))
    if stored.dtype != np.uint8 or stored.ndim != 3 or stored.shape[0] != stored.shape[1]:
        return
    # As the frames were made (render_images.py records how), so that an upright frame matches closely.
    spec = {**made, "camera": camera, "size": int(stored.shape[0])}  # RenderSpec.from_stored drops keys it does not know
    # In a process of its own, as every render here is: a GL context in this process would stay for
    # its life (the renderer keeps one per process), and torch's triton, imported after one, crashes.
    ctx = multiprocessing.get_context("spawn")
    try:
        with concurrent.futures.ProcessPoolExecutor(1, mp_context=ctx) as pool:
            reference = pool.submit(_render_state, str(path), env_args, name, model_file, states, spec).result()
    except concurrent.futures.process.BrokenProcessPool:
        raise DatasetError(path, "frame orientation could not be checked: the process rendering the first state died",
                           "check that rendering works here: python scripts/render_images.py on this file",
                           demo=name, key=f"obs/{key}") from None
    reference = reference.astype(np.float32)

    def distance(frame: np.ndarray) -> float:
        return float(np.abs(frame.astype(np.float32) - reference).mean())

    as_stored = distance(stored)
    for turned, frame in (("upside down", stored[::-1]), ("rotated by 180°", stored[::-1, ::-1])):
        # Half the difference when turned back: not a renderer's small differences, the picture is turned.
        if distance(frame) < 0.5 * as_stored:
            raise DatasetError(path, f"frames are stored {turned}: frame 0 differs from a render of its own state by "
                               f"{as_stored:.0f} grey levels as stored, {distance(frame):.0f} turned back",
                               "store frames upright (row 0 at the top), e.g. re-render them with scripts/render_images.py",
                               demo=name, key=f"obs/{key}")
