"""The paper's Table I metrics over a set of evaluated episodes (docs/design.md, Evaluation protocol).

success rate (%)          successful episodes / all episodes
mean success length       steps to success, averaged over successful episodes only
task return               mean over *all* episodes of gamma^T / (1 - gamma) for a success at step T, 0 for a failure

The return is the discounted value of a sparse task reward that, once reached, pays 1 forever: an
episode that succeeds at step T is worth gamma^T + gamma^(T+1) + ... = gamma^T / (1 - gamma).
With gamma = 0.999 a success at step 622 is worth 536.7; the paper's Lift row (622 +- 192 steps,
return 546) is higher because gamma^T is convex, so spread lengths average above gamma^mean.

An episode that raised or whose worker died is an *error*: it counts in the denominator of the
success rate (it did not succeed) and is reported by number, never silently dropped.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

GAMMA = 0.999


@dataclass
class EpisodeResult:
    index: int  # position in the evaluation (episode i uses seed base + i)
    seed: int
    success: bool
    length: int  # steps taken, the success step included
    wall_s: float = 0.0
    error: str | None = None  # why the episode did not finish (exception or dead worker); None when it ran

    def to_dict(self) -> dict:
        return {**asdict(self), "return": episode_return(self.success, self.length)}


def episode_return(success: bool, length: int, gamma: float = GAMMA) -> float:
    """gamma^T / (1 - gamma) for a success at step T; 0 for a failure."""
    return float(gamma**length / (1.0 - gamma)) if success else 0.0


def summarize(episodes: list[EpisodeResult], wall_s: float | None = None, gamma: float = GAMMA) -> dict[str, float]:
    """Table I numbers (NaN mean length when nothing succeeded), error count, and throughput when `wall_s` is given."""
    n = len(episodes)
    if n == 0:
        raise ValueError("no episodes to summarize")
    ok = [e.length for e in episodes if e.success and e.error is None]
    steps = sum(e.length for e in episodes)
    out = {
        "success_rate": 100.0 * len(ok) / n,
        "mean_success_length": float(np.mean(ok)) if ok else float("nan"),
        "task_return": float(np.mean([episode_return(e.success and e.error is None, e.length, gamma) for e in episodes])),
        "episodes": n,
        "errors": sum(e.error is not None for e in episodes),
        "env_steps": steps,
    }
    if wall_s is not None:
        out["wall_s"] = float(wall_s)
        out["env_steps_per_s"] = steps / wall_s if wall_s > 0 else float("nan")
    return out


def length_text(m: dict) -> str:
    """The mean successful length, or a dash when nothing succeeded (NaN)."""
    length = m["mean_success_length"]
    return "–" if length != length else f"{length:.0f}"


def one_line(m: dict) -> str:
    """`success 81.0% | length 312 | return 730.1 | 100 episodes | 0 errors | 152 steps/s | 4.0 min`"""
    parts = [f"success {m['success_rate']:.1f}%", f"length {length_text(m)}", f"return {m['task_return']:.1f}",
             f"{m['episodes']} episodes", f"{m['errors']} errors" + (" (SEE metrics.json)" if m["errors"] else "")]
    if "env_steps_per_s" in m:
        parts += [f"{m['env_steps_per_s']:.0f} steps/s", f"{m['wall_s'] / 60:.1f} min"]
    return " | ".join(parts)
