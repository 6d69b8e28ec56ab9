"""Learned parts: the CVAE landmark generator and the goal-conditioned double DQN controller."""
