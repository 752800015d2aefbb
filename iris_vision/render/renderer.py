"""Off-screen frames of a MuJoCo scene: one renderer for dataset replay and live rollouts alike.

The renderer owns a *render model* compiled from the scene XML (optionally with simplified
visual meshes) and mirrors a physics model into it before each frame: joint positions, mocap
poses and the colours robosuite changes at run time. Kinematics alone places every geom, so a
frame depends only on the state, whichever path produced it.
"""

from __future__ import annotations

import atexit
import time
from dataclasses import asdict, dataclass

import numpy as np

from iris_vision.gl_backend import ensure_backend

ensure_backend()  # MUJOCO_GL must be set before mujoco is imported

import mujoco  # noqa: E402

from iris_vision.render.fast_meshes import MeshQuality, simplify_model_xml  # noqa: E402

# robosuite's off-screen context: collision geoms (group 0) hidden, visual (1) and group 2 shown.
GEOM_GROUPS = (0, 1, 1, 0, 0, 0)
HIDDEN_GROUP = 3  # shown by neither GEOM_GROUPS nor MjvOption's default site groups (0-2)
_MAX_GEOM = 10000

# Mean |difference| between horizontally adjacent pixels. Rendered scenes sit around 3-10 grey
# levels; a read-back of an uninitialised buffer is noise at ~85. Anything above this is re-rendered.
NOISE_THRESHOLD = 40.0


MESH_DETAILS = ("scaled", "uniform")
REFLECTIONS = ("cached", "drawn")


@dataclass(frozen=True)
class RenderSpec:
    """What a frame is: camera, square size, and whether (and how) the renderer's speed-ups apply.

    `fast=False` draws the scene as robosuite does (full meshes, the floor's reflection drawn every
    frame); `fast=True` applies `mesh_detail` and `reflection`.
    `mesh_detail`: "scaled" gives the meshes MeshQuality's per-mesh tolerances (both front cameras
    >= 35 dB against full meshes); "uniform" gives every mesh `max_error_mm`, as all frames were made
    before the scaled tolerances existed.
    `reflection`: "cached" draws the floor's reflection of the static scene (every geom welded to the
    world) once and pastes it wherever that background shows, so a frame is one pass of the scene
    instead of two; the moving parts' own reflections in the 1 %-reflective floor are left out.
    "drawn" mirrors the whole scene every frame, as frames were made before.
    A stored spec without a key predates it (from_stored), so old files and checkpoints keep
    rendering the frames they were made and trained with."""

    camera: str = "frontview"
    size: int = 128
    fast: bool = True
    max_error_mm: float = 2.0
    min_faces: int = 400
    mesh_detail: str = "scaled"
    reflection: str = "cached"

    def __post_init__(self) -> None:
        if self.mesh_detail not in MESH_DETAILS:
            raise ValueError(f"mesh_detail {self.mesh_detail!r}: choose one of {', '.join(MESH_DETAILS)}")
        if self.reflection not in REFLECTIONS:
            raise ValueError(f"reflection {self.reflection!r}: choose one of {', '.join(REFLECTIONS)}")

    @classmethod
    def from_stored(cls, stored: dict) -> RenderSpec:
        """The spec a dataset or checkpoint recorded (render_images.py writes it); keys it does not know are left out."""
        known = {k: v for k, v in stored.items() if k in cls.__dataclass_fields__}
        return cls(**{"mesh_detail": "uniform", "reflection": "drawn", **known})

    @property
    def quality(self) -> MeshQuality:
        if self.mesh_detail == "uniform":
            return MeshQuality(self.max_error_mm, self.min_faces, error_scale=())
        return MeshQuality(self.max_error_mm, self.min_faces)

    def to_dict(self) -> dict:
        return asdict(self)


class CorruptFrameError(RuntimeError):
    pass


def frame_noise(frame: np.ndarray) -> float:
    """Cheap corruption score: mean absolute difference of horizontal neighbours (grey levels)."""
    a = frame.astype(np.int16)
    return float(np.abs(a[:, 1:] - a[:, :-1]).mean())


_GL_CONTEXT = None


def _gl_context(size: int):
    """One GL context per process, kept for the process's life: rebuilding contexts is slow and is
    where corrupt read-backs were seen."""
    global _GL_CONTEXT
    if _GL_CONTEXT is None:
        _GL_CONTEXT = mujoco.GLContext(max(size, 640), max(size, 480))
        _GL_CONTEXT.make_current()
        atexit.register(_free_gl_context)  # before interpreter teardown, when EGL can still be called
    return _GL_CONTEXT


def _free_gl_context() -> None:
    global _GL_CONTEXT
    if _GL_CONTEXT is not None:
        try:
            _GL_CONTEXT.free()
        except Exception:  # the EGL display may already be terminated at exit; nothing is left to free
            _GL_CONTEXT._context = None  # keep GLContext.__del__ from trying again
        _GL_CONTEXT = None


