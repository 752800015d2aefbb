"""Closed-loop episodes with a policy on low-dim observations (Graph Reach, robosuite state).

Episodes run in groups of `num_envs` environments stepped in lockstep, so each policy call is
one batch (the torch seed is set from the group's first episode seed, so results repeat); an episode ends at its first success or at `horizon` steps. Finished environments
keep their last observation in the batch (the policy's batch shape stays fixed) but are not
stepped. Image observations (render -> landmarks) are the evaluator's job (issue 6).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import torch
from tqdm import tqdm

from iris_vision.envs.graph_reach import ENV_TYPE as GRAPH_REACH_TYPE
from iris_vision.envs.graph_reach import GraphReachEnv


@dataclass
class Episode:
    seed: int
    success: bool
    length: int  # steps taken (the success step included)


def make_env(env_args: dict):
    if env_args.get("type") == GRAPH_REACH_TYPE:
        return GraphReachEnv(**env_args.get("env_kwargs", {}))
    from iris_vision.envs.robosuite_env import RobosuiteEnv

    return RobosuiteEnv(env_args)


def _batch(observations: list[dict], keys: list[str]) -> dict[str, np.ndarray]:
    return {k: np.stack([np.asarray(o[k]) for o in observations]) for k in keys}


def run_episodes(policy, env_args: dict, seeds: list[int], horizon: int, num_envs: int = 10,
                 progress: bool = True) -> list[Episode]:
    """One episode per seed; `policy` has reset() and select_action({key: (B, ...)}) -> (B, A)."""
    keys = policy.spec.keys
    episodes: list[Episode] = []
    envs = [make_env(env_args) for _ in range(min(num_envs, len(seeds)))]
    bar = tqdm(total=len(seeds), desc="rollouts", unit="ep", disable=not progress)
    try:
        for start in range(0, len(seeds), len(envs)):
            group = seeds[start:start + len(envs)]
            obs = [env.reset(seed=s) for env, s in zip(envs, group)]
            torch.manual_seed(group[0])  # stochastic policies (goal and action samples) repeat too
            policy.reset()
            done = np.zeros(len(group), bool)
            success = np.zeros(len(group), bool)
            length = np.zeros(len(group), int)
            for _ in range(horizon):
                actions = policy.select_action(_batch(obs, keys))
                for i in np.flatnonzero(~done):
                    obs[i], _, ok, _ = envs[i].step(actions[i])
                    length[i] += 1
                    success[i] = done[i] = ok
                if done.all():
                    break
            episodes += [Episode(s, bool(ok), int(n)) for s, ok, n in zip(group, success, length)]
            bar.update(len(group))
    finally:
        bar.close()
        for env in envs:
            if hasattr(env, "close"):
                env.close()
    return episodes


def summarize(episodes: list[Episode]) -> dict[str, float]:
    """Success rate (%) and mean length over successful episodes (NaN if none succeeded)."""
    ok = [e.length for e in episodes if e.success]
    return {"success_rate": 100.0 * len(ok) / max(len(episodes), 1),
            "mean_success_length": float(np.mean(ok)) if ok else float("nan"), "episodes": float(len(episodes))}


def episodes_as_dicts(episodes: list[Episode]) -> list[dict]:
    return [asdict(e) for e in episodes]
