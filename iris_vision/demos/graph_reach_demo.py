"""Graph Reach demonstrations as in the IRIS paper: a random connected path over the grid from
start to goal, followed with noisy, random-magnitude actions. Paths that leave the central line
take longer detours before rejoining it, so lengths spread widely around a fast core."""

from __future__ import annotations

import numpy as np

from iris_vision.data.robomimic_hdf5 import Demo
from iris_vision.envs.graph_reach import GOAL, GRID, START, GraphReachEnv


def sample_path(rng: np.random.Generator, stay_central: float = 0.4) -> list[np.ndarray]:
    """Grid nodes from START to GOAL. For each inner column a row is drawn (the central row with
    probability `stay_central`, else any); consecutive columns are joined vertically then across."""
    rows = [int(START[1])]
    for _ in range(1, GRID - 1):
        rows.append(int(START[1]) if rng.random() < stay_central else int(rng.integers(0, GRID)))
    rows.append(int(GOAL[1]))
    nodes = [START.copy()]
    for x, (r0, r1) in enumerate(zip(rows[:-1], rows[1:])):
        step = 1 if r1 > r0 else -1
        nodes += [np.array([float(x), float(r)]) for r in range(r0 + step, r1 + step, step)] if r1 != r0 else []
        nodes.append(np.array([float(x + 1), float(r1)]))
    return nodes


def graph_reach_demo(env: GraphReachEnv, seed: int, max_steps: int = 40000) -> Demo | None:
    """One demonstration, or None if it did not reach the goal within `max_steps`."""
    rng = np.random.default_rng(seed)
    path = sample_path(rng)
    env.reset(seed=seed)
    noise = rng.uniform(0.1, 0.4)
    states, actions, obs = [], [], []
    waypoint, magnitude = 1, rng.uniform(0.3, 1.0)
    for _ in range(max_steps):
        if np.linalg.norm(path[waypoint] - env.pos) < 0.05 and waypoint < len(path) - 1:
            waypoint += 1
        delta = path[waypoint] - env.pos
        if rng.random() < 0.01:  # speed changes now and then
            magnitude = rng.uniform(0.3, 1.0)
        direction = delta / max(np.linalg.norm(delta), 1e-9)
        action = np.clip(direction * magnitude + rng.normal(0, noise, 2), -1, 1)
        states.append(env.get_state())
        obs.append(env.observation()["agent_pos"])
        _, _, success, _ = env.step(action)
        actions.append(action)
        if success:
            n = len(actions)
            rewards = np.zeros(n)
            rewards[-1] = 1.0
            detour = int(sum(abs(a[1] - b[1]) for a, b in zip(path[:-1], path[1:])))
            return Demo(
                actions=np.asarray(actions), rewards=rewards, dones=rewards.astype(np.int64), states=np.asarray(states),
                obs={"agent_pos": np.asarray(obs)},
                # next_obs[t] = obs[t+1], the last from the final (goal) state: robomimic's layout
                next_obs={"agent_pos": np.asarray(obs[1:] + [env.observation()["agent_pos"]])},
                attrs={"strategy": "central" if detour == 0 else "detour", "detour_rows": detour,
                       "path": np.asarray(path), "noise_scale": noise, "seed": seed, "final_state": env.get_state()},
            )
    return None
