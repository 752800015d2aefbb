#!/usr/bin/env python
"""Train IRIS, its ablations or a baseline offline from a robomimic-layout HDF5 file.

    python scripts/train_iris.py --obs {low_dim,image,image_proprio,image_relative} --dataset F.hdf5 --out DIR
        [--algo iris|iris_no_q|iris_no_goal_vae|bc|bc_rnn|bcq] [--config YAML ...]
        [--set section.key=value ...] [--seed S] [--max-steps N] [--filter-key K]
        [--landmark-ckpt C] [--resume]

Config: configs/iris/base.yaml, then configs/iris/<algo>.yaml, then each --config file (a task
file such as configs/iris/graph_reach.yaml), then --set overrides; the merged config is saved as
DIR/config.yaml. --resume continues DIR from its last checkpoint with the config saved there
(--max-steps may raise the step budget). Writes DIR/policy.ckpt, periodic checkpoints and
DIR/logs/version_<k>/metrics.csv (one version per start or resume). SIGINT/SIGTERM stop at the end
of a step, save it as DIR/checkpoints/last.ckpt and exit 130/143; a start killed before its first
checkpoint is simply run again, with or without --resume.

Several processes or GPUs (Lightning DDP; gloo on CPU): --set train.strategy=ddp --set
train.devices=N [--set train.accelerator=gpu] [--set train.num_nodes=M]. The step count is that of
optimizer steps, as in one process; train.batch_size is per process; rank 0 alone writes DIR.

--obs: low_dim reads state keys (data.obs_keys); image reads only the 16 landmarks (32-D) of the
frames, the paper's setting; image_proprio reads the landmarks plus robot0_eef_pos, robot0_eef_quat
and robot0_gripper_qpos (41-D on robosuite), robomimic's image-policy observations; image_relative
adds each landmark's offset from the end effector's image position (73-D; robosuite's
Can_to_robot0_eef_pos, in the image), computed from the landmarks, robot0_eef_pos and the camera.
The mode is recorded in the checkpoint, and the evaluator renders frames live for every image mode.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from iris_vision.algos import ALGOS  # light, as OBS_MODES: --help imports no torch
from iris_vision.cli import below_minimum, fail
from iris_vision.data.observations import OBS_MODES
from iris_vision.interrupts import exits_on_signals


@exits_on_signals("the last step is saved in OUT/checkpoints/last.ckpt when training had begun; rerun with --resume to continue")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--obs", default="low_dim", choices=OBS_MODES)
    p.add_argument("--dataset", required=True)
    p.add_argument("--algo", default="iris", choices=list(ALGOS))
    p.add_argument("--config", action="append", default=[], help="YAML merged over the defaults (repeatable)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one config value, e.g. --set train.batch_size=50 (repeatable)")
    p.add_argument("--seed", type=int)
    p.add_argument("--max-steps", type=int)
    p.add_argument("--filter-key", help="train / valid / best_10 / best_50, or 'none' for all demos")
    p.add_argument("--landmark-ckpt", help="image modes: the landmark encoder (embedded in the policy); it encodes "
                   "the frames, unless the file holds its codes (encode_landmarks.py)")
    p.add_argument("--out", required=True)
    p.add_argument("--resume", action="store_true")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)

    bad = below_minimum(args, max_steps=1)
    if bad:
        return fail(bad)

    from iris_common.config import load_yaml
    from iris_vision.algos.config import load_config, override
    from iris_vision.config_files import find_config
    from iris_vision.data.robomimic_hdf5 import DatasetError
    from iris_vision.eval.config import check_settings
    from iris_vision.eval.evaluate import rollout_evaluator
    from iris_vision.training.run import train

    shorthand = [f"train.seed={args.seed}"] if args.seed is not None else []
    shorthand += [f"train.max_steps={args.max_steps}"] if args.max_steps is not None else []
    if args.filter_key is not None:
        shorthand.append("data.filter_key=" + ("null" if args.filter_key == "none" else args.filter_key))
    try:
        if args.resume:
            saved = Path(args.out) / "config.yaml"
            cfg, where = override(load_yaml(saved), args.overrides + shorthand), f"{saved}: rollout"
        else:
            for f in args.config:  # each file's rollout: by its own name, before the merge loses where a key came from
                check_settings(load_yaml(find_config(f)).get("rollout"), f"{f}: rollout")
            cfg, where = load_config(args.algo, args.config, args.overrides + shorthand), "--set rollout"
        # rollout: scores the periodic checkpoints by closed-loop episodes when train.eval_every > 0; checked either way
        scorer = rollout_evaluator(cfg, where)
        train(cfg, args.dataset, args.out, obs_mode=args.obs, landmark_ckpt=args.landmark_ckpt, resume=args.resume,
              evaluate=scorer if int(cfg["train"]["eval_every"]) > 0 else None, progress=not args.quiet)
    except (DatasetError, FileNotFoundError, FileExistsError, KeyError, ValueError) as e:
        return fail(e)
    from landmark.distributed import is_ddp_worker

    if not is_ddp_worker():  # under DDP rank 0 wrote it, and says so once
        print(f"wrote {Path(args.out) / 'policy.ckpt'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
