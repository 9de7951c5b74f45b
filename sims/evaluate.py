"""Evaluate a trained policy: ``vt-evaluate --policy logs/policy/policy.pt --episodes 20``.

Runs N seeded episodes of the policy checkpoint (representation + actor, as
training saves it) as the TorchPolicy system in the closed loop; prints and
saves (JSON next to the policy) the normalised episode reward (mean ± std) and
the share of each outcome (completed / inserted / touched / failed).
"""

import argparse
import json
from pathlib import Path

from vt_drake.rl.evaluation import evaluate_checkpoint
from vt_drake.scenario import load_scenario


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--policy", required=True, help="policy.pt, written by vt-train-policy")
    parser.add_argument("--scenario", default="square")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--max-steps", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--stochastic", action="store_true", help="sample actions (default: the mean)")
    args = parser.parse_args(argv)
    result = evaluate_checkpoint(
        args.policy, load_scenario(args.scenario), args.episodes, args.seed, args.max_steps, args.stochastic
    )
    print(
        f"normalised reward {result['normalized_reward_mean']:.3f} ± {result['normalized_reward_std']:.3f}; "
        + ", ".join(f"{s} {result[s]:.0%}" for s in ("completed", "inserted", "touched", "failed"))
    )
    path = Path(args.policy).with_suffix(".evaluation.json")
    path.write_text(json.dumps({"args": vars(args), **result}, indent=1))
    print(f"-> {path}")


if __name__ == "__main__":
    main()
