"""An experiment's report: Table I (mean +- std over seeds), the dataset-size study (table and plot), learning curves
and, for Graph Reach, rollout paths over the demonstrations (the paper's Fig. 4).

Reads the run directory `scripts/run_experiment.py` writes:

    RUN/experiment.yaml                                 the experiment config, as run
    RUN/<subset>/<algo>/seed_<s>/final/metrics.json     the selected checkpoint on the full evaluation
    RUN/<subset>/<algo>/seed_<s>/final/traces.npz       positions per step of those episodes
    RUN/<subset>/<algo>/seed_<s>/eval/step_<k>.eval/metrics.json   training-time evaluations
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

from iris_vision.eval.config import eval_config, selection_config  # noqa: E402
from iris_vision.eval.metrics import GAMMA  # noqa: E402

SUBSET_NAMES = {"best_10": "best 10 %", "best_50": "best 50 %", "train": "train split", "all": "all"}


def subset_dir(filter_key: str | None) -> str:
    return "all" if filter_key in (None, "none") else str(filter_key)


@dataclass
class Run:
    subset: str
    algo: str
    seed: int
    path: Path
    final: dict | None = None  # final/metrics.json
    curve: list[tuple[int, float]] = field(default_factory=list)  # (step, success %) of training-time evaluations


def find_runs(run_dir: str | os.PathLike) -> list[Run]:
    runs = []
    for seed_dir in sorted(Path(run_dir).glob("*/*/seed_*")):
        if not seed_dir.is_dir():  # seed_<k>.lock beside it: that run is in progress
            continue
        subset, algo = seed_dir.parent.parent.name, seed_dir.parent.name
        run = Run(subset, algo, int(seed_dir.name.split("_", 1)[1]), seed_dir)
        final = seed_dir / "final" / "metrics.json"
        if final.exists():
            run.final = json.loads(final.read_text())
        for m in seed_dir.glob("eval/step_*.eval/metrics.json"):
            step = int(re.match(r"step_(\d+)", m.parent.name).group(1))
            run.curve.append((step, float(json.loads(m.read_text())["success_rate"])))
        run.curve.sort()
        runs.append(run)
    return runs


def _mean_std(values: list[float | None], fmt: str = "{:.1f}") -> str:
    v = np.array([x for x in values if x is not None and not np.isnan(x)], float)
    if len(v) == 0:
        return "–"
    return f"{fmt.format(v.mean())} ± {fmt.format(v.std())}" if len(v) > 1 else fmt.format(v[0])


def _ordered(runs: list[Run], key: str, order: list[str]) -> list[str]:
    seen = list(dict.fromkeys(getattr(r, key) for r in runs))
    return [x for x in order if x in seen] + [x for x in seen if x not in order]


def dataset_row(dataset: str | os.PathLike, filter_key: str | None) -> str:
    """The demonstrations as a Table I row: 100 % success, their mean length and task return."""
    from iris_vision.data.robomimic_hdf5 import demo_names, read_masks

    with h5py.File(dataset, "r") as f:
        names = read_masks(f)[filter_key] if filter_key not in (None, "all") else demo_names(f)
        lengths = np.array([int(f["data"][n].attrs["num_samples"]) for n in names])
    returns = GAMMA**lengths / (1 - GAMMA)
    return (f"| dataset ({len(lengths)} demos) | 100 | {lengths.mean():.0f} ± {lengths.std():.0f} | "
            f"{returns.mean():.1f} ± {returns.std():.1f} | – |")


def table_one(runs: list[Run], subset: str, algos: list[str]) -> list[str]:
    lines = ["| model | success % | length (successful) | task return | seeds |", "|---|---|---|---|---|"]
    for algo in algos:
        done = [r.final for r in runs if r.subset == subset and r.algo == algo and r.final]
        if not done:
            continue
        errors = sum(m.get("errors", 0) for m in done)
        lines.append(f"| {algo} | {_mean_std([m['success_rate'] for m in done])} | "
                     f"{_mean_std([m['mean_success_length'] for m in done], '{:.0f}')} | "
                     f"{_mean_std([m['task_return'] for m in done])} | {len(done)}"
                     + (f" ({errors} episode errors)" if errors else "") + " |")
    return lines


def subset_label(subset: str, counts: dict[str, int], sep: str = " ") -> str:
    return SUBSET_NAMES.get(subset, subset) + (f"{sep}({counts[subset]} demos)" if subset in counts else "")


def subset_table(runs: list[Run], subsets: list[str], algos: list[str], counts: dict[str, int]) -> list[str]:
    lines = ["| model | " + " | ".join(subset_label(s, counts) for s in subsets) + " |", "|---" * (len(subsets) + 1) + "|"]
    for algo in algos:
        cells = [_mean_std([r.final["success_rate"] for r in runs if r.subset == s and r.algo == algo and r.final])
                 for s in subsets]
        lines.append(f"| {algo} | " + " | ".join(cells) + " |")
    return lines


def demo_counts(dataset: str | os.PathLike | None, subsets: list[str]) -> dict[str, int]:
    """Demos per subset (its filter key; "all": every demo) of the dataset, for the plot's labels; {} without it."""
    from iris_vision.data.robomimic_hdf5 import demo_names, read_masks

    if not dataset or not Path(dataset).exists():
        return {}
    with h5py.File(dataset, "r") as f:
        masks = read_masks(f)
        return {s: len(demo_names(f) if s == "all" else masks[s]) for s in subsets if s == "all" or s in masks}


