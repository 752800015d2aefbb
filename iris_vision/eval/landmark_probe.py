"""Probe landmark codes against the dataset's ground truth: how the landmarks' quality is measured.

Targets per frame: end-effector position, object position (m), gripper opening (m). A ridge
probe is fitted on training demos and scored on held-out demos, for the trained encoder and two
baselines on the same split: PCA-32 of pixels and the same architecture untrained.

`object_at_rest` is the object's position over the frames before it first moves, probed on those
frames alone: what a policy must read to reach for the object. Over all frames the carried
object's position is the gripper's, which the arm's landmarks give, and that hides how well the
resting object is placed.

`following` asks whether a landmark stays on the object once it is carried: the landmark nearest the
resting object, and its distance to the object's image position at rest and while carried, and to
the object's start spot while carried. A landmark left on the start spot makes "carrying it" and
"not yet holding it" look alike; one that jumps elsewhere does not, though it no longer places the
object. `following_picture` shows which: that landmark's heatmap on resting and carried frames.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import h5py
import numpy as np
import torch

from iris_vision.data.observations import LANDMARK_KEY, codes_stored_by, eef_projection, landmarks_to_eef
from iris_vision.data.robomimic_hdf5 import read, read_env_args
from iris_vision.envs.robosuite_tasks import OBJECT_POS_KEYS
from landmark import LandmarkEncoder
from landmark.frames import Frames, load_frames, split_demos
from landmark.pictures import draw_heatmaps, draw_landmarks, grid
from landmark.probe import PixelPCA, fit_probe, jitter_ratio, mean_error, r2, ridge_predict

OBJECT_KEYS = tuple(OBJECT_POS_KEYS.values())
REST_TOLERANCE = 0.005  # m: an object this close to where its demo started has not been moved yet
CARRIED = 0.03  # m: an object this far from where its demo started is being carried
ON_OBJECT = 1 / 16  # of the frame's width (8 px at 128): a landmark this close to the object's centre is on it


def probe_targets(path: str | os.PathLike, demos: list[str]) -> dict[str, np.ndarray]:
    """{'eef': (N, 3), 'object': (N, 3), 'gripper': (N, 1)} concatenated over demos, in metres, and
    'at_rest': (N,) bool, the frames before the object first moves REST_TOLERANCE from its start."""
    out: dict[str, list[np.ndarray]] = {"eef": [], "object": [], "gripper": [], "at_rest": []}
    with h5py.File(path, "r") as f:
        for name in demos:
            obs = f["data"][name]["obs"]
            obj = next((k for k in OBJECT_KEYS if k in obs), None)
            if obj is None or "robot0_eef_pos" not in obs or "robot0_gripper_qpos" not in obs:
                raise ValueError(f"{path}: {name}: obs needs robot0_eef_pos, robot0_gripper_qpos and one of {OBJECT_KEYS} "
                                 "for the probe; collect with scripts/collect_demos.py, which stores them")
            out["eef"].append(read(obs["robot0_eef_pos"]))
            pos = read(obs[obj])
            out["object"].append(pos)
            out["at_rest"].append(np.logical_and.accumulate(np.linalg.norm(pos - pos[0], axis=1) < REST_TOLERANCE))
            q = read(obs["robot0_gripper_qpos"])
            out["gripper"].append(q[:, :1] - q[:, 1:2])
    return {k: np.concatenate(v) if k == "at_rest" else np.concatenate(v).astype(np.float64) for k, v in out.items()}


@dataclass
class ProbeResult:
    """Per method: {target: (R², mean error in cm)}, mean |error| per axis (cm), its jitter ratio on
    held-out demos, seconds taken, and (coordinates only, a camera fixed in the world) its following; and the
    trained encoder's following picture."""

    scores: dict[str, dict[str, tuple[float, float]]] = field(default_factory=dict)
    axes: dict[str, dict[str, list[float]]] = field(default_factory=dict)
    jitter: dict[str, float] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    following: dict[str, Following] = field(default_factory=dict)
    picture: np.ndarray | None = None  # following_picture of the trained encoder's following landmark
    stored_codes: bool = False  # the trained encoder's codes were read from the file (stored_codes), not recomputed


