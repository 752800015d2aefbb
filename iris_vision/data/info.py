"""Summary statistics of a robomimic-layout dataset: lengths, strategies, injected suboptimality."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import h5py
import numpy as np

from iris_vision.data.robomimic_hdf5 import demo_names, read_env_args, read_masks

# Per-demo counters the scripted demonstrators record (absent from files others wrote).
INJECTED = ("detours", "pause_steps", "regrasps", "drift_steps", "detour_rows")


@dataclass
class DatasetInfo:
    env_name: str
    lengths: np.ndarray
    strategies: Counter = field(default_factory=Counter)
    injected: dict[str, int] = field(default_factory=dict)
    masks: dict[str, int] = field(default_factory=dict)

    def lines(self) -> list[str]:
        n, L = len(self.lengths), self.lengths
        out = [
            f"env: {self.env_name}",
            f"demos: {n}   transitions: {int(L.sum())}",
            f"length: mean {L.mean():.1f}  std {L.std():.1f}  min {L.min()}  max {L.max()}",
        ]
        if self.strategies:
            out.append("strategies: " + ", ".join(f"{k} {v}" for k, v in sorted(self.strategies.items())))
        if self.injected:
            out.append("injected (totals): " + ", ".join(f"{k} {v}" for k, v in self.injected.items()))
        if self.masks:
            out.append("filter keys: " + ", ".join(f"{k} ({v})" for k, v in sorted(self.masks.items())))
        return out


def dataset_info(f: h5py.File) -> DatasetInfo:
    names = demo_names(f)
    lengths = np.array([len(f["data"][n]["actions"]) for n in names])
    strategies, injected = Counter(), Counter()
    for n in names:
        attrs = f["data"][n].attrs
        if "strategy" in attrs:
            strategies[str(attrs["strategy"])] += 1
        for key in INJECTED:
            if key in attrs:
                injected[key] += int(attrs[key])
    return DatasetInfo(
        env_name=read_env_args(f)["env_name"], lengths=lengths, strategies=strategies, injected=dict(injected),
        masks={k: len(v) for k, v in read_masks(f).items()},
    )
