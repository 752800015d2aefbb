#!/usr/bin/env python
"""The IRIS actor's LSTM alone, one training step (forward, backward, fused Adam) in ms, in one process.

    python benchmarks/bench_lstm.py [--in-dim 38] [--steps 60] [--warmup 10] [--threads 2]

robomimic's sizes (2 layers of 400, batch 100, T = 10; 38 inputs = Lift's state and goal) as
torch's nn.LSTM (oneDNN's fused kernel) under bf16 autocast and in fp32, against the same cell written
out step by step (one input projection per layer for all T steps, one recurrent matmul per step,
gates in fp32), eager and under torch.compile. The LSTM is 60 % of an IRIS step (bench_train.py
--profile), so this says how far a faster LSTM could move the ratio against robomimic.
"""

from __future__ import annotations

import argparse
import time

import torch
from torch import nn

from iris_common.precision import native_bf16

BATCH, T, HIDDEN, LAYERS = 100, 10, 400, 2


class WrittenOutLSTM(nn.Module):
    """nn.LSTM's equations, batch-first, zero initial state; returns the last layer's outputs (B, T, H)."""

    def __init__(self, in_dim: int, hidden: int, layers: int):
        super().__init__()
        self.hidden = hidden
        self.input = nn.ModuleList(nn.Linear(in_dim if i == 0 else hidden, 4 * hidden) for i in range(layers))
        self.recurrent = nn.ModuleList(nn.Linear(hidden, 4 * hidden, bias=False) for _ in range(layers))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for w_in, w_rec in zip(self.input, self.recurrent):
            gates_in = w_in(x)  # every step's input projection in one matmul
            h = gates_in.new_zeros(len(x), self.hidden)
            c = torch.zeros(len(x), self.hidden)
            out = []
            for t in range(x.shape[1]):
                i, f, g, o = (gates_in[:, t] + w_rec(h)).float().chunk(4, 1)
                c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
                h = (torch.sigmoid(o) * torch.tanh(c)).to(gates_in.dtype)
                out.append(h)
            x = torch.stack(out, 1)
        return x


def ms_per_step(model: nn.Module, in_dim: int, bf16: bool, steps: int, warmup: int) -> float:
    opt = torch.optim.Adam(model.parameters(), fused=True)
    x = torch.randn(BATCH, T, in_dim)
    for i in range(warmup + steps):
        if i == warmup:
            start = time.perf_counter()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            y = model(x)
            loss = (y[0] if isinstance(y, tuple) else y).float().pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    return (time.perf_counter() - start) / steps * 1e3


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--in-dim", type=int, default=38)
    p.add_argument("--steps", type=int, default=60)
    p.add_argument("--warmup", type=int, default=10, help="untimed steps first (compilation happens here)")
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    def lstm() -> nn.Module:
        return nn.LSTM(args.in_dim, HIDDEN, LAYERS, batch_first=True)

    variants = {
        "nn.LSTM, bf16 autocast (shipped)": (lstm, True),
        "nn.LSTM, fp32": (lstm, False),
        "written out, bf16 autocast": (lambda: WrittenOutLSTM(args.in_dim, HIDDEN, LAYERS), True),
        "written out, fp32": (lambda: WrittenOutLSTM(args.in_dim, HIDDEN, LAYERS), False),
        "written out, bf16, torch.compile": (lambda: torch.compile(WrittenOutLSTM(args.in_dim, HIDDEN, LAYERS)), True),
    }
    if not native_bf16():  # oneDNN has no bf16 LSTM here; precision auto trains it in fp32
        variants = {"nn.LSTM, fp32 (shipped here: no native bf16)": (lstm, False),
                    **{k: v for k, v in variants.items() if not k.startswith("nn.LSTM")}}
    print(f"LSTM {LAYERS}x{HIDDEN}, batch {BATCH}, T {T}, {args.in_dim} inputs, {args.threads} threads, "
          f"{args.steps} timed steps each")
    print("| variant | ms per step | / shipped |\n|---|---|---|")
    shipped = None
    for name, (build, bf16) in variants.items():
        ms = ms_per_step(build(), args.in_dim, bf16, args.steps, args.warmup)
        shipped = shipped or ms
        print(f"| {name} | {ms:.1f} | {shipped / ms:.2f} |", flush=True)


if __name__ == "__main__":
    main()
