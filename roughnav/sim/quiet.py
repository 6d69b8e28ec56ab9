"""pybullet without its import banner.

pybullet's C extension prints "pybullet build time: ..." to the process's stdout when it is
first imported, which corrupts ``--json`` output. The import runs with file descriptor 1
pointed at /dev/null.
"""

from __future__ import annotations

import os
import sys


def _import_quietly():
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:  # no real stdout (an embedded interpreter): nothing to hide
        import pybullet

        return pybullet
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        import pybullet
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
    return pybullet


pybullet = _import_quietly()