@dataclass
class Following:
    """The landmark nearest the resting object and its median distance (px) to the object's image position,
    at rest and while carried, and to the object's start spot while carried; the nearest landmark of any
    number while carried (the arm's, mostly); and the share of carried frames with that landmark on the
    object, which a median hides when it follows the object over part of its path only. The carried
    figures are NaN when no held-out frame has the object carried."""

    landmark: int
    at_rest_px: float
    carried_px: float
    nearest_carried_px: float
    carried_frames: int
    start_spot_px: float = float("nan")  # the landmark's distance to the object's start spot while carried
    carried_on_object: float = float("nan")  # the share of carried frames with the landmark on the object (ON_OBJECT)


def carried_frames(objects: np.ndarray, frames: Frames) -> np.ndarray:
    """(N,) bool: the object more than CARRIED from where its demo started."""
    return np.linalg.norm(objects - objects[frames.start[frames.demo]], axis=1) > CARRIED


def following(codes: np.ndarray, objects: np.ndarray, at_rest: np.ndarray, frames: Frames,
              projection: np.ndarray) -> Following:
    """`codes` (N, 2K) of `frames`, `objects` (N, 3) the object's position (m), `at_rest` (N,) the frames before it
    first moves (probe_targets), `projection` the camera's (3, 4) (observations.eef_projection)."""
    size = frames.images.shape[1]

    def px(points: np.ndarray) -> np.ndarray:  # (N, K) landmark-to-point distances
        offsets = landmarks_to_eef(codes, points, projection).reshape(len(codes), -1, 2)  # normalised
        return np.linalg.norm(offsets, axis=-1) * size / 2

    distance = px(objects)
    carried = carried_frames(objects, frames)
    at_rest_median = np.median(distance[at_rest], axis=0)
    k = int(at_rest_median.argmin())
    if not carried.any():
        return Following(k, float(at_rest_median[k]), float("nan"), float("nan"), 0)
    start_spot = px(objects[frames.start[frames.demo]])
    return Following(k, float(at_rest_median[k]), float(np.median(distance[carried, k])),
                     float(np.median(distance[carried].min(1))), int(carried.sum()),
                     float(np.median(start_spot[carried, k])), float(np.mean(distance[carried, k] < ON_OBJECT * size)))


def following_picture(encoder: LandmarkEncoder, frames: Frames, codes: np.ndarray, objects: np.ndarray,
                      at_rest: np.ndarray, landmark: int, columns: int = 6) -> np.ndarray:
    """Up to `columns` resting frames, then as many carried ones, spread over the held-out demos: each frame
    with all landmarks, and under it `landmark`'s heatmap (pictures.draw_heatmaps)."""
    rows, k = [], encoder.cfg.num_landmarks
    for chosen in (at_rest, carried_frames(objects, frames)):
        index = np.flatnonzero(chosen)
        if len(index) == 0:
            continue
        index = index[np.linspace(0, len(index) - 1, min(columns, len(index))).round().astype(int)]
        rows.append(draw_landmarks(frames.images[index], codes[index].reshape(len(index), k, 2)))
        rows.append(draw_heatmaps(frames.images[index], encoder.heatmaps(frames.images[index])[:, landmark].cpu().numpy()))
    return grid(rows)


def stored_codes(path: str | os.PathLike, demos: list[str], encoder: LandmarkEncoder,
                 frames: Frames) -> np.ndarray | None:
    """obs/landmarks of `demos`, in `frames`' order, where they are this encoder's (codes_stored_by); None otherwise,
    or where a demo's code count is not its frame count."""
    with h5py.File(path, "r") as f:
        data = f["data"]
        if not codes_stored_by(data.attrs, encoder.sha256):
            return None
        obs = [data[d]["obs"] for d in demos]
        if any(LANDMARK_KEY not in o or len(o[LANDMARK_KEY]) != n for o, n in zip(obs, frames.lengths)):
            return None
        return np.concatenate([read(o[LANDMARK_KEY]) for o in obs])


