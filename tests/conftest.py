import hashlib
import os
from pathlib import Path

import h5py
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]

from iris_vision.gl_backend import ensure_backend  # noqa: E402

ensure_backend()

# Lightning (through torch's triton) segfaults when first imported after this process has rendered
# with GL; tests render in-process and train landmarks in-process, so import it before any frame.
import lightning  # noqa: E402, F401


def sha256(path: os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


@pytest.fixture(scope="session")
def lift_env_args():
    from iris_vision.envs.robosuite_tasks import make_env_args

    return make_env_args("lift")


@pytest.fixture(scope="session")
def random_lift_file(tmp_path_factory, lift_env_args):
    """Two short random-action Lift demos with states, model_file, final_state and next_obs, as collect writes them."""
    from iris_vision.data.robomimic_hdf5 import write_dataset
    from iris_vision.demos.random_policy import random_demo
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
    from iris_vision.scripts import render_images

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


# --- real processes: the fault-injection tests find and watch a script's workers through /proc ----
def children(pid: int) -> list[int]:
    """Pids of the live processes whose parent is `pid` (a script's workers)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()  # after "(comm)": state, ppid, ...
        except OSError:  # it exited while we looked
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(stat.parent.name))
    return found


def workers(pid: int) -> list[int]:
    """The multiprocessing workers among a process's children (not its resource tracker, also spawned)."""
    found = []
    for child in children(pid):
        try:
            if b"spawn_main" in (Path("/proc") / str(child) / "cmdline").read_bytes():
                found.append(child)
        except OSError:
            continue
    return found


def state(pid: int) -> str | None:
    """A process's state letter (R running, S waiting, Z exited, ...), None when it is gone."""
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return None


def alive(pid: int) -> bool:
    """Whether `pid` is a running process (a zombie, exited but not yet reaped, runs nothing)."""
    return state(pid) not in (None, "Z")


def wait_for(condition, timeout: float, what: str, proc=None) -> None:
    """Poll `condition()` until true; fail after `timeout` s, or at once if `proc` exited meanwhile."""
    import time

    deadline = time.time() + timeout
    while not condition():
        assert proc is None or proc.poll() is None, f"the process exited (status {proc.returncode}) before {what}"
        assert time.time() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)
