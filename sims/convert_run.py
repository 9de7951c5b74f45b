"""Convert a TRPO run folder written before run state stopped carrying code: ``vt-convert-run RUN [RUN ...]``.

A run folder used to hold ``vecnormalize.pkl`` (a pickle) and an sb3 ``trpo.zip`` with cloudpickled objects
in its ``data``: reading either runs whatever the file says, so ``vt-train-policy`` now refuses such a
folder. This command is the one place that reads them, and only the folders named here: convert only
run folders you made or trust. It writes ``vecnormalize.npz`` (arrays), removes the pickled entries from
``trpo.zip`` (the weights stay), deletes ``vecnormalize.pkl``, and prints what it did per folder.
"""

from sims.cli import Parser, command
from vt_drake.rl.run_state import convert_run


def main(argv=None):
    parser = Parser(prog="vt-convert-run", description=__doc__)
    parser.add_argument("runs", nargs="+", help="run folders (vt-train-policy --out)")
    args = parser.parse_args(argv)
    for run in args.runs:
        done = convert_run(run)
        print(f"{run}: {'; '.join(done) if done else 'already converted'}")


cli = command(main, "vt-convert-run")

if __name__ == "__main__":
    cli()
