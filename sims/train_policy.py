"""Train a TRPO policy: ``vt-train-policy --preset zoo --representation R.pt --out logs/policy``.

A preset sets the budget and hyperparameters (``vt_drake.rl.trpo.TRPO_PRESETS``);
the flags below override its fields, and ``config.json`` in ``--out`` records
what ran. ``--observation state`` trains the privileged-state oracle (no
representation, no rendering). Rerunning the same command resumes a stopped
run; ``--max-minutes`` ends a stage after the first evaluation past that time.
``--demonstrations N`` clones the policy from N episodes of the scripted heuristic before TRPO
(``vt_drake.rl.demonstrations``; a departure from the paper, which starts from scratch).
"""

import dataclasses

from sims.cli import (
    Parser,
    add_config_arguments,
    command,
    count_arg,
    natural_arg,
    non_negative_arg,
    resolve_config,
    seed_arg,
)
from vt_drake.policies.observation import OBSERVATIONS
from vt_drake.policies.torch_policy import ACTION_MAPS
from vt_drake.rl.trpo import TRPO_PRESETS, TrpoConfig, train_policy

BUDGET_FIELDS = (
    *("episodes", "max_steps", "eval_every", "eval_trials", "n_steps", "envs"),
    *("demonstrations", "dagger", "clone_epochs"),
)


def main(argv=None):
    parser = Parser(prog="vt-train-policy", description=__doc__)
    parser.add_argument("--preset", default="small", choices=sorted(TRPO_PRESETS))
    parser.add_argument("--representation", help="representation checkpoint (vt-train-repr's last.pt)")
    parser.add_argument("--observation", choices=OBSERVATIONS, default="representation")
    parser.add_argument("--height-gain", type=float, help="training reward's reward.height_gain (1/m); 0: the paper's")
    parser.add_argument(
        "--hole-error",
        type=non_negative_arg,
        default=0.0,
        help="m: per-episode error of the hole in the state observation",
    )
    parser.add_argument(
        "--expert-error",
        type=non_negative_arg,
        help="m: std of the heuristic's per-episode belief error in --demonstrations (its search)",
    )
    parser.add_argument("--end-at-completion", action="store_true", help="training episodes end at completion (rl.env)")
    parser.add_argument(
        "--dagger-stochastic", action="store_true", help="DAgger's clone drives with its exploration noise"
    )
    parser.add_argument(
        "--reward",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="training-reward settings (scenario reward: fields, e.g. speed_penalty=50 stop_reward=-10)",
    )
    parser.add_argument(
        "--heuristic",
        nargs="+",
        default=[],
        metavar="KEY=VALUE",
        help="the training scenario's heuristic settings (the demonstrations' teacher, e.g. label_aligned=0.002)",
    )
    parser.add_argument(
        "--log-std-init", type=float, help="initial log std of the normalised action (default: preset's)"
    )
    parser.add_argument(
        "--action-map", choices=sorted(ACTION_MAPS), help="normalised action -> Δx (default: the preset's, linear)"
    )
    parser.add_argument("--init-from", metavar="RUN", help="a policy run folder to start from (fine-tuning)")
    parser.add_argument("--scenario", default="square")
    parser.add_argument("--out", default="logs/policy")
    parser.add_argument("--seed", type=seed_arg, default=0)
    parser.add_argument(
        "--max-minutes", type=non_negative_arg, help="end this stage after the first evaluation past it"
    )
    parser.add_argument("--vec-env", choices=("subprocess", "ray"), default="subprocess", help="where --envs run")
    parser.add_argument("--address", help="the Ray cluster for --vec-env ray (auto or HOST:PORT)")
    for name in BUDGET_FIELDS:
        clone_only = "; 0 with --demonstrations: the clone only" if name == "episodes" else ""
        kind = natural_arg if clone_only else count_arg
        parser.add_argument("--" + name.replace("_", "-"), type=kind, help="default: the preset's" + clone_only)
    add_config_arguments(parser)
    args = parser.parse_args(argv)
    overrides = {name: getattr(args, name) for name in BUDGET_FIELDS if getattr(args, name) is not None}
    if args.height_gain is not None:
        overrides["height_gain"] = args.height_gain
    if args.log_std_init is not None:
        overrides["log_std_init"] = args.log_std_init
    if args.action_map is not None:
        overrides["action_map"] = args.action_map
    if args.init_from is not None:
        overrides["init_from"] = args.init_from
    if args.expert_error is not None:
        overrides["expert_error"] = args.expert_error
    if args.end_at_completion:
        overrides["end_at_completion"] = True
    if args.dagger_stochastic:
        overrides["dagger_stochastic"] = True
    for flag in ("reward", "heuristic"):
        given = {}
        for item in getattr(args, flag):
            key, _, value = item.partition("=")
            try:
                given[key] = float(value)
            except ValueError:
                parser.error(f"--{flag} {item!r}: expected KEY=NUMBER")
        if given:
            overrides[flag] = {**getattr(TRPO_PRESETS[args.preset], flag), **given}
    config = dataclasses.replace(
        TRPO_PRESETS[args.preset],
        representation=args.representation,
        observation=args.observation,
        scenario=args.scenario,
        out=args.out,
        seed=args.seed,
        hole_error=args.hole_error,
        vec_env=args.vec_env,
        address=args.address,
        **overrides,
    )
    config = resolve_config(TrpoConfig, config, args)
    if (config.observation == "state") != (config.representation is None):
        parser.error("--representation is needed for a representation observation, and only for one")
    curve = train_policy(config, max_minutes=args.max_minutes)
    if curve:
        print(curve[-1])


cli = command(main, "vt-train-policy")

if __name__ == "__main__":
    cli()
