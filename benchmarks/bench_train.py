#!/usr/bin/env python
"""Gradient steps/s of training, measured in one run on one machine (run it on an idle one).

    python benchmarks/bench_train.py [--algos iris,bc,...]     every algorithm at configs/iris/<algo>.yaml,
                                                               fp32 against bf16, on synthetic 32-D data
    python benchmarks/bench_train.py --against-robomimic [--dataset F.hdf5]
                                                               IRIS here against robomimic 0.3.0's own
                                                               train.py, same file, same sizes
    python benchmarks/bench_train.py --levers                  IRIS with each speed lever turned off in turn
    python benchmarks/bench_train.py --profile                 torch.profiler table of IRIS steps

Common: [--steps 50] [--warmup 10] [--repeats 3] [--threads N] (N: both sides; default: each side's own
default, this project's train.num_threads and robomimic's train.py, which sets 2 threads itself).

--against-robomimic: both train IRIS at their default sizes (configs/iris/iris.yaml is robomimic's:
goal cVAE, action cVAE and critics (300, 400), LSTM 2x400 then MLP (1024, 1024), batch 100, T = 10)
on the same file, all of its demos, observing robot0_eef_pos, robot0_eef_quat, robot0_gripper_qpos
and `object`. This side runs with its defaults (train.precision, train.num_threads) through the real
Trainer; robomimic runs its own scripts/train.py in a subprocess (CPU, no rollouts, no validation,
no saving) and reports each epoch's time. Each side trains `repeats` blocks of `steps` steps after a
first block of `warmup` steps (robomimic: its first epoch); steps/s is the median block. Without
--dataset, two scripted Lift demos are collected (iris_vision.scripts.collect_demos). Needs robomimic
(pip install -e ".[robomimic]"); without it this side alone is measured and the output says so.
It also prints the arithmetic ceiling: the FLOPs of one of this side's steps (step_flops) over the best
rate this CPU multiplies matrices at in the training precision (gemm_rate), and the rate a 3x lead
over robomimic would need.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROBOMIMIC_KEYS = ["robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos", "object"]


def synthetic_dataset(path: Path, demos: int = 20, steps: int = 200) -> None:
    import numpy as np

    from iris_vision.data.robomimic_hdf5 import Demo, write_dataset
    from iris_vision.envs.robosuite_tasks import ROBOSUITE_ENV_TYPE

    rng = np.random.default_rng(0)
    out = []
    for _ in range(demos):
        rewards = np.zeros(steps)
        rewards[-1] = 1
        out.append(Demo(actions=rng.uniform(-1, 1, (steps, 7)), rewards=rewards, dones=rewards.astype(np.int64),
                        obs={"landmarks": rng.normal(size=(steps, 32)).astype(np.float32)}))
    env_args = {"env_name": "Lift", "type": ROBOSUITE_ENV_TYPE, "env_kwargs": {}}
    write_dataset(path, out, env_args, masks={"train": [f"demo_{i}" for i in range(demos)]})


def block_rates(stamps: list[float], warmup: int, steps: int) -> list[float]:
    """steps/s of each block of `steps` steps after the first `warmup`, from per-step end times."""
    rates = []
    start = warmup
    while start + steps < len(stamps):
        rates.append(steps / (stamps[start + steps] - stamps[start]))
        start += steps
    return rates


@functools.cache
def torch_default_threads() -> int:
    """torch's own thread count, taken before any row sets one: what train.num_threads: null trains
    with (an earlier row's count must not carry over into a later null row)."""
    import torch

    return torch.get_num_threads()


def _lstm_layer_flops(input, weight_ih, weight_hh, *args, out_shape=None, **kwargs) -> int:
    """oneDNN's LSTM layer (aten.mkldnn_rnn_layer), which torch's flop counter has no formula for:
    2 * (T * B) * 4H * (I + H), the input and recurrent GEMMs of every time step."""
    gates, inputs = weight_ih
    return 2 * (math.prod(input) // inputs) * gates * (inputs + weight_hh[1])


def _lstm_layer_backward_flops(input, weight_ih, weight_hh, *args, out_shape=None, **kwargs) -> int:
    """Its backward: twice the forward (the gradients of the inputs and of the weights), as the counter's mm rule."""
    return 2 * _lstm_layer_flops(input, weight_ih, weight_hh)


def lstm_flop_formulas() -> dict:
    import torch

    return {torch.ops.aten.mkldnn_rnn_layer: _lstm_layer_flops,
            torch.ops.aten.mkldnn_rnn_layer_backward: _lstm_layer_backward_flops}


def gemm_rate(precision: str, threads: int, n: int = 2048, repeats: int = 5) -> float:
    """FLOP/s of this CPU's best square (n x n) matrix product in the training precision, on `threads`
    threads, best of `repeats`: an upper bound on the rate any training step here computes at."""
    import torch

    dtype = torch.bfloat16 if precision.startswith("bf16") else torch.float32
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    torch.mm(a, b)  # warm-up: the library's first call plans its kernels
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        torch.mm(a, b)
        best = min(best, time.perf_counter() - start)
    torch.set_num_threads(previous)
    return 2 * n**3 / best


def train_rates(algo: str, dataset: Path, obs_mode: str, steps: int, warmup: int, repeats: int, overrides: list[str] = (),
                threads: int | None = None, profile: bool = False, patch=None) -> tuple[list[float], dict]:
    """This project's training through the real Trainer and data module: steps/s per block, and in the
    info dict `step_flops`, the FLOPs of one step (its second, inside the warm-up; torch's flop counter).
    `patch(model)` changes the built model before training (--levers: the code before a lever)."""
    import lightning as L
    import torch

    from iris_common.precision import resolve_precision
    from iris_vision.algos import algo_class
    from iris_vision.algos.config import load_config
    from iris_vision.data.sequence import DataConfig, SequenceDataModule
    from iris_vision.training.run import seq_length

    cfg = load_config(algo, [], list(overrides))
    t = cfg["train"]
    torch.set_num_threads(threads or t["num_threads"] or torch_default_threads())
    L.seed_everything(0, verbose=False)
    dm = SequenceDataModule(DataConfig(path=str(dataset), obs_mode=obs_mode, obs_keys=cfg["data"]["obs_keys"],
                                       filter_key=cfg["data"]["filter_key"], seq_length=seq_length(cfg["algo"]),
                                       batch_size=int(t["batch_size"]), pad_end=bool(cfg["data"]["pad_end"])))
    model = algo_class(algo)(algo=cfg["algo"], spec=dm.spec.to_dict(), action_dim=dm.seq.action_dim, env_args=dm.env_args)
    model.fit_stats(dm)
    if patch is not None:
        patch(model)

    if warmup < 2:
        raise ValueError(f"--warmup {warmup}: at least 2 (the second step is counted for its FLOPs, untimed)")
    from torch.utils.flop_counter import FlopCounterMode

    class Clock(L.Callback):
        stamps: list[float] = []
        prof = None
        flops = FlopCounterMode(display=False, custom_mapping=lstm_flop_formulas())

        def on_train_batch_start(self, trainer, *args):
            if trainer.global_step == 1:  # gradient steps, not batch_idx, which restarts every epoch
                self.flops.__enter__()
            if profile and trainer.global_step == warmup:
                self.prof = torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU])
                self.prof.__enter__()

        def on_train_batch_end(self, trainer, *args):
            if trainer.global_step == 2:
                self.flops.__exit__(None, None, None)
            self.stamps.append(time.perf_counter())

    clock = Clock()
    clock.stamps = [time.perf_counter()]
    precision = resolve_precision(t["precision"], "cpu", "train.precision")
    trainer = L.Trainer(max_steps=warmup + steps * repeats, precision=precision, accelerator="cpu", devices=1, logger=False,
                        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False, callbacks=[clock])
    trainer.fit(model, datamodule=dm)
    if clock.prof is not None:
        clock.prof.__exit__(None, None, None)
        print(clock.prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=30))
    return block_rates(clock.stamps, warmup, steps), {"precision": precision, "threads": torch.get_num_threads(),
                                                      "step_flops": clock.flops.get_total_flops()}


