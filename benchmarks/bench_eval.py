#!/usr/bin/env python
"""Image-rollout speed: the evaluator against the bare render-bound step on the same states, where its time goes, and workers.

    python benchmarks/bench_eval.py [--ckpt policy.ckpt | --landmark-ckpt landmarks.ckpt [--set algo.key=value ...]]
        [--episodes N] [--num-envs N] [--horizon 100] [--workers 1 2]

    e.g. python benchmarks/bench_eval.py --ckpt results/policies/lift_image_proprio_iris.ckpt \\
             --episodes 10 --num-envs 10 --horizon 100 --workers 1 2

Policy: a trained image checkpoint (--ckpt), or IRIS with this project's default Lift networks
(configs/iris/iris.yaml) and untrained weights on the given landmark encoder; speed does not
depend on the weights. --num-envs defaults to configs/eval.yaml's (episodes stepped in lockstep
per group, one encoder and one policy call per step for the group); --episodes to one group.

1. The evaluator (in this process) runs the episodes, recording the actions it took; again with
   the policy under bf16 autocast.
2. Baseline, the same seeds and actions, hence the same states: env.reset, then env.render +
   env.step per step, nothing else, one episode after another on an environment built as the
   evaluator builds its own.
3. The encoder alone on the recorded frames, at batch 1 and at the group's batch, and the policy
   alone on the recorded batches (checked: the evaluator's landmarks are the replayed frames').
4. The evaluator in 1, 2, ... spawned worker processes on the same groups (--workers).

Output: one table of milliseconds per env step by phase (the evaluator's own clock,
iris_vision.eval.rollout.PHASES; the phases add up to the episode loops' time), a column per
loop: bare, in process fp32, in process bf16, then each worker count (its workers' time summed).
Its last rows: the total, env steps/s, and the overhead over the bare loop in % (the issue's goal:
<= 10 %). Then the encoder and policy alone, and worker scaling: steps/s in wall clock (start-up
included) and in episodes (steps / the workers' loop time shared out evenly), and the speed-up over the
first row. Ratios are within this run; the machine's load average is printed, since it moves
every figure. LP_NUM_THREADS is 0 unless set (llvmpipe rasterises in the calling thread), in every
loop and worker alike, so that the columns compare like with like; an evaluation outside this
benchmark gives each worker cores // workers rasteriser threads.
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
    """Wraps a policy; keeps, per group (each reset), the batches it is given and the actions it returns."""

    def __init__(self, policy):
        self.policy, self.spec = policy, policy.spec
        self.groups: list[list[tuple[dict, np.ndarray]]] = []

    def __getattr__(self, name):  # obs_mean, _goal, encoder, env_args...: the wrapped policy's
        return getattr(self.policy, name)

    def reset(self):
        self.policy.reset()
        self.groups.append([])

    def select_action(self, obs):
        a = self.policy.select_action(obs)
        self.groups[-1].append(({k: v.copy() for k, v in obs.items()}, a))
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


def bare_loop(runner, episodes, actions) -> tuple[dict[str, float], list[np.ndarray]]:
    """(seconds by phase, frames): env.reset, then env.render + env.step with the recorded actions."""
    from iris_vision.eval.rollout import PhaseClock

    env = runner.make_env()
    clock, frames = PhaseClock(), []
    for e, acts in zip(episodes, actions):
        env.reset(seed=e.seed)
        clock.lap("physics")
        for a in acts:
            read_back = env.read_back_s
            frames.append(env.render())
            clock.lap("render")
            clock.move(env.read_back_s - read_back, "render", "read-back")
            env.step(a)
            clock.lap("physics")
    env.close()
    return clock.seconds, frames


def episode_actions(rec: Recording, episodes, num_envs: int) -> list[list[np.ndarray]]:
    """Each episode's actions, in episode order, from the recorded lockstep batches."""
    out = []
    for g, group in enumerate(rec.groups):
        for j, e in enumerate(episodes[g * num_envs:(g + 1) * num_envs]):
            out.append([a[j] for _, a in group[:e.length]])
    return out


