"""Reinforcement learning on the station: a Gymnasium environment (and, later, TRPO)."""
