import hashlib
import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

from iris_vision.gl_backend import ensure_backend  # noqa: E402

ensure_backend()


def sha256(path: os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.fixture(scope="session")
def lift_env_args():
    from iris_vision.envs.robosuite_env import make_env_args

    return make_env_args("lift")


@pytest.fixture(scope="session")
def random_lift_file(tmp_path_factory, lift_env_args):
    """Two short random-action Lift demos with states and model_file (no next_obs)."""
    from iris_vision.data.collect_random import random_demo
    from iris_vision.data.robomimic_hdf5 import write_dataset
    from iris_vision.envs.robosuite_env import RobosuiteEnv

    env = RobosuiteEnv(lift_env_args)
    demos = [random_demo(env, steps=12, seed=s) for s in (0, 1)]
    env.close()
    path = tmp_path_factory.mktemp("data") / "random_lift.hdf5"
    write_dataset(path, demos, lift_env_args, masks={"train": ["demo_0"], "valid": ["demo_1"]})
    return path