def episode_landmarks(rec: Recording, episodes, num_envs: int) -> np.ndarray:
    """The landmarks the policy saw, (steps, 32) in episode order (a finished episode's rows are not its)."""
    return np.concatenate([np.stack([o["landmarks"][j] for o, _ in group[:e.length]])
                           for g, group in enumerate(rec.groups)
                           for j, e in enumerate(episodes[g * num_envs:(g + 1) * num_envs])])


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--ckpt")
    p.add_argument("--landmark-ckpt", default=str(ROOT / "runs/landmarks/lift/landmarks.ckpt"))
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--episodes", type=int, help="default: one group (--num-envs)")
    p.add_argument("--num-envs", type=int, help="episodes in lockstep per group; default: configs/eval.yaml's")
    p.add_argument("--horizon", type=int, default=100)
    p.add_argument("--workers", type=int, nargs="*", default=[1, 2])
    args = p.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("LP_NUM_THREADS", "0")

    import torch

    from iris_common.precision import native_bf16
    from iris_vision.eval.config import EvalConfig
    from iris_vision.eval.evaluate import evaluate
    from iris_vision.eval.rollout import PHASES, Runner

    torch.set_num_threads(1)
    num_envs = args.num_envs or EvalConfig().num_envs
    episodes = args.episodes or num_envs
    source = functools.partial(build_policy, args.ckpt, None if args.ckpt else args.landmark_ckpt, tuple(args.overrides))
    policy = source()
    print(f"policy: {policy.algo_name}, {sum(p.numel() for p in policy.parameters()) / 1e6:.1f} M parameters; "
          f"{episodes} episodes x {args.horizon} steps, {num_envs} in lockstep; load average {load_avg()}")

    # 1. the evaluator, recording what it did (after a warm-up: mesh cache, first torch calls, and
    # oneDNN's kernels for the group's batch size)
    cfg = EvalConfig(episodes=episodes, num_envs=num_envs, workers=0, horizon=args.horizon, progress=False)
    evaluate(source, replace(cfg, episodes=min(episodes, num_envs), horizon=3), policy.env_args)
    rec = Recording(policy)
    ev = evaluate(lambda: rec, cfg, policy.env_args)
    steps = ev.metrics["env_steps"]
    columns = {"in process": (ev.seconds, steps)}
    bf16_ok = native_bf16()  # elsewhere bf16 is refused: oneDNN has no bf16 LSTM there
    if bf16_ok:
        bf16 = evaluate(lambda: policy, replace(cfg, precision="bf16"), policy.env_args)
        columns["in process, bf16"] = (bf16.seconds, bf16.metrics["env_steps"])

    # 2. the bare render-bound step on the same states: the same seeds and actions
    runner = Runner(lambda: policy, policy.env_args, cfg, args.horizon)
    bare, frames = bare_loop(runner, ev.episodes, episode_actions(rec, ev.episodes, num_envs))
    columns = {"bare": (bare, steps), **columns}

    # 3. the encoder and the policy, each alone on the recorded inputs
    enc = runner.observer.encoder

    def encoder_ms(batch: int) -> float:
        start = time.perf_counter()
        codes = [enc(np.stack(frames[k:k + batch])) for k in range(0, len(frames), batch)]
        ms = (time.perf_counter() - start) / len(frames) * 1e3
        assert np.allclose(torch.cat(codes).numpy(), episode_landmarks(rec, ev.episodes, num_envs), atol=1e-5), \
            "the evaluator's landmarks differ from the encoder's on the replayed frames"
        return ms

    enc_ms = {b: encoder_ms(b) for b in sorted({1, num_envs})}

    def policy_ms(dtype: str) -> float:
        torch.manual_seed(0)
        policy.reset()
        group = rec.groups[0]
        start = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=dtype == "bf16"):
            for o, _ in group:
                policy.select_action(o)
        return (time.perf_counter() - start) / (len(group) * len(group[0][1])) * 1e3

    pol_ms = {d: policy_ms(d) for d in (("32", "bf16") if bf16_ok else ("32",))}

    # 4. worker processes, on as many groups as the most workers asked for (every row: the same episodes)
    scaling = []
    wcfg = replace(cfg, episodes=max(args.workers or [1]) * num_envs)
    for w in args.workers:
        r = evaluate(source, replace(wcfg, workers=w), policy.env_args)
        columns[f"{w} worker{'s' if w > 1 else ''}"] = (r.seconds, r.metrics["env_steps"])
        scaling.append((w, r))

    ms = {name: {k: v / n * 1e3 for k, v in seconds.items()} for name, (seconds, n) in columns.items()}
    bare_ms = sum(ms["bare"].values())
    print(f"\nms per env step, by phase ({steps} steps; workers: {wcfg.episodes} episodes, each worker's time summed)\n")
    print("| phase | " + " | ".join(ms) + " |\n|---|" + "---|" * len(ms))
    for phase in PHASES:
        print(f"| {phase} | " + " | ".join(f"{m.get(phase, 0.0):.2f}" for m in ms.values()) + " |")
    print("| **total** | " + " | ".join(f"{sum(m.values()):.2f}" for m in ms.values()) + " |")
    print("| env steps/s | " + " | ".join(f"{1e3 / sum(m.values()):.1f}" for m in ms.values()) + " |")
    print("| overhead over bare | " + " | ".join(f"{100 * (sum(m.values()) / bare_ms - 1):+.0f} %" for m in ms.values()) + " |")

    print("\nalone, on the recorded inputs: encoder " + ", ".join(f"{v:.2f} ms/frame at batch {b}" for b, v in enc_ms.items())
          + f"; policy {pol_ms['32']:.2f} ms/env step fp32" + (f", {pol_ms['bf16']:.2f} bf16" if bf16_ok else "")
          + f" at batch {num_envs} (IRIS re-plans every {policy.cfg.get('horizon', '?')} steps, included)")
    if bf16_ok:
        same = sum(a.success == b.success and a.length == b.length for a, b in zip(ev.episodes, bf16.episodes))
        print(f"bf16 episodes with fp32's outcome (success, length): {same}/{len(ev.episodes)}")
    else:
        print("bf16: not measured, this CPU has no native bf16 (AMX or AVX512-BF16)")

    if scaling:
        print("\n| workers | episodes | steps/s, wall clock | steps/s in episodes | vs first row | load average |")
        print("|---|---|---|---|---|---|")
        base = None
        for w, r in scaling:
            in_eps = r.metrics["env_steps"] / (sum(r.seconds.values()) / w)  # the workers' loop time, shared out evenly
            base = base or in_eps
            print(f"| {w} | {len(r.episodes)} | {r.metrics['env_steps_per_s']:.1f} | {in_eps:.1f} | {in_eps / base:.2f} | "
                  f"{load_avg()} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
