"""Render dataset samples to PNG: ``vt-dataset-viz logs/dataset --episode 0 --steps 5 10 --out viz/``."""

from pathlib import Path

from sims.cli import Parser, command, natural_arg
from vt_drake.dataset.manifest import read_manifest
from vt_drake.dataset.training import labelled_episode
from vt_drake.dataset.visualize import sample_figure


def main(argv=None):
    parser = Parser(prog="vt-dataset-viz", description=__doc__)
    parser.add_argument("collection")
    parser.add_argument("--episode", type=natural_arg, default=0)
    parser.add_argument("--steps", type=natural_arg, nargs="+", default=[0, 10, 20])
    parser.add_argument("--out", default="logs/viz")
    args = parser.parse_args(argv)
    rows = {r["episode"]: r for r in read_manifest(args.collection)}
    if args.episode not in rows:
        raise SystemExit(f"vt-dataset-viz: episode {args.episode} is not in {args.collection}'s manifest")
    labelled = labelled_episode(Path(args.collection) / rows[args.episode]["file"])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for step in args.steps:
        if labelled is None or step >= len(labelled["step"]):
            raise SystemExit(f"vt-dataset-viz: episode {args.episode} has no step {step}")
        sample = {k: v[step] for k, v in labelled.items()}
        path = out / f"episode{args.episode:06d}_step{step:04d}.png"
        sample_figure(sample, path, f"episode {args.episode} ({rows[args.episode]['policy']}), step {step}")
        print(path)


cli = command(main, "vt-dataset-viz")

if __name__ == "__main__":
    cli()