def dataset_size_plot(runs: list[Run], subsets: list[str], algos: list[str], counts: dict[str, int], out: Path) -> bool:
    """Success % per subset (smallest first), mean +- std over seeds and each seed as a dot: the paper's Fig. 5."""
    order = sorted(subsets, key=lambda s: counts.get(s, float("inf")))
    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=120)
    drawn = False
    for i, algo in enumerate(algos):
        colour = plt.cm.tab10(i % 10)
        xs, means, stds = [], [], []
        for x, s in enumerate(order):
            rates = [r.final["success_rate"] for r in runs if r.subset == s and r.algo == algo and r.final]
            if rates:
                ax.scatter([x + 0.06 * (i - (len(algos) - 1) / 2)] * len(rates), rates, color=colour, s=9, alpha=0.5)
                xs.append(x)
                means.append(np.mean(rates))
                stds.append(np.std(rates))
        if xs:
            ax.errorbar(xs, means, yerr=stds, color=colour, lw=1.8, marker="o", ms=4, capsize=3, label=algo)
            drawn = True
    if drawn:
        ax.set_xticks(range(len(order)), [subset_label(s, counts, "\n") for s in order])
        ax.set_ylabel("success % (test, mean ± std over seeds)")
        ax.set_ylim(-3, 103)
        ax.legend(fontsize=7)
        ax.set_title("dataset size")
        fig.tight_layout()
        fig.savefig(out)
    plt.close(fig)
    return drawn


def learning_curves(runs: list[Run], subset: str, algos: list[str], out: Path) -> bool:
    fig, ax = plt.subplots(figsize=(6, 3.6), dpi=120)
    drawn = False
    for i, algo in enumerate(algos):
        curves = [r.curve for r in runs if r.subset == subset and r.algo == algo and r.curve]
        if not curves:
            continue
        colour = plt.cm.tab10(i % 10)
        for c in curves:
            ax.plot(*zip(*c), color=colour, lw=0.6, alpha=0.35)
        steps = sorted(set(s for c in curves for s, _ in c))
        mean = [np.mean([v for c in curves for s, v in c if s == step]) for step in steps]
        label = f"{algo} ({len(curves)} seed{'s' if len(curves) > 1 else ''})"
        ax.plot(steps, mean, color=colour, lw=1.8, marker="o", ms=3, label=label)
        drawn = True
    if drawn:
        ax.set_xlabel("gradient steps")
        ax.set_ylabel("success % (training-time evaluation)")
        ax.set_ylim(-3, 103)
        ax.legend(fontsize=7)
        ax.set_title(f"learning curves ({SUBSET_NAMES.get(subset, subset)})")
        fig.tight_layout()
        fig.savefig(out)
    plt.close(fig)
    return drawn


