"""The simulated iiwa behind Drake's driver messages: ``vt-sim-driver --lcm-url URL --seed 3``.

The station's plant behind Drake's SimIiwaDriver (torque-only), publishing ``IIWA_STATUS`` and the wrist F/T
at 1 kHz and the camera at its rate, applying the newest ``IIWA_COMMAND`` (expired after 50 ms), in real
time; at the driver's external-torque limits it stops as drake-iiwa-driver does ("unsafe state", exit 1).
Run ``vt-robot`` against it (docs/hardware.md).
"""

import dataclasses
import sys

from sims.cli import Parser, command, positive_arg, seed_arg
from sims.robot import hardware_scenario
from vt_drake.hardware import run_sim_driver
from vt_drake.scenario import validate


def main(argv=None):
    parser = Parser(prog="vt-sim-driver", description=__doc__)
    parser.add_argument("--scenario", default="square", help="a shipped scenario name or a YAML file")
    parser.add_argument("--lcm-url", help="the LCM bus (default: the scenario's hardware.lcm_url)")
    parser.add_argument("--seed", type=seed_arg, help="the box and start (default: the scenario's random_seed)")
    parser.add_argument("--duration", type=positive_arg, help="seconds to run (default: the scenario's duration)")
    parser.add_argument("--box", type=float, nargs=2, metavar=("X", "Y"), help="the hole's centre (m, W), fixed")
    args = parser.parse_args(argv)
    scenario = hardware_scenario(args)
    if args.box:
        box = dataclasses.replace(scenario.box, position=type(scenario.box.position)(min=args.box, max=args.box))
        scenario = validate(dataclasses.replace(scenario, box=box), source="--box")
    from pydrake.lcm import DrakeLcm

    seed = scenario.random_seed if args.seed is None else args.seed
    result = run_sim_driver(scenario, DrakeLcm(scenario.hardware.lcm_url), seed, args.duration or scenario.duration)
    print(
        f"vt-sim-driver: {result['time']:.2f} s; the plant's truth: stage {result['stage']}, "
        f"peak contact force {result['peak_contact_force']} N"
    )
    if result["stop"]:
        print(f"vt-sim-driver: Robot0 is in an unsafe state ({result['stop']})", file=sys.stderr)
        raise SystemExit(1)


cli = command(main, "vt-sim-driver")

if __name__ == "__main__":
    cli()
