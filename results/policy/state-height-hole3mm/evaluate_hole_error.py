"""Mean-action env episodes with the hole known to within hole_error: outcomes and the plant's peak contact force."""
import json, sys, numpy as np, torch
from vt_drake.policies.torch_policy import load_policy
from vt_drake.rl.env import PegInsertionEnv
path, error, steps, n = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
network, _, _ = load_policy(path)
env = PegInsertionEnv("square", max_steps=steps, observation="state", hole_error=error, end_at_completion=True)
stages, peaks, lengths = [], [], []
for i in range(n):
    obs, info = env.reset(seed=3 * 10**6 + i); done = False; k = 0
    while not done:
        with torch.no_grad(): mean, _ = network(torch.from_numpy(obs)[None])
        obs, _, term, trunc, info = env.step(mean[0].numpy().astype(np.float32)); done = term or trunc; k += 1
    stages.append(info["stage"]); peaks.append(float(env._port("task.peak_contact_force")[0])); lengths.append(k)
c = [l for s, l in zip(stages, lengths) if s == "completed"]
print(json.dumps({"policy": path, "hole_error": error, "episodes": n, "max_steps": steps,
    **{s: stages.count(s) / n for s in ("completed", "inserted", "touched", "failed")},
    "peak_contact_force_median": float(np.median(peaks)), "peak_contact_force_max": float(np.max(peaks)),
    "completion_steps_mean": float(np.mean(c)) if c else None}))
