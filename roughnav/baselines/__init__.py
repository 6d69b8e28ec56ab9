"""Baselines: the random policy (roughnav.planning.RandomController), SB3 HER and Map Planner."""
