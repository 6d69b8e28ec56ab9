"""Figures and tables: from single mazes up to every figure of the paper."""
