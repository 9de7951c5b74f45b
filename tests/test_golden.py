"""Golden artifact: what the shipped policies do on a committed observation, pinned, so that a refactor that
changes what the shipped weights do (loading, observation, locator, network, action map) fails.

``tests/data/golden_observation.npz``: the station outputs a learned policy reads, at 4 s of a heuristic
episode (square_no_stop, seed 11: the peg at the bottom of the hole, pressing about 23 N), made by
``vt-sim``'s loop (``build_closed_loop`` + ``run_episode(seed=11, duration=4.0, stop_on_completion=False)``),
and ``control.target`` of that state (added later from the same run, which reproduced every other array
bit for bit).
"""

from pathlib import Path

import numpy as np
import pytest
import torch

from vt_drake.policies import SHIPPED_POLICIES
from vt_drake.policies.observation import hole_memory, observe, z_size
from vt_drake.policies.torch_policy import load_policy

GOLDEN = Path(__file__).parent / "data" / "golden_observation.npz"
# Each shipped policy's observation kind, action map, tip from the hole it believes (m, p_WE - p_WH: the
# entries after z) and action (m) on the golden observation.
LOCATED = [0.00108355, -0.00207092, -0.03001461]  # the render-trained locator's hole: the peg 2 mm off it
PINNED = {
    # self-supervised: from this image (the peg in the hole; the head learnt from start images) z's hole head
    # places the hole 5 mm from where the locator does; the policy moves towards it, lifting a little
    "learned": (
        "representation_head_first_search", "mixed", [0.00271082, -0.00664209, 0.00998539],
        [0.00032742, 0.00091636, -0.00027662],
    ),
    # trained under the protective stop: at the bottom it presses on gently, half a millimetre a step
    "learned-locator": ("representation_located", "mixed", LOCATED, [7.65449447e-06, -1.27121693e-05, -5.19787778e-04]),
    # trained by TRPO alone without the stop: 4 mm a step into the bottom
    "learned-no-stop": ("representation_located", "linear", LOCATED, [-0.00148786, 0.00085084, -0.00401068]),
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(PINNED))
def test_the_shipped_policies_act_as_pinned_on_the_golden_observation(name):
    data = np.load(GOLDEN)
    ports = ("camera.rgb", "ft.window", "robot.ee_pose", "robot.ee_velocity", "control.target")
    values = {port: data[port.replace(".", "_")] for port in ports}
    assert values["ft.window"].reshape(-1, 6)[-1, 2] < -20.0  # in contact: the F/T path is exercised
    network, model, kind = load_policy(SHIPPED_POLICIES[name])
    pinned_kind, action_map, tip_from_hole, pinned = PINNED[name]
    assert kind == pinned_kind and network.action_map == action_map
    with torch.no_grad():
        features = observe(kind, values, model, hole_memory(kind, model))
        action = network.act(features)
    # tip − hole, m: the hole is a float32 near 0.6 m, whose resolution is 6e-8 m, and CPUs' convolution kernels
    # round it differently by an ulp (an AVX-512 AMD EPYC against the machine that pinned it): 2e-7 is three ulps.
    z = z_size(kind, model)
    np.testing.assert_allclose(features[z : z + 3], tip_from_hole, atol=2e-7)
    np.testing.assert_allclose(action, pinned, atol=2e-7)  # m: that ulp moves the action by 3e-8 m
