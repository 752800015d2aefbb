"""bf16 only where the machine runs it natively: the one test of that, and what `precision: auto` means.

oneDNN runs bf16 matmuls, convolutions and LSTMs natively on CPUs with AMX or AVX512-BF16 (there,
landmark training ran 2.7x and IRIS 1.3x faster than fp32; docs/results.md, Speed). Elsewhere (AVX2
CPUs such as AMD Zen 3 and most laptops) it emulates them: landmark training ran 9x slower than fp32,
and the LSTM has no bf16 kernel at all ("could not create a primitive descriptor for the LSTM forward
propagation primitive"). Hence the configs' `precision: auto`.
"""

from __future__ import annotations

import torch


def native_bf16(device: str = "cpu") -> bool:
    """Whether `device` ("cpu" or "cuda") runs bf16 matmuls natively."""
    if device == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    return bool(torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported())


def refuse_emulated_bf16(setting: str, fix: str, device: str = "cpu") -> None:
    """Raise, naming `setting` (e.g. "train.precision=bf16-mixed") and `fix`, unless `device` runs bf16 natively."""
    if not native_bf16(device):
        raise ValueError(f"{setting}: this {device} has no native bf16 (on a CPU: AMX or AVX512-BF16), where bf16 "
                         "runs emulated (landmark training 9x slower than fp32) or fails (oneDNN has no bf16 LSTM); "
                         f"fix: {fix}")


def trainer_device(accelerator: str) -> str:
    """The device kind a Lightning `accelerator` setting trains on: "cuda" or "cpu"."""
    if accelerator in ("gpu", "cuda") or (accelerator == "auto" and torch.cuda.is_available()):
        return "cuda"
    return "cpu"


def resolve_precision(precision: str, accelerator: str, key: str) -> str:
    """Lightning's precision for a config's `precision` (named `key` in errors): auto is bf16-mixed where
    the device `accelerator` selects runs bf16 natively, else 32-true. bf16 asked for where it is not
    native is refused: it would run many times slower than fp32, or fail in the LSTM."""
    device = trainer_device(accelerator)
    if precision == "auto":
        return "bf16-mixed" if native_bf16(device) else "32-true"
    if str(precision).startswith("bf16"):
        refuse_emulated_bf16(f"{key}={precision}", f"--set {key}=auto (bf16 where native, else fp32), or 32-true", device)
    return precision
