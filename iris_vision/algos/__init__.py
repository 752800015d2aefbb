"""Offline algorithms: IRIS, its ablations, and the BC / BC-RNN / BCQ baselines, registered by name."""

from iris_vision.algos import bc, bc_rnn, bcq, iris  # noqa: F401  (registration)
from iris_vision.algos.base import ALGOS, PolicyModule, algo_class, load_policy

__all__ = ["ALGOS", "PolicyModule", "algo_class", "load_policy"]
