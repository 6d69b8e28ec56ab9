"""bf16 matrix products for the wide first layers of the Q-heads (CPU AMX).

The heads' first layer is 8192 -> 1024: a quarter of an update's time in float32. This CPU
has AMX bf16 tiles; one (75, 4096) x (4096, 1024) product took 1.3 ms in bf16 and 6.5 ms in
float32 here. ``bf16_linear`` rounds the inputs and the weight to bf16, multiplies, and returns
float32; the backward pass runs the same way and returns float32 gradients, so the optimiser
keeps float32 master weights. Autocast does the same rounding with more copies (measured fwd +
bwd of two 4096-wide halves on 75 rows: autocast 18-24 ms, this 16-19 ms, float32 24-31 ms).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class _Bf16Linear(torch.autograd.Function):
    @staticmethod
    def forward(
        ctx: torch.autograd.function.FunctionCtx,
        x: torch.Tensor,
        weight: torch.Tensor,
        bias: torch.Tensor | None,
    ) -> torch.Tensor:
        xb, wb = x.to(torch.bfloat16), weight.to(torch.bfloat16)
        ctx.save_for_backward(xb, wb)
        ctx.has_bias = bias is not None  # type: ignore[attr-defined]
        out = torch.mm(xb, wb.t()).float()
        return out if bias is None else out.add_(bias)

    @staticmethod
    def backward(  # type: ignore[override]
        ctx: torch.autograd.function.FunctionCtx, grad: torch.Tensor
    ) -> tuple[torch.Tensor | None, ...]:
        xb, wb = ctx.saved_tensors  # type: ignore[attr-defined]
        gb = grad.to(torch.bfloat16)
        needs = ctx.needs_input_grad  # type: ignore[attr-defined]
        grad_x = torch.mm(gb, wb).float() if needs[0] else None
        # A contiguous transposed gradient: 0.9 ms against 1.6 ms for a strided one (73 rows).
        grad_w = torch.mm(gb.t().contiguous(), xb).float() if needs[1] else None
        grad_b = grad.sum(0) if ctx.has_bias and needs[2] else None  # type: ignore[attr-defined]
        return grad_x, grad_w, grad_b


def bf16_linear(
    x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None = None
) -> torch.Tensor:
    """x W^T + b with bf16 products and float32 inputs, outputs and gradients (2-D x)."""
    return _Bf16Linear.apply(x, weight, bias)


def linear(
    x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None, bf16: bool
) -> torch.Tensor:
    """``bf16_linear`` or float32 ``F.linear``."""
    return bf16_linear(x, weight, bias) if bf16 else F.linear(x, weight, bias)


class Bf16Linear(nn.Linear):
    """An ``nn.Linear`` whose products run in bf16 (see ``bf16_linear``)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """x W^T + b in bf16 products."""
        return bf16_linear(x, self.weight, self.bias)

    @classmethod
    def sharing(cls, layer: nn.Linear) -> Bf16Linear:
        """A Bf16Linear over the same parameter objects (an optimiser over them stays valid)."""
        new = cls.__new__(cls)
        nn.Module.__init__(new)
        new.in_features, new.out_features = layer.in_features, layer.out_features
        new.weight, new.bias = layer.weight, layer.bias
        return new
