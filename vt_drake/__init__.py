"""vt_drake: a Drake simulator and learning stack for peg insertion with vision and touch.

Importing the package registers its Gymnasium environment (``vt_drake.rl.env.PegInsertionEnv``)::

    import gymnasium as gym
    import vt_drake  # noqa: F401

    env = gym.make("vt_drake/PegInsertion-v0", scenario="square", observation="state", max_steps=100)

The keyword arguments are ``PegInsertionEnv``'s. The entry point is a string: nothing of the
environment is imported until ``gym.make``.
"""

import gymnasium

ENV_ID = "vt_drake/PegInsertion-v0"

if ENV_ID not in gymnasium.registry:
    # No max_episode_steps: the environment ends its own episodes (max_steps, truncated).
    gymnasium.register(id=ENV_ID, entry_point="vt_drake.rl.env:PegInsertionEnv")
