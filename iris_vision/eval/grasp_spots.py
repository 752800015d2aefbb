"""Where a policy's gripper went down to grasp, against where the task's object rested, and whether the
object then left the table: read from an evaluation's outputs (metrics.json and traces.npz, the end
effector and the object per step).

A pick-and-place episode fails first at the grasp when the policy misreads where the object is, then
at the carry. The object's resting position is the instance's (the environment reset with the
episode's seed, as the evaluator reset it), so no rendering is needed and any finished evaluation can
be read again; what became of the object (lifted, tipped over, pushed, left in place) needs its path,
which evaluations keep since 2026-12-24.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from iris_vision.envs import make_env, object_key
from iris_vision.envs.robosuite_tasks import TRACE_KEY
from iris_vision.eval.config import EvaluationError
from iris_vision.eval.evaluate import read_traces

GRASP_HEIGHT = 0.04  # m above the resting object's centre: low enough for the fingers to close on it
WITHIN = (0.01, 0.02, 0.04)  # m: the shares of episodes reported
LIFTED = 0.05  # m above its resting centre: the object is off the table, in the gripper
TIPPED = 0.01  # m below its resting centre at the end: lying on its side (a can's centre drops 1.6 cm)
PUSHED = 0.015  # m moved across the table at most: more is a push, not the contact of a grasp
FATES = ("lifted", "tipped", "pushed", "in place")


@dataclass
class GraspSpot:
    seed: int
    success: bool
    distance: float  # m, horizontal: the gripper's closest to the object's resting spot at grasp height; inf: never that low
    offset: np.ndarray  # (2,) x (depth), y of that closest approach, m (nan when never that low)
    fate: str | None = None  # one of FATES, the first that holds of the object's path; None: its path was not kept

    @property
    def lifted(self) -> bool | None:
        return None if self.fate is None else self.fate == "lifted"


def grasp_spot(trace: np.ndarray, start: np.ndarray) -> tuple[float, np.ndarray]:
    """(distance, offset) for one episode's end-effector positions `trace` (T+1, 3) and the object's resting centre
    `start` (3,)."""
    low = trace[:, 2] < start[2] + GRASP_HEIGHT
    if not low.any():
        return float("inf"), np.full(2, np.nan)
    offsets = trace[low, :2] - start[:2]
    j = int(np.linalg.norm(offsets, axis=1).argmin())
    return float(np.linalg.norm(offsets[j])), offsets[j]


def object_fate(path: np.ndarray, start: np.ndarray) -> str:
    """What became of the object over one episode, from its path (T+1, 3) and resting centre `start` (3,): it
    rose LIFTED above its rest at some step; else it ended TIPPED below it; else it moved more than PUSHED
    across the table; else it stayed in place."""
    if (path[:, 2] >= start[2] + LIFTED).any():
        return "lifted"
    if path[-1, 2] < start[2] - TIPPED:
        return "tipped"
    return "pushed" if np.linalg.norm(path[:, :2] - start[:2], axis=1).max() > PUSHED else "in place"


def object_starts(env_args: dict, seeds: list[int]) -> dict[int, np.ndarray]:
    """{seed: the object's centre (3,) after the task's reset with that seed}."""
    key = object_key(env_args)
    if key is None:
        raise EvaluationError(f"the task {env_args.get('env_name')} has no object to grasp")
    env = make_env(env_args, keys=[key])
    try:
        return {seed: np.asarray(env.reset(seed=seed)[key], float) for seed in seeds}
    finally:
        env.close()


def grasp_spots(eval_dir: str | os.PathLike, env_args: dict | None = None) -> list[GraspSpot]:
    """One GraspSpot per episode of an evaluation directory (evaluate.py's --out, or a run's final/). The task
    is the evaluated checkpoint's (metrics.json names it) unless `env_args` are given."""
    d = Path(eval_dir)
    for name in ("metrics.json", "traces.npz"):
        if not (d / name).exists():
            raise EvaluationError(f"{d}: no {name}; point at an evaluation's output (evaluate.py --out, a run's final/)")
    metrics = json.loads((d / "metrics.json").read_text())
    key, traces = read_traces(d / "traces.npz")
    _, objects = read_traces(d / "traces.npz", objects=True)
    if key != TRACE_KEY:
        raise EvaluationError(f"{d}/traces.npz traces {key!r}, not the end effector ({TRACE_KEY}): not a robot arm's task")
    if env_args is None:
        from iris_vision.eval.observer import load_source

        env_args = load_source(metrics["checkpoint"]).env_args
    episodes = metrics["per_episode"]
    starts = object_starts(env_args, [e["seed"] for e in episodes])
    spots = []
    for e in episodes:
        start, path = starts[e["seed"]], objects.get(e["index"])
        distance, offset = grasp_spot(traces[e["index"]], start)
        fate = None if path is None else object_fate(path, start)
        spots.append(GraspSpot(e["seed"], bool(e["success"]), distance, offset, fate))
    return spots


def format_grasp_spots(runs: dict[str, list[GraspSpot]]) -> str:
    """A markdown table, one row per evaluation: the shares of episodes whose gripper came, at grasp height,
    within each distance of the object's resting spot; those never that low; of the episodes that went
    low but missed by more than 2 cm, the median miss along x (depth) and y; the mean ± std of every low
    episode's offset along x and y, which tells a systematic miss (a bias) from scatter; the share whose
    object was lifted; and how many failed episodes left it tipped, pushed or in place ("–" where the
    evaluation kept no object paths)."""
    head = " | ".join(f"≤ {100 * w:.0f} cm" for w in WITHIN)
    lines = [f"| evaluation | episodes | success % | {head} | never low | missed: median x / y (cm) "
             f"| offset: mean ± std x / y (cm) | lifted {100 * LIFTED:.0f} cm | failed: {' / '.join(FATES[1:])} |",
             "|---|---|---|" + "---|" * len(WITHIN) + "---|---|---|---|---|"]
    for name, spots in runs.items():
        dist = np.array([s.distance for s in spots])
        missed = [s.offset for s in spots if s.distance > WITHIN[1] and np.isfinite(s.distance)]
        miss = "/".join(f"{v:.1f}" for v in 100 * np.median(np.abs(missed), 0)) if missed else "–"
        low = 100 * np.array([s.offset for s in spots if np.isfinite(s.distance)]).reshape(-1, 2)
        offset = " / ".join(f"{m:.1f} ± {d:.1f}" for m, d in zip(low.mean(0), low.std(0))) if len(low) else "–"
        shares = " | ".join(f"{np.mean(dist <= w):.0%}" for w in WITHIN)
        kept = all(s.fate is not None for s in spots)
        lifted = f"{np.mean([s.lifted for s in spots]):.0%}" if kept else "–"
        failed = " / ".join(str(sum(not s.success and s.fate == f for s in spots)) for f in FATES[1:]) if kept else "–"
        lines.append(f"| {name} | {len(spots)} | {100 * np.mean([s.success for s in spots]):.0f} | {shares} | "
                     f"{np.mean(np.isinf(dist)):.0%} | {miss} | {offset} | {lifted} | {failed} |")
    return "\n".join(lines)
