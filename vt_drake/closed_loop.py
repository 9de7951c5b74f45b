"""One function wires the full closed loop; one runs an episode."""

import contextlib
import dataclasses
import functools

import numpy as np
from pydrake.common import RandomGenerator
from pydrake.multibody.tree import BodyIndex
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorStatus
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput

from vt_drake.events import due_but_not_dispatched
from vt_drake.policies import make_policy
from vt_drake.recording.recorder import McapRecorder
from vt_drake.recording.topics import encode_scene
from vt_drake.scenario import Scenario, load_scenario_string
from vt_drake.station import build_station, scene_geometry
from vt_drake.systems.episode_statistics import stop_reason
from vt_drake.systems.task_reward import Stage, normalized_return


@dataclasses.dataclass(frozen=True)
class ClosedLoop:
    diagram: object
    station: object  # station.Station
    policy: object
    reward_log: object  # VectorLogSink of task.reward at the policy rate
    simulator: object  # the loop's one Simulator: every episode reuses it and its Context (below)
    recorder: object = None  # McapRecorder, when built with record=True

    def reset(self, root_context, seed: int, draws: int = 0) -> None:
        """Time 0 and a fresh random state drawn from ``seed`` (same seed, same state).

        ``root_context`` is the root Context of whatever diagram holds this loop. The diagram's random
        sources take their numbers from the seed's generator before the box pose and the arm's start are
        drawn, so a seed's episode depends on the policy: a learned policy's noise source
        (``TorchPolicy``) takes one (``torch_policy.SEED_DRAWS``), the heuristic none. ``draws`` more
        numbers are taken first: a loop without that source then starts from the episode a learned
        policy's loop has for ``seed`` (``PegInsertionEnv.reset``'s ``deployed`` option).
        """
        root_context.SetTime(0.0)
        self.reward_log.FindMutableLog(root_context).Clear()
        generator = RandomGenerator(seed)
        self.diagram.SetRandomContext(self.diagram.GetMyMutableContextFromRoot(root_context), generator)
        for _ in range(draws):
            generator()
        self.station.sample_initial_state(root_context, generator)


