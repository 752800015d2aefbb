#!/usr/bin/env python
"""Pretrain the unsupervised 16-landmark encoder on a dataset's frames.

    python scripts/pretrain_landmarks.py --dataset F.hdf5 [--config configs/landmark/lift.yaml]
        [--max-steps N] [--out DIR] [--set section.key=value] ...

Writes DIR/landmarks.ckpt (the final encoder, weights only: not a resume point), DIR/checkpoints/
(every trainer.checkpoint_every_steps, and last.ckpt), DIR/config.yaml (the config as run),
DIR/logs/version_<i>/metrics.csv (one version per (re)start), DIR/tensorboard/, and pictures:
DIR/pictures/step_<N>.png at each validation and DIR/landmarks.png at the end. Rerun the same
command after an interruption to resume from DIR/checkpoints/last.ckpt. SIGINT/SIGTERM stop at
the next step boundary, save last.ckpt there and exit 130/143; finished checkpoints stay.

Several processes or GPUs (Lightning DDP; gloo on CPU): --set trainer.strategy=ddp --set
trainer.devices=N [--set trainer.num_nodes=M]. data.batch_size is per process; rank 0 alone writes DIR.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from iris_vision.cli import below_minimum, config_below_minimum, fail
from iris_vision.interrupts import exits_on_signals


@exits_on_signals("finished checkpoints stay in OUT/checkpoints; rerun the same command to resume from last.ckpt")
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset", required=True, help="robomimic-layout HDF5 with obs/<camera>_image")
    p.add_argument("--config", default="configs/landmark/lift.yaml", help="configs/landmark/<task>.yaml")
    p.add_argument("--max-steps", type=int, default=None, help="shortcut for --set trainer.max_steps=N")
    p.add_argument("--out", default=None, help="default: runs/landmarks/<dataset name>, in the working directory")
    p.add_argument("--set", dest="overrides", action="extend", nargs="+", default=[], metavar="KEY=VALUE",
                   help="override config values, e.g. --set data.batch_size=16 (repeatable)")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)

    bad = below_minimum(args, max_steps=1)
    if bad:
        return fail(bad)

    # iris_vision for what landmark/ must not know (robots, renders): the output's lock, the frames'
    # orientation against a render of the dataset's own first state, and how a signal ends a script.
    from lightning.pytorch.utilities.exceptions import SIGTERMException

    from iris_common.config import apply_overrides, load_yaml
    from iris_common.files import check_new_output, output_lock
    from iris_vision import interrupts
    from iris_vision.config_files import find_config
    from iris_vision.data.checks import check_frames_upright
    from iris_vision.data.robomimic_hdf5 import DatasetError
    from iris_vision.training.callbacks import SaveOnInterrupt
    from landmark.checkpoints import CheckpointError
    from landmark.distributed import is_ddp_worker
    from landmark.frames import only_camera
    from landmark.train import pretrain, with_trainer_defaults

    overrides = args.overrides + ([f"trainer.max_steps={args.max_steps}"] if args.max_steps is not None else [])
    try:
        cfg = apply_overrides(with_trainer_defaults(load_yaml(find_config(args.config))), overrides)
    except (OSError, ValueError) as e:
        return fail(e)
    bad = config_below_minimum(cfg, {"data.batch_size": 1, "data.image_size": 8, "data.valid_frames": 1, "model.num_landmarks": 1,
                                     "trainer.max_steps": 1, "trainer.val_every_steps": 1, "trainer.checkpoint_every_steps": 1})
    if bad:
        return fail(bad)
    out = Path(args.out or Path("runs") / "landmarks" / Path(args.dataset).stem)
    try:
        if is_ddp_worker():  # a DDP rank other than 0 (--set trainer.strategy=ddp): rank 0 checked and locked OUT
            final = pretrain(cfg, args.dataset, out, progress=not args.quiet)
        else:
            check_new_output(out, inputs=[args.dataset], directory=True)
            with output_lock(out):
                check_frames_upright(args.dataset, cfg["data"]["camera"] or only_camera(args.dataset))
                # SIGINT/SIGTERM wait for the end of the step (a checkpoint saved mid-step would hold half an
                # update): SaveOnInterrupt saves last.ckpt there and raises Interrupted; the rerun resumes it.
                with interrupts.deferred():
                    final = pretrain(cfg, args.dataset, out, progress=not args.quiet,
                                     callbacks=[SaveOnInterrupt(out / "checkpoints" / "last.ckpt")])
    except SIGTERMException:  # Lightning's own stop on SIGTERM (SaveOnInterrupt saved last.ckpt): say interrupted
        raise interrupts.Interrupted(signal.SIGTERM) from None
    # CheckpointError: an unreadable checkpoints/last.ckpt, or a resume with another dataset or config
    except (DatasetError, CheckpointError) as e:
        return fail(e)
    if not is_ddp_worker():  # under DDP rank 0 wrote them, and says so once
        print(f"wrote {final}; pictures in {out}/landmarks.png and {out}/pictures/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
