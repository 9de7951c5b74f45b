"""The typed scenario: one dataclass tree, loaded from YAML, never mutated.

Loading uses ``pydrake.common.yaml.yaml_load_typed``: an unknown key is an
error that names it; keys left out keep the defaults below. Variants of a
scenario are made with ``dataclasses.replace``, never by assignment. Units are
SI throughout (m, s, rad, kg, N, Pa); positions are in the world frame W,
whose origin is the robot base on the table top, z up.
"""

import dataclasses
import math
from importlib import resources
from pathlib import Path

from pydrake.common.schema import Transform, UniformVector
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import SimulatorConfig
from pydrake.systems.sensors import CameraConfig

from vt_drake.geometry import SHAPES
from vt_drake.run_config import strict_yaml

_field = dataclasses.field


@dataclasses.dataclass
class RobotConfig:
    """The arm and where each episode starts it."""

    # Our offline iiwa 14; Drake's own (same link names) also works:
    # package://drake_models/iiwa_description/sdf/iiwa14_no_collision.sdf
    model_url: str = "package://vt_drake_models/iiwa14/iiwa14.sdf"
    # Joint posture (rad) used as the IK seed and the nullspace target.
    q_nominal: list[float] = _field(default_factory=lambda: [0.0, 0.6, 0.0, -1.6, 0.0, 1.0, 0.0])
    # Peg-tip start position p_WE (m), uniform per episode; the start posture is
    # solved by IK with the peg pointing down.
    initial_ee_position: UniformVector[3] = _field(
        default_factory=lambda: UniformVector[3](min=[0.52, -0.12, 0.14], max=[0.68, 0.12, 0.2])
    )


@dataclasses.dataclass
class PegConfig:
    """The peg (and through ``clearance`` its hole)."""

    shape: str = "square"
    size: float = 0.025  # m: diameter, side, or across flats (geometry.cross_section)
    length: float = 0.08  # m, from the F/T tool face to the tip
    clearance: float = 0.002  # m, hole size minus peg size
    density: float = 1200.0  # kg/m^3 (printed PLA)
    hydroelastic_modulus: float = 1.0e8  # Pa, compliant hydroelastic (see README, "Contact")
    hunt_crossley_dissipation: float = 5.0  # s/m
    friction: float = 0.3  # static = dynamic Coulomb coefficient


@dataclasses.dataclass
class BoxConfig:
    """The box with the hole, resting on the table (its pose is locked per episode)."""

    size: float = 0.12  # m, side of the square box
    hole_depth: float = 0.03  # m, h_d
    bottom_thickness: float = 0.01  # m
    # Hole centre (x, y) on the table in W (m), uniform per episode.
    position: UniformVector[2] = _field(default_factory=lambda: UniformVector[2](min=[0.55, -0.08], max=[0.65, 0.08]))
    yaw: float = 0.0  # rad; the controller holds the peg at this yaw
    friction: float = 0.3

    @property
    def top(self) -> float:
        """m, W: the height of the box's top face (the rim) above the table; a real cell calibrates it."""
        return self.bottom_thickness + self.hole_depth


