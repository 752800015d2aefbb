"""Tiny robomimic-layout files for the algorithm tests, written with the project's own writer."""

from __future__ import annotations

import numpy as np

from iris_vision.data.robomimic_hdf5 import Demo, write_dataset
from iris_vision.envs.graph_reach import make_env_args

TINY = {  # small networks: every algorithm trains in a second or two
    "bc": {"actor": {"hidden": [32, 32], "lr": 3e-3}},
    "bc_rnn": {"horizon": 4, "actor": {"lstm_hidden": 32, "lstm_layers": 1, "lr": 3e-3}},
    "bcq": {"actor": {"hidden": [32], "action_samples": 8}, "action_vae": {"hidden": [32, 32], "lr": 3e-3},
            "critic": {"hidden": [32, 32], "target_action_samples": 4, "lr": 3e-3}},
    "iris": {"horizon": 4, "actor": {"lstm_hidden": 32, "lstm_layers": 1, "mlp": [], "lr": 3e-3},
             "goal": {"latent_dim": 2, "hidden": [32, 32], "lr": 3e-3, "num_samples": 6},
             "action_vae": {"hidden": [32, 32], "lr": 3e-3},
             "critic": {"hidden": [32, 32], "target_action_samples": 4, "value_action_samples": 4, "lr": 3e-3,
                        "n_step": 6}},  # longer than the horizon: windows of 6, low level on the first 4
    "iris_no_q": {"horizon": 4, "actor": {"lstm_hidden": 32, "lstm_layers": 1, "mlp": [], "lr": 3e-3},
                  "goal": {"latent_dim": 2, "hidden": [32, 32], "lr": 3e-3}},
    "iris_no_goal_vae": {"horizon": 4, "actor": {"lstm_hidden": 32, "lstm_layers": 1, "mlp": [], "lr": 3e-3},
                         "goal": {"hidden": [32, 32], "lr": 3e-3}},
}


def tiny_config(algo: str, **train) -> dict:
    from iris_common.config import merge
    from iris_vision.algos.config import load_config

    cfg = load_config(algo)
    cfg["algo"] = merge(cfg["algo"], TINY[algo])
    cfg["train"].update({"batch_size": 32, "max_steps": 10, "ckpt_every": 5, "log_every": 5, "precision": "32-true", **train})
    return cfg


def line_demo(n: int, start: float, width: int = 2, last_done: bool = True) -> Demo:
    """obs/agent_pos row t = start + t (every column), action = a smooth function of the state, reward 1 at the end."""
    pos = (start + np.arange(n, dtype=np.float64))[:, None].repeat(width, 1)
    actions = np.stack([np.tanh((pos[:, 0] - 100) / 60), np.sin(pos[:, 0] / 40)], 1)
    rewards = np.zeros(n)
    rewards[-1] = 1.0
    dones = np.zeros(n, np.int64)
    dones[-1] = int(last_done)
    return Demo(actions=actions, rewards=rewards, dones=dones, states=pos.copy(), obs={"agent_pos": pos})


def write_lines(path, lengths=(30, 25, 3), width: int = 2, extra_obs: dict | None = None, attrs: dict | None = None):
    demos = [line_demo(n, 100.0 * i, width) for i, n in enumerate(lengths)]
    for d in demos:
        for k, fn in (extra_obs or {}).items():
            d.obs[k] = fn(len(d))
    names = [f"demo_{i}" for i in range(len(demos))]
    write_dataset(path, demos, make_env_args(), masks={"train": names, "valid": names[:1]})
    if attrs:
        import h5py

        with h5py.File(path, "a") as f:
            f["data"].attrs.update(attrs)
    return path
