#!/usr/bin/env python
"""Roll out low-dim policies closed-loop and print a markdown table (success %, mean successful length).

    python scripts/rollout.py --ckpt runs/gr/iris_s0/policy.ckpt [--ckpt ...] [--episodes 50]
        [--seed 1000] [--horizon 10000] [--num-envs 25] [--dataset F.hdf5] [--out results.json]

Episode i of every policy uses seed + i. With --dataset, the table adds the demos' mean length.
"""

from __future__ import annotations

import argparse
import json
import os
import sys


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ckpt", action="append", required=True)
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--horizon", type=int, default=10000)
    p.add_argument("--num-envs", type=int, default=25)
    p.add_argument("--dataset", help="robomimic-layout file whose mean demo length to show")
    p.add_argument("--out", help="JSON with every episode")
    args = p.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    import h5py
    import numpy as np
    import torch

    from iris_vision.algos import load_policy
    from iris_vision.data.files import atomic_output
    from iris_vision.eval.evaluate import EvalConfig, evaluate

    torch.set_num_threads(1)
    seeds = [args.seed + i for i in range(args.episodes)]
    cfg = EvalConfig(episodes=args.episodes, seed=args.seed, horizon=args.horizon, num_envs=args.num_envs, workers=0)
    rows, results = [], {}
    for ckpt in args.ckpt:
        policy = load_policy(ckpt)
        ev = evaluate(lambda: policy, cfg, policy.env_args)
        s = ev.metrics
        results[ckpt] = {"algo": policy.algo_name, **s, "per_episode": [e.to_dict() for e in ev.episodes]}
        rows.append(f"| {policy.algo_name} | {ckpt} | {s['success_rate']:.0f} | {s['mean_success_length']:.0f} |")
    print(f"\nseeds {seeds[0]}..{seeds[-1]}, horizon {args.horizon}\n")
    print("| algo | checkpoint | success % | mean successful length |\n|---|---|---|---|")
    print("\n".join(rows))
    if args.dataset:
        with h5py.File(args.dataset, "r") as f:
            lengths = [int(g.attrs["num_samples"]) for g in f["data"].values()]
        print(f"| dataset | {args.dataset} | 100 | {np.mean(lengths):.0f} |")
    if args.out:
        with atomic_output(args.out) as tmp:
            tmp.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