@dataclasses.dataclass
class ControlConfig:
    """Rates, action bound and gains of the 20 Hz -> 200 Hz Cartesian stack."""

    policy_period: float = 0.05  # s (20 Hz)
    control_period: float = 0.005  # s (200 Hz)
    max_action: float = 0.01  # m; each component of the action is clipped to +-this
    # The reference is the moving average of the target path over this many policy periods:
    # peak acceleration 2 max_action / (n T^2) = 4 m/s^2 per axis for a full reversal at n = 2,
    # well inside the arm's torque budget over the start workspace (benchmarks/bench_station.py).
    smoothing_steps: int = 2
    max_lead: float = 0.03  # m; anti-windup: the target stays within this of the measured tip, per axis
    # m, W: the target stays in this box. Beyond x = 0.7 m the arm's reach leaves less torque than a
    # full-size reversal needs (about 7 m/s^2 along x at x = 0.72); z = 0 is the table top. It holds
    # the box (0.49-0.71 x, +-0.14 y) and the start box with margin.
    workspace_min: list[float] = _field(default_factory=lambda: [0.45, -0.2, 0.0])
    workspace_max: list[float] = _field(default_factory=lambda: [0.7, 0.2, 0.3])
    # m; an axis whose tracking error exceeds this is held by contact: its spring saturates there
    # (press force about Λ_zz kp * 2 mm ≈ 20 N down) and the OSC decouples it (decoupled_feedback).
    max_position_error: float = 0.002
    kp: float = 400.0  # 1/s^2, translational impedance stiffness (per unit mass)
    kv: float = 40.0  # 1/s, translational damping
    kp_rotation: float = 400.0  # 1/s^2, orientation PD
    kv_rotation: float = 40.0  # 1/s
    # OSC task force F = Λ (a_u − a_b − J̇v) + diag(Λ) a_b, a_b = a_u on the axes held by contact
    # (error beyond max_position_error): a push down held by the box does not also push sideways.
    # false: the paper's F = Λ (a_u − J̇v) everywhere (systems/operational_space_controller.py).
    decoupled_feedback: bool = True
    kp_nullspace: float = 10.0  # N m / rad, posture term
    kv_nullspace: float = 2.0  # N m s / rad


@dataclasses.dataclass
class HeuristicConfig:
    """Tuning of the scripted heuristic policy (vt_drake/policies/heuristic.py); lengths in H, m."""

    hover: float = 0.015  # m above the rim where the reach ends
    aligned: float = 0.0005  # m: xy error that counts as above the believed centre
    # m: the same, when the heuristic labels another policy's steps (DAgger, rl.env expert="labels"): a
    # learner that cannot know the hole that well (a located hole) is told to descend within this.
    label_aligned: float = 0.0005
    gain: float = 0.3  # share of the remaining xy (and reach) error commanded per step
    push: float = 0.003  # m per step down, far from any expected contact
    approach_push: float = 0.0005  # m per step (1 cm/s) within slow_zone of the rim or the bottom
    slow_zone: float = 0.004  # m
    contact_force: float = 3.0  # N: |f| above this, with the tip above -entry_depth, is the rim
    entry_depth: float = 0.002  # m below the rim: the tip is in the hole
    press_force: float = 10.0  # N held (by the F/T reading) while searching on the surface
    force_gain: float = 2.0e-5  # m per N of press-force error, per step
    spiral_pitch: float = 0.0005  # m between the search spiral's turns (below the 1 mm play)
    spiral_speed: float = 0.0005  # m per step along the spiral (1 cm/s)
    spiral_max: float = 0.008  # m, the spiral's largest radius
    # How the search finds its next point: "clock", the spiral's point after the search's step count (a state
    # no observation carries); "offset", the command's target's offset from the believed centre turned along
    # the spiral (a function of the tip, the command's lead and the belief: a student can imitate it); "arm",
    # the same from the spiral's arm nearest that offset, so that a radial error under half the pitch is undone
    # at the next step (a student's small steady bias does not add up over a search).
    search: str = "clock"


SEARCHES = ("clock", "offset", "arm")  # HeuristicConfig.search


@dataclasses.dataclass
class ForceTorqueConfig:
    period: float = 0.001  # s (1 kHz)
    window: int = 32  # samples kept in ft.window


