"""Run a policy on an iiwa through Drake's LCM driver: ``vt-robot --policy learned --lcm-url URL``.

The arm side of vt_drake/hardware.py: it reads ``IIWA_STATUS``, the wrist F/T and the camera from the bus,
runs the trajectory interpolator, the impedance law and the OSC, and sends torque-only ``IIWA_COMMAND`` at the
status rate. Against a real arm run drake-iiwa-driver (DrakeFRITorqueOnlyDriver) first; against the simulated
one, ``vt-sim-driver`` (docs/hardware.md). ``--dry-run SECONDS`` only listens and reports each channel's rate,
commanding nothing: run it first.
"""

import dataclasses
import time

from sims.cli import Parser, command, non_negative_arg, output_path, positive_arg
from vt_drake.hardware import connect_robot, listen, run_robot
from vt_drake.policies import POLICIES, make_policy
from vt_drake.recording.recorder import McapSink
from vt_drake.scenario import load_scenario, validate


def hardware_scenario(args):
    """The scenario with the command line's LCM URL and calibrated hole, validated."""
    scenario = load_scenario(args.scenario)
    hardware = scenario.hardware
    if args.lcm_url:
        hardware = dataclasses.replace(hardware, lcm_url=args.lcm_url)
    if getattr(args, "hole", None):
        hardware = dataclasses.replace(hardware, hole_position=list(args.hole))
    return validate(dataclasses.replace(scenario, hardware=hardware), source=f"--scenario {args.scenario}")


def main(argv=None):
    parser = Parser(prog="vt-robot", description=__doc__)
    parser.add_argument("--scenario", default="square", help="a shipped scenario name or a YAML file")
    parser.add_argument("--lcm-url", help="the LCM bus (default: the scenario's hardware.lcm_url)")
    parser.add_argument("--policy", default="learned", help=f"one of {', '.join(POLICIES)}, or a policy.pt")
    parser.add_argument("--stochastic", action="store_true", help="a learned policy samples its actions")
    parser.add_argument("--duration", type=positive_arg, help="seconds to run (default: the scenario's duration)")
    parser.add_argument(
        "--hole", type=float, nargs=3, metavar=("X", "Y", "Z"), help="the calibrated hole (m, W; the heuristic)"
    )
    parser.add_argument("--wait", type=positive_arg, default=5.0, help="seconds to wait for the driver (default 5)")
    parser.add_argument("--dry-run", type=non_negative_arg, metavar="SECONDS", help="only listen, and report rates")
    parser.add_argument("--record", metavar="LOG.mcap", help="record the episode's topics to this MCAP file")
    parser.add_argument("--overwrite", action="store_true", help="let --record replace an existing file")
    args = parser.parse_args(argv)
    if args.record:
        output_path(args.record, "--record")
    scenario = hardware_scenario(args)
    from pydrake.lcm import DrakeLcm

    lcm = DrakeLcm(scenario.hardware.lcm_url)
    if args.dry_run is not None:
        counts = listen(lcm, scenario.hardware, args.dry_run, time.monotonic)
        print(f"vt-robot: listened {args.dry_run:g} s on {scenario.hardware.lcm_url}, commanding nothing")
        for channel, count in counts.items():
            rate = f"{count / args.dry_run:.0f} Hz" if args.dry_run > 0 else "-"
            print(f"  {channel:20s} {count:7d} messages  {rate}")
        if counts[scenario.hardware.command_channel]:
            print(f"  another controller is sending {scenario.hardware.command_channel}: stop it before a run")
        return
    policy = make_policy(args.policy, scenario, args.stochastic)
    run = connect_robot(scenario, policy, lcm, args.wait, time.monotonic, record=bool(args.record))
    duration = args.duration or scenario.duration
    if args.record:
        with McapSink(args.record, scenario, args.overwrite) as sink:
            summary = run_robot(run, duration, sink)
    else:
        summary = run_robot(run, duration)
    print(
        f"vt-robot: {summary['outcome']} after {summary['time']:.2f} s"
        + (f": {summary['stop']}" if "stop" in summary else "")
    )
    print(f"  policy held for a late sensor: {summary['stale_steps']} steps")
    print(f"  peak external torque (N·m, joints 1-7): {summary['peak_external_torque']}")


cli = command(main, "vt-robot")

if __name__ == "__main__":
    cli()
