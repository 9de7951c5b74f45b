"""The protective stop (scenario.safety, systems/plant_monitor.py) against the plant's ground truth."""

import dataclasses

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import LogVectorOutput

from sims.mcap_cli import main as mcap
from vt_drake.closed_loop import build_closed_loop, run_episode
from vt_drake.policies import make_constant_policy
from vt_drake.probes import fixed_scenario
from vt_drake.recording.reader import open_log
from vt_drake.recording.recorder import McapSink
from vt_drake.scenario import SafetyConfig, load_scenario_string, validate
from vt_drake.systems.episode_statistics import peg_contact_force

BESIDE_THE_HOLE = 0.03  # m in x from the hole's centre: the peg lands on the box top


def descent(scenario, speed_per_step: float, height: float = 0.06, **safety):
    """The box at (0.6, 0); the tip starting ``height`` above the box top beside the hole, driven straight
    down by a constant action of ``speed_per_step`` m per policy step."""
    start = [0.6 + BESIDE_THE_HOLE, 0.0, scenario.box.top + height]
    landing = dataclasses.replace(fixed_scenario(scenario, start), safety=SafetyConfig(**safety))
    return build_closed_loop(validate(landing), make_constant_policy([0.0, 0.0, -speed_per_step]))


def test_a_full_speed_descent_onto_the_box_top_trips_joint_2_at_the_impact(scenario):
    """At 20 cm/s the landing's first millisecond loads joint 2 past its 60 N·m (a downward tip force of
    about 100 N is its limit); the stop is at the first contact sample of the same run unstopped."""
    unstopped = run_episode(descent(scenario, 0.01, enabled=False), seed=0, duration=1.0, stop_on_completion=False)
    assert unstopped.stop is None and unstopped.outcome == "touched"
    assert unstopped.peak_external_torque[1] > 60.0  # it would have tripped
    loop = descent(scenario, 0.01)
    stopped = run_episode(loop, seed=0, duration=1.0, stop_on_completion=False)
    stop = stopped.station_output(loop, "task.protective_stop")
    assert stopped.outcome == "stopped" and stopped.stage.name == "TOUCHED"
    assert stopped.stop.startswith("joint 2: ") and stop[0] == 1 and stop[2] > 60.0
    assert stopped.final_time == pytest.approx(stop[1], abs=1.01e-3)  # the episode ended where it tripped
    assert stop[1] == pytest.approx(first_contact_time(scenario), abs=1.01e-3)  # at the impact
    assert stopped.normalized_reward < 0.05  # the steps it did not run count at 0


def first_contact_time(scenario) -> float:
    """When the unstopped full-speed descent first touches (s): a 1 kHz log of the peak contact force."""
    loop = descent(scenario, 0.01, enabled=False)
    builder = DiagramBuilder()
    builder.AddSystem(loop.diagram)
    log = LogVectorOutput(loop.diagram.GetOutputPort("task.peak_contact_force"), builder, publish_period=0.001)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    loop.reset(context, 0)
    simulator.AdvanceTo(1.0)
    data = log.FindLog(context)
    touched = data.sample_times()[data.data()[0] > 0]
    return float(touched[0])


def test_the_external_torque_is_the_transpose_jacobian_of_the_contact_wrenches(scenario):
    """Pressing on the box top at rest (2 s after a gentle 1 cm/s landing): the torque the stop reads on each
    joint equals Jᵀ F summed over the peg's hydroelastic contacts (spatial force at each surface's centroid),
    computed here from the contact results and the plant's Jacobian, and stays below every limit."""
    loop = descent(scenario, 0.0005, height=0.01)
    result = run_episode(loop, seed=0, duration=2.0, stop_on_completion=False)
    assert result.stop is None and result.outcome == "touched"
    station, plant = loop.station, loop.station.plant
    plant_context = plant.GetMyContextFromRoot(result.context)
    results = result.station_output(loop, "plant.contact_results")
    peg = station.arm.peg_body
    peg_geometries = set(plant.GetCollisionGeometriesForBody(peg))
    expected = np.zeros(plant.num_velocities())
    for i in range(results.num_hydroelastic_contacts()):
        info = results.hydroelastic_contact_info(i)
        surface = info.contact_surface()
        sign = 1.0 if surface.id_M() in peg_geometries else -1.0  # F_Ac_W acts on M's body
        assert (surface.id_M() in peg_geometries) != (surface.id_N() in peg_geometries)
        p_WC = surface.centroid()
        p_PC = plant.CalcPointsPositions(plant_context, plant.world_frame(), p_WC, peg.body_frame())
        J = plant.CalcJacobianSpatialVelocity(
            plant_context, JacobianWrtVariable.kV, peg.body_frame(), p_PC, plant.world_frame(), plant.world_frame()
        )
        expected += sign * J.T @ info.F_Ac_W().get_coeffs()
    arm = plant.GetVelocitiesFromArray(station.arm.instance, expected)
    measured = plant.get_generalized_contact_forces_output_port(station.arm.instance).Eval(plant_context)
    np.testing.assert_allclose(measured, arm, atol=0.02 * np.abs(arm).max())
    assert np.abs(arm).max() > 1.0  # the press loads the arm
    assert np.all(result.peak_external_torque >= np.abs(measured) - 1e-9)
    assert np.all(result.peak_external_torque < np.array(SafetyConfig().external_torque_limits))