def probe(encoder: LandmarkEncoder, path: str | os.PathLike, train_key: str | None = None, valid_key: str | None = None,
          progress: bool = True) -> ProbeResult:
    train_demos, valid_demos = split_demos(path, train_key, valid_key)
    train = load_frames(path, train_demos, encoder.camera, encoder.image_size, progress)
    valid = load_frames(path, valid_demos, encoder.camera, encoder.image_size, progress)
    y_train, y_valid = probe_targets(path, train_demos), probe_targets(path, valid_demos)
    rest_train, rest_valid = y_train.pop("at_rest"), y_valid.pop("at_rest")
    # (frame selection of the training and held-out frames, target) per probed quantity
    targets = {t: (slice(None), slice(None), t) for t in y_train} | {"object_at_rest": (rest_train, rest_valid, "object")}

    torch.manual_seed(0)
    untrained = LandmarkEncoder(encoder.cfg, encoder.camera).to(next(encoder.parameters()).device)
    result = ProbeResult()
    stored = stored_codes(path, train_demos, encoder, train), stored_codes(path, valid_demos, encoder, valid)
    result.stored_codes = stored[0] is not None and stored[1] is not None
    # per method: (training codes, held-out codes), computed when called
    methods = {"landmarks": (lambda: stored) if result.stored_codes else _codes(encoder, train, valid),
               "untrained": _codes(untrained, train, valid)}
    try:
        with h5py.File(path, "r") as f:
            projection = eef_projection(read_env_args(f), encoder.camera, path)
    except ValueError:  # a camera that moves with the arm: no one projection places the object, so no following
        projection = None
    start = time.perf_counter()
    pca = PixelPCA(train.images)
    methods["pca32"] = lambda: (pca(train.images), pca(valid.images))
    result.seconds["pca32_fit"] = time.perf_counter() - start
    for name, codes in methods.items():
        start = time.perf_counter()
        x_train, x_valid = codes()
        result.seconds[name] = time.perf_counter() - start
        result.scores[name], result.axes[name] = {}, {}
        for target, (in_train, in_valid, key) in targets.items():
            model = fit_probe(x_train[in_train], y_train[key][in_train], train.demo[in_train])
            truth, pred = y_valid[key][in_valid], ridge_predict(model, x_valid[in_valid])
            result.scores[name][target] = (r2(truth, pred), 100 * mean_error(truth, pred))
            result.axes[name][target] = (100 * np.abs(truth - pred).mean(0)).tolist()
        if name != "pca32":  # jitter and following of coordinates, not of PCA coefficients
            result.jitter[name] = jitter_ratio(x_valid, valid.start)
            if projection is not None:
                result.following[name] = following(x_valid, y_valid["object"], rest_valid, valid, projection)
        if name == "landmarks" and projection is not None:
            result.picture = following_picture(encoder, valid, x_valid, y_valid["object"], rest_valid,
                                               result.following[name].landmark)
    return result


def _codes(encoder: torch.nn.Module, train: Frames, valid: Frames) -> Callable[[], tuple[np.ndarray, np.ndarray]]:
    return lambda: (encoder(train.images).cpu().numpy(), encoder(valid.images).cpu().numpy())


def format_probe(result: ProbeResult) -> str:
    """Markdown table: one row per target, R² and mean error (cm) per method; then the error per axis, the
    jitter and the following of each method, a line each."""
    methods = list(result.scores)
    lines = ["| target | " + " | ".join(f"{m} R² | {m} err cm" for m in methods) + " |",
             "|---|" + "---|---|" * len(methods)]
    for target in result.scores[methods[0]]:
        cells = [f"{result.scores[m][target][0]:.3f} | {result.scores[m][target][1]:.2f}" for m in methods]
        lines.append(f"| {target} | " + " | ".join(cells) + " |")
    lines.append("")
    for m in methods:
        lines.append(f"{m}: mean |error| per axis (x = depth for frontview, y, z), cm: "
                     + "; ".join(f"{t} " + "/".join(f"{e:.2f}" for e in errs) for t, errs in result.axes[m].items()))
    lines.append("")
    lines.append("jitter (mean |2nd difference| / mean |1st difference| per landmark, held-out demos): "
                 + ", ".join(f"{m} {v:.2f}" for m, v in result.jitter.items()))
    lines.append("")
    for m, fo in result.following.items():
        lines.append(f"{m}: following (median px): landmark {fo.landmark}, nearest the resting object, {fo.at_rest_px:.1f} "
                     f"from it at rest and {fo.carried_px:.1f} while carried; nearest landmark while carried "
                     f"{fo.nearest_carried_px:.1f} ({fo.carried_frames} frames); landmark {fo.landmark} while carried: "
                     f"{fo.start_spot_px:.1f} from the object's start spot, on the object in "
                     f"{100 * fo.carried_on_object:.0f} % of the frames")
    if result.stored_codes:
        lines += ["", "landmarks: the file's obs/landmarks, which encode_landmarks.py wrote with this checkpoint"]
    return "\n".join(lines)
