#!/usr/bin/env python
"""Collect demonstrations into a robomimic-layout HDF5 file.

    python scripts/collect_demos.py --task lift --num-demos 2 --steps 40 --policy random --out demos.hdf5

--policy random: a smoothed random policy (real trajectories, not task solutions): for tests and
a quick pipeline check. Stores states, actions, rewards, dones, low-dim obs, model_file, env_args.
"""

from __future__ import annotations

import argparse
import sys

from tqdm import tqdm


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="lift", choices=["lift", "can"])
    p.add_argument("--robot", default="Panda", choices=["Panda", "Sawyer"])
    p.add_argument("--num-demos", type=int, default=2)
    p.add_argument("--steps", type=int, default=40, help="steps per random demo")
    p.add_argument("--policy", default="random", choices=["random"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)

    from iris_vision.data.collect_random import random_demo
    from iris_vision.data.robomimic_hdf5 import write_dataset
    from iris_vision.envs.robosuite_env import RobosuiteEnv, make_env_args

    env_args = make_env_args(args.task, robot=args.robot)
    env = RobosuiteEnv(env_args)
    demos = [random_demo(env, args.steps, seed=args.seed + i) for i in tqdm(range(args.num_demos), desc="collect", unit="demo")]
    names = [f"demo_{i}" for i in range(len(demos))]
    masks = {"train": names[:-1], "valid": names[-1:]} if len(names) > 1 else {"train": names}
    write_dataset(args.out, demos, env_args, masks=masks)
    print(f"wrote {len(demos)} demos ({sum(len(d) for d in demos)} transitions) to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