def build_closed_loop(
    scenario: Scenario, policy="heuristic", meshcat=None, record: bool = False, shadow=None
) -> ClosedLoop:
    """Station + policy: every policy input is wired from the station output of the same name.

    The loop diagram exports every station output and the policy's action
    (``policy.action``) under their names, for loggers and benchmarks, and
    ``policy.features`` when the policy has a ``features`` output.

    ``policy`` is a name of ``vt_drake.policies.POLICIES`` or a System; ``meshcat``
    (optional) visualises the station; ``record`` adds an ``McapRecorder``
    (topics and rates from ``scenario.recording``) that writes to the sink
    given to ``run_episode``. A ``shadow`` policy System reads the station as the policy does, but its
    action drives nothing: it is exported as ``shadow.action`` (an expert labelling what the policy
    does: ``rl.env``).
    """
    builder = DiagramBuilder()
    station = build_station(scenario, meshcat=meshcat)
    builder.AddNamedSystem("station", station.diagram)
    policy_system = make_policy(policy, scenario) if isinstance(policy, str) else policy
    builder.AddNamedSystem("policy", policy_system)
    station_outputs = {station.diagram.get_output_port(i).get_name() for i in range(station.diagram.num_output_ports())}
    readers = [policy_system]
    if shadow is not None:
        readers.append(builder.AddNamedSystem("shadow", shadow))
    for reader in readers:
        for i in range(reader.num_input_ports()):
            port = reader.get_input_port(i)
            if port.get_name() not in station_outputs:
                known = sorted(station_outputs)
                raise ValueError(f"policy input {port.get_name()!r} names no station output ({known})")
            builder.Connect(station.diagram.GetOutputPort(port.get_name()), port)
    builder.Connect(policy_system.GetOutputPort("action"), station.diagram.GetInputPort("policy.action"))
    for name in sorted(station_outputs):  # the loop exports every station output under its own name
        builder.ExportOutput(station.diagram.GetOutputPort(name), name)
    policy_outputs = {"policy.action": policy_system.GetOutputPort("action")}
    if policy_system.HasOutputPort("features"):  # a learned policy's representation
        policy_outputs["policy.features"] = policy_system.GetOutputPort("features")
    for name, port in policy_outputs.items():
        builder.ExportOutput(port, name)
    if shadow is not None:
        builder.ExportOutput(shadow.GetOutputPort("action"), "shadow.action")
    recorder = None
    if record:
        ports = {name: station.diagram.GetOutputPort(name) for name in station_outputs} | policy_outputs
        plant = station.plant
        bodies = {i: plant.get_body(BodyIndex(i)).name() for i in range(1, plant.num_bodies())}
        scene = encode_scene(scene_geometry(station), 0)
        recorder = builder.AddNamedSystem("recorder", McapRecorder(ports, scenario, bodies, scene))
        for i in range(recorder.num_input_ports()):
            port = recorder.get_input_port(i)
            builder.Connect(ports[port.get_name()], port)
    reward_log = LogVectorOutput(
        station.diagram.GetOutputPort("task.reward"), builder, publish_period=scenario.control.policy_period
    )
    diagram = builder.Build()
    diagram.set_name("closed_loop")
    # One Simulator (and Context) for all of the loop's episodes: a Context that has run an episode is
    # never freed by pydrake (Python systems' values keep it), about 2 MB per episode, 20 with rendering
    # and recording; reset in place, the loop runs any number of episodes in constant memory.
    simulator = Simulator(diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    return ClosedLoop(diagram, station, policy_system, reward_log, simulator, recorder)


@functools.lru_cache(maxsize=10)  # every shape with two policies; an evicted loop is not freed (above)
def shared_loop(
    scenario_yaml: str, policy: str, stochastic: bool = False, record: bool = False, locator_memory: int | None = None
) -> ClosedLoop:
    """This process's loop for a scenario (as ``dump_scenario`` YAML) and a policy name of
    ``policies.make_policy``: built on first use, then reused by every episode that asks for the same,
    so that a worker running many episodes (a Ray task worker) builds each loop once and stays in
    constant memory. Per-episode values go through ``run_episode``'s seed and ``configure``."""
    scenario = load_scenario_string(scenario_yaml)
    return build_closed_loop(scenario, make_policy(policy, scenario, stochastic, locator_memory), record=record)


@dataclasses.dataclass(frozen=True)
class EpisodeResult:
    seed: int
    stage: Stage
    steps: int  # policy steps simulated
    reward_sum: float  # Σ task.reward after each policy step
    normalized_reward: float  # the paper's: task_reward.normalized_return over the episode's duration
    peak_contact_force: float  # N: the largest net contact force on the peg (plant's ground truth, every step)
    peak_external_torque: np.ndarray  # N·m, per joint: the largest |external torque| (plant's ground truth)
    stop: str | None  # the protective stop that ended the episode ("joint 2: 61.3 N·m at 1.234 s"), or None
    stop_time: float | None  # s: when the protective stop tripped (None: it did not)
    saturation_share: float  # share of the 200 Hz torque commands scaled at an effort limit
    completion_time: float | None  # s: when the insertion completed (None: it did not, or was not watched)
    final_time: float
    final_state: np.ndarray  # the whole diagram's discrete state vector at the end
    # The loop's root Context at the end: valid until the loop's next episode, which reuses it.
    context: object = dataclasses.field(repr=False, compare=False, default=None)

    @property
    def outcome(self) -> str:
        """``stopped`` when a protective stop ended the episode, else the furthest stage's name."""
        return "stopped" if self.stop else self.stage.name.lower()

    def station_output(self, loop: "ClosedLoop", name: str):
        """Value of a station output port (exported by the loop) in the final state."""
        return loop.diagram.GetOutputPort(name).Eval(self.context)


def _discrete_state(context) -> np.ndarray:
    discrete = context.get_discrete_state()
    return np.concatenate([discrete.get_vector(i).CopyToVector() for i in range(discrete.num_groups())])


def run_episode(
    loop: ClosedLoop,
    seed: int,
    duration: float,
    stop_on_completion: bool = True,
    sink=None,
    settle: float = 0.0,
    configure=None,
) -> EpisodeResult:
    """Simulates one episode from ``seed``; stops early once the insertion is complete, and at once when
    the protective stop (``scenario.safety``) trips (``result.stop`` says which limit, when).

    The episode runs on the loop's Simulator, its Context reset to time 0 and the
    seed's random state: one episode is the same whatever ran before it on the
    loop. ``configure(root_context)``, when given, runs after that reset: per
    episode parameters (``HeuristicPolicy.set_belief_error``).

    The normalised reward is the paper's over the whole ``duration``: an episode
    stopped at its completion counts its remaining steps at the completion reward
    (one ended by a protective stop counts them at 0).

    With ``settle`` > 0 it stops that many seconds after the completion instead, the
    policy in control all the while, so that the statistics (peak contact force,
    saturation, a protective stop) include what the policy does once it is at the
    bottom: ``duration`` bounds the time to complete, and an insertion completed
    less than ``settle`` before it is held past it for the whole ``settle``. The
    steps include the held ones; the normalised reward counts the steps within
    ``duration`` alone (each completed step earns the completion reward), and
    ``completion_time`` says when the insertion completed.

    With a ``sink`` (an ``McapSink``; the loop built with ``record=True``) the
    episode is recorded; whatever happens during the simulation (a solver
    failure, Ctrl-C), the episode is closed in the file before the error
    propagates, so nothing recorded is lost.
    """
    scenario = loop.station.scenario
    simulator = loop.simulator
    context = simulator.get_mutable_context()
    loop.reset(context, seed)
    if configure is not None:
        configure(context)
    stage_port = loop.diagram.GetOutputPort("task.stage")
    completed_at = []  # simulation time of the first step that ended completed
    if stop_on_completion:

        def monitor(root_context):
            if not completed_at and stage_port.Eval(root_context)[0] >= Stage.COMPLETED:
                completed_at.append(root_context.get_time())
            if completed_at and root_context.get_time() >= completed_at[0] + settle - 1e-9:
                return EventStatus.ReachedTermination(loop.diagram, "insertion completed")
            return EventStatus.DidNothing()

        simulator.set_monitor(monitor)
    else:
        simulator.clear_monitor()
    if sink is not None and loop.recorder is None:
        raise ValueError("run_episode: a sink needs a loop built with record=True")
    recording = loop.recorder.episode(sink, seed, context) if loop.recorder is not None else contextlib.nullcontext({})
    with recording as summary:
        simulator.Initialize()
        status = simulator.AdvanceTo(duration)
        if completed_at and settle > 0 and status.reason() != SimulatorStatus.ReturnReason.kReachedTerminationCondition:
            simulator.AdvanceTo(completed_at[0] + settle)  # the hold of a completion near the horizon
        log = loop.reward_log.FindLog(context)
        times, rewards = log.sample_times(), log.data()[0]
        rewards = rewards[times > 0]
        if due_but_not_dispatched(context.get_time(), scenario.control.policy_period):
            rewards = np.append(rewards, loop.diagram.GetOutputPort("task.reward").Eval(context)[0])
        steps = len(rewards)
        reward_sum = float(rewards.sum())
        horizon = round(duration / scenario.control.policy_period)
        best = scenario.reward.completion
        stage = Stage(int(stage_port.Eval(context)[0]))
        peak_force = float(loop.diagram.GetOutputPort("task.peak_contact_force").Eval(context)[0])
        saturation = float(loop.diagram.GetOutputPort("control.saturation_share").Eval(context)[0])
        peak_torque = np.array(loop.diagram.GetOutputPort("task.peak_external_torque").Eval(context))
        stop_value = loop.diagram.GetOutputPort("task.protective_stop").Eval(context)
        stop = stop_reason(stop_value)
        summary |= dict(
            outcome="stopped" if stop else stage.name.lower(),
            stage=stage.name.lower(),
            **({"stop": stop, "stop_time": round(float(stop_value[1]), 4)} if stop else {}),
            steps=steps,
            reward_sum=reward_sum,
            peak_contact_force=round(peak_force, 3),
            peak_external_torque=[round(float(t), 3) for t in peak_torque],
            saturation_share=round(saturation, 5),
        )
    return EpisodeResult(
        seed=seed,
        stage=stage,
        steps=steps,
        reward_sum=reward_sum,
        normalized_reward=normalized_return(
            float(rewards[:horizon].sum()), min(steps, horizon), horizon, stage == Stage.COMPLETED and not stop, best
        ),
        peak_contact_force=peak_force,
        peak_external_torque=peak_torque,
        stop=stop,
        stop_time=float(stop_value[1]) if stop else None,
        saturation_share=saturation,
        completion_time=completed_at[0] if completed_at else None,
        final_time=context.get_time(),
        final_state=_discrete_state(context),
        context=context,
    )