@dataclasses.dataclass
class RewardConfig:
    """Constants of the staged reward (spec.md section 3); see systems/task_reward.py."""

    c_r: float = 1.0  # reaching scale: reaching reward lies in (0, c_r]
    c_a: float = 50.0  # 1/m, alignment slope
    lam: float = 10.0  # 1/m, tanh scale of the reaching term
    eps_align: float = 0.01  # m, epsilon_1: |s_xy| within which the peg is aligned
    eps_bottom: float = 0.003  # m, epsilon_2: distance to the bottom that counts as completed
    insert_depth: float = 0.005  # m below the rim that counts as "inserted" (stage)
    completion: float = 10.0  # reward of the completed stage (the highest attainable)
    # 1/m. Alignment shaping: 0 is the paper's flat alignment term; > 0 subtracts
    # tanh(height_gain · max(s_z, 0)), so that descending while aligned pays (docs/policy.md).
    height_gain: float = 0.0  # at most lam: then alignment still pays more than reaching
    # Gentle-landing terms (docs/policy.md), all 0 in the paper's reward. Subtracted each policy step:
    # force_penalty · max(0, F − force_threshold), F the largest net contact force on the peg (N, plant)
    # during the step (FORGE: 0.2 /N above 5-10 N) ...
    force_penalty: float = 0.0  # 1/N
    force_threshold: float = 10.0  # N
    # ... and speed_penalty · max(0, v_down − (approach_speed + h / approach_time)), v_down the tip's
    # downward speed (m/s) and h its height above the surface below it (the hole's bottom when the tip is
    # over the hole, within clearance/2 of its centre, or inside it; else the rim): a braking funnel that
    # allows approach_speed at touch-down, and no step can jump it.
    speed_penalty: float = 0.0  # s/m
    approach_speed: float = 0.01  # m/s allowed at the surface
    approach_time: float = 0.25  # s: the allowed speed grows by 1 m/s per this many s of height (m)
    # Reward of the step at which a protective stop (safety) ends a training episode (rl.env); <= 0.
    stop_reward: float = 0.0


# External joint torques (N·m, joints 1-7) at which the iiwa driver of Drake's hardware stack stops
# the arm (its default external-torque limits; drake-iiwa-driver's "unsafe state" check).
IIWA_EXTERNAL_TORQUE_LIMITS = [60.0, 60.0, 60.0, 30.0, 12.0, 12.0, 6.0]


@dataclasses.dataclass
class SafetyConfig:
    """The protective stop of a real iiwa's driver (systems/plant_monitor.py).

    Every plant step the external torque on each arm joint (the generalized contact forces on the arm's
    joints, plant ground truth: Jᵀ of every contact wrench on the arm and the peg) is compared with its
    limit, and optionally the net contact force on the peg with ``max_contact_force``; the first
    excess ends the episode at once with the outcome ``stopped``. ``enabled: false`` is the paper's task.
    At the insertion pose the joint limits amount to about 92-105 N down at the peg tip (joint 2 first)
    and about 50 N sideways (joint 6): docs/station.md."""

    enabled: bool = True
    external_torque_limits: list[float] = _field(default_factory=lambda: list(IIWA_EXTERNAL_TORQUE_LIMITS))
    max_contact_force: float = 0.0  # N; 0: no limit on the net contact force


@dataclasses.dataclass
class HardwareConfig:
    """The arm behind Drake's iiwa driver over LCM (vt_drake/hardware.py; docs/hardware.md): channels, rates,
    timeouts, and what a cell calibrates. Used only by the hardware station and the simulated driver.

    The driver runs torque-only (drake-iiwa-driver's DrakeFRITorqueOnlyDriver: joint impedance gains zero,
    the cabinet compensating gravity): the arm then feels our operational-space controller's torque, the law
    tested in simulation; position-and-torque would add the cabinet's joint stiffness around a position 1 ms
    old, a second controller nobody has tested with ours. ``control_mode`` accepts only ``torque_only``."""

    lcm_url: str = "memq://"  # in-process (tests); a cell's: e.g. udpm://239.255.76.67:7667?ttl=0
    control_mode: str = "torque_only"
    status_channel: str = "IIWA_STATUS"
    command_channel: str = "IIWA_COMMAND"
    ft_channel: str = "WRIST_FT"  # lcmt_force_torque: tared, about the tool face S, in S
    camera_channel: str = "CAMERA_IMAGES"  # lcmt_image_array: the scenario's camera (8-bit RGB or RGBA)
    status_period: float = 0.001  # s: the torque-only FRI session's 1 kHz (status and command)
    command_timeout: float = 0.05  # s: a command older than this expires (the driver applies no torque)
    status_timeout: float = 0.01  # s without a status: the arm side stops (the driver stopped or was lost)
    ft_timeout: float = 0.005  # s: an older F/T reading is late, and the policy holds
    camera_timeout: float = 0.15  # s: an older image is late (three frames at 20 Hz), and the policy holds
    # s: the simulated driver's low-pass filter on the external torque it publishes and checks (Drake's
    # SimIiwaDriver; > 0). One plant step: Drake's 10 ms would pass the 1-5 ms spikes the station's stop counts.
    ext_joint_filter_tau: float = 0.001
    # m: the hole frame H's origin in W (the centre of the rim) as a cell calibrates it, for a policy told the
    # hole (the heuristic: ``task.peg_in_hole``); empty: not calibrated, and such a policy is refused.
    hole_position: list[float] = _field(default_factory=list)


