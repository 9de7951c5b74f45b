"""Evaluate a policy: ``vt-evaluate --policy logs/policy/policy.pt --episodes 50 [--perturb all]``.

Runs N seeded episodes (seeds --seed, --seed+1, ...) of a policy checkpoint
(representation + actor, as training saves it; ``learned`` is the shipped one,
``learned-locator`` and ``learned-no-stop`` the earlier ones)
as the TorchPolicy system in the closed loop, or of ``heuristic`` as a
reference, on the scenario's reward (the paper's for the shipped scenarios,
whatever the policy trained on); prints and saves (JSON next to the policy,
or in ``--out``) the paper's normalised episode reward (mean ± std), the
share of each outcome (completed / inserted / touched / failed, or stopped: a
protective stop of ``scenario.safety`` ended it), and what they took: peak
contact force (plant ground truth) and the share of saturated torque commands;
the JSON lists every episode (``per_episode``: seed, outcome, steps, peak force,
peak external torque per joint, stop reason). ``--perturb occlusion|push|noise|all`` runs the same seeds again
with the named perturbations (``vt_drake.rl.evaluation.PERTURBATIONS``) and
prints both rows. ``--seed A B C`` evaluates each seed set (episodes A, A+1,
... and so on; a JSON each, ``-seed<S>`` in its name) and leads with them
pooled (``-pooled.json``: every episode once, each outcome's share with its
95 % Wilson interval, and each set's shares beside it). ``--clearance`` (m)
evaluates with the hole that much larger than the peg (``-<mm>mm`` in the name).

``--protocol report`` is the evaluation of every table (``vt_drake.rl.evaluation.PROTOCOLS``): the three
report seed sets of 50 episodes, at most 500 steps to complete, then the policy held in control 2 s more
(a protective stop in that time counts as stopped); ``--protocol validation`` is the one set on which
recipes are chosen. Either sets the seeds, episodes, steps and hold (giving them too is an error);
``--hold`` alone changes the hold of a hand-seeded evaluation (1 s before the protocol existed).
"""

from pathlib import Path

from sims.cli import Parser, command, count_arg, non_negative_arg, positive_arg, seed_arg
from vt_drake.policies import SHIPPED_POLICIES
from vt_drake.rl.evaluation import (
    HOLD,
    PERTURBATIONS,
    PROTOCOLS,
    evaluate_policy,
    evaluation_name,
    perturbed,
    save_evaluations,
)
from vt_drake.scenario import load_scenario, with_clearance
from vt_drake.systems.task_reward import OUTCOMES


def _line(name: str, result: dict) -> str:
    steps = result["completion_steps_mean"]
    return (
        f"{name:<12} normalised reward {result['normalized_reward_mean']:.3f} ± {result['normalized_reward_std']:.3f}; "
        + ", ".join(f"{s} {result[s]:.0%}" for s in OUTCOMES)
        + f"; peak contact force median {result['peak_contact_force_median']:.1f} N, "
        f"max {result['peak_contact_force_max']:.1f} N; saturated {100 * result['saturation_share']:.2f} %; "
        + ("no completion" if steps is None else f"{steps:.0f} steps to completion on average")
    )


def main(argv=None):
    parser = Parser(prog="vt-evaluate", description=__doc__)
    parser.add_argument(
        "--policy",
        required=True,
        help="policy.pt (vt-train-policy), 'learned', 'learned-locator', 'learned-no-stop' or 'heuristic'",
    )
    parser.add_argument("--scenario", default="square")
    parser.add_argument("--protocol", choices=sorted(PROTOCOLS), help="the tables' seed sets and lengths (above)")
    parser.add_argument("--episodes", type=count_arg, help="episodes a seed set (default 20)")
    parser.add_argument("--max-steps", type=count_arg, help="policy steps to complete (default 500)")
    parser.add_argument("--seed", type=seed_arg, nargs="+", help="first seed of each seed set (default 0)")
    parser.add_argument("--hold", type=non_negative_arg, help=f"s in control after a completion (default {HOLD:g})")
    parser.add_argument(
        "--clearance", type=positive_arg, help="m: the hole this much larger than the peg (default: scenario's)"
    )
    parser.add_argument("--stochastic", action="store_true", help="sample actions (default: the mean)")
    parser.add_argument("--perturb", choices=sorted(PERTURBATIONS), help="also run the seeds perturbed")
    parser.add_argument(
        "--locator-memory",
        type=count_arg,
        help="policy steps: the located hole is the median of the episode's last K estimates (default: the file's)",
    )
    parser.add_argument("--out", help="folder for the JSON (default: next to the policy checkpoint)")
    args = parser.parse_args(argv)
    if args.protocol:
        given = [
            f"--{key.replace('_', '-')}"
            for key in ("episodes", "max_steps", "seed", "hold")
            if getattr(args, key) is not None
        ]
        if given:
            raise ValueError(f"--protocol {args.protocol} sets {', '.join(given)}: give one or the other")
        protocol = PROTOCOLS[args.protocol]
        args.episodes, args.max_steps, args.seed, args.hold = (
            protocol.episodes,
            protocol.max_steps,
            list(protocol.seeds),
            protocol.hold,
        )
    defaults = {"episodes": 20, "max_steps": 500, "seed": [0], "hold": HOLD}
    for key, value in defaults.items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    policy = str(SHIPPED_POLICIES.get(args.policy, args.policy))
    scenario = load_scenario(args.scenario)
    if args.clearance is not None:
        scenario = with_clearance(scenario, args.clearance)
    runs = {"unperturbed": scenario}
    if args.perturb:
        runs[args.perturb] = perturbed(scenario, args.perturb)
    checkpoint = Path(policy) if str(policy).endswith(".pt") else None
    folder = Path(args.out) if args.out else (checkpoint.parent if checkpoint else Path("logs"))
    stem = checkpoint.stem if checkpoint else str(policy)
    name = evaluation_name(
        stem, args.episodes, args.stochastic, args.perturb, args.clearance, args.locator_memory, args.protocol
    )
    by_set = {}
    for seed in args.seed:
        results = {}
        for label, run_scenario in runs.items():
            results[label] = evaluate_policy(
                policy,
                run_scenario,
                args.episodes,
                seed,
                args.max_steps,
                args.stochastic,
                progress=True,
                locator_memory=args.locator_memory,
                hold=args.hold,
            )
        by_set[seed] = results
    pooled, paths = save_evaluations(folder, name, by_set, vars(args))
    if len(args.seed) > 1:
        for label, result in pooled.items():
            print(_line(f"{label}, {len(args.seed)} sets pooled", result))
            print(
                "  95 % intervals: "
                + ", ".join(f"{o} {result[o + '_interval'][0]:.0%}-{result[o + '_interval'][1]:.0%}" for o in OUTCOMES)
            )
    for seed, results in by_set.items():
        for label, result in results.items():
            print(_line(label if len(args.seed) == 1 else f"{label}, seeds {seed}+", result))
    print("-> " + ", ".join(str(path) for path in paths))


cli = command(main, "vt-evaluate")

if __name__ == "__main__":
    cli()
