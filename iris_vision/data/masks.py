"""robomimic filter keys: a seeded train/valid split and the fastest 10 % / 50 % of demos."""

from __future__ import annotations

import numpy as np


def make_masks(names: list[str], lengths: list[int], seed: int = 0, valid_fraction: float = 0.1) -> dict[str, list[str]]:
    n = len(names)
    order = np.random.default_rng(seed).permutation(n)
    n_valid = int(round(n * valid_fraction)) if n > 1 else 0
    valid = sorted(order[:n_valid].tolist())
    train = sorted(order[n_valid:].tolist())
    by_length = sorted(range(n), key=lambda i: (lengths[i], i))  # fastest first; ties by index
    masks = {
        "train": [names[i] for i in train],
        "valid": [names[i] for i in valid],
        "best_10": [names[i] for i in sorted(by_length[: max(1, int(round(n * 0.1)))])],
        "best_50": [names[i] for i in sorted(by_length[: max(1, int(round(n * 0.5)))])],
    }
    return {k: v for k, v in masks.items() if v}
