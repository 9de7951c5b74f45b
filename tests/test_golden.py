"""Golden artifact: what the shipped policies do on a committed observation, pinned, so that a refactor that
changes what the shipped weights do (loading, observation, locator, network, action map) fails.

``tests/data/golden_observation.npz``: the station outputs a learned policy reads, at 4 s of a heuristic
episode (square_no_stop, seed 11: the peg at the bottom of the hole, pressing about 23 N), made by
``vt-sim``'s loop (``build_closed_loop`` + ``run_episode(seed=11, duration=4.0, stop_on_completion=False)``).
"""

from pathlib import Path

import numpy as np
import pytest
import torch

from vt_drake.policies import SHIPPED_POLICIES
from vt_drake.policies.observation import observe
from vt_drake.policies.torch_policy import load_policy

GOLDEN = Path(__file__).parent / "data" / "golden_observation.npz"
# Each shipped policy's action map and action (m) on the golden observation; both read the same hole.
PINNED = {
    # trained under the protective stop: at the bottom it presses on gently, half a millimetre a step
    "learned": ("mixed", [7.65449447e-06, -1.27121693e-05, -5.19787778e-04]),
    # trained by TRPO alone without the stop: 4 mm a step into the bottom
    "learned-no-stop": ("linear", [-0.00148786, 0.00085084, -0.00401068]),
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_the_shipped_policies_act_as_pinned_on_the_golden_observation(name):
    data = np.load(GOLDEN)
    values = {
        name: data[name.replace(".", "_")] for name in ("camera.rgb", "ft.window", "robot.ee_pose", "robot.ee_velocity")
    }
    assert values["ft.window"].reshape(-1, 6)[-1, 2] < -20.0  # in contact: the F/T path is exercised
    network, model, kind = load_policy(SHIPPED_POLICIES[name])
    action_map, pinned = PINNED[name]
    assert kind == "representation_located" and network.action_map == action_map
    with torch.no_grad():
        features = observe(kind, values, model)
        action = network.act(features)
    # tip − hole, m: the hole is a float32 near 0.6 m, whose resolution is 6e-8 m, and CPUs' convolution kernels
    # round it differently by an ulp (an AVX-512 AMD EPYC against the machine that pinned it): 2e-7 is three ulps.
    np.testing.assert_allclose(features[128:131], [0.00108355, -0.00207092, -0.03001461], atol=2e-7)
    np.testing.assert_allclose(action, pinned, atol=2e-7)  # m: that ulp moves the action by 3e-8 m