@dataclasses.dataclass
class OcclusionConfig:
    """Camera occlusion, applied to ``camera.rgb`` as the policy and the recorder see it.

    Scheduled intervals [start, start + duration): periodic starts phase + k·period
    (none when period is 0) and the listed ``times``; off when there are none."""

    period: float = 0.0  # s; 0: not periodic
    duration: float = 0.5  # s each occlusion lasts
    phase: float = 0.0  # s, the first periodic start
    times: list[float] = _field(default_factory=list)  # s, further starts
    kind: str = "blank"  # "blank": the whole image black; "patch": a black square
    patch_size: int = 48  # px, the patch's side
    patch_center: list[float] = _field(default_factory=lambda: [64.0, 64.0])  # px (column, row)

    @property
    def enabled(self) -> bool:
        return self.period > 0 or bool(self.times)


@dataclasses.dataclass
class PushConfig:
    """Force pulses on a body of the arm or the peg (at its origin), scheduled like the occlusion;
    off when ``force`` is 0 or nothing is scheduled."""

    body: str = "peg"  # a plant body name
    force: float = 0.0  # N
    direction: list[float] = _field(default_factory=list)  # W; empty: horizontal, drawn per push (seeded)
    duration: float = 0.2  # s
    period: float = 0.0  # s; 0: not periodic
    phase: float = 1.0  # s
    times: list[float] = _field(default_factory=list)  # s

    @property
    def enabled(self) -> bool:
        return self.force != 0 and (self.period > 0 or bool(self.times))


@dataclasses.dataclass
class NoiseConfig:
    """Sensor noise, seeded by the Context; off when every std is 0 (or none is given)."""

    ft_std: list[float] = _field(default_factory=list)  # N, N·m: f_x f_y f_z τ_x τ_y τ_z, per 1 kHz sample
    # N/√s, N·m/√s: a bias that drifts as a random walk from 0 at t = 0 (std ft_drift·√t), per channel
    ft_drift: list[float] = _field(default_factory=list)
    position_std: float = 0.0  # m, on the p_WE the policy and the recorder see (per control period)
    velocity_std: float = 0.0  # m/s, on v_WE
    image_std: float = 0.0  # intensity levels (0-255), per pixel and frame

    @property
    def enabled(self) -> bool:
        return any(v > 0 for v in self.ft_std) or any(v > 0 for v in self.ft_drift)

    @property
    def proprio_enabled(self) -> bool:
        return self.position_std > 0 or self.velocity_std > 0


@dataclasses.dataclass
class PerturbationConfig:
    """Perturbations of an episode (vt_drake/systems/perturbations.py); all off by default."""

    occlusion: OcclusionConfig = _field(default_factory=OcclusionConfig)
    push: PushConfig = _field(default_factory=PushConfig)
    noise: NoiseConfig = _field(default_factory=NoiseConfig)


@dataclasses.dataclass
class TopicConfig:
    enabled: bool = True
    rate: float = 0.0  # Hz; 0 keeps the topic's default (vt_drake/recording/topics.py)


@dataclasses.dataclass
class RecordingConfig:
    """MCAP recording: per-topic overrides by topic name; unnamed topics keep their defaults.

    Every topic is recorded by default but ``/camera/depth`` and ``/camera/label`` (what a robot does not
    sense; the dataset renders them offline from the logged poses): ``/camera/depth: {}`` records one live.

    The names and rates are checked against the data contract (recording/topics.py) by the
    recording layer, when a recorder is built: before anything is simulated."""

    topics: dict[str, TopicConfig] = _field(default_factory=dict)


