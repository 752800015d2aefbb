"""Graph Reach, the IRIS paper's 2-D navigation task.

A point agent moves on the plane [0, 4] x [0, 4] over a 5x5 grid of points. It starts at the
middle of the left column and must reach the middle of the right column; the straight central
line between them is the fast route. An action in [-1, 1]^2 moves the agent by at most
`MAX_STEP` per axis. Success: within `GOAL_RADIUS` of the goal.
"""

from __future__ import annotations

import numpy as np

GRID = 5
START = np.array([0.0, 2.0])
GOAL = np.array([4.0, 2.0])
MAX_STEP = 0.0029  # world units per step at full action (sets the mean demo length near the paper's 3844)
GOAL_RADIUS = 0.1
ENV_NAME = "GraphReach"
ENV_TYPE = 100  # not a robomimic type: this project's own environment
LOW_DIM_KEYS = ("agent_pos",)
TRACE_KEY = "agent_pos"


def grid_points() -> np.ndarray:
    """The 25 grid points, (25, 2), row-major in y then x."""
    ys, xs = np.mgrid[0:GRID, 0:GRID]
    return np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float64)


def make_env_args() -> dict:
    return {"env_name": ENV_NAME, "type": ENV_TYPE, "env_kwargs": {"max_step": MAX_STEP, "goal_radius": GOAL_RADIUS}}


class GraphReachEnv:
    """Gym-like: reset(seed) -> obs, step(action) -> (obs, reward, success, info), render() -> RGB."""

    def __init__(self, max_step: float = MAX_STEP, goal_radius: float = GOAL_RADIUS, image_size: int = 64):
        self.max_step = max_step
        self.goal_radius = goal_radius
        self.image_size = image_size
        self.pos = START.copy()

    @property
    def action_dim(self) -> int:
        return 2

    def reset(self, seed: int | None = None) -> dict[str, np.ndarray]:
        # Start and goal are fixed, as in the paper; the seed is accepted for a uniform interface.
        self.pos = START.copy()
        return self.observation()

    def observation(self) -> dict[str, np.ndarray]:
        return {"agent_pos": self.pos.copy()}

    def is_success(self) -> bool:
        return bool(np.linalg.norm(self.pos - GOAL) <= self.goal_radius)

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, dict]:
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self.pos = np.clip(self.pos + action * self.max_step, 0.0, GRID - 1.0)
        success = self.is_success()
        return self.observation(), float(success), success, {"success": success}

    def get_state(self) -> np.ndarray:
        return self.pos.copy()

    def set_state(self, state: np.ndarray) -> None:
        self.pos = np.asarray(state, dtype=np.float64).copy()

    def reset_to(self, model_file: str | None, state: np.ndarray) -> None:
        """The robosuite-style reset; there is no model to load."""
        self.set_state(state)

    def close(self) -> None:
        """Nothing to release (drawn in numpy); every environment has close()."""

    @property
    def rerenders(self) -> int:
        return 0  # drawn in numpy: no GL read-back to go wrong

    @property
    def read_back_s(self) -> float:
        return 0.0  # drawn in numpy: nothing to read back

    def render(self) -> np.ndarray:
        """An upright (size, size, 3) uint8 picture: grey grid points, green goal, red agent."""
        s = self.image_size
        img = np.full((s, s, 3), 245, np.uint8)
        yy, xx = np.mgrid[0:s, 0:s]

        def disc(p, radius_px, color):
            # world y up, image rows down
            cx, cy = (p[0] + 0.5) / GRID * s, (GRID - 0.5 - p[1]) / GRID * s
            img[(xx - cx) ** 2 + (yy - cy) ** 2 <= radius_px**2] = color

        for p in grid_points():
            disc(p, max(1.0, s / 64), (150, 150, 150))
        disc(GOAL, self.goal_radius / GRID * s + 1, (40, 170, 60))
        disc(self.pos, max(2.0, s / 32), (210, 40, 40))
        return img
