"""Closed-loop evaluation, as the paper scored its models (docs/design.md, Evaluation protocol):
an evaluation config in, episode results out (iris_vision.eval.rollout runs the episodes,
iris_vision.eval.pool the worker processes), then the files: metrics.json, traces.npz, the
contact sheet. An error is never a success and never silently dropped (metrics count `errors`).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import numpy as np
import torch

from iris_common.files import atomic_output
from iris_common.precision import refuse_emulated_bf16
from iris_vision import envs, interrupts
from iris_vision.eval.config import EvalConfig, run_horizon, selection_config
from iris_vision.eval.metrics import EpisodeResult, summarize
from iris_vision.eval.observer import PolicySource, check_obs_mode, load_source, with_goal_samples
from iris_vision.eval.pool import run_pool
from iris_vision.eval.rollout import PHASES, GroupResult, Runner
from iris_vision.eval.video import contact_sheet
from iris_vision.gl_backend import select_backend
from landmark.progress import progress_bar


@dataclass
class Evaluation:
    metrics: dict[str, float]
    episodes: list[EpisodeResult]
    traces: dict[int, np.ndarray] = field(default_factory=dict)  # episode index -> (T+1, d) positions
    sheet_rows: dict[int, np.ndarray] = field(default_factory=dict)  # episode index -> annotated thumbnails
    trace_key: str | None = None
    object_traces: dict[int, np.ndarray] = field(default_factory=dict)  # episode index -> (T+1, 3), the task's object
    object_key: str | None = None
    horizon: int = 0
    seconds: dict[str, float] = field(default_factory=dict)  # phase -> seconds of the episode loops, all groups (PHASES)


class _Tally:
    """The groups finished so far, and the progress bar that shows them and the step rate."""

    def __init__(self, episodes: int, progress: bool):
        self.bar = progress_bar(total=episodes, unit="ep", desc="evaluate", disable=not progress, smoothing=0.05)
        self.done: dict[int, GroupResult] = {}
        self.start = time.perf_counter()
        self.steps = 0

    def rate(self) -> str:
        return f"{self.steps / (time.perf_counter() - self.start):.0f} steps/s"

    def on_steps(self, k: int) -> None:
        self.steps += k
        self.bar.set_postfix_str(self.rate(), refresh=False)
        interrupts.check()  # inside training (signals deferred), an in-process evaluation stops here

    def on_group(self, gid: int, group: GroupResult) -> None:
        self.done[gid] = group
        episodes = [r for g in self.done.values() for r in g.episodes]
        ok, errors = sum(r.success for r in episodes), sum(r.error is not None for r in episodes)
        # no refresh here: update() redraws, within the bar's rate limit off a terminal
        self.bar.set_postfix_str(f"{ok} ok, {errors} errors, {self.rate()}", refresh=False)
        self.bar.update(len(group.episodes))


def evaluate(source: PolicySource, cfg: EvalConfig | None = None, env_args: dict | None = None) -> Evaluation:
    """Evaluate a checkpoint (or a policy factory) on episodes seed .. seed + episodes - 1."""
    cfg = cfg or EvalConfig()
    backend = select_backend(cfg.backend)  # probed once here; workers reuse it
    policy = with_goal_samples(load_source(source), cfg.goal_samples)  # early, clear errors before any worker starts
    check_obs_mode(policy.spec, cfg.obs, str(source) if not callable(source) else "the policy")
    env_args = env_args or policy.env_args
    horizon = run_horizon(cfg, env_args)
    if cfg.episodes <= 0 or horizon <= 0:
        raise ValueError("episodes and horizon must be positive")
    if cfg.precision not in ("32", "bf16"):
        raise ValueError(f"precision must be '32' or 'bf16', got {cfg.precision!r}")
    if cfg.precision == "bf16":
        refuse_emulated_bf16("precision=bf16", "--set precision=32")
    if cfg.out:
        cfg = replace(cfg, out=str(Path(cfg.out).resolve()))
    seeds = [(i, cfg.seed + i) for i in range(cfg.episodes)]
    groups = [seeds[k:k + cfg.num_envs] for k in range(0, len(seeds), max(1, cfg.num_envs))]
    tally = _Tally(cfg.episodes, cfg.progress)
    try:
        if cfg.workers == 0:  # in this process: no crash isolation
            # One torch thread, as in a worker: thread counts change float rounding, and so outcomes
            threads = torch.get_num_threads()
            torch.set_num_threads(1)
            runner = Runner(lambda: policy, env_args, cfg, horizon)
            try:
                for gid, items in enumerate(groups):
                    tally.on_group(gid, runner.run(items, tally.on_steps))
            finally:
                runner.close_envs()
                torch.set_num_threads(threads)
        else:
            run_pool(partial(Runner, source, env_args, cfg, horizon), groups, cfg.workers, backend, cfg.hang_timeout_s,
                     tally.on_group, tally.on_steps)
    finally:
        tally.bar.close()
    wall = time.perf_counter() - tally.start
    done = tally.done.values()
    results = sorted((r for g in done for r in g.episodes), key=lambda r: r.index)
    traces = {k: v for g in done for k, v in g.traces.items()}
    objects = {k: v for g in done for k, v in g.object_traces.items()}
    sheet = {k: v for g in done for k, v in g.sheet_rows.items()}
    seconds = {p: sum(g.seconds.get(p, 0.0) for g in done) for p in PHASES}
    return Evaluation(summarize(results, wall), results, traces, sheet, envs.trace_key(env_args), objects,
                      envs.object_key(env_args), horizon, seconds)


def _json_safe(x):
    if isinstance(x, float) and x != x:
        return None  # NaN (no successful episode): null in JSON
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_json_safe(v) for v in x]
    return x


def write_outputs(ev: Evaluation, out: str | os.PathLike, info: dict | None = None) -> Path:
    """DIR/metrics.json (metrics, `per_episode` records, `info`), DIR/traces.npz (`key` and its path per episode, ep_<i>;
    `object`, the task's object's key, and its path, object_<i>), DIR/contact_sheet.png."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if ev.traces:
        with atomic_output(out / "traces.npz") as tmp:
            with open(tmp, "wb") as f:
                arrays = {"key": np.array(ev.trace_key), **{f"ep_{i}": v for i, v in sorted(ev.traces.items())}}
                if ev.object_key:
                    arrays.update(object=np.array(ev.object_key), **{f"object_{i}": v for i, v in ev.object_traces.items()})
                np.savez_compressed(f, **arrays)
    if ev.sheet_rows:
        contact_sheet(out / "contact_sheet.png", [ev.sheet_rows[i] for i in sorted(ev.sheet_rows)])
    record = {**ev.metrics, **(info or {}), "per_episode": [e.to_dict() for e in ev.episodes]}
    path = out / "metrics.json"
    with atomic_output(path) as tmp:
        tmp.write_text(json.dumps(_json_safe(record), indent=1))
    return path