# --- robomimic ------------------------------------------------------------------------------
def robomimic_installed() -> bool:
    import importlib.util

    return importlib.util.find_spec("robomimic") is not None


def robomimic_config(dataset: Path, out_dir: Path, steps: int, epochs: int, keys: list[str]) -> dict:
    """robomimic's default IRIS config, changed only in what a speed run must not do (rollouts,
    validation, saving, logging to TensorBoard, CUDA) and pointed at `dataset` with `keys` observed."""
    from robomimic.config import config_factory

    config = config_factory("iris")
    with config.values_unlocked():
        e, tr = config.experiment, config.train
        e.name, e.validate, e.rollout.enabled, e.render_video, e.save.enabled = "bench", False, False, False, False
        e.logging.log_tb, e.logging.terminal_output_to_txt = False, False
        e.epoch_every_n_steps = steps
        tr.data, tr.output_dir, tr.num_epochs, tr.cuda, tr.hdf5_filter_key = str(dataset), str(out_dir), epochs, False, None
        o = config.observation
        for modalities in (o.value_planner.planner.modalities.obs, o.value_planner.planner.modalities.subgoal,
                           o.value_planner.value.modalities.obs, o.actor.modalities.obs):
            modalities.low_dim = list(keys)
    return json.loads(config.dump())


