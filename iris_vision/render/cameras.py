"""The added front cameras: robosuite's front view, raised and zoomed onto each task's workspace.

robosuite's `frontview` (1.6, 0, 1.45) m, 15° down, 45° field of view, leaves the table and robot
a quarter of a 128 px frame and sees 1 cm of depth as 0.29 px. `frontview_framed` stays in front
of the robot, facing it, but looks down 30° from 1.6 m and narrows the view to the workspace:
every visual geom of the arm, gripper and objects (and Can's bins) over all collected demos' states
stays inside the frame. Depth then moves the image 2.5x as much; y and z about as much as before.
`frontview_steep` (Can only) is fitted the same way looking down 60°: Can's framing must keep both
bins in view (fovy 53°), so at 30° the resting can's depth moves its image only 0.42 px per cm, and
a grasp needs that depth to about a centimetre; at 60° it is 0.65, for 0.37 instead of 0.65 in height.
Trained on, its landmarks missed the can, whose lid is half the pixels of its side from 30°
(docs/results.md, Landmarks), so frontview_framed stays the pipeline's camera.

The camera is added to the XML the renderer compiles, so it works for any file of the task,
including files made elsewhere; robosuite's own cameras keep their meaning.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull

from iris_vision.gl_backend import ensure_backend

ensure_backend()  # MUJOCO_GL must be set before mujoco is imported

import mujoco  # noqa: E402

FRAMED_CAMERA = "frontview_framed"
STEEP_CAMERA = "frontview_steep"


@dataclass(frozen=True)
class CameraPose:
    pos: tuple[float, float, float]  # metres, world frame
    xyaxes: tuple[float, float, float, float, float, float]  # the camera's right and up axes in world coordinates
    fovy: float  # vertical field of view, degrees


# fit_front_camera over every 10th state of the collected demos, aimed at their mean end-effector
# position (scripts/camera_geometry.py --fit [--elevation 60]), then widened by 2° for instances no demo
# had. The aim matters to the landmarks: an untrained network's spatial softmax sits at the image centre,
# and the landmarks lock onto what moves near where they start (docs/results.md, Cameras).
ADDED_CAMERAS: dict[str, dict[str, CameraPose]] = {
    FRAMED_CAMERA: {  # 30° down
        "Lift": CameraPose((1.371, 0.002, 1.722), (0.0, 1.0, 0.0, -0.5, 0.0, 0.866), 27.2),
        "PickPlaceCan": CameraPose((1.514, -0.127, 1.751), (0.0, 1.0, 0.0, -0.5, 0.0, 0.866), 53.0),
    },
    STEEP_CAMERA: {  # 60° down
        "PickPlaceCan": CameraPose((0.928, -0.127, 2.336), (0.0, 1.0, 0.0, -0.866, 0.0, 0.5), 54.1),
    },
}


def added_pose(camera: str, env_name: str) -> CameraPose:
    poses = ADDED_CAMERAS[camera]
    if env_name not in poses:
        raise ValueError(f"no {camera} camera is fitted for env {env_name!r} (fitted: {sorted(poses)}); "
                         "render with --camera frontview")
    return poses[env_name]


def with_camera(xml: str, env_name: str, camera: str) -> str:
    """`xml` with `camera` in its worldbody when it is one of ADDED_CAMERAS and missing; else `xml` unchanged."""
    if camera not in ADDED_CAMERAS:
        return xml
    root = ET.fromstring(xml)
    world = root.find("worldbody")
    if world is None:
        raise ValueError("the model XML has no <worldbody>")
    if any(c.get("name") == camera for c in world.iter("camera")):
        return xml
    pose = added_pose(camera, env_name)
    ET.SubElement(world, "camera", name=camera, mode="fixed", pos=" ".join(map(str, pose.pos)),
                  xyaxes=" ".join(map(str, pose.xyaxes)), fovy=str(pose.fovy))
    return ET.tostring(root, encoding="unicode")


def project(model: mujoco.MjModel, data: mujoco.MjData, camera: str, points: np.ndarray, size: int) -> np.ndarray:
    """(N, 3) world points -> (N, 2) pixel coordinates (column, row) in an upright size x size frame."""
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    rel = (np.atleast_2d(points) - data.cam_xpos[cam]) @ data.cam_xmat[cam].reshape(3, 3)
    return _pinhole(rel, model.cam_fovy[cam], size)


def landmark_projection(xml: str, camera: str) -> np.ndarray:
    """(3, 4) matrix P taking a world point p to the landmarks' normalised image coordinates:
    (x, y) = (P @ [p, 1])[:2] / (P @ [p, 1])[2], x along columns and y down the upright frame, both -1..1
    over the frame (landmark/spatial.py's convention; a frame's size cancels out). The camera must be
    fixed in the world, as robosuite's cameras and the framed camera are."""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_camlight(model, data)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cam < 0:
        raise ValueError(f"camera {camera!r} is not in the model")
    if model.cam_mode[cam] != mujoco.mjtCamLight.mjCAMLIGHT_FIXED or model.body_weldid[model.cam_bodyid[cam]] != 0:
        raise ValueError(f"camera {camera!r} moves with the scene, so no one projection places the gripper in its frames; "
                         f"fix: render with a camera fixed in the world (frontview, {', '.join(ADDED_CAMERAS)})")
    rot, pos = data.cam_xmat[cam].reshape(3, 3), data.cam_xpos[cam]
    k = 1.0 / np.tan(np.radians(model.cam_fovy[cam]) / 2)  # _pinhole's focal over half the frame
    rows = np.stack([k * rot[:, 0], -k * rot[:, 1], -rot[:, 2]])  # camera frame: x right, y up, looking along -z
    return np.concatenate([rows, -(rows @ pos)[:, None]], 1)


