"""What results/ ships: the landmark encoders load weights-only and read live frames of their camera; the
policies are small and carry their encoder; the Lift policies act in the simulator from live-rendered frames
and lift the cube, as does the Lift state policy; the Can state policy puts the can in its bin; the three
image policies that fail most instances (Can from landmarks, with and without proprioception, and Lift from
landmarks alone) act from live frames."""

import numpy as np
import pytest
import torch

from iris_vision.envs.robosuite_env import RobosuiteEnv
from iris_vision.envs.robosuite_tasks import make_env_args
from iris_vision.eval.config import EvalConfig
from iris_vision.eval.evaluate import evaluate
from iris_vision.render.renderer import RenderSpec
from landmark import LandmarkEncoder

from conftest import ROOT

POLICY = ROOT / "results" / "policies" / "lift_image_proprio_iris.ckpt"
RELATIVE_POLICY = ROOT / "results" / "policies" / "lift_image_relative_iris.ckpt"
LIFT_STATE_POLICY = ROOT / "results" / "policies" / "lift_lowdim_iris.ckpt"
CAN_STATE_POLICY = ROOT / "results" / "policies" / "can_lowdim_iris.ckpt"
CAN_IMAGE_POLICY = ROOT / "results" / "policies" / "can_image_proprio_iris.ckpt"
CAN_LANDMARKS_ONLY_POLICY = ROOT / "results" / "policies" / "can_image_iris.ckpt"
LANDMARKS_ONLY_POLICY = ROOT / "results" / "policies" / "lift_image_iris.ckpt"
SHIPPED = {"lift": ROOT / "results" / "landmarks" / "lift.ckpt", "can": ROOT / "results" / "landmarks" / "can.ckpt"}


@pytest.mark.parametrize("task", sorted(SHIPPED))
def test_shipped_encoder_reads_live_frames_of_its_camera(task):
    encoder = LandmarkEncoder.load(SHIPPED[task])
    assert (encoder.camera, encoder.image_size) == ("frontview_framed", 128)
    env = RobosuiteEnv(make_env_args(task), render=RenderSpec(camera=encoder.camera, size=encoder.image_size))
    env.reset(seed=0)
    still = env.render()
    for _ in range(15):  # move the arm: the codes must follow
        env.step(np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0]))
    moved = env.render()
    env.close()
    with torch.no_grad():
        codes = encoder(torch.from_numpy(np.stack([still, moved]))).cpu().numpy()
    assert codes.shape == (2, 32) and np.isfinite(codes).all() and np.abs(codes).max() <= 1
    assert np.abs(codes[1] - codes[0]).max() > 2 / 128  # some landmark moved by more than a pixel


# Test instances 1000-1002 (docs/results.md, Table I), stepped together, and a horizon that leaves room (the
# protocol's: 500 / 700). One success of the three is asked for, not one given instance: how many steps an
# instance takes changes with the CPU (physics, rasteriser and torch round differently by instruction set).
# Instance 1000 alone: Lift image_proprio 84 steps on the AMX machine, 443 on an AVX2 AMD EPYC; Lift
# image_relative 171 (90 in the table's groups of 5); Lift state 100 (groups of 25); Can state 192 (199 in groups of 25).
@pytest.mark.parametrize(("policy", "obs", "horizon"), [(POLICY, "image_proprio", 150), (RELATIVE_POLICY, "image_relative", 300),
                                                        (LIFT_STATE_POLICY, "low_dim", 300), (CAN_STATE_POLICY, "low_dim", 400)],
                         ids=["lift_image_proprio", "lift_image_relative", "lift_low_dim", "can_low_dim"])
def test_shipped_policy_solves_test_instances(policy, obs, horizon):
    """The Lift policies lift the cube, from live-rendered frames or from state; the Can state policy puts the can in its bin."""
    cfg = EvalConfig(episodes=3, seed=1000, horizon=horizon, workers=0, num_envs=3, obs=obs, progress=False)
    ev = evaluate(str(policy), cfg)
    assert all(e.error is None for e in ev.episodes) and any(e.success for e in ev.episodes), ev.episodes


def test_shipped_policies_are_small_and_image_policies_embed_their_encoder():
    policies = sorted((ROOT / "results" / "policies").glob("*.ckpt"))
    assert {POLICY, RELATIVE_POLICY, LIFT_STATE_POLICY, CAN_STATE_POLICY, CAN_IMAGE_POLICY, CAN_LANDMARKS_ONLY_POLICY,
            LANDMARKS_ONLY_POLICY} <= set(policies)
    for path in policies:
        assert path.stat().st_size <= 15 * 2**20, path.name
        blob = torch.load(path, map_location="cpu", weights_only=True)["landmark_encoder"]
        assert (blob is not None and isinstance(blob["bytes"], bytes)) == ("image" in path.name), path.name


def test_shipped_encoders_and_image_policies_render_the_frames_they_were_trained_on():
    """They predate per-mesh tolerances and the cached reflection: render_images.py --landmark-ckpt and the
    evaluator make their frames as before (uniform meshes, reflection drawn)."""
    from iris_vision.algos import load_policy
    from iris_vision.eval.observer import Observer

    for path in SHIPPED.values():
        made = RenderSpec.from_stored(LandmarkEncoder.load(path).frames_made or {})
        assert (made.mesh_detail, made.reflection) == ("uniform", "drawn"), path.name
    for path in sorted((ROOT / "results" / "policies").glob("*image*.ckpt")):
        render = Observer(load_policy(path), EvalConfig()).render
        assert (render.mesh_detail, render.reflection) == ("uniform", "drawn"), path.name


@pytest.mark.parametrize(("policy", "obs"), [(CAN_IMAGE_POLICY, "image_proprio"), (CAN_LANDMARKS_ONLY_POLICY, "image"),
                                             (LANDMARKS_ONLY_POLICY, "image")],
                         ids=["can_image_proprio", "can_image", "lift_image"])
def test_shipped_policies_that_fail_most_instances_act_from_live_frames(policy, obs):
    """Can from landmarks + proprioception (44 %) or alone (14 %) and Lift from landmarks alone (32 %) fail most
    instances (docs/results.md, Table I): each must load, with its embedded encoder, and act from live-rendered frames."""
    cfg = EvalConfig(episodes=1, seed=1000, horizon=5, workers=0, num_envs=1, obs=obs, progress=False)
    ev = evaluate(str(policy), cfg)
    assert ev.episodes[0].error is None and ev.episodes[0].length == 5


def test_videos_of_a_whole_group_of_rendering_envs_are_written(tmp_path):
    # ffmpeg forked from a process holding 10 rendering contexts failed with ENOMEM (overcommit), and the
    # group's episodes all came back as errors: `evaluate.py --episodes 10 --video 2` lost every episode
    cfg = EvalConfig(episodes=10, seed=1000, horizon=5, workers=0, num_envs=10, obs="image_proprio", progress=False,
                     video=10, out=str(tmp_path))
    ev = evaluate(str(POLICY), cfg)
    assert all(e.error is None for e in ev.episodes)
    assert len(list((tmp_path / "videos").glob("episode_*.mp4"))) == 10
