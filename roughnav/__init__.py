"""roughnav: a reproducibility harness for hierarchical navigation with rough 2-D maps."""

__version__ = "0.2.0"