class SceneRenderer:
    """Renders upright uint8 (size, size, 3) frames of the scene described by `xml`."""

    def __init__(self, xml: str, spec: RenderSpec = RenderSpec()):
        self.spec = spec
        self.rerenders = 0
        self.read_back_s = 0.0  # seconds in mjr_readPixels and the flip, for the rollout's time breakdown
        render_xml = simplify_model_xml(xml, spec.quality) if spec.fast else xml
        self.model = mujoco.MjModel.from_xml_string(render_xml)
        # An off-screen buffer of exactly the frame's size: robosuite's 640x480 default makes llvmpipe
        # clear and resolve 19x the samples each frame, for bit-identical pixels (measured: -25 % time).
        self.model.vis.global_.offwidth = spec.size
        self.model.vis.global_.offheight = spec.size
        self.data = mujoco.MjData(self.model)
        cam_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, spec.camera)
        if cam_id < 0:
            names = [mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(self.model.ncam)]
            raise ValueError(f"camera {spec.camera!r} is not in the model (cameras: {names}); fix: name one of those cameras")
        _gl_context(spec.size).make_current()
        self._scene = mujoco.MjvScene(self.model, maxgeom=_MAX_GEOM)
        self._context = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[:] = GEOM_GROUPS
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._camera.fixedcamid = cam_id
        self._perturb = mujoco.MjvPerturb()
        self._viewport = mujoco.MjrRect(0, 0, spec.size, spec.size)
        self._pixels = np.empty((spec.size, spec.size, 3), dtype=np.uint8)
        self._reflection = self._cache_reflection() if spec.fast and spec.reflection == "cached" else None

    def _cache_reflection(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(pixels, background, reflected): the flat indices of the pixels the floor's reflection of
        the static scene changes, and their colours without and with it. Drawn once, with every geom
        and site that can move hidden; the reflection pass is then switched off for good."""
        m = self.model
        # A body moves if a joint moves it or it hangs from a mocap body (both have body_weldid 0).
        moving = (m.body_weldid != 0) | (m.body_mocapid[m.body_rootid] >= 0)
        geom_group, site_group = m.geom_group.copy(), m.site_group.copy()
        m.geom_group[moving[m.geom_bodyid]], m.site_group[moving[m.site_bodyid]] = HIDDEN_GROUP, HIDDEN_GROUP
        self._forward_kinematics()
        reflected = self._checked_draw().reshape(-1, 3)
        m.mat_reflectance[:] = 0
        background = self._checked_draw().reshape(-1, 3)
        m.geom_group[:], m.site_group[:] = geom_group, site_group
        pixels = np.flatnonzero((reflected != background).any(axis=1))
        return pixels, background[pixels], reflected[pixels]

    def close(self) -> None:
        if self._context is not None:
            self._context.free()
            self._context = None

    def sync(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Mirror the pose and run-time colours of a physics model (same XML) into the render model."""
        if model.nq != self.model.nq or model.ngeom != self.model.ngeom:
            raise ValueError("render model and physics model come from different scenes")
        self.data.qpos[:] = data.qpos
        self.data.mocap_pos[:] = data.mocap_pos
        self.data.mocap_quat[:] = data.mocap_quat
        self.model.geom_rgba[:] = model.geom_rgba
        self.model.site_rgba[:] = model.site_rgba
        self._forward_kinematics()

    def _forward_kinematics(self) -> None:
        # Geom, site and camera poses are all a frame needs; no dynamics, no collisions.
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def _paste_reflection(self, frame: np.ndarray) -> None:
        # Where a pixel is exactly the static background, nothing moving covers it: it takes the reflected colour.
        pixels, background, reflected = self._reflection
        flat = frame.reshape(-1, 3)
        shown = (flat[pixels] == background).all(axis=1)
        flat[pixels[shown]] = reflected[shown]

    def _draw(self) -> np.ndarray:
        # Several renderers may share the process's GL context: bind our own framebuffer each time.
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._context)
        mujoco.mjv_updateScene(
            self.model, self.data, self._option, self._perturb, self._camera, mujoco.mjtCatBit.mjCAT_ALL, self._scene
        )
        mujoco.mjr_render(self._viewport, self._scene, self._context)
        mujoco.mjr_finish()  # the rasteriser ends here, not inside the read-back, so read_back_s is the copy alone
        start = time.perf_counter()
        mujoco.mjr_readPixels(self._pixels, None, self._viewport, self._context)
        frame = self._pixels[::-1].copy()  # OpenGL reads bottom-up; store upright
        self.read_back_s += time.perf_counter() - start
        return frame

    def render(self, retries: int = 3) -> np.ndarray:
        """The current frame, upright. A corrupt read-back is re-rendered (counted in `rerenders`)."""
        frame = self._checked_draw(retries)
        if self._reflection is not None:
            self._paste_reflection(frame)
        return frame

    def _checked_draw(self, retries: int = 3) -> np.ndarray:
        _gl_context(self.spec.size).make_current()
        for _ in range(retries + 1):
            frame = self._draw()
            if frame_noise(frame) < NOISE_THRESHOLD:
                return frame
            self.rerenders += 1
        raise CorruptFrameError(
            f"{retries + 1} read-backs in a row were noise (score {frame_noise(frame):.0f} >= {NOISE_THRESHOLD}); "
            "the GL driver is not rendering. Try --backend osmesa."
        )
