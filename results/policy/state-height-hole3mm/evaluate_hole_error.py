"""Mean-action env episodes with the hole known to within hole_error: outcomes and the plant's peak contact force.

python evaluate_hole_error.py POLICY.pt HOLE_ERROR_M MAX_STEPS EPISODES
"""

import json
import sys

import numpy as np
import torch

from vt_drake.policies.torch_policy import load_policy
from vt_drake.rl.env import PegInsertionEnv

path, error, steps, n = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
network, _, _ = load_policy(path)
env = PegInsertionEnv("square", max_steps=steps, observation="state", hole_error=error, end_at_completion=True)
stages, peaks, lengths = [], [], []
for i in range(n):
    observation, info = env.reset(seed=3 * 10**6 + i)
    done, k = False, 0
    while not done:
        with torch.no_grad():
            mean, _ = network(torch.from_numpy(observation)[None])
        observation, _, terminated, truncated, info = env.step(mean[0].numpy().astype(np.float32))
        done, k = terminated or truncated, k + 1
    stages.append(info["stage"])
    peaks.append(float(env._port("task.peak_contact_force")[0]))
    lengths.append(k)
completed = [k for stage, k in zip(stages, lengths, strict=True) if stage == "completed"]
shares = {s: stages.count(s) / n for s in ("completed", "inserted", "touched", "failed")}
result = {"policy": path, "hole_error": error, "episodes": n, "max_steps": steps, **shares}
result["peak_contact_force_median"], result["peak_contact_force_max"] = float(np.median(peaks)), float(np.max(peaks))
result["completion_steps_mean"] = float(np.mean(completed)) if completed else None
print(json.dumps(result))
