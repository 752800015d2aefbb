"""What a policy observes: the observation modes, each environment's default keys, and ObsSpec,
the record of a policy's inputs that every checkpoint keeps."""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass

import numpy as np

from iris_common.hdf5 import DatasetError
from iris_vision import envs
from iris_vision.envs import robosuite_tasks

# robomimic's robosuite wrapper stores robosuite's "object-state" as "object" (the same values), so
# files made by its dataset_states_to_obs.py have that name: robomimic's name -> robosuite's.
ROBOMIMIC_KEY_ALIASES = {"object": "object-state"}
LANDMARK_KEY = "landmarks"
# Each landmark's offset from the end effector's image position, computed from the landmarks, the
# robot's eef position and the camera (never stored): robosuite's Can_to_robot0_eef_pos, in the image.
RELATIVE_KEY = "landmarks_to_eef"
EEF_POS_KEY = robosuite_tasks.TRACE_KEY
# The cube's yaw relative to the gripper's, as (sin 4d, cos 4d) of their difference d (never stored). A cube
# looks the same every quarter turn, and the demos turn the gripper to d = 0 mod 90 degrees before closing:
# from cube_quat and robot0_eef_quat that target repeats four times over a turn, here it is one smooth value.
CUBE_YAW_KEY = "cube_yaw_to_eef"
# Keys computed from others, never read from a file or a step: each one's inputs (derive() computes them).
DERIVED_INPUTS = {RELATIVE_KEY: (LANDMARK_KEY, EEF_POS_KEY), CUBE_YAW_KEY: ("cube_quat", "robot0_eef_quat")}
# What a policy observes (`--obs`): low-dim state keys; landmarks of frames only (the paper's
# setting); landmarks plus the robot's proprioception; or those plus each landmark relative to the gripper.
OBS_MODES = ("low_dim", "image", "image_proprio", "image_relative")
IMAGE_MODES = ("image", "image_proprio", "image_relative")  # modes that read frames: live rendering, a landmark encoder


def mode_keys(mode: str) -> list[str] | None:
    """The observation keys a mode fixes, in the order they are concatenated; None for low_dim (the config's keys).
    image_proprio adds the robot's proprioception keys (robosuite_tasks.PROPRIO_KEYS) to the landmarks, in any
    environment: a file without them is refused by name when read. image_relative adds RELATIVE_KEY too."""
    if mode not in OBS_MODES:
        raise ValueError(f"obs mode {mode!r}: choose one of {', '.join(OBS_MODES)}")
    proprio = list(robosuite_tasks.PROPRIO_KEYS)
    return {"image": [LANDMARK_KEY], "image_proprio": [LANDMARK_KEY, *proprio],
            "image_relative": [LANDMARK_KEY, RELATIVE_KEY, *proprio]}.get(mode)


def codes_stored_by(data_attrs: Mapping, sha256: str | None) -> bool:
    """Whether a file's obs/landmarks are the codes of the landmark checkpoint with this sha256, which
    scripts/encode_landmarks.py records (data.attrs['landmark_ckpt_sha256']) when it encodes the file's own
    frames: then they are read, rather than the encoder run over every frame again."""
    return sha256 is not None and data_attrs.get("landmark_ckpt_sha256") == sha256


def eef_projection(env_args: dict, camera: str | None, where: str | os.PathLike) -> np.ndarray:
    """The (3, 4) projection of `camera` in the task's scene (render/cameras.landmark_projection), for RELATIVE_KEY;
    `where` (the data file) is named when there is no end effector or no known camera."""
    from iris_vision.render.cameras import landmark_projection, with_camera

    if envs.is_graph_reach(env_args):
        raise DatasetError(where, "is a Graph Reach file: --obs image_relative needs a robot's end effector",
                           "train with --obs image")
    if camera is None:
        raise DatasetError(where, "its landmarks' camera is unknown (no data.attrs['landmark_camera'] or render_spec), "
                           "so --obs image_relative cannot place the gripper in their frame",
                           "re-encode with scripts/encode_landmarks.py (it records the camera), or pass --landmark-ckpt")
    env = envs.make_env(env_args)
    try:
        xml = with_camera(env.model_xml(), env_args["env_name"], camera)
    finally:
        env.close()
    return landmark_projection(xml, camera)


def landmarks_to_eef(landmarks, eef_pos, projection) -> np.ndarray:
    """(N, 2K) landmark coordinates minus the (x, y) image position of the end effector (N, 3 metres)
    under `projection` (3, 4), landmark by landmark: what a policy needs to reach for whatever a landmark sits on."""
    landmarks, eef_pos = np.asarray(landmarks, np.float32), np.asarray(eef_pos, np.float64)
    image = np.concatenate([eef_pos, np.ones((len(eef_pos), 1))], 1) @ np.asarray(projection, np.float64).T
    xy = (image[:, :2] / image[:, 2:]).astype(np.float32)
    return (landmarks.reshape(len(landmarks), -1, 2) - xy[:, None]).reshape(landmarks.shape)


