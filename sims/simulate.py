"""Run one episode of the station: ``vt-sim --scenario square --policy heuristic --seed 3``.

``--policy`` is ``heuristic``, ``random``, ``learned`` (the shipped policy,
models/pretrained/square-full/policy.pt) or the path of a ``policy.pt``
(vt-train-policy's output); a learned policy runs its mean action unless
``--stochastic``.
"""

import contextlib
import dataclasses
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path

import cv2

from sims.cli import TERMINATED, Parser, Terminated, command, output_path, positive_arg, seed_arg
from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.policies import POLICIES, make_policy
from vt_drake.recording.recorder import McapSink
from vt_drake.scenario import load_scenario, validate


def write_diagram(diagram, path) -> None:
    """The diagram as an SVG (Graphviz's dot on ``GetGraphvizString``): the loop, the station's systems and
    their connections by port name (two levels: the station's inside, not the policy's own)."""
    import subprocess

    if shutil.which("dot") is None:
        raise SystemExit("vt-sim: --diagram needs Graphviz's dot (apt-get install graphviz; setup.sh does it as root)")
    dot = diagram.GetGraphvizString(max_depth=2)
    svg = subprocess.run(["dot", "-Tsvg"], input=dot, capture_output=True, text=True, check=True).stdout
    Path(path).write_text(svg)


def main(argv=None):
    parser = Parser(prog="vt-sim", description=__doc__)
    parser.add_argument("--scenario", default="square", help="a shipped scenario name or a YAML file")
    parser.add_argument("--policy", default="heuristic", help=f"one of {', '.join(POLICIES)}, or a policy.pt")
    parser.add_argument("--stochastic", action="store_true", help="a learned policy samples its actions")
    parser.add_argument("--seed", type=seed_arg, help="episode seed (default: the scenario's random_seed)")
    parser.add_argument("--duration", type=positive_arg, help="simulated seconds (default: the scenario's duration)")
    parser.add_argument("--full", action="store_true", help="keep simulating after the insertion completes")
    parser.add_argument("--meshcat", action="store_true", help="show the scene in Meshcat (localhost only)")
    parser.add_argument("--png", help="write the camera's final RGB view to this PNG file")
    parser.add_argument("--record", metavar="LOG.mcap", help="record every topic to this MCAP file")
    parser.add_argument("--overwrite", action="store_true", help="let --record replace an existing file")
    parser.add_argument(
        "--html", metavar="FILE.html", help="write the episode as a replay page (vt-mcap html; works offline)"
    )
    parser.add_argument(
        "--diagram", metavar="FILE.svg", help="draw the closed loop's diagram (Graphviz, station level) to this SVG"
    )
    args = parser.parse_args(argv)
    for flag in ("record", "png", "html", "diagram"):  # checked before anything runs
        if getattr(args, flag):
            output_path(getattr(args, flag), f"--{flag}")

    scenario = load_scenario(args.scenario)
    if args.seed is not None:
        scenario = dataclasses.replace(scenario, random_seed=args.seed)
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import Meshcat, MeshcatParams

        meshcat = Meshcat(MeshcatParams(host="localhost"))
        print(f"Meshcat: {meshcat.web_url()}")
    if args.duration:  # the log's resolved scenario states the duration that runs (validated: at most 1 h)
        scenario = validate(dataclasses.replace(scenario, duration=args.duration), source=f"--duration {args.duration}")
    try:
        policy = make_policy(args.policy, scenario, args.stochastic)
    except (ValueError, FileNotFoundError) as e:
        raise SystemExit(f"vt-sim: --policy: {e}") from None
    record = args.record
    loop = build_closed_loop(scenario, policy, meshcat=meshcat, record=bool(record or args.html))
    if args.diagram:
        write_diagram(loop.diagram, args.diagram)
        print(f"diagram: {args.diagram}")
    duration = scenario.duration
    start = time.perf_counter()
    with contextlib.ExitStack() as stack:
        if args.html and not record:  # the page is made from a log: a temporary one unless --record keeps it
            scratch = stack.enter_context(tempfile.TemporaryDirectory(prefix="vt-sim-"))
            record = str(Path(scratch) / "episode.mcap")
        try:
            sink = stack.enter_context(McapSink(record, scenario, args.overwrite)) if record else None
        except FileExistsError as e:
            raise SystemExit(f"vt-sim: --record {e}") from None
        try:
            result = run_episode(loop, scenario.random_seed, duration, stop_on_completion=not args.full, sink=sink)
        except KeyboardInterrupt as stop:  # Ctrl-C, or SIGTERM (cli.Terminated): the log is closed already
            terminated = isinstance(stop, Terminated) or bool(TERMINATED)
            if sink:
                sink.close()
            note = f"; {sink.path} is finalised up to the interruption" if args.record else ""
            print(f"vt-sim: {'terminated' if terminated else 'interrupted'}{note}", file=sys.stderr)
            raise SystemExit(128 + (TERMINATED[-1] if TERMINATED else signal.SIGINT)) from None
        wall = time.perf_counter() - start
        if args.html:  # from the closed log, before a temporary one is removed with its folder
            from vt_drake.recording.reader import open_log
            from vt_drake.replay import replay_html

            sink.close()
            page = replay_html(open_log(sink.path), 0)
            Path(args.html).parent.mkdir(parents=True, exist_ok=True)
            Path(args.html).write_text(page)
    print(f"scenario {args.scenario}  policy {args.policy}  seed {result.seed}")
    print(f"outcome: {result.outcome}  after {result.steps} policy steps ({result.final_time:.2f} s)")
    if result.stop:
        print(
            f"protective stop: {result.stop} (stage before it, sampled at 200 Hz: {result.stage.name.lower()}; "
            "a real iiwa's driver would have stopped the arm here; safety.enabled: false runs on)"
        )
    print(f"reward: sum {result.reward_sum:.2f}  normalised {result.normalized_reward:.3f}")
    print(
        f"what it took: peak contact force {result.peak_contact_force:.1f} N (plant), "
        f"torque saturated in {100 * result.saturation_share:.2f} % of control samples"
    )
    print("peak external joint torque (N·m, joints 1-7): " + " ".join(f"{t:.1f}" for t in result.peak_external_torque))
    print(f"wall time {wall:.2f} s  (real-time factor {result.final_time / wall:.2f})")
    if args.record:
        print(f"log: {args.record}  (inspect with: vt-mcap info {args.record})")
    if args.html:
        print(f"replay page: {args.html}")
    if args.png:
        image = result.station_output(loop, "camera.rgb").data
        if not cv2.imwrite(args.png, cv2.cvtColor(image, cv2.COLOR_RGB2BGR)):
            raise SystemExit(f"--png {args.png}: could not write the image")
        print(f"camera view: {args.png}")


cli = command(main, "vt-sim")

if __name__ == "__main__":
    cli()