def graph_reach_paths(runs: list[Run], dataset: str | os.PathLike, subset: str, algos: list[str], out: Path,
                      max_paths: int = 20) -> bool:
    """One panel per model: its rollout paths (first seed) over the demonstrations, like the paper's Fig. 4."""
    from iris_common.hdf5 import read
    from iris_vision.data.robomimic_hdf5 import demo_names
    from iris_vision.envs.graph_reach import GOAL, START, grid_points
    from iris_vision.eval.evaluate import read_traces

    panels = []
    for algo in algos:
        run = next((r for r in sorted(runs, key=lambda r: r.seed) if r.subset == subset and r.algo == algo
                    and (r.path / "final" / "traces.npz").exists()), None)
        if run is not None:
            panels.append((algo, run, read_traces(run.path / "final" / "traces.npz")[1]))
    if not panels:
        return False
    with h5py.File(dataset, "r") as f:
        demos = [read(f["data"][n]["obs"]["agent_pos"]) for n in demo_names(f)[:250]]  # a damaged chunk: one line
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.3 * rows + 0.3), dpi=120, squeeze=False)
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    for ax, (algo, run, traces) in zip(axes.flat, panels):
        for d in demos:
            ax.plot(d[:, 0], d[:, 1], lw=0.4, alpha=0.25, color="#9aaabb")
        for t in list(traces.values())[:max_paths]:
            ax.plot(t[:, 0], t[:, 1], lw=0.9, alpha=0.8, color="#cc3311")
        pts = grid_points()
        ax.scatter(pts[:, 0], pts[:, 1], s=12, color="black", zorder=3)
        ax.scatter(*START, s=60, marker="s", color="#ee7733", zorder=4)
        ax.scatter(*GOAL, s=90, marker="*", color="#228833", zorder=4)
        length = run.final["mean_success_length"]
        ax.set_title(f"{algo}: {run.final['success_rate']:.0f} %" + (f", {length:.0f} steps" if length else ""), fontsize=8)
        ax.set_xlim(-0.3, 4.3)
        ax.set_ylim(-0.3, 4.3)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("Graph Reach: rollouts (red), demos (grey)", fontsize=9)  # fits one 3.2-inch panel
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return True


def selection_rule(cfg: dict) -> str:
    """The experiment's checkpoint rule in words, with the instances the selection was scored on.
    An experiment.yaml from before `select` existed used best.ckpt whenever eval_every > 0."""

    select = cfg.get("select") or ("best" if cfg.get("eval_every") else "final")
    if select != "best":
        return "its final checkpoint"
    selection = selection_config(("train_eval", cfg.get("train_eval")))
    first, n = selection.seed, selection.episodes
    return (f"the best of its checkpoints saved every {cfg['eval_every']} steps, scored by a training-time evaluation on "
            f"{n} episodes (seeds {first}–{first + n - 1})")


def algo_settings(cfg: dict) -> str:
    """The experiment's per-algorithm evaluation settings (algo_eval) as a sentence, e.g. ` Evaluated with, per
    algorithm, iris: goal_samples 10.`, for the algorithms it ran; empty when they have none."""
    parts = [f"{algo}: " + ", ".join(f"{k} {v}" for k, v in section.items())
             for algo, section in (cfg.get("algo_eval") or {}).items() if section and algo in cfg.get("algos", [])]
    return f" Evaluated with, per algorithm, {'; '.join(parts)}." if parts else ""


def selected_steps(runs: list[Run], subset: str, algos: list[str]) -> str:
    """Which step each seed's tested checkpoint came from, e.g. `iris: 20, 10 (seeds 0, 1)`."""
    parts = []
    for algo in algos:
        done = sorted((r for r in runs if r.subset == subset and r.algo == algo and r.final), key=lambda r: r.seed)
        if done and any(r.final.get("checkpoint_step") is not None for r in done):
            steps = ", ".join(str(r.final.get("checkpoint_step") or "?") for r in done)
            parts.append(f"{algo}: {steps} (seed{'s' if len(done) > 1 else ''} {', '.join(str(r.seed) for r in done)})")
    return "; ".join(parts)


