#!/usr/bin/env python
"""How a camera sees a dataset's workspace: pose, field of view, px per cm at the end effector, margins.

    python scripts/camera_geometry.py --dataset demos.hdf5 [--camera frontview_framed] [--every 10] [--fit [--elevation 30]]

Over every `--every`-th state of every demo: the smallest distance (px) from the frame's edge of the
workspace's visual geoms (arm without pedestal, gripper, objects, bins) and the px that 1 cm of motion
along world x (depth), y and z moves the end effector's image, at its mean position. --fit also prints
the narrowest front camera looking down --elevation degrees at the mean end-effector position from 1.6 m
that keeps everything 3 px inside (how frontview_framed, 30°, and frontview_steep, 60°, were made,
each then widened by 2°).
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from iris_vision.cli import fail


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", required=True)
    p.add_argument("--camera", default="frontview_framed")
    p.add_argument("--size", type=int, default=128)
    p.add_argument("--every", type=int, default=10)
    p.add_argument("--fit", action="store_true")
    p.add_argument("--elevation", type=float, default=30.0, help="--fit's camera looks down this many degrees")
    args = p.parse_args(argv)

    from iris_vision.data.robomimic_hdf5 import DatasetError, demo_names, open_dataset, read  # noqa: I001
    from iris_vision.render.cameras import fit_front_camera, pixels_per_cm, project, with_camera, workspace_points  # noqa: I001

    import mujoco  # after iris_vision, which picks the off-screen GL backend mujoco binds to

    try:  # a missing, damaged or state-less file: one line, as every tool's
        with open_dataset(args.dataset, require_states=True) as f:
            env_name = json.loads(f["data"].attrs["env_args"])["env_name"]
            names = demo_names(f)
            xml = f["data"][names[0]].attrs["model_file"]
            states = np.concatenate([read(f["data"][n]["states"], np.s_[:: args.every]) for n in names])
    except DatasetError as e:
        return fail(e)
    model = mujoco.MjModel.from_xml_string(with_camera(xml, env_name, args.camera))
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "gripper0_right_grip_site")
    points, eef = [], []
    for state in states:
        data.qpos[:] = state[1 : 1 + model.nq]  # states are [time, qpos, qvel]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        points.append(workspace_points(model, data))
        eef.append(data.site_xpos[site].copy())
    points = np.concatenate(points)
    uv = project(model, data, args.camera, points, args.size)
    margin = float(min(uv.min(), args.size - uv.max()))
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, args.camera)
    ppc = pixels_per_cm(model, data, args.camera, np.mean(eef, 0), args.size)
    print(f"{env_name} {args.camera}: pos {data.cam_xpos[cam].round(3).tolist()}, fovy {model.cam_fovy[cam]:.1f}°; "
          f"{len(states)} states of {len(names)} demos: smallest margin {margin:.1f} px "
          f"({'inside' if margin >= 0 else 'CUT OFF'}); px per cm at the mean end effector x/y/z "
          + "/".join(f"{v:.2f}" for v in ppc))
    if args.fit:
        print(f"fitted: {fit_front_camera(points, np.mean(eef, 0), elevation_deg=args.elevation, size=args.size)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
