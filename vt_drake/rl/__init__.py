"""Reinforcement learning on the station: the Gymnasium environment, TRPO and imitation (behaviour cloning,
DAgger), evaluation under the protocol, and run state that carries no code."""