def _default_camera() -> CameraConfig:
    X_WB = RigidTransform(RollPitchYaw([-2.0962, 0.0, 2.3036]), [1.1, 0.45, 0.45])
    return CameraConfig(
        name="camera",
        width=128,
        height=128,
        fps=20.0,
        renderer_name="vtk",
        renderer_class="RenderEngineVtk",
        X_PB=Transform(X_WB),
        z_near=0.1,
        z_far=3.0,
        clipping_far=5.0,
        rgb=True,
        depth=True,
        label=True,
    )


@dataclasses.dataclass
class Scenario:
    """Everything one simulation needs; saved, resolved, with every log."""

    random_seed: int = 0
    duration: float = 25.0  # s; 500 policy steps at 20 Hz
    plant_config: MultibodyPlantConfig = _field(
        default_factory=lambda: MultibodyPlantConfig(
            time_step=0.001,
            contact_model="hydroelastic_with_fallback",
            discrete_contact_approximation="lagged",
            # Output ports computed from the current state, not sampled into the state at each
            # step: Drake's sampling step is an unrestricted update, which invalidates every
            # cache once per ms, so the 200 Hz controllers and the recorder computed the same
            # values twice (docs/speed.md).
            use_sampled_output_ports=False,
        )
    )
    simulator_config: SimulatorConfig = _field(default_factory=SimulatorConfig)
    robot: RobotConfig = _field(default_factory=RobotConfig)
    peg: PegConfig = _field(default_factory=PegConfig)
    box: BoxConfig = _field(default_factory=BoxConfig)
    camera: CameraConfig = _field(default_factory=_default_camera)
    control: ControlConfig = _field(default_factory=ControlConfig)
    ft: ForceTorqueConfig = _field(default_factory=ForceTorqueConfig)
    reward: RewardConfig = _field(default_factory=RewardConfig)
    heuristic: HeuristicConfig = _field(default_factory=HeuristicConfig)
    safety: SafetyConfig = _field(default_factory=SafetyConfig)
    recording: RecordingConfig = _field(default_factory=RecordingConfig)
    perturbations: PerturbationConfig = _field(default_factory=PerturbationConfig)
    hardware: HardwareConfig = _field(default_factory=HardwareConfig)


SCENARIO_DIR = resources.files("vt_drake") / "scenarios"
MAX_SCENARIO_BYTES = 1_000_000  # a shipped scenario is 2-4 kB; a file this large is not one
MAX_CAMERA_PIXELS = 4_000_000  # width x height (2000 x 2000); the policy's camera is 128 x 128
MAX_FT_WINDOW = 10_000  # samples (10 s at 1 kHz); the shipped window is 32
MAX_DURATION = 3_600.0  # s of simulated time in one episode (the shipped 25 s)


def check_yaml(text: str, source: str) -> None:
    """Refuses, naming ``source`` and the place, a scenario text over ``MAX_SCENARIO_BYTES``, one that is not
    YAML, one with a duplicate key, or one whose tags would construct objects."""
    if len(text) > MAX_SCENARIO_BYTES:
        raise ValueError(f"scenario {source}: {len(text)} bytes, over the {MAX_SCENARIO_BYTES} a scenario may have")
    try:
        strict_yaml(text)
    except ValueError as error:
        raise ValueError(f"scenario {source}: not an accepted YAML scenario ({error})") from None


def _non_finite(value, key: str = ""):
    """The dotted keys of every NaN or infinite number in a parsed YAML tree."""
    if isinstance(value, dict):
        for name, item in value.items():
            yield from _non_finite(item, f"{key}.{name}" if key else str(name))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            yield from _non_finite(item, f"{key}[{i}]")
    elif isinstance(value, float) and not math.isfinite(value):
        yield f"{key}: {value}"