def robomimic_rates(dataset: Path, steps: int, repeats: int, threads: int | None, work: Path) -> tuple[list[float], dict]:
    """robomimic's own scripts/train.py on `dataset`: steps/s of each epoch after the first (its
    warm-up; epoch_every_n_steps = steps, so the first epoch is `steps` long, not `warmup`)."""
    stub = work / "stub" / "mujoco_py"  # robomimic's robosuite wrapper imports mujoco_py at module level, never calls it here
    stub.mkdir(parents=True, exist_ok=True)
    (stub / "__init__.py").write_text('"""Stand-in for mujoco_py: robomimic.envs.env_robosuite imports it."""\n')
    cfg_path = work / "robomimic_iris.json"
    cfg_path.write_text(json.dumps(robomimic_config(dataset, work / "robomimic_out", steps, 1 + repeats, ROBOMIMIC_KEYS)))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(stub.parent), os.environ.get("PYTHONPATH")]))}
    code = ("import sys, runpy; sys.argv = ['train.py', '--config', sys.argv[1]]; "
            "runpy.run_module('robomimic.scripts.train', run_name='__main__')")
    if threads:  # robomimic's train.py calls torch.set_num_threads(2) itself; pin another count over it
        code = ("import torch; _set = torch.set_num_threads; torch.set_num_threads = lambda n: _set(" + str(int(threads)) + "); "
                + code)
    result = subprocess.run([sys.executable, "-c", code, str(cfg_path)], env=env, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError("robomimic's train.py failed:\n" + (result.stdout[-2000:] + result.stderr[-3000:]))
    minutes = [float(m) for m in re.findall(r'"Time_Epoch": ([0-9.eE+-]+)', result.stdout)]
    if len(minutes) != 1 + repeats:
        raise RuntimeError(f"expected {1 + repeats} epoch times from robomimic's train.py, found {len(minutes)}:\n"
                           + result.stdout[-2000:])
    return [steps / (m * 60.0) for m in minutes[1:]], {"precision": "fp32", "threads": threads or 2}


def lift_file(work: Path) -> Path:
    path = work / "lift_2demos.hdf5"
    subprocess.run([sys.executable, "-m", "iris_vision.scripts.collect_demos", "--task", "lift", "--num-demos", "2",
                    "--workers", "1", "--seed", "0", "--quiet", "--out", str(path)], check=True)
    return path


def against_robomimic(args, work: Path) -> None:
    dataset = Path(args.dataset) if args.dataset else lift_file(work)
    overrides = [f"data.obs_keys={json.dumps(ROBOMIMIC_KEYS)}", "data.filter_key=null"]  # robomimic: every demo, its keys
    ours, o_info = train_rates("iris", dataset, "low_dim", args.steps, args.warmup, args.repeats, overrides, args.threads)
    print(f"this project's IRIS ({o_info['precision']}, {o_info['threads']} thread(s)): "
          + ", ".join(f"{r:.2f}" for r in ours) + " steps/s", flush=True)
    if not robomimic_installed():
        print("robomimic is NOT installed: no ratio measured. Install it beside this project's pins with\n"
              "  pip install -e '.[robomimic]'   (or: pip install --no-deps robomimic==0.3.0 tensorboardX termcolor egl_probe)")
        print(f"| this project's IRIS | {statistics.median(ours):.2f} steps/s | robomimic: not installed |")
        print_ceiling(o_info, robomimic_rate=None)
        return
    theirs, r_info = robomimic_rates(dataset, args.steps, args.repeats, args.threads, work)
    print(f"robomimic 0.3.0's IRIS ({r_info['precision']}, {r_info['threads']} threads, its train.py): "
          + ", ".join(f"{r:.2f}" for r in theirs) + " steps/s", flush=True)
    a, b = statistics.median(ours), statistics.median(theirs)
    source = dataset if args.dataset else "2 scripted Lift demos (scripts/collect_demos.py)"
    print(f"\nfile: {source}, batch 100, T = 10, {args.repeats} blocks of {args.steps} steps, medians:")
    print("| | steps/s | precision | threads |\n|---|---|---|---|")
    print(f"| this project's IRIS | {a:.2f} | {o_info['precision']} | {o_info['threads']} |")
    print(f"| robomimic 0.3.0 IRIS | {b:.2f} | {r_info['precision']} | {r_info['threads']} |")
    print(f"| ratio (this / robomimic) | {a / b:.2f}x | | |")
    print_ceiling(o_info, robomimic_rate=b)


def print_ceiling(info: dict, robomimic_rate: float | None) -> None:
    """How fast this side's step could run here at all: its FLOPs at this CPU's best GEMM rate."""
    rate = gemm_rate(info["precision"], info["threads"])
    flops = info["step_flops"]
    line = (f"\narithmetic ceiling: one step is {flops / 1e9:.1f} GFLOP; this CPU's best {info['precision']} GEMM "
            f"(2048^3, {info['threads']} thread(s)) runs at {rate / 1e9:.0f} GFLOP/s, so at most {rate / flops:.2f} steps/s")
    if robomimic_rate:
        line += (f", {rate / flops / robomimic_rate:.2f}x robomimic; 3x robomimic ({3 * robomimic_rate:.2f} steps/s) "
                 f"needs {3 * robomimic_rate * flops / 1e9:.0f} GFLOP/s")
    print(line)


def per_critic_matmuls(model) -> None:
    """The critic ensemble as it was before the stacking: a ModuleList of MLPs run one after the
    other (same weights), for the --levers row that measures the batched ensemble."""
    import torch
    from torch import nn

    from iris_vision.algos.networks import mlp

    class PerCritic(nn.Module):
        def __init__(self, stacked):
            super().__init__()
            depth, num = len(stacked.weights), stacked.num
            hidden = [w.shape[-1] for w in stacked.weights[:-1]]
            self.nets = nn.ModuleList(mlp(stacked.weights[0].shape[1], hidden, stacked.weights[-1].shape[-1]) for _ in range(num))
            with torch.no_grad():
                for k, net in enumerate(self.nets):
                    for i in range(depth):
                        net[2 * i].weight.copy_(stacked.weights[i][k].t())
                        net[2 * i].bias.copy_(stacked.biases[i][k, 0])
            self.nets.requires_grad_(stacked.weights[0].requires_grad)

        def forward(self, x):
            return torch.stack([net(x) for net in self.nets], dim=0)

    critics = model.value.critics
    critics.online, critics.target = PerCritic(critics.online), PerCritic(critics.target)


LEVERS = [  # (name, overrides that turn one lever off or change it, patch), each against the shipped defaults
    ("shipped defaults", []),
    ("per-critic matmuls (the ensemble before stacking)", [], per_critic_matmuls),
    ("per-tensor Adam (algo.fused_adam=false)", ["algo.fused_adam=false"]),
    ("fp32 everywhere (train.precision=32-true)", ["train.precision=32-true"]),
    ("every network bf16 (algo.fp32_networks=[])", ["algo.fp32_networks=[]"]),
    ("goals and value fp32 (algo.fp32_networks=[goals,value])", ["algo.fp32_networks=[goals,value]"]),
    ("value and its target fp32 (algo.fp32_networks=[value,value_target])", ["algo.fp32_networks=[value,value_target]"]),
    ("1 thread (train.num_threads=1)", ["train.num_threads=1"]),
    ("2 threads (train.num_threads=2)", ["train.num_threads=2"]),
    ("shipped defaults again (drift and noise)", []),
]


def levers(args, work: Path) -> None:
    dataset = work / "synthetic.hdf5"
    synthetic_dataset(dataset)
    print("IRIS at configs/iris/iris.yaml (robomimic's sizes), 32-D observations, one lever changed per row")
    print("| variant | steps/s (median) | / shipped |\n|---|---|---|")
    base = None
    for name, overrides, *patch in LEVERS:
        rates, info = train_rates("iris", dataset, "image", args.steps, args.warmup, args.repeats, overrides, args.threads,
                                  patch=patch[0] if patch else None)
        rate = statistics.median(rates)
        base = base or rate
        print(f"| {name}: {info['precision']}, {info['threads']} thread(s) | {rate:.2f} | {rate / base:.2f} |", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--algos", default="iris,iris_no_q,iris_no_goal_vae,bc,bc_rnn,bcq")
    p.add_argument("--against-robomimic", action="store_true")
    p.add_argument("--levers", action="store_true")
    p.add_argument("--profile", action="store_true")
    p.add_argument("--dataset", help="--against-robomimic: a robomimic-layout file with the keys above (default: 2 Lift demos)")
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--warmup", type=int, default=10)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--threads", type=int, default=None, help="default: each side's own default")
    args = p.parse_args(argv)
    if args.threads:
        os.environ["OMP_NUM_THREADS"] = str(args.threads)
    import torch

    from iris_common.precision import native_bf16

    torch_default_threads()  # before any row sets its own
    print(f"torch {torch.__version__}, {os.cpu_count()} CPUs, {args.repeats} blocks of {args.steps} steps after {args.warmup}")
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        if args.against_robomimic:
            against_robomimic(args, work)
        elif args.levers:
            levers(args, work)
        elif args.profile:
            dataset = work / "synthetic.hdf5"
            synthetic_dataset(dataset)
            rates, info = train_rates("iris", dataset, "image", args.steps, args.warmup, 1, threads=args.threads, profile=True)
            print(f"IRIS at its defaults ({info['precision']}, {info['threads']} thread(s)), profiled: {rates[0]:.2f} steps/s")
        else:
            dataset = work / "synthetic.hdf5"
            synthetic_dataset(dataset)
            print("| algo | fp32 steps/s | bf16 steps/s | bf16 / fp32 |\n|---|---|---|---|")
            for algo in args.algos.split(","):
                fp32 = statistics.median(train_rates(algo, dataset, "image", args.steps, args.warmup, args.repeats,
                                                     ["train.precision=32-true"], args.threads)[0])
                if not native_bf16():  # refused there: oneDNN has no bf16 LSTM (iris_common/precision.py)
                    print(f"| {algo} | {fp32:.2f} | – (no native bf16 on this CPU) | – |", flush=True)
                    continue
                bf16 = statistics.median(train_rates(algo, dataset, "image", args.steps, args.warmup, args.repeats,
                                                     ["train.precision=bf16-mixed"], args.threads)[0])
                print(f"| {algo} | {fp32:.2f} | {bf16:.2f} | {bf16 / fp32:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
