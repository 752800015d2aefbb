"""What a policy observes in an evaluation: loading it, checking its observation mode, and turning
environment observations (and, for image policies, live frames) into its input batch.

Observations are what the policy was trained on, by the observation mode its checkpoint records:
low-dim state keys, or, for `--obs image` policies, a frame rendered live with the camera/size/
fast-mesh settings the training frames were made with (`env.render()` gives the same pixels a
replayed dataset frame has) and encoded by the checkpoint's landmark encoder into `landmarks`
(B, 32). `--obs image_proprio` policies get those landmarks and, beside them, the robot's
proprioception keys from the environment's step observation, as low-dim policies get their keys;
`--obs image_relative` ones also compute each landmark's offset from the gripper (in the policy).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from iris_vision.algos import load_policy
from iris_vision.data.observations import IMAGE_MODES, LANDMARK_KEY, OBS_MODES, ROBOMIMIC_KEY_ALIASES, read_keys
from iris_vision.eval.config import EvalConfig, EvaluationError

PolicySource = str | os.PathLike | Callable[[], Any]  # a checkpoint, or a picklable factory


def load_source(source: PolicySource):
    if callable(source):
        return source()
    path = Path(source)
    if not path.exists():
        raise EvaluationError(f"{path}: no such checkpoint; train one with scripts/train_iris.py")
    return load_policy(path)


def with_goal_samples(policy, m: int | None):
    """`policy` proposing `m` goals per re-plan (IRIS's M, among which its value picks) instead of its trained
    config's algo.goal.num_samples; unchanged for None. M is read only when acting, so no retraining."""
    if m is None:
        return policy
    if not (getattr(policy, "goal_vae", False) and getattr(policy, "use_value", False)):
        name = getattr(policy, "algo_name", type(policy).__name__)
        raise EvaluationError(f"goal_samples {m}: only IRIS with its value (algo iris) picks among proposed goals, "
                              f"and this policy is {name}; fix: leave goal_samples at null")
    if isinstance(m, bool) or not isinstance(m, int) or m < 1:
        raise EvaluationError(f"goal_samples {m!r}: must be a whole number, at least 1; fix: --set goal_samples=5, or null")
    policy.cfg["goal"]["num_samples"] = m
    return policy


def check_obs_mode(spec, expected: str | None, where: str = "the policy") -> str:
    """The policy's observation mode, after refusing one this evaluator does not know or one other
    than `expected`: a policy acts only on the inputs it was trained on (an image policy's 32
    landmarks are not an image_proprio policy's 41 inputs, and neither is a low-dim state)."""
    mode = getattr(spec, "mode", "low_dim")  # policy factories (scripted policies) may name keys only
    if mode not in OBS_MODES:
        raise EvaluationError(f"{where}: observation mode {mode!r} is unknown to this evaluator "
                              f"(it knows {', '.join(OBS_MODES)})")
    if expected is not None and expected not in OBS_MODES:
        raise EvaluationError(f"evaluation obs mode {expected!r}: choose one of {', '.join(OBS_MODES)}")
    if expected is not None and mode != expected:
        raise EvaluationError(f"{where} was trained with --obs {mode} (it observes {list(spec.keys)}) and cannot be "
                              f"evaluated with --obs {expected}; evaluate it as {mode}, or train a policy with --obs {expected}")
    return mode


def current_goal(policy) -> np.ndarray | None:
    """IRIS's held goal in raw observation units (B, D), or None for policies without one."""
    goal = policy.current_goal() if hasattr(policy, "current_goal") else None
    return None if goal is None else goal.detach().cpu().numpy()


class Observer:
    """Turns environment observations into the policy's input batch; renders and encodes for image
    policies (every image mode), and passes the low-dim keys (all of a low_dim policy's, an
    image_proprio policy's proprioception) through from the step observation."""

    def __init__(self, policy, cfg: EvalConfig):
        # Here, not at the top: the renderer picks the GL backend as it loads, after evaluate() chose one.
        from iris_vision.render.renderer import RenderSpec

        spec = policy.spec
        self.image = check_obs_mode(spec, cfg.obs) in IMAGE_MODES
        # From the step observation: all but the landmarks, and for a derived key what it is made of (the policy derives it)
        self.low_dim_keys = [k for k in read_keys(spec.keys) if not (self.image and k == LANDMARK_KEY)]
        self.aliases = ROBOMIMIC_KEY_ALIASES  # a policy trained on robomimic's files names some keys its way
        # The landmark part of an observation vector, e.g. of IRIS's held goal (for the videos' goal marks)
        self.landmark_cols = spec.columns(LANDMARK_KEY) if self.image else None
        self.encoder = None
        # Frames as the training frames were made (the dataset's render_spec, kept in the checkpoint),
        # unless the config says otherwise (RenderSpec.from_stored: a spec recorded before a speed-up renders without it).
        made = getattr(spec, "render_spec", None) or {}
        asked = {k: v for k, v in (("fast", cfg.fast_render), ("max_error_mm", cfg.max_error_mm)) if v is not None}
        if self.image:
            self.encoder = policy.encoder
            camera, size = self.encoder.camera, int(self.encoder.image_size)
            if (spec.camera or camera) != camera or (spec.image_size or size) != size:
                raise EvaluationError(f"the policy was trained on {spec.camera} {spec.image_size}px frames but its "
                                      f"landmark encoder {self.encoder.checkpoint} reads {camera} {size}px")
            self.render = RenderSpec.from_stored({**made, **asked, "camera": camera, "size": size})
        else:  # frames only for videos
            self.render = RenderSpec(**asked)

    def frames(self, envs: list) -> np.ndarray | None:
        """(n, H, W, 3) frames of these environments for an image policy, None for a low-dim one."""
        return np.stack([env.render() for env in envs]) if self.image else None

    def assemble(self, raw: list[dict], frames: np.ndarray | None) -> dict[str, np.ndarray]:
        """{key: (n, ...)} from the step observations and, for an image policy, its frames, encoded
        in one encoder call for the whole batch; the policy concatenates the keys in its checkpoint's order."""
        obs = {k: np.stack([np.asarray(o[k] if k in o else o[self.aliases.get(k, k)]) for o in raw]) for k in self.low_dim_keys}
        if frames is not None:
            obs[LANDMARK_KEY] = self.encoder(frames).cpu().numpy()
        return obs

    def observe(self, envs: list, raw: list[dict]) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
        """(assemble()'s batch, frames or None) for these environments."""
        frames = self.frames(envs)
        return self.assemble(raw, frames), frames

    def env_keys(self) -> set[str]:
        """The environment's observations that assemble() reads, under either of a key's names."""
        return {name for k in self.low_dim_keys for name in (k, self.aliases.get(k, k))}

    def goal_landmarks(self, goal: np.ndarray | None) -> np.ndarray | None:
        """The landmark coordinates of a held goal (D,) in the policy's observation space, or None."""
        return None if goal is None or not self.image else goal[self.landmark_cols]