def shipped_scenarios() -> dict[str, Path]:
    """The scenarios shipped with the package, by name (one per peg shape)."""
    return {p.stem: Path(p) for p in sorted(SCENARIO_DIR.iterdir()) if p.suffix == ".yaml"}


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Loads a scenario file, or a shipped scenario by name (``square``, ...)."""
    shipped = shipped_scenarios()
    path = shipped.get(str(path_or_name), Path(path_or_name))
    if not path.is_file():
        raise FileNotFoundError(
            f"scenario {str(path_or_name)!r}: no such file, and not one of the shipped scenarios {sorted(shipped)}"
        )
    if path.stat().st_size > MAX_SCENARIO_BYTES:
        raise ValueError(
            f"scenario {path}: {path.stat().st_size} bytes, over the {MAX_SCENARIO_BYTES} a scenario may have"
        )
    try:
        check_yaml(path.read_text(), str(path))
    except UnicodeDecodeError:
        raise ValueError(f"scenario {path}: not a text file") from None
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path))
    except RuntimeError as e:
        raise ValueError(f"scenario file {path}: {e}") from None
    return validate(scenario, source=str(path))


def load_scenario_string(text: str) -> Scenario:
    """Loads a scenario from YAML text (tests, notebooks, a log's embedded scenario)."""
    check_yaml(text, "<string>")
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text)
    except RuntimeError as e:
        raise ValueError(f"scenario: {e}") from None
    return validate(scenario, source="<string>")


def validate(scenario: Scenario, source: str = "<scenario>") -> Scenario:
    """Checks the values no type can express; errors name the key."""
    problems = []
    if scenario.peg.shape not in SHAPES:
        problems.append(f"peg.shape: {scenario.peg.shape!r} is not one of {SHAPES}")
    if len(scenario.robot.q_nominal) != 7:
        problems.append("robot.q_nominal: needs 7 joint angles")
    problems += [f"{key} must be finite" for key in _non_finite(strict_yaml(dump_scenario(scenario)))]
    c = scenario.control
    if not (0 < c.control_period <= MAX_DURATION and 0 < c.policy_period <= MAX_DURATION):
        problems.append(
            f"control.control_period and control.policy_period must be positive (s), at most {MAX_DURATION:g}"
        )
    elif abs(c.policy_period / c.control_period - round(c.policy_period / c.control_period)) > 1e-9:
        problems.append("control.policy_period must be a whole multiple of control.control_period")
    if not 0 < scenario.duration <= MAX_DURATION:
        problems.append(f"duration: {scenario.duration} s must be positive and at most {MAX_DURATION:g}")
    camera = scenario.camera
    if not (0 < camera.width and 0 < camera.height and camera.width * camera.height <= MAX_CAMERA_PIXELS):
        problems.append(
            f"camera.width x camera.height: {camera.width} x {camera.height} must be positive and at most "
            f"{MAX_CAMERA_PIXELS} pixels"
        )
    if not camera.fps > 0:
        problems.append(f"camera.fps: {camera.fps} must be positive")
    if c.max_action <= 0:
        problems.append("control.max_action must be positive")
    if scenario.heuristic.search not in SEARCHES:
        problems.append(f"heuristic.search: {scenario.heuristic.search!r} is not one of {SEARCHES}")
    if c.smoothing_steps < 1:
        problems.append("control.smoothing_steps must be >= 1")
    if (
        len(c.workspace_min) != 3
        or len(c.workspace_max) != 3
        or any(lo >= hi for lo, hi in zip(c.workspace_min, c.workspace_max, strict=False))
    ):
        problems.append("control.workspace_min/max: need 3 values each, min < max")
    if c.max_lead <= 0 or c.max_position_error <= 0:
        problems.append("control.max_lead and control.max_position_error must be positive")
    if not 1 <= scenario.ft.window <= MAX_FT_WINDOW or not 0 < scenario.ft.period <= MAX_DURATION:
        problems.append(f"ft.window must be in [1, {MAX_FT_WINDOW}] and ft.period in (0, {MAX_DURATION:g}] s")
    occlusion, push = scenario.perturbations.occlusion, scenario.perturbations.push
    if occlusion.kind not in ("blank", "patch"):
        problems.append(f"perturbations.occlusion.kind: {occlusion.kind!r} is not 'blank' or 'patch'")
    for name, schedule in (("occlusion", occlusion), ("push", push)):
        if schedule.duration <= 0 or schedule.period < 0 or (schedule.period and schedule.duration >= schedule.period):
            problems.append(f"perturbations.{name}: need duration > 0, period >= 0 and duration < period")
    noise = scenario.perturbations.noise
    if noise.ft_std and (len(noise.ft_std) != 6 or min(noise.ft_std) < 0):
        problems.append("perturbations.noise.ft_std: 6 standard deviations >= 0 (f_x f_y f_z τ_x τ_y τ_z)")
    if noise.ft_drift and (len(noise.ft_drift) != 6 or min(noise.ft_drift) < 0):
        problems.append("perturbations.noise.ft_drift: 6 drift rates >= 0 (N/√s, N·m/√s; f_x f_y f_z τ_x τ_y τ_z)")
    if min(noise.position_std, noise.velocity_std, noise.image_std) < 0:
        problems.append("perturbations.noise: position_std, velocity_std and image_std must be >= 0")
    if len(push.direction) not in (0, 3):
        problems.append("perturbations.push.direction: 3 values (W), or none for a random horizontal direction")
    if not 0 <= scenario.reward.height_gain <= scenario.reward.lam:
        problems.append("reward.height_gain must lie in [0, reward.lam] (beyond, alignment can pay less than reaching)")
    safety = scenario.safety
    if len(safety.external_torque_limits) != 7 or min(safety.external_torque_limits) <= 0:
        problems.append(
            f"safety.external_torque_limits: {safety.external_torque_limits} needs 7 positive limits (N·m, joints 1-7)"
        )
    if safety.max_contact_force < 0:
        problems.append(f"safety.max_contact_force: {safety.max_contact_force} N must be >= 0 (0: no limit)")
    r = scenario.reward
    if min(r.force_penalty, r.force_threshold, r.speed_penalty, r.approach_speed) < 0 or r.approach_time <= 0:
        problems.append(
            "reward: force_penalty, force_threshold, speed_penalty and approach_speed must be >= 0, approach_time > 0"
        )
    if r.stop_reward > 0:
        problems.append(f"reward.stop_reward: {r.stop_reward} must be <= 0 (a protective stop never pays)")
    if scenario.peg.length <= scenario.box.hole_depth:
        problems.append("peg.length must exceed box.hole_depth")
    if scenario.peg.clearance <= 0:
        problems.append("peg.clearance must be positive (m, hole size minus peg size)")
    problems += _hardware_problems(scenario.hardware)
    if problems:
        raise ValueError(f"scenario {source}: " + "; ".join(problems))
    return scenario


