"""One group of evaluation episodes, stepped in lockstep: the episode loop, its per-phase clock, the runner.

Episode i of an evaluation uses seed `seed + i`, so every model faces the same task instances.
Episodes run in fixed groups of `num_envs` environments stepped in lockstep (per step, one encoder
call on the live environments' stacked frames and one batched policy call); group k is always
episodes k*num_envs .. and its torch generator is seeded from its first episode's seed, so the
results do not depend on how many workers share the groups.

What the policy observes, and how it is built from live frames: eval/observer.py.
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from iris_vision import envs
from iris_vision.data.observations import LANDMARK_KEY
from iris_vision.eval.config import EvalConfig
from iris_vision.eval.metrics import EpisodeResult
from iris_vision.eval.observer import Observer, PolicySource, current_goal, load_source, with_goal_samples
from iris_vision.eval.video import annotate, caption, thumbnails, write_mp4

PROGRESS_EVERY = 50  # steps between progress messages from a worker (the hang timeout's heartbeat)
MAX_VIDEO_FRAMES = 1000  # longer episodes are subsampled in time (Graph Reach runs ~10^4 steps)


@dataclass
class _Recording:
    """One recorded episode: frames, and for image policies the landmarks seen and the goal held, per step."""

    stride: int
    frames: list = field(default_factory=list)
    landmarks: list = field(default_factory=list)
    goals: list = field(default_factory=list)

    def add(self, env, frame: np.ndarray | None, landmarks: np.ndarray | None, goal: np.ndarray | None) -> None:
        """One step's picture: `frame` as the policy saw it, or (None: a low-dim policy) one rendered for the video."""
        self.frames.append(frame if frame is not None else env.render())
        if landmarks is not None:
            self.landmarks.append(landmarks.reshape(-1, 2))
            self.goals.append(goal.reshape(-1, 2) if goal is not None else np.full_like(self.landmarks[-1], np.nan))


@dataclass(frozen=True)
class RolloutSettings:
    """What a group's episodes share: their horizon, which episodes to record, and where outputs go."""

    horizon: int
    record: frozenset[int] = frozenset()  # episode indices whose frames become a video and a contact-sheet row
    video_dir: str | None = None  # None: the recorded episodes give contact-sheet rows only
    trace_key: str | None = None  # the observation kept per step for path plots
    object_key: str | None = None  # the task's object's position, kept per step beside it (None: no object)
    precision: str = "32"  # "bf16": the encoder and the policy run under bf16 autocast


# The phases a group's time is split into (PhaseClock), in the order a step runs them: drawing the
# frames (kinematics included), reading them back from GL, the observation batch (the landmark
# encoder, one call for all live environments), the policy, env.step (robosuite's controller,
# physics and observables), recording for videos, progress reports (a pipe message in a worker),
# and the loop's own work between them.
PHASES = ("render", "read-back", "encode", "policy", "physics", "video", "pipes", "bookkeeping")


class PhaseClock:
    """Where a group's time goes: each lap adds the seconds since the last lap to the phase it names,
    so the phases add up to the loop's wall time (benchmarks/bench_eval.py prints them per step)."""

    def __init__(self) -> None:
        self.seconds = dict.fromkeys(PHASES, 0.0)
        self._last = time.perf_counter()

    def lap(self, phase: str) -> None:
        now = time.perf_counter()
        self.seconds[phase] += now - self._last
        self._last = now

    def move(self, seconds: float, source: str, to: str) -> None:
        """Count `seconds` already lapped as `source` as `to` instead (a part the lap's code timed itself)."""
        self.seconds[source] -= seconds
        self.seconds[to] += seconds


@dataclass
class GroupResult:
    """One group's episodes, their traces {index: (T+1, d)}, the object's {index: (T+1, 3)} and contact-sheet
    rows {index: images}; `seconds` {phase: s} of its episode loop (PHASES); `traceback` when an exception
    ended the group (its episodes are then errors)."""

    episodes: list[EpisodeResult]
    traces: dict[int, np.ndarray] = field(default_factory=dict)
    object_traces: dict[int, np.ndarray] = field(default_factory=dict)
    sheet_rows: dict[int, np.ndarray] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    traceback: str | None = None



def precision_autocast(precision: str) -> torch.autocast:
    """The context the encoder and the policy run in during a rollout: bf16 autocast for "bf16", else a no-op."""
    return torch.autocast("cpu", dtype=torch.bfloat16, enabled=precision == "bf16")


