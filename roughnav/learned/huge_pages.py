"""Large CPU tensors on transparent huge pages: PyTorch's ``THP_MEM_ALLOC_ENABLE``.

A conv's activations over a batch of views are 100-200 MB. glibc maps each such block afresh
and unmaps it on free, so every update faults it in again, 4 KB at a time: in the encoder's
forward and backward that was over a third of the time (float32 and bf16). With
``THP_MEM_ALLOC_ENABLE=1`` PyTorch aligns blocks of 2 MB or more to pages and advises the
kernel to back them with 2 MB pages (``madvise(MADV_HUGEPAGE)``): about 500 times fewer faults,
the same kernels on the same numbers, so no result changes and memory is still returned on
free. ``roughnav bench train`` times the update with and without it in one run.

PyTorch reads the variable once, at its first CPU allocation, so roughnav sets it when it is
imported (``roughnav/__init__.py``), before torch. ``ROUGHNAV_HUGE_PAGES``: ``auto`` (the
default: on where the kernel offers transparent huge pages, ``always`` or ``madvise`` in
``/sys/kernel/mm/transparent_hugepage/enabled``) or ``off``. A ``THP_MEM_ALLOC_ENABLE`` set by
the user is left as it is. What took effect is recorded in each unit's runtime.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

from roughnav.errors import RoughnavError

CHOICES = ("auto", "off")
TORCH_VARIABLE = "THP_MEM_ALLOC_ENABLE"
SYSFS = Path("/sys/kernel/mm/transparent_hugepage/enabled")


def huge_pages_setting() -> str:
    """``ROUGHNAV_HUGE_PAGES`` (auto | off), checked."""
    value = os.environ.get("ROUGHNAV_HUGE_PAGES", "auto").strip().lower() or "auto"
    if value not in CHOICES:
        raise RoughnavError(
            f"ROUGHNAV_HUGE_PAGES={value!r}: use one of {', '.join(CHOICES)} "
            "(auto puts large CPU tensors on transparent huge pages where the kernel has them)"
        )
    return value


def kernel_mode(path: Path = SYSFS) -> str:
    """The kernel's transparent huge page mode (always | madvise | never), or 'none' where
    it has none (not Linux, or no THP)."""
    try:
        text = path.read_text()
    except OSError:
        return "none"
    chosen = [word.strip("[]") for word in text.split() if word.startswith("[")]
    return chosen[0] if chosen else "none"


def request_huge_pages() -> None:
    """Ask PyTorch for huge pages (before torch is imported) where the setting and the kernel
    allow; a bad setting is left for ``huge_pages_state`` to report."""
    try:
        wanted = huge_pages_setting() == "auto"
    except RoughnavError:
        return
    if wanted and kernel_mode() in ("always", "madvise"):
        os.environ.setdefault(TORCH_VARIABLE, "1")


def huge_pages_state() -> str:
    """What took effect in this process, for a unit's records: 'on (madvise)', or 'off' and
    why. Checks the setting (a bad one raises)."""
    setting = huge_pages_setting()
    mode = kernel_mode()
    if mode not in ("always", "madvise"):
        return f"off (kernel THP {mode})"
    variable = os.environ.get(TORCH_VARIABLE)
    if variable != "1":
        return (
            "off (ROUGHNAV_HUGE_PAGES=off)"
            if setting == "off"
            else f"off ({TORCH_VARIABLE}={variable!r})"
        )
    if not _page_aligned():
        return "off (torch allocated memory before roughnav was imported)"
    return f"on ({mode})"


@functools.cache
def _page_aligned() -> bool:
    """Whether torch page-aligns large blocks, as it does only with the variable read as on
    (glibc's own large blocks sit 16 bytes into a page); fixed for a process once torch has
    read the variable, so asked once."""
    import torch

    blocks = [torch.empty(2**20) for _ in range(3)]  # 4 MB each
    return all(b.data_ptr() % 4096 == 0 for b in blocks)
