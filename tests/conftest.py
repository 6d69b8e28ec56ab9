"""Shared fixtures: a session-wide cache directory, so tests never touch ~/.cache."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import pytest
from helpers import PIPELINE, TINY, write_study

from roughnav.pipeline import Workspace, resolve_study, run_study

# Under pytest-xdist (`make test` runs `-n auto --dist worksteal`) each worker is pinned to its
# own share of the cores (one core each on 2 cores) before torch is imported: its torch threads,
# and every study process it spawns (which inherit the mask; roughnav sizes its threads by it),
# then stay there instead of each worker's torch taking every core (measured: -n 2 without
# pinning was slower than one process).
_WORKER = os.environ.get("PYTEST_XDIST_WORKER", "")
if _WORKER.startswith("gw") and hasattr(os, "sched_setaffinity"):
    _cores = sorted(os.sched_getaffinity(0))
    _n = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    _share = len(_cores) // _n
    if _share >= 1:
        _i = int(_WORKER[2:]) % _n
        os.sched_setaffinity(0, set(_cores[_i * _share : (_i + 1) * _share]))
        # torch is imported above (through the helpers), and its thread pool was sized by the
        # mask it found then: two threads on one core spin against each other (measured: a
        # training test 8x slower), so the pool is resized to the share.
        import torch

        torch.set_num_threads(_share)

_CACHE = tempfile.mkdtemp(prefix="roughnav-test-cache-")
os.environ["ROUGHNAV_CACHE_DIR"] = _CACHE
# Removed when this process ends (each xdist worker and the controller make their own).
atexit.register(shutil.rmtree, _CACHE, ignore_errors=True)


@pytest.fixture(scope="session")
def cache_root() -> str:
    """The cache directory the test session shares."""
    return _CACHE


@pytest.fixture(scope="session")
def finished(tmp_path_factory):
    """A finished tiny study: (study file, workspace, first summary)."""
    folder = tmp_path_factory.mktemp("tiny")
    path = write_study(folder, TINY)
    workspace = Workspace(folder / "ws")
    summary = run_study(resolve_study(path), PIPELINE, workspace)
    return path, workspace, summary
