"""Evaluate a trained policy: ``vt-evaluate --policy logs/policy/policy.pt --episodes 50``.

Runs N seeded episodes (seeds --seed, --seed+1, ...) of the policy checkpoint
(representation + actor, as training saves it; ``learned`` is the shipped
one) as the TorchPolicy system in the closed loop, on the scenario's reward
(the paper's for the shipped scenarios, whatever the policy trained on);
prints and saves (JSON next to the policy) the paper's normalised episode
reward (mean ± std), the share of each outcome (completed / inserted /
touched / failed), and what they took: peak contact force (plant ground
truth) and the share of saturated torque commands.
"""

import argparse
import json
from pathlib import Path

from vt_drake.policies import LEARNED
from vt_drake.rl.evaluation import evaluate_checkpoint
from vt_drake.scenario import load_scenario


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--policy", required=True, help="policy.pt, written by vt-train-policy, or 'learned'")
    parser.add_argument("--scenario", default="square")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--max-steps", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--stochastic", action="store_true", help="sample actions (default: the mean)")
    args = parser.parse_args(argv)
    policy = LEARNED if args.policy == "learned" else Path(args.policy)
    result = evaluate_checkpoint(
        policy, load_scenario(args.scenario), args.episodes, args.seed, args.max_steps, args.stochastic, progress=True
    )
    print(
        f"normalised reward {result['normalized_reward_mean']:.3f} ± {result['normalized_reward_std']:.3f}; "
        + ", ".join(f"{s} {result[s]:.0%}" for s in ("completed", "inserted", "touched", "failed"))
    )
    steps = result["completion_steps_mean"]
    print(
        f"what it took: peak contact force median {result['peak_contact_force_median']:.1f} N, "
        f"max {result['peak_contact_force_max']:.1f} N; saturated {100 * result['saturation_share']:.2f} %; "
        + ("no completion" if steps is None else f"{steps:.0f} steps to completion on average")
    )
    mode = "stochastic" if args.stochastic else "mean"
    path = policy.with_name(f"{policy.stem}.evaluation-{mode}-{args.episodes}.json")
    path.write_text(json.dumps({"args": vars(args), **result}, indent=1))
    print(f"-> {path}")


if __name__ == "__main__":
    main()
