"""Baselines: random policy, SB3 HER and Map Planner (issue 5)."""
