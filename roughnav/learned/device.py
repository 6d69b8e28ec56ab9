"""The device every trained component runs on: ``auto | cpu | cuda | cuda:N``.

One setting for the controller, the CVAE, SB3 HER (through SB3's own ``device``) and Map
Planner's UVFA, resolved like ``precision``: ``auto`` is the first CUDA device when torch sees
one, else the CPU. It is a run setting, not part of a config (a config says what to train, the
device where): ``--device`` on ``roughnav study run``, ``roughnav train ...`` and ``roughnav
bench train``, or ``ROUGHNAV_DEVICE`` in the environment (what a Dask worker's job carries).

The kind of device (``cpu`` or ``cuda``) changes numbers (other kernels), so it is part of a
trained unit's key where it is not the CPU; which GPU of a kind is not (``cuda:0`` and
``cuda:1`` give the same bits), so units computed on one GPU are found on another.
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterator
from contextlib import contextmanager

from roughnav.errors import RoughnavError

#: The environment variable holding the run's device setting (``auto`` when unset).
DEVICE_ENV = "ROUGHNAV_DEVICE"
#: The evaluation units' own setting (``--eval-device``; the run's device when unset).
EVAL_DEVICE_ENV = "ROUGHNAV_EVAL_DEVICE"
DEVICE_CHOICES = "auto, cpu, cuda or cuda:N"
_PATTERN = re.compile(r"auto|cpu|cuda(:\d+)?")


def check_device(setting: str) -> str:
    """The setting itself if it is auto, cpu, cuda or cuda:N; else a one-line error."""
    if not isinstance(setting, str) or not _PATTERN.fullmatch(setting):
        raise RoughnavError(f"device {setting!r}: use {DEVICE_CHOICES}")
    return setting


def device_setting(evaluation: bool = False) -> str:
    """This run's device setting: ``ROUGHNAV_DEVICE`` if set, else ``auto``; with
    ``evaluation``, ``ROUGHNAV_EVAL_DEVICE`` first (evaluation units can run elsewhere)."""
    names = (EVAL_DEVICE_ENV, DEVICE_ENV) if evaluation else (DEVICE_ENV,)
    for name in names:
        value = os.environ.get(name, "").strip()
        if value:
            try:
                return check_device(value)
            except RoughnavError as error:
                raise RoughnavError(f"{name}: {error}") from None
    return "auto"


def cuda_count() -> int:
    """How many CUDA devices torch sees here (0 without CUDA)."""
    import torch

    return torch.cuda.device_count() if torch.cuda.is_available() else 0


def resolve_device(setting: str | None = None) -> str:
    """``cpu`` or ``cuda:N`` for a setting (default: this run's) on this machine.

    ``auto`` takes ``cuda:0`` where torch sees a GPU; asking for a GPU that is not there is a
    one-line error (a run never falls back to the CPU behind the user's back)."""
    setting = check_device(setting or device_setting())
    count = cuda_count()
    if setting == "auto":
        return "cuda:0" if count else "cpu"
    if setting == "cpu":
        return "cpu"
    index = int(setting.partition(":")[2] or 0)
    if index >= count:
        seen = f"{count} CUDA device(s)" if count else "no CUDA device"
        raise RoughnavError(f"device {setting!r}: torch sees {seen} on this machine")
    return f"cuda:{index}"


def device_kind(setting: str | None = None) -> str:
    """``cpu`` or ``cuda``: the kind a setting runs on, the part of a unit's key it changes.

    An explicit ``cuda`` is ``cuda`` without a GPU here (a study submitted from a laptop to a
    cluster's GPU workers); ``auto`` is resolved on this machine."""
    setting = check_device(setting or device_setting())
    if setting.startswith("cuda"):
        return "cuda"
    return resolve_device(setting).partition(":")[0]


def device_info(device: str) -> dict[str, str]:
    """The resolved device and, for a GPU, its name (manifests, MLflow tags, provenance)."""
    info = {"device": device}
    if device.startswith("cuda"):
        import torch

        info["device_name"] = torch.cuda.get_device_name(int(device.partition(":")[2] or 0))
    return info


@contextmanager
def using_device(setting: str | None, evaluation: str | None = None) -> Iterator[None]:
    """``ROUGHNAV_DEVICE`` (and ``ROUGHNAV_EVAL_DEVICE``) set inside the block, then restored;
    None leaves a variable as it is."""
    chosen = {DEVICE_ENV: setting, EVAL_DEVICE_ENV: evaluation}
    previous = {name: os.environ.get(name) for name in chosen}
    for name, value in chosen.items():
        if value is not None:
            os.environ[name] = check_device(value)
    try:
        yield
    finally:
        for name, value in previous.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
