"""Offline algorithms: IRIS, its ablations, and the BC / BC-RNN / BCQ baselines.

ALGOS is their one registry, by name. The training script's --algo choices, an experiment's
`algos:`, the training configs (configs/iris/<name>.yaml, their `derive:`, a task file's `algos:`)
and checkpoint loading all read it. It names each class by module instead of importing it, so that
reading it costs no torch import (a script's --help, an experiment refused before anything runs);
algo_class imports the one asked for.
"""

from __future__ import annotations

import importlib
from typing import Any

ALGOS: dict[str, str] = {  # name -> "module:class"
    "iris": "iris_vision.algos.iris:IRIS",
    "iris_no_q": "iris_vision.algos.iris:IRISNoQ",
    "iris_no_goal_vae": "iris_vision.algos.iris:IRISNoGoalVAE",
    "bc": "iris_vision.algos.bc:BC",
    "bc_rnn": "iris_vision.algos.bc_rnn:BCRNN",
    "bcq": "iris_vision.algos.bcq:BCQ",
}


def check_algo(name: str, where: str | None = None) -> str:
    """`name` when it is registered, else a one-line ValueError naming `where` (a file and key) and the choices."""
    if name not in ALGOS:
        prefix = f"{where}: " if where else ""
        raise ValueError(f"{prefix}unknown algorithm {name!r}; fix: choose among {', '.join(ALGOS)}")
    return name


def algo_class(name: str) -> type:
    """The registered algorithm's class, a PolicyModule subclass (its module imported on first use). Typed
    `type` alone: naming PolicyModule here would import algos/base.py, which imports this registry."""
    module, cls = ALGOS[check_algo(name)].split(":")
    return getattr(importlib.import_module(module), cls)


def __getattr__(name: str) -> Any:
    # PolicyModule and load_policy stay importable from here, as before the registry went light; they
    # import torch, so only when asked for.
    if name in ("PolicyModule", "load_policy"):
        return getattr(importlib.import_module("iris_vision.algos.base"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ALGOS", "PolicyModule", "algo_class", "check_algo", "load_policy"]
