"""Pictures of a dataset: a demo-length histogram, and Graph Reach paths over the grid."""

from __future__ import annotations

import os

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from iris_vision.data.robomimic_hdf5 import demo_names, read  # noqa: E402


def length_histogram(lengths: np.ndarray, title: str, out: str | os.PathLike) -> None:
    fig, ax = plt.subplots(figsize=(5, 3.2), dpi=120)
    ax.hist(lengths, bins=min(30, max(5, len(lengths) // 3)), color="#4477aa", edgecolor="white")
    ax.axvline(lengths.mean(), color="#cc3311", lw=1.5, label=f"mean {lengths.mean():.0f}")
    ax.set_xlabel("demo length (steps)")
    ax.set_ylabel("demos")
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out, format="png")  # whatever the name ends with (a temporary OUT.partial)
    plt.close(fig)


def graph_reach_paths(f: h5py.File, out: str | os.PathLike, max_demos: int = 250) -> None:
    """Demonstrated agent paths over the 5x5 grid, like Fig. 2 of the IRIS paper."""
    from iris_vision.envs.graph_reach import GOAL, START, grid_points

    fig, ax = plt.subplots(figsize=(4.5, 4.5), dpi=120)
    for name in demo_names(f)[:max_demos]:
        pos = read(f["data"][name]["obs"]["agent_pos"])
        ax.plot(pos[:, 0], pos[:, 1], lw=0.5, alpha=0.35, color="#4477aa")
    pts = grid_points()
    ax.scatter(pts[:, 0], pts[:, 1], s=25, color="black", zorder=3)
    ax.scatter(*START, s=120, marker="s", color="#ee7733", zorder=4, label="start")
    ax.scatter(*GOAL, s=160, marker="*", color="#228833", zorder=4, label="goal")
    ax.set_xlim(-0.3, 4.3)
    ax.set_ylim(-0.3, 4.3)
    ax.set_aspect("equal")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("Graph Reach demonstrations")
    fig.tight_layout()
    fig.savefig(out, format="png")  # whatever the name ends with (a temporary OUT.partial)
    plt.close(fig)
