"""Benchmarks behind ``roughnav bench``: speed targets are checked here, not in tests."""
