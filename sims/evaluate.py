"""Evaluate a TRPO policy: ``vt-evaluate --policy logs/policy/trpo.zip --representation R.pt --episodes 20``.

Prints and saves (JSON next to the policy) the normalised episode reward (mean ± std)
and the share of each outcome (completed / inserted / touched / failed).
"""

import argparse
import json
from pathlib import Path

from vt_drake.rl.env import PegInsertionEnv
from vt_drake.rl.trpo import run_episodes


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--policy", required=True)
    parser.add_argument("--representation", required=True)
    parser.add_argument("--scenario", default="square")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--max-steps", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--stochastic", action="store_true", help="sample actions (default: the mean)")
    args = parser.parse_args(argv)
    from sb3_contrib import TRPO

    model = TRPO.load(args.policy)
    env = PegInsertionEnv(args.scenario, checkpoint=args.representation, max_steps=args.max_steps)
    result = run_episodes(model, env, args.episodes, args.seed, deterministic=not args.stochastic)
    print(
        f"normalised reward {result['normalized_reward_mean']:.3f} ± {result['normalized_reward_std']:.3f}; "
        + ", ".join(f"{s} {result[s]:.0%}" for s in ("completed", "inserted", "touched", "failed"))
    )
    path = Path(args.policy).with_suffix(".evaluation.json")
    path.write_text(json.dumps({"args": vars(args), **result}, indent=1))
    print(f"-> {path}")


if __name__ == "__main__":
    main()
