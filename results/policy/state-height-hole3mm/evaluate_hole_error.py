"""Env evaluation of a state-observation policy with the hole known only to within ``hole_error``.

  python evaluate_hole_error.py POLICY.pt HOLE_ERROR_M MAX_STEPS EPISODES

Episodes seeds 3000000 + i, stopped at completion, the paper's reward; the mean action and the
stochastic policy, with the plant's peak contact force (``rl.evaluation.evaluate_network``).
"""

import json
import sys

from vt_drake.policies.torch_policy import load_policy
from vt_drake.rl.env import PegInsertionEnv
from vt_drake.rl.evaluation import evaluate_network

path, error, steps, episodes = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
network, _, _ = load_policy(path)
env = PegInsertionEnv("square", max_steps=steps, observation="state", hole_error=error, end_at_completion=True)
result = {"policy": path, "hole_error": error, "max_steps": steps, "episodes": episodes}
for mode, deterministic in (("mean", True), ("stochastic", False)):
    result[mode] = evaluate_network(network, env, episodes, 3 * 10**6, deterministic, forces=True)
print(json.dumps(result, indent=1))
