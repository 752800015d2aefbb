"""Choose the OpenGL backend for off-screen rendering, before mujoco or robosuite is imported.

MuJoCo and PyOpenGL read `MUJOCO_GL` / `PYOPENGL_PLATFORM` once, at import, and robosuite
forces EGL unless told otherwise, so the choice must be made first and only once per process.
Each candidate is probed in a child process: a failed GL initialisation can leave the
parent's PyOpenGL unusable for the next candidate.
"""

from __future__ import annotations

import os
import subprocess
import sys

BACKENDS = ("egl", "osmesa")
APT_FIX = "apt-get update && apt-get install -y libosmesa6 libegl1 libegl-mesa0 libgl1-mesa-dri   (or run ./setup.sh)"

# Creates a tiny GL context and MuJoCo render context, renders nothing: enough to prove the stack loads.
_PROBE = """
import mujoco
ctx = mujoco.GLContext(16, 16)
ctx.make_current()
model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>")
con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
con.free()
ctx.free()
"""


class RenderBackendError(RuntimeError):
    pass


def _env_for(backend: str) -> dict[str, str]:
    return {"MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}


def use_backend(backend: str) -> None:
    """Set a backend already known to work (probed by a parent process) without probing again."""
    os.environ.update(_env_for(backend))


def probe(backend: str, timeout: float = 60.0) -> str | None:
    """Return None if `backend` can render here, else the reason it cannot."""
    env = {**os.environ, **_env_for(backend)}
    try:
        out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"timed out after {timeout:.0f} s"
    if out.returncode == 0:
        return None
    lines = [ln for ln in out.stderr.strip().splitlines() if ln.strip()]
    return lines[-1] if lines else f"exit code {out.returncode}"


def select_backend(requested: str = "auto") -> str:
    """Set MUJOCO_GL / PYOPENGL_PLATFORM for this process and return the backend in use.

    `auto` respects a user-set MUJOCO_GL; otherwise it tries EGL (GPU, or Mesa's llvmpipe on CPU),
    then OSMesa. Raises RenderBackendError naming every backend tried and why it failed.
    """
    if requested not in ("auto", *BACKENDS):
        raise ValueError(f"--backend must be one of auto, {', '.join(BACKENDS)}; got {requested!r}")
    if "mujoco" in sys.modules and not os.environ.get("MUJOCO_GL"):
        raise RenderBackendError(
            "mujoco was imported before an off-screen GL backend was chosen, so it bound to its default "
            "(glfw, which needs a display). Fix: import iris_vision (or call "
            "iris_vision.gl_backend.select_backend()) before mujoco/robosuite, or set MUJOCO_GL=egl."
        )
    if "mujoco" in sys.modules and os.environ.get("MUJOCO_GL"):
        current = os.environ["MUJOCO_GL"]
        if requested not in ("auto", current):
            raise RenderBackendError(
                f"mujoco was already imported with MUJOCO_GL={current}; the backend cannot change to "
                f"{requested} inside this process. Choose the backend before importing mujoco/robosuite."
            )
        return current
    if requested == "auto" and os.environ.get("MUJOCO_GL"):
        candidates = [os.environ["MUJOCO_GL"].lower()]
    elif requested == "auto":
        candidates = list(BACKENDS)
    else:
        candidates = [requested]

    failures = []
    for backend in candidates:
        reason = probe(backend)
        if reason is None:
            use_backend(backend)
            return backend
        failures.append(f"  {backend}: {reason}")
    raise RenderBackendError(
        "No off-screen OpenGL backend works on this machine. Tried:\n"
        + "\n".join(failures)
        + f"\nFix: {APT_FIX}\nor set MUJOCO_GL to a backend that works (egl, osmesa)."
    )


def ensure_backend() -> str:
    """Called by every module that imports mujoco, before it does: pick `auto` unless a script
    (--backend) or the user (MUJOCO_GL) already chose."""
    return os.environ["MUJOCO_GL"] if os.environ.get("MUJOCO_GL") else select_backend("auto")
