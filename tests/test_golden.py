"""Golden artifact: what the shipped policy does on a committed observation, pinned, so that a refactor that
changes what the shipped weights do (loading, observation, locator, network, action map) fails.

``tests/data/golden_observation.npz``: the station outputs a learned policy reads, at 4 s of a heuristic
episode (square_no_stop, seed 11: the peg at the bottom of the hole, pressing about 23 N), made by
``vt-sim``'s loop (``build_closed_loop`` + ``run_episode(seed=11, duration=4.0, stop_on_completion=False)``).
"""

from pathlib import Path

import numpy as np
import torch

from vt_drake.policies import LEARNED
from vt_drake.policies.observation import observe
from vt_drake.policies.torch_policy import load_policy

GOLDEN = Path(__file__).parent / "data" / "golden_observation.npz"


def test_the_shipped_policy_acts_as_pinned_on_the_golden_observation():
    data = np.load(GOLDEN)
    values = {
        name: data[name.replace(".", "_")] for name in ("camera.rgb", "ft.window", "robot.ee_pose", "robot.ee_velocity")
    }
    assert values["ft.window"].reshape(-1, 6)[-1, 2] < -20.0  # in contact: the F/T path is exercised
    network, model, kind = load_policy(LEARNED)
    assert kind == "representation_located" and network.action_map == "linear"
    with torch.no_grad():
        features = observe(kind, values, model)
        action = network.act(features)
    np.testing.assert_allclose(features[128:131], [0.00108355, -0.00207092, -0.03001461], atol=2e-8)  # tip − hole
    np.testing.assert_allclose(action, [-0.00148786, 0.00085084, -0.00401068], atol=2e-8)  # m
