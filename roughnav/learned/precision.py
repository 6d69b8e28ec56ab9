"""Numeric precision chosen by the hardware: bf16 only where the CPU runs it natively.

bf16 products are the fast path on CPUs with AMX tiles or AVX512-BF16 (several times faster
than float32 there). On an AVX2-only CPU bf16 is emulated and several times slower than
float32 (``roughnav bench train --precision bfloat16`` shows it), so ``auto`` picks float32
there and keeps every other lever (deduplication, projections, target caching,
compact replay, channels_last, fused Adam).

The probe reads torch's CPU capability (which honours ``ATEN_CPU_CAPABILITY``), the CPU flags
and oneDNN's ISA cap (``ONEDNN_MAX_CPU_ISA``), so the slow branch can be forced on any machine:
``ATEN_CPU_CAPABILITY=avx2 ONEDNN_MAX_CPU_ISA=AVX2`` makes this machine an AVX2 one.
"""

from __future__ import annotations

import os
import platform
import warnings
from dataclasses import dataclass
from functools import lru_cache

from roughnav.errors import RoughnavError

PRECISIONS = ("auto", "float32", "bfloat16")
#: CPU flags (/proc/cpuinfo) that mean native bf16 products.
BF16_FLAGS = ("amx_bf16", "avx512_bf16")


@dataclass(frozen=True)
class CpuInfo:
    """What decides the precision: the CPU model, torch's capability, flags, oneDNN's cap."""

    model: str
    capability: str
    """``torch.backends.cpu.get_cpu_capability()``: DEFAULT, AVX2, AVX512, ..."""
    flags: frozenset[str]
    onednn_max_isa: str = ""
    """``ONEDNN_MAX_CPU_ISA`` if set (it can forbid the bf16 instructions)."""

    @property
    def native_bf16(self) -> bool:
        """Whether bf16 products run in hardware here (AMX or AVX512-BF16, not capped)."""
        if not self.capability.upper().startswith("AVX512"):
            return False
        if not any(flag in self.flags for flag in BF16_FLAGS):
            return False
        isa = self.onednn_max_isa.upper()
        return not isa or isa == "ALL" or any(k in isa for k in ("BF16", "AMX", "AVX10"))

    def to_dict(self) -> dict[str, str]:
        """Plain strings for JSON, MLflow tags and manifests."""
        return {
            "cpu_model": self.model,
            "cpu_capability": self.capability,
            "cpu_native_bf16": str(self.native_bf16).lower(),
        }


def _cpuinfo() -> tuple[str, frozenset[str]]:
    model, flags = platform.processor() or platform.machine(), frozenset()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name":
                    model = value.strip()
                elif key in ("flags", "Features") and not flags:
                    flags = frozenset(value.split())
    except OSError:
        pass
    return model, flags


@lru_cache(maxsize=1)
def probe_cpu() -> CpuInfo:
    """This machine's CpuInfo (read once per process)."""
    import torch

    model, flags = _cpuinfo()
    return CpuInfo(
        model=model,
        capability=str(torch.backends.cpu.get_cpu_capability()),
        flags=flags,
        onednn_max_isa=os.environ.get("ONEDNN_MAX_CPU_ISA", ""),
    )


_warned: set[str] = set()


def resolve_precision(setting: str, cpu: CpuInfo | None = None, device: str = "cpu") -> str:
    """``float32`` or ``bfloat16`` for a setting of auto | float32 | bfloat16 on this CPU
    (or on the CUDA ``device``, a resolved ``cuda:N``).

    ``auto`` takes bf16 only where it is native: on a GPU, where torch says it supports bf16
    (Ampere and later). Forcing bf16 on a CPU without it prints one warning per process.
    """
    check_precision(setting)
    if device.startswith("cuda"):
        import torch

        with torch.cuda.device(device):
            native = torch.cuda.is_bf16_supported()
        return ("bfloat16" if native else "float32") if setting == "auto" else setting
    cpu = cpu or probe_cpu()
    if setting == "auto":
        return "bfloat16" if cpu.native_bf16 else "float32"
    if setting == "bfloat16" and not cpu.native_bf16 and "bf16" not in _warned:
        _warned.add("bf16")
        warnings.warn(
            f"precision bfloat16 forced on a CPU without native bf16 ({cpu.model}, torch "
            f"capability {cpu.capability}): emulated bf16 is several times slower than float32",
            RuntimeWarning,
            stacklevel=2,
        )
    return setting


def check_precision(setting: str) -> str:
    """The setting itself if it is one of PRECISIONS, else a one-line error."""
    if setting not in PRECISIONS:
        raise RoughnavError(f"precision {setting!r}: use one of {', '.join(PRECISIONS)}")
    return setting


def runtime_info(precision: str, device: str = "cpu") -> dict[str, str]:
    """The precision chosen, the device it ran on, the CPU and whether large tensors sat on
    huge pages, for a unit's records."""
    from roughnav.learned.device import device_info
    from roughnav.learned.huge_pages import huge_pages_state

    info = {"precision": precision, **device_info(device), **probe_cpu().to_dict()}
    return {**info, "huge_pages": huge_pages_state()}
