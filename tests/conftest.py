"""Shared fixtures: a session-wide cache directory, so tests never touch ~/.cache."""

from __future__ import annotations

import os
import tempfile

import pytest

_CACHE = tempfile.mkdtemp(prefix="roughnav-test-cache-")
os.environ["ROUGHNAV_CACHE_DIR"] = _CACHE


@pytest.fixture(scope="session")
def cache_root() -> str:
    """The cache directory the test session shares."""
    return _CACHE
