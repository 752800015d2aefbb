import hashlib
import os
import sys
from pathlib import Path

import h5py
import numpy as np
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
    """Two short random-action Lift demos with states, model_file, final_state and next_obs, as collect writes them."""
    from iris_vision.data.collect_random import random_demo
    from iris_vision.data.robomimic_hdf5 import write_dataset
    from iris_vision.envs.robosuite_env import RobosuiteEnv

    env = RobosuiteEnv(lift_env_args)
    demos = [random_demo(env, steps=12, seed=s) for s in (0, 1)]
    env.close()
    path = tmp_path_factory.mktemp("data") / "random_lift.hdf5"
    write_dataset(path, demos, lift_env_args, masks={"train": ["demo_0"], "valid": ["demo_1"]})
    return path


@pytest.fixture(scope="session")
def rendered_lift_file(random_lift_file, tmp_path_factory):
    """random_lift_file with 128x128 frontview frames, made by scripts/render_images.py."""
    import render_images

    out = tmp_path_factory.mktemp("render") / "frames.hdf5"
    before = sha256(random_lift_file)
    assert render_images.main(["--dataset", str(random_lift_file), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    assert sha256(random_lift_file) == before, "the input file was modified"
    return out


def contents(path):
    """Every dataset and attribute of a file, for equality checks."""
    out = {}
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            out[name + "/@attrs"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in obj.attrs.items()}
            if isinstance(obj, h5py.Dataset):
                out[name] = obj[()]
        f.visititems(visit)
        out["/@attrs"] = dict(f.attrs)
    return out


def assert_same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], np.ndarray):
            assert np.array_equal(a[k], b[k]), k
        else:
            assert a[k] == b[k], k