def cube_yaw_to_eef(cube_quat, eef_quat) -> np.ndarray:
    """(N, 2) CUBE_YAW_KEY: sin and cos of 4 x (the cube's yaw - the gripper's), 0 and 1 when a face is square to the fingers."""
    d = 4 * (robosuite_tasks.yaw(cube_quat) - robosuite_tasks.yaw(eef_quat))
    return np.stack([np.sin(d), np.cos(d)], 1).astype(np.float32)


def read_keys(keys: Iterable[str]) -> list[str]:
    """The keys to read (from a file or a step) for observing `keys`: each derived key replaced by its inputs."""
    return list(dict.fromkeys(k for key in keys for k in DERIVED_INPUTS.get(key, (key,))))


def derive(key: str, obs: Mapping[str, np.ndarray], projection=None) -> np.ndarray:
    """A DERIVED_INPUTS key from its inputs in `obs` (N rows each); RELATIVE_KEY needs the camera's `projection`."""
    inputs = [obs[k] for k in DERIVED_INPUTS[key]]
    if key == RELATIVE_KEY:
        return landmarks_to_eef(*inputs, projection)
    if key == CUBE_YAW_KEY:
        return cube_yaw_to_eef(*inputs)
    raise KeyError(f"derived key {key!r} has inputs in DERIVED_INPUTS but no formula in derive()")


def default_obs_keys(env_args: dict, stored: Iterable[str] = ()) -> list[str]:
    """The environment's low-dim state keys (iris_vision.envs): the agent's position on Graph Reach; eef pose,
    gripper and object state on robosuite. With `stored` (a demo's obs keys), a key the file holds under
    robomimic's name is asked for by that name."""
    keys, stored = envs.low_dim_keys(env_args), set(stored)
    for theirs, ours in ROBOMIMIC_KEY_ALIASES.items():
        if ours not in stored and theirs in stored:
            keys[keys.index(ours)] = theirs
    return keys


@dataclass
class ObsSpec:
    """What the policy observes, as stored in every checkpoint: keys (concatenated in this order),
    their widths, and for the image modes the landmark encoder and the frames it was fed."""

    mode: str  # one of OBS_MODES
    keys: list[str]
    dims: list[int]
    camera: str | None = None
    image_size: int | None = None
    landmark_ckpt: str | None = None
    landmark_sha256: str | None = None
    render_spec: dict | None = None  # how the frames were rendered (data.attrs['render_spec']), for live rendering
    projection: list | None = None  # image_relative: the camera's (3, 4) eef_projection, for RELATIVE_KEY

    @property
    def dim(self) -> int:
        return int(sum(self.dims))

    @property
    def image(self) -> bool:
        """Observes frames (through the landmark encoder), rendered live at evaluation."""
        return self.mode in IMAGE_MODES

    def columns(self, key: str) -> slice:
        """Where `key` sits in the concatenated observation vector."""
        start = int(sum(self.dims[:self.keys.index(key)]))
        return slice(start, start + int(self.dims[self.keys.index(key)]))

    def to_dict(self) -> dict:
        return asdict(self)

    def check_matches(self, other: ObsSpec, where: str | os.PathLike) -> None:
        """Raise a DatasetError for another observation mode, or naming the first key whose width
        differs (checkpoint vs data)."""
        if self.mode != other.mode:
            raise DatasetError(where, f"observation mode differs: checkpoint was trained with --obs {self.mode}, "
                               f"this run asks for --obs {other.mode}",
                               f"resume with --obs {self.mode}, or start a fresh run for --obs {other.mode}")
        if self.projection is not None and other.projection is not None and not np.allclose(self.projection, other.projection):
            raise DatasetError(where, "the camera's projection differs from the checkpoint's (two cameras' landmarks_to_eef)",
                               "resume with data from the checkpoint's camera, or start a fresh run")
        if (self.keys, self.dims) == (other.keys, other.dims):
            return
        mine, theirs = dict(zip(self.keys, self.dims)), dict(zip(other.keys, other.dims))
        for key in dict.fromkeys(self.keys + other.keys):
            if mine.get(key) != theirs.get(key):
                raise DatasetError(
                    where, f"observation width differs: checkpoint has {mine.get(key)}, data has {theirs.get(key)}",
                    "train on data with the checkpoint's observations (keys and order: "
                    f"{self.keys}), or start a fresh run instead of resuming", key=f"obs/{key}")