class PeakOfEveryStep(LeafSystem):
    """The largest |net contact force| on the peg over every plant step, from the contact results of each."""

    def __init__(self, plant, peg, period):
        super().__init__()
        geometries, body = frozenset(plant.GetCollisionGeometriesForBody(peg)), int(peg.index())
        contacts = self.DeclareAbstractInputPort("contact_results", plant.get_contact_results_output_port().Allocate())

        def update(context, state):
            force = np.linalg.norm(peg_contact_force(contacts.Eval(context), geometries, body))
            state.set_value(0, [max(context.get_discrete_state_vector()[0], force)])
            return EventStatus.Succeeded()

        self.DeclareStateOutputPort("peak", self.DeclareDiscreteState(1))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, update)


def test_the_peak_force_is_that_of_every_steps_contact_results(scenario):
    """The monitor reads the contact results only while the arm's generalized contact forces are not all zero
    (something touches the arm or the peg): at every millisecond of a landing, free space then a press, its
    peak contact force equals the peak over every step's contact results, bit for bit."""
    loop = descent(scenario, 0.0005, height=0.01)
    builder = DiagramBuilder()
    builder.AddSystem(loop.diagram)
    plant, step = loop.station.plant, scenario.plant_config.time_step
    reference = builder.AddSystem(PeakOfEveryStep(plant, loop.station.arm.peg_body, step))
    builder.Connect(loop.diagram.GetOutputPort("plant.contact_results"), reference.get_input_port())
    logs = [
        LogVectorOutput(port, builder, publish_period=step)
        for port in (loop.diagram.GetOutputPort("task.peak_contact_force"), reference.get_output_port())
    ]
    simulator = Simulator(builder.Build())
    context = simulator.get_mutable_context()
    loop.reset(context, 0)
    simulator.AdvanceTo(1.5)
    monitor, expected = (log.FindLog(context).data()[0] for log in logs)
    np.testing.assert_array_equal(monitor, expected)
    assert expected[0] == 0.0 and expected[-1] > 10.0  # free space first, then the press


def test_a_contact_force_limit_trips_on_its_own_and_a_disabled_stop_never_does(scenario):
    loop = descent(scenario, 0.0005, height=0.01, max_contact_force=20.0)
    result = run_episode(loop, seed=0, duration=2.0, stop_on_completion=False)
    assert result.outcome == "stopped" and result.stop.startswith("contact force: ")
    assert result.peak_contact_force == pytest.approx(float(result.stop.split()[2]), abs=0.05)
    off = run_episode(descent(scenario, 0.01, enabled=False, max_contact_force=20.0), seed=0, duration=1.0)
    assert off.stop is None and off.peak_contact_force > 20.0


def test_a_stopped_episode_is_recorded_with_its_stop_and_plotted(scenario, tmp_path):
    landing = descent(scenario, 0.01).station.scenario
    loop = build_closed_loop(landing, make_constant_policy([0.0, 0.0, -0.01]), record=True)
    path = tmp_path / "stopped.mcap"
    with McapSink(path, loop.station.scenario) as sink:
        result = run_episode(loop, seed=0, duration=1.0, sink=sink)
    (episode,) = open_log(path).episodes()
    assert episode.info["outcome"] == "stopped" and episode.info["stage"] == "touched"
    assert episode.info["stop"] == result.stop and float(episode.info["stop_time"]) == pytest.approx(
        result.final_time, abs=1.01e-3
    )
    assert len(eval(episode.info["peak_external_torque"])) == 7
    mcap(["plot", str(path), "--out", str(tmp_path / "stopped.png")])
    assert (tmp_path / "stopped.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    "text, key",
    [
        ("safety: {external_torque_limits: [60, 60, 60, 30, 12, 12]}", "safety.external_torque_limits"),
        ("safety: {external_torque_limits: [60, 60, 60, 30, 12, 12, -6]}", "safety.external_torque_limits"),
        ("safety: {max_contact_force: -1.0}", "safety.max_contact_force"),
        ("reward: {stop_reward: 5.0}", "reward.stop_reward"),
        ("reward: {approach_time: 0.0}", "approach_time"),
        ("safety: {enable: false}", "enable"),
    ],
)
def test_bad_safety_and_reward_settings_are_named(text, key):
    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        load_scenario_string(text)
