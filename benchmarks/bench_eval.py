#!/usr/bin/env python
"""Image-rollout speed: the evaluator's env steps/s against the bare render-bound step on the same states.

    python benchmarks/bench_eval.py [--ckpt policy.ckpt | --landmark-ckpt landmarks.ckpt [--set algo.key=value ...]]
        [--episodes 2] [--horizon 100] [--workers 1 2]

Policy: a trained image checkpoint (--ckpt), or IRIS with this project's default Lift networks
(configs/iris/iris.yaml: LSTM 2x400, M=100 goals, 100 action samples per value) and untrained
weights on the given landmark encoder; speed does not depend on the weights.

1. The evaluator (in this process) runs the episodes; the actions it took are recorded.
2. Baseline, same seeds and actions, hence the same states: env.step + env.render per step, nothing else.
3. The encoder alone on the recorded frames (batch 1) and the policy alone on the recorded landmarks.
4. The evaluator with 1, 2, ... spawned worker processes (one episode per group), steps/s.
Ratios are within this run; the machine's other load is printed, since it moves every figure.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


class Recording:
    """Wraps a policy; keeps each batch it is given and each action it returns."""

    def __init__(self, policy):
        self.policy, self.spec = policy, policy.spec
        self.obs, self.actions = [], []

    def __getattr__(self, name):  # obs_mean, _goal, encoder, env_args...: the wrapped policy's
        return getattr(self.policy, name)

    def reset(self):
        self.policy.reset()

    def select_action(self, obs):
        a = self.policy.select_action(obs)
        self.obs.append({k: v.copy() for k, v in obs.items()})
        self.actions.append(a)
        return a


def build_policy(ckpt: str | None, landmark_ckpt: str | None, overrides: tuple[str, ...] = ()):
    import torch

    torch.set_num_threads(1)
    if ckpt:
        from iris_vision.algos import load_policy

        return load_policy(ckpt)
    from iris_vision.algos import algo_class
    from iris_vision.algos.config import load_config
    from iris_vision.data.observations import ObsSpec
    from iris_vision.envs.robosuite_tasks import make_env_args
    from landmark.encoder import LandmarkEncoder

    enc = LandmarkEncoder.load(landmark_ckpt)
    spec = ObsSpec(mode="image", keys=["landmarks"], dims=[enc.code_dim], camera=enc.camera, image_size=enc.image_size)
    cfg = load_config("iris", overrides=list(overrides))
    policy = algo_class("iris")(algo=cfg["algo"], spec=spec.to_dict(), action_dim=7, env_args=make_env_args("lift"))
    policy.attach_encoder(landmark_ckpt)
    return policy.eval()


def load_avg() -> str:
    return " ".join(open("/proc/loadavg").read().split()[:3])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ckpt")
    p.add_argument("--landmark-ckpt", default=str(ROOT / "runs/landmarks/lift/landmarks.ckpt"))
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--episodes", type=int, default=2)
    p.add_argument("--horizon", type=int, default=100)
    p.add_argument("--workers", type=int, nargs="*", default=[1, 2])
    args = p.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("LP_NUM_THREADS", "0")

    import torch

    from iris_vision.envs import make_env
    from iris_vision.eval.config import EvalConfig
    from iris_vision.eval.evaluate import evaluate
    from iris_vision.eval.rollout import Observer

    torch.set_num_threads(1)
    source = functools.partial(build_policy, args.ckpt, None if args.ckpt else args.landmark_ckpt, tuple(args.overrides))
    policy = source()
    print(f"policy: {policy.algo_name}, {sum(p.numel() for p in policy.parameters()) / 1e6:.1f} M parameters; "
          f"{args.episodes} episodes x {args.horizon} steps; load average {load_avg()}")

    # 1. the evaluator, recording what it did (after a warm-up: mesh cache, first torch calls).
    # Steps/s are per-episode (reset to end), so building the env is not counted; its renderer,
    # made at the first frame, is, here and in the baseline alike.
    def in_episodes(r) -> float:
        return sum(e.length for e in r.episodes) / sum(e.wall_s for e in r.episodes)

    evaluate(source, EvalConfig(episodes=1, workers=0, horizon=3, progress=False), policy.env_args)
    rec = Recording(policy)
    cfg = EvalConfig(episodes=args.episodes, num_envs=1, workers=0, horizon=args.horizon, progress=False)
    ev = evaluate(lambda: rec, cfg, policy.env_args)
    eval_sps = in_episodes(ev)
    steps = ev.metrics["env_steps"]
    bf16 = evaluate(lambda: policy, replace(cfg, precision="bf16"), policy.env_args)
    bf16_sps = in_episodes(bf16)

    # 2. the bare render-bound step on the same states: the same seeds and actions
    observer = Observer(policy, cfg)
    env = make_env(policy.env_args, observer.render)
    frames, k = [], 0
    start = time.perf_counter()
    for e in ev.episodes:
        env.reset(seed=e.seed)
        for _ in range(e.length):
            frames.append(env.render())
            env.step(rec.actions[k][0])
            k += 1
    bare = time.perf_counter() - start
    env.close()
    bare_sps = steps / bare

    # 3. the encoder and the policy, each alone on the recorded inputs
    enc = observer.encoder
    start = time.perf_counter()
    codes = [enc(f[None]) for f in frames]
    enc_ms = (time.perf_counter() - start) / len(frames) * 1e3
    seen = np.concatenate([o["landmarks"] for o in rec.obs])
    assert np.allclose(np.concatenate([c.numpy() for c in codes]), seen, atol=1e-5), \
        "the evaluator's landmarks differ from the encoder's on the replayed frames"
    def policy_ms(dtype) -> float:
        torch.manual_seed(0)
        policy.reset()
        start = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=dtype == "bf16"):
            for o in rec.obs[:ev.episodes[0].length]:
                policy.select_action(o)
        return (time.perf_counter() - start) / ev.episodes[0].length * 1e3

    pol_ms, pol_bf16_ms = policy_ms("32"), policy_ms("bf16")

    print("\n| loop | env steps/s | ms/step | vs bare |\n|---|---|---|---|")
    print(f"| bare: env.step + env.render (same states) | {bare_sps:.1f} | {1e3 / bare_sps:.1f} | 1.00 |")
    print(f"| evaluator: + landmark encoder + policy | {eval_sps:.1f} | {1e3 / eval_sps:.1f} | "
          f"{bare_sps / eval_sps:.2f}x slower |")
    print(f"| evaluator, policy under bf16 autocast | {bf16_sps:.1f} | {1e3 / bf16_sps:.1f} | "
          f"{bare_sps / bf16_sps:.2f}x slower |")
    print(f"\nalone, on the recorded inputs: encoder {enc_ms:.1f} ms/frame "
          f"({100 * enc_ms * bare_sps / 1e3:.0f} % of a bare step); "
          f"policy {pol_ms:.1f} ms/step fp32, {pol_bf16_ms:.1f} bf16 ({100 * pol_ms * bare_sps / 1e3:.0f} % / "
          f"{100 * pol_bf16_ms * bare_sps / 1e3:.0f} %; IRIS re-plans every {policy.cfg.get('horizon', '?')} steps, included)")
    same = sum(a.success == b.success and a.length == b.length for a, b in zip(ev.episodes, bf16.episodes))
    print(f"bf16 episodes with fp32's outcome (success, length): {same}/{len(ev.episodes)}")

    # 4. scaling with worker processes. Wall-clock steps/s include each worker's start-up (imports,
    # env and renderer, ~5-10 s); "in episodes" divides each process's steps by its time in episodes.
    if args.workers:
        print("\n| workers | episodes | steps/s, wall clock | steps/s in episodes (all workers) | vs first row | load average |")
        print("|---|---|---|---|---|---|")
        base = None
        for w in args.workers:
            n = max(args.episodes, w)
            r = evaluate(source, EvalConfig(episodes=n, num_envs=1, workers=w, horizon=args.horizon, progress=False))
            in_eps = sum(e.length for e in r.episodes) / sum(e.wall_s for e in r.episodes) * w
            base = base or in_eps
            print(f"| {w} | {n} | {r.metrics['env_steps_per_s']:.1f} | {in_eps:.1f} | {in_eps / base:.2f} | {load_avg()} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
