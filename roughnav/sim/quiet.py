"""pybullet without its build banner.

pybullet prints "pybullet build time: ..." from C to stderr when it is imported, once per
process (every study worker too), which no Python redirect catches. Here pybullet is imported,
and DIRECT clients are connected, with file descriptor 2 pointed at /dev/null (C's buffers
flushed before it is restored). Python errors raised meanwhile still surface as exceptions.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager


def _flush_c_stdio() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


@contextmanager
def _silenced_stderr() -> Iterator[None]:
    sys.stderr.flush()
    _flush_c_stdio()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
        _flush_c_stdio()
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


with _silenced_stderr():
    import pybullet


def connect_direct() -> int:
    """A new DIRECT pybullet client, without the banner."""
    with _silenced_stderr():
        return pybullet.connect(pybullet.DIRECT)


__all__ = ["connect_direct", "pybullet"]
