import os
import subprocess
import sys

import pytest

from iris_vision.gl_backend import probe, select_backend


def test_this_machine_has_a_working_backend():
    assert probe("egl") is None or probe("osmesa") is None


def test_unknown_backend_is_rejected():
    with pytest.raises(ValueError, match="auto, egl, osmesa"):
        select_backend("vulkan")


def test_failure_names_each_backend_and_the_fix():
    """A user-chosen backend that cannot work here (glfw needs a display) fails with a clear message."""
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["MUJOCO_GL"] = "glfw"
    code = "from iris_vision.gl_backend import select_backend; select_backend('auto')"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode != 0
    assert "Tried:" in out.stderr and "glfw:" in out.stderr and "apt-get install" in out.stderr


def test_mujoco_imported_first_is_a_clear_error():
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    code = "import mujoco\nfrom iris_vision.gl_backend import ensure_backend\nensure_backend()"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode != 0
    assert "imported before an off-screen GL backend was chosen" in out.stderr and "MUJOCO_GL=egl" in out.stderr
