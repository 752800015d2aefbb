"""Running beside other processes under Lightning's DDP (landmark pretraining: `--set
trainer.strategy=ddp --set trainer.devices=N`; IRIS training: `--set train.strategy=ddp ...`):
which process may touch the run directory. Here, in the lower package, so that both use it.

Lightning's DDP launcher starts ranks 1..N-1 by running the same command again with LOCAL_RANK set;
torchrun and multi-machine starts set RANK or NODE_RANK. Only global rank 0 makes, locks and writes
the run directory (Lightning already writes checkpoints and logs from rank 0 only); the others
train and read what rank 0 made.
"""

from __future__ import annotations

import os

RANK_VARIABLES = ("RANK", "LOCAL_RANK", "NODE_RANK")


def is_ddp_worker() -> bool:
    """Whether this process is a DDP rank other than global rank 0 (known from the environment
    before any Trainer exists, as the run directory's checks happen first)."""
    return any(int(os.environ.get(k) or 0) > 0 for k in RANK_VARIABLES)