def _pinhole(rel: np.ndarray, fovy: float, size: int) -> np.ndarray:
    """Camera-frame points (x right, y up, looking along -z) -> upright pixel coordinates (column, row)."""
    focal = (size / 2) / np.tan(np.radians(fovy) / 2)
    return size / 2 + focal * np.stack([rel[:, 0], -rel[:, 1]], 1) / -rel[:, 2:]


def pixels_per_cm(model: mujoco.MjModel, data: mujoco.MjData, camera: str, point: np.ndarray, size: int) -> np.ndarray:
    """How far (px) 1 cm of motion of `point` along world x, y and z moves its image in a size x size frame."""
    moved = project(model, data, camera, point + 0.01 * np.eye(3), size)
    return np.linalg.norm(moved - project(model, data, camera, point, size), axis=1)


# Bodies whose visual geoms must stay in frame: the gripper (wherever the arm takes it), the objects, the bins.
# The arm's upper links are left out: the gripper is what control needs, and framing the whole arm widens the view.
WORKSPACE_PREFIXES = ("gripper0_", "cube", "Can", "Visual", "bin")
ABOVE_TABLE = 0.75  # m: the bins' legs and the table's below it need not be seen


def workspace_points(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """(N, 3) corners of the bounding boxes of the workspace's visual geoms, at the current pose."""
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in range(model.nbody)]
    bodies = {b for b, n in enumerate(names) if n.startswith(WORKSPACE_PREFIXES)}
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    points = [data.geom_xpos[g] + (model.geom_aabb[g, :3] + corners * model.geom_aabb[g, 3:]) @ data.geom_xmat[g].reshape(3, 3).T
              for g in range(model.ngeom) if model.geom_bodyid[g] in bodies and model.geom_group[g] == 1]
    points = np.concatenate(points)
    return points[points[:, 2] > ABOVE_TABLE]


def fit_front_camera(points: np.ndarray, aim: np.ndarray, elevation_deg: float = 30.0, distance: float = 1.6,
                     margin_px: float = 3.0, size: int = 128) -> CameraPose:
    """The narrowest camera in front of the robot (+x), `distance` from `aim` and looking down `elevation_deg` at it,
    that keeps every point `margin_px` inside the frame (bisection on the vertical field of view)."""
    points = points[ConvexHull(points).vertices]  # a projection's extremes are hull vertices
    up = np.radians(elevation_deg)
    pos = aim + distance * np.array([np.cos(up), 0.0, np.sin(up)])
    ahead = (aim - pos) / distance
    right = np.cross(ahead, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    rot = np.stack([right, np.cross(right, ahead), -ahead], 1)  # camera x right, y up, looking along -z
    rel = (points - pos) @ rot
    narrow, wide = 5.0, 120.0
    for _ in range(30):
        fovy = (narrow + wide) / 2
        uv = _pinhole(rel, fovy, size)
        inside = (uv.min() >= margin_px) and (uv.max() <= size - margin_px)
        narrow, wide = (narrow, fovy) if inside else (fovy, wide)
    return CameraPose(tuple(pos.round(3)), tuple(np.concatenate([rot[:, 0], rot[:, 1]]).round(4)), round(wide, 1))
