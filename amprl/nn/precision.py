"""Mixed precision for the networks: ``train.precision`` = ``auto`` | ``fp32`` | ``bf16``.

Under bf16 each MLP's hidden layers run under ``torch.autocast(..., dtype=torch.bfloat16)`` (their matmuls
in bf16, fp32 accumulation) and its **output layer stays fp32**, fed the hidden features cast back to fp32:
the policy mean, V(s) and D(φ) are fp32 numbers. (With the output layer in bf16 too, V near 50 is
rounded to 0.25 and (measured with a throwaway patch) the value loss at iteration 16 went from 0.251 to 0.589; the action mean, rounded
at 0.004 against σ = 0.055, moves each log-probability by ~0.1.) Weights, optimiser state,
normalisers, returns, advantages and losses stay fp32, and so do checkpoints: a run may resume under
another precision.

``auto`` resolves to bf16 where the hardware computes it natively — a CPU with AVX-512 BF16 or AMX
(``torch.cpu._is_avx512_bf16_supported``), a CUDA GPU that reports bf16 support — and to fp32
elsewhere (on a CPU without it, bf16 is emulated and slower than fp32).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Literal

import torch
from torch import nn

Precision = Literal["auto", "fp32", "bf16"]


def bf16_is_native(device: str | torch.device = "cpu") -> bool:
    """Does ``device`` run bf16 matmuls natively (fast)?"""
    device = torch.device(device)
    if device.type == "cuda":
        return torch.cuda.is_available() and torch.cuda.is_bf16_supported()
    if device.type == "cpu":
        cpu = torch.cpu
        return bool(getattr(cpu, "_is_avx512_bf16_supported", lambda: False)()
                    or getattr(cpu, "_is_amx_tile_supported", lambda: False)())
    return False


def resolve_precision(precision: Precision, device: str | torch.device = "cpu") -> Literal["fp32", "bf16"]:
    """``auto`` → ``bf16`` where :func:`bf16_is_native`, else ``fp32``; the others as they are."""
    if precision == "auto":
        return "bf16" if bf16_is_native(device) else "fp32"
    if precision not in ("fp32", "bf16"):
        raise ValueError(f"precision must be auto, fp32 or bf16, got {precision!r}")
    return precision


def describe_precision(precision: Precision, device: str | torch.device = "cpu") -> str:
    """One line for the start-up log: what runs in which precision, and why."""
    got = resolve_precision(precision, device)
    dev = torch.device(device).type
    why = (f"auto: {dev} {'has' if got == 'bf16' else 'lacks'} native bf16" if precision == "auto"
           else f"train.precision={precision}")
    if got == "bf16" and not bf16_is_native(device):
        why += f"; {dev} lacks native bf16, so it is emulated (slower than fp32)"
    return f"precision {got} ({why})" + (": hidden layers in bf16, outputs, weights and losses fp32"
                                         if got == "bf16" else "")


def set_precision(modules: Iterable[nn.Module], precision: Precision, device: str | torch.device = "cpu") -> str:
    """Make each network in ``modules`` (anything with a ``bf16`` attribute) run at ``precision``; returns
    the resolved precision."""
    got = resolve_precision(precision, device)
    for m in modules:
        if m is not None:
            m.bf16 = got == "bf16"
    return got


def mlp_forward(net: nn.Sequential, x: torch.Tensor, bf16: bool) -> torch.Tensor:
    """``net(x)``; with ``bf16``, all but its last layer under bf16 autocast and the last in fp32."""
    if not bf16:
        return net(x)
    with torch.autocast(x.device.type, dtype=torch.bfloat16):
        for layer in net[:-1]:
            x = layer(x)
    return net[-1](x.float())