def read_traces(path: str | os.PathLike, objects: bool = False) -> tuple[str | None, dict[int, np.ndarray]]:
    """(key, {episode index: (T+1, d)}) from a traces.npz written by write_outputs: the trace key's paths, or with
    `objects` the task's object's ((None, {}) where none were kept: a task without an object, or an older file)."""
    name, prefix = ("object", "object_") if objects else ("key", "ep_")
    with np.load(path) as z:
        return (str(z[name]) if name in z.files else None), {int(k[len(prefix):]): z[k] for k in z.files if k.startswith(prefix)}


def checkpoint_evaluator(cfg: EvalConfig, env_args: dict | None = None) -> Callable[[str], dict[str, float]]:
    """evaluate(checkpoint path) -> metrics, for the training-time EvalCallback (train(evaluate=...)):
    scores each periodic checkpoint on `cfg.episodes` episodes and writes `<ckpt stem>.eval/metrics.json`
    (and traces) beside it, which make_report reads for learning curves."""

    def run(path: str) -> dict[str, float]:
        ev = evaluate(path, replace(cfg, out=None, video=0), env_args)
        p = Path(path)
        write_outputs(ev, p.parent / f"{p.stem}.eval", {"checkpoint": str(p)})
        return {k: float(v) for k, v in ev.metrics.items()}

    return run


def rollout_evaluator(cfg: dict, where: str = "rollout", progress: bool = False) -> Callable[[str], dict[str, float]]:
    """The built-in evaluate(checkpoint) -> Table I metrics for a training config: configs/eval.yaml's selection
    settings with its `rollout:` overrides (an unknown key refused, named with `where`), run in this process
    (workers 0), where it stops at the training's deferred signals between steps."""
    return checkpoint_evaluator(selection_config((where, cfg.get("rollout")), workers=0, progress=progress))
