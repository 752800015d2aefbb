"""IRIS's high level along a rollout: at each re-planning step, the goals its cVAE proposed and the
one its value picked, against where the task's object is. It shows which of the two sends a
wandering policy away: candidates that already point away from the object, or a value that prefers
the ones that do."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from iris_vision.envs import make_env, object_key
from iris_vision.envs.robosuite_tasks import TRACE_KEY
from iris_vision.eval.config import EvalConfig, EvaluationError
from iris_vision.eval.observer import Observer, with_goal_samples
from iris_vision.eval.rollout import precision_autocast


@dataclass
class GoalStep:
    step: int
    object_distance: float  # m, end effector to the object
    proposed_cos: float  # mean over the candidates: cosine of (goal's eef - eef) with (object - eef)
    chosen_cos: float  # the same for the goal the policy holds
    value_held: float  # the held goal's value, the highest of the candidates' (nan without a value)
    value_mean: float  # mean over the candidates (nan without a value)


def _cos(moves: np.ndarray, to_object: np.ndarray) -> np.ndarray:
    return moves @ to_object / (np.linalg.norm(moves, axis=-1) * np.linalg.norm(to_object) + 1e-9)


def trace_goals(policy, seed: int, steps: int, cfg: EvalConfig | None = None) -> list[GoalStep]:
    """One episode (instance `seed`) of `steps` steps, acting as the evaluator does (with `cfg`'s render
    settings and goal_samples; default configs/eval.yaml's); a GoalStep per proposal."""
    if not hasattr(policy, "propose_goals") or not getattr(policy, "goal_vae", False):
        raise EvaluationError("goal traces need an IRIS policy with a goal cVAE (iris or iris_no_q)")
    if TRACE_KEY not in policy.spec.keys:
        raise EvaluationError(f"the policy does not observe {TRACE_KEY}, so its goals say nothing of where the gripper "
                              f"goes (it observes {policy.spec.keys}); trace a low_dim, image_proprio or image_relative policy")
    cfg = cfg or EvalConfig()
    policy = with_goal_samples(policy, cfg.goal_samples)
    observer = Observer(policy, cfg)
    eef_cols = policy.spec.columns(TRACE_KEY)
    obj = object_key(policy.env_args)
    if obj is None:
        raise EvaluationError(f"the task {policy.env_args.get('env_name')} has no object to trace goals against")
    env = make_env(policy.env_args, render=observer.render if observer.image else None)
    try:
        raw, rows = env.reset(seed=seed), []
        policy.reset()
        torch.manual_seed(seed)  # as the evaluator seeds a group by its first instance: a 1-env run repeats
        for t in range(steps):
            with precision_autocast(cfg.precision):
                batch, _ = observer.observe([env], [raw])
                action = policy.select_action(batch)[0]
            if t % policy.cfg["horizon"] == 0:  # a new goal was proposed for this step
                candidates, values = policy.last_proposal
                goals = (candidates[0].float() * policy.obs_std + policy.obs_mean).cpu().numpy()
                held = policy.current_goal()[0].cpu().numpy()
                eef, to_object = raw[TRACE_KEY], raw[obj] - raw[TRACE_KEY]
                v = values[0].float().cpu().numpy() if values is not None else np.full(1, np.nan)
                rows.append(GoalStep(t, float(np.linalg.norm(to_object)), float(_cos(goals[:, eef_cols] - eef, to_object).mean()),
                                     float(_cos(held[eef_cols] - eef, to_object)), float(v.max()), float(v.mean())))
            raw = env.step(action)[0]
    finally:
        env.close()
    return rows


def format_trace(rows: list[GoalStep], seed: int) -> str:
    lines = [f"instance {seed}", "",
             "| step | eef to object (cm) | proposed goals toward it (mean cos) | held goal toward it (cos) | V held | V mean |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {r.step} | {100 * r.object_distance:.1f} | {r.proposed_cos:+.2f} | {r.chosen_cos:+.2f} | {r.value_held:.2f} | "
              f"{r.value_mean:.2f} |" for r in rows]
    return "\n".join(lines)