def _hardware_problems(hardware: HardwareConfig) -> list[str]:
    problems = []
    if hardware.control_mode != "torque_only":
        problems.append(f"hardware.control_mode: {hardware.control_mode!r}: only 'torque_only' (docs/hardware.md)")
    timing = ("status_period", "command_timeout", "status_timeout", "ft_timeout", "camera_timeout")
    for name in (*timing, "ext_joint_filter_tau"):
        if not 0 < getattr(hardware, name) <= MAX_DURATION:
            problems.append(f"hardware.{name}: {getattr(hardware, name)} s must be positive, at most {MAX_DURATION:g}")
    channels = [hardware.status_channel, hardware.command_channel, hardware.ft_channel, hardware.camera_channel]
    if not all(channels) or len(set(channels)) != 4:
        problems.append(f"hardware: the four channels must be named and distinct ({channels})")
    if len(hardware.hole_position) not in (0, 3):
        problems.append("hardware.hole_position: 3 values (m, W), or none when the hole is not calibrated")
    return problems


def with_clearance(scenario: Scenario, clearance: float) -> Scenario:
    """The same scenario with the hole ``clearance`` (m) larger than the peg, validated."""
    return validate(dataclasses.replace(scenario, peg=dataclasses.replace(scenario.peg, clearance=clearance)))


def dump_scenario(scenario: Scenario) -> str:
    """The resolved scenario as YAML (what every log stores)."""
    return yaml_dump_typed(scenario)