def make_report(run_dir: str | os.PathLike) -> Path:
    """Write RUN/report.md (and the PNGs it links); returns the markdown path."""
    from iris_common.files import atomic_output
    from iris_vision.envs.graph_reach import ENV_NAME

    run_dir = Path(run_dir)
    cfg_path = run_dir / "experiment.yaml"
    if not cfg_path.exists():
        raise FileNotFoundError(f"{cfg_path}: not an experiment directory (made by scripts/run_experiment.py)")
    cfg = yaml.safe_load(cfg_path.read_text())
    runs = find_runs(run_dir)
    if not any(r.final for r in runs):
        raise FileNotFoundError(f"{run_dir}: no finished runs (no */*/seed_*/final/metrics.json yet)")
    algos = _ordered(runs, "algo", list(cfg.get("algos", [])))
    subsets = _ordered(runs, "subset", [subset_dir(s) for s in cfg.get("subsets", [])])
    main = next((s for s in ("train", "all") if s in subsets), subsets[0])
    dataset = cfg.get("dataset")
    test = eval_config(("final_eval", cfg.get("final_eval")))
    first, episodes = test.seed, test.episodes
    # The horizon each run recorded: the protocol is one per task, so a table that mixes horizons says so.
    horizons = sorted({r.final["horizon"] for r in runs if r.final and r.final.get("horizon") is not None})
    horizon = (f"horizon {horizons[0]} steps" if len(horizons) == 1 else "horizon not recorded" if not horizons else
               f"horizons {', '.join(map(str, horizons))} steps (they differ between runs)")
    steps = selected_steps(runs, main, algos)
    lines = [f"# {cfg.get('name', run_dir.name)}", "",
             f"Dataset `{dataset}` ({cfg.get('obs', 'low_dim')} observations). Selection rule, the same for every row: "
             f"each run is tested with {selection_rule(cfg)}. "
             f"Test: {episodes} fixed instances (seeds {first}–{first + episodes - 1}), {horizon}; "
             "mean ± std (population) over seeds. "
             "Task return: mean of 0.999^T / (1 − 0.999) for a success at step T, 0 for a failure."
             + algo_settings(cfg), "",
             f"## Table I ({SUBSET_NAMES.get(main, main)})", "", *table_one(runs, main, algos)]
    if dataset and Path(dataset).exists():
        with h5py.File(dataset, "r") as f:
            is_gr = json.loads(f["data"].attrs["env_args"])["env_name"] == ENV_NAME
        lines.append(dataset_row(dataset, None if main == "all" else main))
    else:
        is_gr = False
    if steps:
        lines += ["", f"Tested checkpoints (gradient step per seed): {steps}."]
    if len(subsets) > 1:
        counts = demo_counts(dataset, subsets)
        lines += ["", "## Dataset size (success %)", "", *subset_table(runs, subsets, algos, counts)]
        if dataset_size_plot(runs, subsets, algos, counts, run_dir / "dataset_size.png"):
            lines += ["", "![dataset size](dataset_size.png)"]
    if learning_curves(runs, main, algos, run_dir / "learning_curves.png"):
        lines += ["", "## Learning curves", "", "![learning curves](learning_curves.png)"]
    if is_gr and graph_reach_paths(runs, dataset, main, algos, run_dir / "graph_reach_paths.png"):
        lines += ["", "## Rollout paths", "", "![Graph Reach rollouts](graph_reach_paths.png)"]
    missing = [f"{r.subset}/{r.algo}/seed_{r.seed}" for r in runs if not r.final]
    if missing:
        lines += ["", f"Unfinished runs (not in the tables): {', '.join(missing)}"]
    out = run_dir / "report.md"
    with atomic_output(out) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return out