def run_group(policy, observer: Observer, envs: list, items: list[tuple[int, int]], settings: RolloutSettings,
              on_steps: Callable[[int], None] | None = None) -> GroupResult:
    """Run episodes `items` [(index, seed), ...] in lockstep, one per environment.

    An episode ends at its first success or after `settings.horizon` steps; a finished environment
    keeps its last observation in the batch (the policy's batch shape stays fixed) but is not stepped."""
    horizon = settings.horizon
    n = len(items)
    start = time.perf_counter()
    clock = PhaseClock()
    raw = [env.reset(seed=seed) for env, (_, seed) in zip(envs, items)]
    torch.manual_seed(items[0][1])  # goal and action samples repeat with the seed
    policy.reset()
    kept = [k for k in (settings.trace_key, settings.object_key) if k]
    paths = {k: {i: [np.asarray(raw[i][k], np.float32)] for i in range(n)} for k in kept}
    recs = {i: _Recording(stride=max(1, horizon // MAX_VIDEO_FRAMES))
            for i, (index, _) in enumerate(items) if index in settings.record}
    batch: dict[str, np.ndarray] = {}
    active = np.ones(n, bool)
    success = np.zeros(n, bool)
    length = np.zeros(n, int)
    ended = np.zeros(n)
    goal = None

    def held(i: int) -> np.ndarray | None:
        return observer.goal_landmarks(goal[i] if goal is not None else None)

    clock.lap("physics")  # the resets
    for t in range(horizon):
        rows = np.flatnonzero(active)
        live = [envs[i] for i in rows]
        read_back = sum(env.read_back_s for env in live)
        clock.lap("bookkeeping")
        frames = observer.frames(live)
        clock.lap("render")
        clock.move(sum(env.read_back_s for env in live) - read_back, "render", "read-back")
        with precision_autocast(settings.precision):  # bf16 convolutions encode ~2x faster, the landmarks within 0.2 px of fp32's
            obs = observer.assemble([raw[i] for i in rows], frames)
        clock.lap("encode")
        for k, v in obs.items():
            if k not in batch:
                batch[k] = np.zeros((n, *v.shape[1:]), v.dtype)
            batch[k][rows] = v
        clock.lap("bookkeeping")
        with precision_autocast(settings.precision):
            actions = policy.select_action(batch)
        clock.lap("policy")
        if recs:  # the held goal is drawn in the videos only
            goal = current_goal(policy)
            for j, i in enumerate(rows):
                if i in recs and t % recs[i].stride == 0:
                    recs[i].add(envs[i], frames[j] if frames is not None else None, batch.get(LANDMARK_KEY, [None] * n)[i],
                                held(i))
            clock.lap("video")
        for i in rows:
            raw[i], _, ok, _ = envs[i].step(actions[i])
            clock.lap("physics")
            length[i] += 1
            for k in kept:
                paths[k][i].append(np.asarray(raw[i][k], np.float32))
            if ok or length[i] == horizon:
                success[i], active[i], ended[i] = ok, False, time.perf_counter()
            clock.lap("bookkeeping")
        if on_steps is not None and (t + 1) % PROGRESS_EVERY == 0:
            on_steps(PROGRESS_EVERY * len(rows))
            clock.lap("pipes")
        if not active.any():
            break
    results = [EpisodeResult(index, seed, bool(success[i]), int(length[i]), float(ended[i] - start))
               for i, (index, seed) in enumerate(items)]
    sheet = {}
    for i, rec in recs.items():
        obs, frames = observer.observe([envs[i]], [raw[i]])  # the final state, success included
        rec.add(envs[i], frames[0] if frames is not None else None, obs.get(LANDMARK_KEY, [None])[0], held(i))
        sheet[items[i][0]] = _write_video(rec, results[i], settings.video_dir)
    stacked = {k: {items[i][0]: np.stack(v) for i, v in p.items()} for k, p in paths.items()}
    return GroupResult(results, stacked.get(settings.trace_key, {}), stacked.get(settings.object_key, {}), sheet,
                       clock.seconds)


def _write_video(rec: _Recording, result: EpisodeResult, video_dir: str | None) -> np.ndarray:
    frames = annotate(np.stack(rec.frames), np.stack(rec.landmarks) if rec.landmarks else None,
                      np.stack(rec.goals) if rec.goals else None)
    if video_dir is not None:
        write_mp4(Path(video_dir) / f"episode_{result.index:03d}.mp4", frames)
    thumbs = thumbnails(frames)
    status = f"success @{result.length}" if result.success else f"fail ({result.length} steps)"
    thumbs[0] = caption(thumbs[0], f"ep {result.index} seed {result.seed}: {status}")
    return thumbs


class Runner:
    """One process's policy, observer and environments (built once, rebuilt after an episode error)."""

    def __init__(self, source: PolicySource, env_args: dict, cfg: EvalConfig, horizon: int):
        self.policy = with_goal_samples(load_source(source), cfg.goal_samples)
        self.observer = Observer(self.policy, cfg)
        self.env_args = env_args
        self.settings = RolloutSettings(horizon, frozenset(range(cfg.video)), str(Path(cfg.out) / "videos") if cfg.out else None,
                                        envs.trace_key(env_args), envs.object_key(env_args), cfg.precision)
        self.envs: list = []

    def make_env(self):
        """An environment as this runner's episodes run in (benchmarks/bench_eval.py's baseline is built so, too):
        it computes only the observations the policy and the traces read, and, for an image policy,
        has its renderer already (made at the first frame, ~1.5 s: here, not in a group's time)."""
        keys = self.observer.env_keys() | {k for k in (self.settings.trace_key, self.settings.object_key) if k}
        env = envs.make_env(self.env_args, self.observer.render, keys)
        if self.observer.image:
            env.render()
        return env

    def ensure_envs(self, n: int) -> None:
        while len(self.envs) < n:
            self.envs.append(self.make_env())

    def close_envs(self) -> None:
        for env in self.envs:
            env.close()
        self.envs = []

    def run(self, items: list[tuple[int, int]], on_steps: Callable[[int], None] | None = None) -> GroupResult:
        """The group's episodes; an exception inside one makes the group's results errors (with the
        traceback), not the caller's end, and the next group starts on fresh environments."""
        try:
            self.ensure_envs(len(items))
            return run_group(self.policy, self.observer, self.envs[:len(items)], items, self.settings, on_steps)
        except Exception as e:  # noqa: BLE001 - whatever an episode raises is recorded in its results
            self.close_envs()  # an env that raised may be in any state
            return GroupResult(error_results(items, f"{type(e).__name__}: {e}"), traceback=traceback.format_exc())


def error_results(items: list[tuple[int, int]], why: str) -> list[EpisodeResult]:
    return [EpisodeResult(index, seed, False, 0, 0.0, error=why) for index, seed in items]
