"""The peg-in-hole station: one builder for the world, its sensors and controllers.

``build_station(scenario)`` returns a ``Station`` whose ``diagram`` exports
ports named ``{instance}.{signal}`` (see ``STATION_PORTS``); the only input is
``policy.action``. The world: the iiwa welded at W's origin on the table top,
a wrist F/T sensor body on its flange, the peg welded to the sensor, and the
box with the hole on a locked planar joint (its pose is sampled per episode).
"""

import dataclasses
from pathlib import Path

import numpy as np
from pydrake.common import RandomDistribution
from pydrake.common.eigen_geometry import Quaternion
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    CollisionFilterDeclaration,
    GeometryFrame,
    GeometryInstance,
    GeometrySet,
    MakeRenderEngineVtk,
    MeshcatVisualizer,
    PerceptionProperties,
    ProximityProperties,
    RenderEngineVtkParams,
    Role,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import BodyIndex, CalcSpatialInertia, FixedOffsetFrame, PlanarJoint, SpatialInertia
from pydrake.solvers import Solve
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, RandomSource
from pydrake.systems.sensors import RgbdSensor

from vt_drake.geometry import PegHoleGeometry, convex_prism, make_peg_hole, square
from vt_drake.scenario import Scenario
from vt_drake.systems.cartesian_impedance import CartesianImpedance
from vt_drake.systems.operational_space_controller import OperationalSpaceController
from vt_drake.systems.perturbations import (
    CameraOcclusion,
    ForceTorqueNoise,
    ImageNoise,
    ProprioceptionNoise,
    Push,
)
from vt_drake.systems.plant_monitor import PlantMonitor
from vt_drake.systems.proprioception import Proprioception
from vt_drake.systems.render_poses import RenderPoses
from vt_drake.systems.rgb_image import RgbImage
from vt_drake.systems.task_reward import TaskReward
from vt_drake.systems.trajectory_interpolator import TrajectoryInterpolator

MODELS_DIR = Path(__file__).resolve().parents[1] / "models"
MODELS_PACKAGE = "vt_drake_models"

# Orientation of the peg tip frame E in the hole frame H when the peg points
# down into the hole. E's z runs along the peg to its tip.
R_HE_INSERTED = RotationMatrix.MakeYRotation(np.pi)

PEG_COLOR = (0.15, 0.35, 0.8, 1.0)
BOX_COLOR = (0.3, 0.65, 0.35, 1.0)

STATION_PORTS = {
    "inputs": ["policy.action"],
    "outputs": [
        "camera.rgb",
        "camera.depth",
        "camera.label",
        "ft.wrench",
        "ft.window",
        "robot.ee_pose",
        "robot.ee_velocity",
        "robot.joint_state",
        "task.reward",
        "task.stage",
        "task.peg_in_hole",
        "task.contact",
        "task.peak_contact_force",
        "task.peak_external_torque",
        "task.step_peak_contact_force",
        "task.protective_stop",
        "control.desired_state",
        "control.target",
        "control.acceleration",
        "control.torque",
        "control.saturated",
        "control.saturation_share",
        "plant.body_poses",
        "plant.contact_results",
        "perturbation.occluded",
        "perturbation.push_force",
    ],
}


def make_parser(plant: MultibodyPlant) -> Parser:
    """A Parser that resolves ``package://vt_drake_models/...`` offline."""
    parser = Parser(plant)
    parser.package_map().Add(MODELS_PACKAGE, str(MODELS_DIR))
    return parser


@dataclasses.dataclass(frozen=True)
class Arm:
    """Handles into one plant's copy of the arm + F/T sensor + peg."""

    instance: object  # ModelInstanceIndex of the iiwa
    frame_E: object  # peg tip frame
    weld: object  # WeldJoint sensor tool face -> peg
    peg_body: object


class UnreachableStartError(RuntimeError, ValueError):
    """No arm posture reaches a start the scenario asks for: a RuntimeError where a sampled start is tried
    again (renders, the env), and bad input (a ValueError: one line) where the scenario fixes it."""


def add_arm(plant: MultibodyPlant, scenario: Scenario, geometry: PegHoleGeometry) -> Arm:
    """Adds the iiwa, the F/T sensor and the peg to ``plant`` (geometry only if it has a SceneGraph)."""
    parser = make_parser(plant)
    try:
        (iiwa,) = parser.AddModels(url=scenario.robot.model_url)
    except RuntimeError as error:  # a missing or malformed model file: the scenario's key, in one line
        first = (str(error).strip().splitlines() or [""])[0]
        raise ValueError(f"robot.model_url: {scenario.robot.model_url}: {first}") from None
    (sensor,) = parser.AddModels(url=f"package://{MODELS_PACKAGE}/ft_sensor/ft_sensor.sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("iiwa_link_0", iiwa))
    flange = plant.GetFrameByName("iiwa_link_7", iiwa)
    X_7F = RigidTransform([0.0, 0.0, 0.045])  # iiwa14.md: the flange is 45 mm along link 7's z
    plant.WeldFrames(flange, plant.GetFrameByName("ft_sensor", sensor), X_7F)

    peg_config = scenario.peg
    # The peg's cross-section expressed in E (= P's axes): H's polygon seen through R_EH.
    peg_xy = (R_HE_INSERTED.inverse().matrix()[:2, :2] @ geometry.peg.T).T[::-1]
    shape = convex_prism(peg_xy, 0.0, peg_config.length, "peg.obj")
    peg = plant.AddRigidBody("peg", sensor, CalcSpatialInertia(shape, peg_config.density))
    weld = plant.WeldFrames(plant.GetFrameByName("ft_tool_face", sensor), peg.body_frame())
    frame_E = plant.AddFrame(FixedOffsetFrame("peg_tip", peg.body_frame(), RigidTransform([0, 0, peg_config.length])))
    if plant.geometry_source_is_registered():
        props = ProximityProperties()
        AddCompliantHydroelasticProperties(peg_config.size / 4, peg_config.hydroelastic_modulus, props)
        AddContactMaterial(
            peg_config.hunt_crossley_dissipation, None, CoulombFriction(peg_config.friction, peg_config.friction), props
        )
        plant.RegisterCollisionGeometry(peg, RigidTransform(), shape, "peg_collision", props)
        plant.RegisterVisualGeometry(peg, RigidTransform(), shape, "peg_visual", np.array(PEG_COLOR))
    return Arm(iiwa, frame_E, weld, peg)


@dataclasses.dataclass(frozen=True)
class BoxModel:
    """Handles into the box: its locked planar joint, the hole frame H, its collision geometries."""

    joint: PlanarJoint
    frame_H: object
    geometries: tuple


def add_box(plant: MultibodyPlant, scenario: Scenario, geometry: PegHoleGeometry) -> BoxModel:
    """The box with the hole on a planar joint over the table (locked at reset)."""
    config = scenario.box
    instance = plant.AddModelInstance("box")
    height = config.hole_depth + config.bottom_thickness
    body = plant.AddRigidBody("box", instance, SpatialInertia.SolidBoxWithMass(2.0, config.size, config.size, height))
    table = plant.GetFrameByName("table_top")
    joint = plant.AddJoint(PlanarJoint("box_on_table", table, body.body_frame(), np.zeros(3)))
    frame_H = plant.AddFrame(FixedOffsetFrame("hole", body.body_frame(), RigidTransform([0, 0, height])))
    props = ProximityProperties()
    AddRigidHydroelasticProperties(props)
    AddContactMaterial(None, None, CoulombFriction(config.friction, config.friction), props)
    pieces = [
        (f"wall_{i}", convex_prism(p, config.bottom_thickness, height, f"wall_{i}.obj"), RigidTransform())
        for i, p in enumerate(geometry.wall_pieces)
    ]
    # The floor is a prism too, not a Box: Drake meshes a rigid Box with a vertex at each face
    # centre, i.e. right under the hole, so the peg's tetrahedra cut more contact polygons (SAP
    # constraints) from a Box's top face than from the prism's, for the same pressure field
    # (docs/speed.md).
    floor = convex_prism(square(config.size / 2), 0.0, config.bottom_thickness, "bottom.obj")
    pieces.append(("bottom", floor, RigidTransform()))
    ids = []
    for name, shape, X_BG in pieces:
        ids.append(plant.RegisterCollisionGeometry(body, X_BG, shape, f"box_{name}", props))
        plant.RegisterVisualGeometry(body, X_BG, shape, f"box_{name}_visual", np.array(BOX_COLOR))
    return BoxModel(joint, frame_H, tuple(ids))


def R_WE_desired(scenario: Scenario) -> RotationMatrix:
    """The peg tip's held orientation: pointing down into the hole at the box's yaw."""
    return RotationMatrix.MakeZRotation(scenario.box.yaw) @ R_HE_INSERTED


@dataclasses.dataclass(frozen=True)
class Station:
    """The station diagram and the handles needed to reset it."""

    diagram: object
    scenario: Scenario
    plant: MultibodyPlant
    controller_plant: MultibodyPlant
    arm: Arm
    controller_arm: Arm
    box: BoxModel
    geometry: PegHoleGeometry

    def solve_initial_posture(self, p_WE) -> np.ndarray:
        """IK: the arm posture with the peg tip at p_WE, pointing down (nearest q_nominal).

        SNOPT started from q_nominal itself can end infeasible at the far corners of the
        start box; started from q_nominal turned towards p_WE (joint 1 at the point's
        azimuth, joint 7 turned by the same angle, which keeps the peg's yaw) it solves every
        point of the distribution (tests/test_station.py). q_nominal is the fallback start.
        """
        plant = self.controller_plant
        ik = InverseKinematics(plant)
        q = ik.q()
        ik.AddPositionConstraint(self.controller_arm.frame_E, np.zeros(3), plant.world_frame(), p_WE, p_WE)
        ik.AddOrientationConstraint(
            self.controller_arm.frame_E, RotationMatrix(), plant.world_frame(), R_WE_desired(self.scenario), 1e-4
        )
        q_nominal = np.asarray(self.scenario.robot.q_nominal)
        ik.prog().AddQuadraticErrorCost(np.eye(len(q_nominal)), q_nominal, q)
        turned = q_nominal.copy()
        turned[[0, 6]] += np.arctan2(p_WE[1], p_WE[0])  # joint 7 points down: the same turn undoes the yaw
        for guess in (turned, q_nominal):
            ik.prog().SetInitialGuess(q, guess)
            result = Solve(ik.prog())
            if result.is_success():
                return result.GetSolution(q)
        raise UnreachableStartError(
            f"robot.initial_ee_position: no arm posture puts the peg tip at {np.round(p_WE, 4).tolist()} m"
        )

    def sample_initial_state(self, root_context, generator) -> None:
        """Draws the box pose and the arm's start from the scenario's distributions."""
        plant_context = self.plant.GetMyMutableContextFromRoot(root_context)
        p_box = self.scenario.box.position.Sample(generator)
        p_WE = self.scenario.robot.initial_ee_position.Sample(generator)
        self.box.joint.set_pose(plant_context, p_box, self.scenario.box.yaw)
        self.box.joint.Lock(plant_context)
        self.plant.SetPositions(plant_context, self.arm.instance, self.solve_initial_posture(p_WE))
        self.plant.SetVelocities(plant_context, self.arm.instance, np.zeros(7))


def _filter_collisions(plant, scene_graph, arm: Arm, box: BoxModel):
    """No self-collision within arm + sensor + peg; the box rests on the table without contact."""
    robot = GeometrySet()
    for body_index in plant.GetBodyIndices(arm.instance) + [arm.peg_body.index()]:
        robot.Add(plant.GetCollisionGeometriesForBody(plant.get_body(body_index)))
    table = GeometrySet(plant.GetCollisionGeometriesForBody(plant.GetBodyByName("table_top")))
    declaration = (
        CollisionFilterDeclaration().ExcludeWithin(robot).ExcludeBetween(GeometrySet(list(box.geometries)), table)
    )
    scene_graph.collision_filter_manager().Apply(declaration)


@dataclasses.dataclass(frozen=True)
class World:
    """The simulated world inside a builder: plant, scene graph, arm and box handles."""

    plant: MultibodyPlant
    scene_graph: object
    arm: Arm
    box: BoxModel
    geometry: PegHoleGeometry


def add_world(builder: DiagramBuilder, scenario: Scenario) -> World:
    """Plant + SceneGraph (proximity and illustration; no renderer), table, arm, F/T sensor, peg, box; finalised."""
    geometry = make_peg_hole(scenario.peg.shape, scenario.peg.size, scenario.peg.clearance, scenario.box.size)
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    make_parser(plant).AddModels(url=f"package://{MODELS_PACKAGE}/table/table.sdf")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("table_top"))
    arm = add_arm(plant, scenario, geometry)
    box = add_box(plant, scenario, geometry)
    plant.Finalize()
    _filter_collisions(plant, scene_graph, arm, box)
    return World(plant, scene_graph, arm, box, geometry)


def add_camera(builder: DiagramBuilder, world: World, config, plant_poses: bool = True):
    """RgbdSensor from a CameraConfig (fixed in W), rendering from its own SceneGraph.

    The render SceneGraph holds a copy of every perception geometry of the
    plant (shape, pose, properties, hence the per-body render labels), one
    frame per body, posed by ``RenderPoses`` from the plant's body poses only
    when an image is evaluated. Images render lazily: an image type costs
    nothing unless a consumer evaluates its port. Returns (rgbd_sensor, rgb_image).
    ``plant_poses=False`` exports the poses' input as ``body_poses`` instead (``CameraFromLog``).
    """
    plant, inspector = world.plant, world.scene_graph.model_inspector()
    render = builder.AddNamedSystem(f"{config.name}_scene_graph", SceneGraph())
    render.AddRenderer(config.renderer_name, MakeRenderEngineVtk(RenderEngineVtkParams()))
    source = render.RegisterSource("plant_mirror")
    frames = {}
    for geometry_id in inspector.GetGeometryIds(GeometrySet(inspector.GetAllGeometryIds()), Role.kPerception):
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(geometry_id))
        index = int(body.index())
        if index not in frames:
            frames[index] = render.RegisterFrame(source, GeometryFrame(f"{body.scoped_name()}"))
        instance = GeometryInstance(
            inspector.GetPoseInFrame(geometry_id), inspector.GetShape(geometry_id), inspector.GetName(geometry_id)
        )
        instance.set_perception_properties(PerceptionProperties(inspector.GetPerceptionProperties(geometry_id)))
        render.RegisterGeometry(source, frames[index], instance)
    poses = builder.AddNamedSystem(f"{config.name}_render_poses", RenderPoses(plant, frames))
    if plant_poses:
        builder.Connect(plant.get_body_poses_output_port(), poses.get_input_port())
    else:
        builder.ExportInput(poses.get_input_port(), "body_poses")
    builder.Connect(poses.get_output_port(), render.get_source_pose_port(source))

    color_camera, depth_camera = config.MakeCameras()
    X_WB = config.X_PB.GetDeterministicValue()
    camera = builder.AddNamedSystem(config.name, RgbdSensor(render.world_frame_id(), X_WB, color_camera, depth_camera))
    builder.Connect(render.get_query_output_port(), camera.query_object_input_port())
    rgb = builder.AddNamedSystem(f"{config.name}_rgb", RgbImage(config.width, config.height))
    builder.Connect(camera.color_image_output_port(), rgb.get_input_port())
    return camera, rgb


class CameraFromLog:
    """The station's camera rendered offline at logged body poses (``/tf``): depth (H, W) float32 m and
    label (H, W) int16 body ids.

    The world and the camera are ``build_station``'s own (``add_world``, ``add_camera``) without dynamics,
    the render scene posed from the body poses the log recorded at the step. ``/tf`` and the images are
    written by events of the same 20 Hz clock, so they saw the same state (``/robot/joint_states``, at
    200 Hz, can be one plant step away from it); it renders what the live camera rendered then, up to the
    rounding of a rotation through its quaternion (tests/test_labels.py). How the dataset gets depth and
    labels from a log of what a robot senses (``/camera/depth`` and ``/camera/label`` are off by default).
    """

    def __init__(self, scenario: Scenario):
        builder = DiagramBuilder()
        world = add_world(builder, scenario)
        camera, _ = add_camera(builder, world, scenario.camera, plant_poses=False)
        diagram = builder.Build()
        self._context = diagram.CreateDefaultContext()
        self._body_poses = diagram.GetInputPort("body_poses")
        self._value = self._body_poses.Allocate()
        self._names = [world.plant.get_body(BodyIndex(i)).name() for i in range(world.plant.num_bodies())]
        self._camera, self._camera_context = camera, camera.GetMyContextFromRoot(self._context)

    def render(self, poses: dict) -> tuple[np.ndarray, np.ndarray]:
        """Depth and label with every body at its pose in ``poses`` (body name -> [x y z qw qx qy qz] in W,
        as ``/tf`` records it; the world body, which /tf leaves out, at the identity)."""
        transforms = [RigidTransform()]
        for name in self._names[1:]:
            if name not in poses:
                raise ValueError(f"CameraFromLog.render: no pose for body {name!r}; the poses name {sorted(poses)}")
            pose = np.asarray(poses[name], dtype=float)
            transforms.append(RigidTransform(Quaternion(pose[3:7]), pose[:3]))
        self._value.set_value(transforms)
        self._body_poses.FixValue(self._context, self._value)
        depth = self._camera.depth_image_32F_output_port().Eval(self._camera_context).data
        label = self._camera.label_image_output_port().Eval(self._camera_context).data
        return np.array(depth, dtype=np.float32)[..., 0], np.array(label, dtype=np.int16)[..., 0]


def add_perturbations(builder, plant, rgb_port, scenario: Scenario):
    """The enabled perturbations of ``scenario.perturbations`` (systems/perturbations.py) on the camera
    and the plant (F/T and proprioception noise: ``add_sensor_noise``).

    Returns (the camera.rgb port as the policy sees it, the occluded flag, the push force in W); a
    perturbation that is off adds only a constant zero output, so it costs nothing."""
    config = scenario.perturbations
    if config.noise.image_std > 0:
        camera = scenario.camera
        noise = builder.AddNamedSystem("image_noise", ImageNoise(camera.width, camera.height, config.noise))
        seed = builder.AddNamedSystem(
            "image_noise_seed", RandomSource(RandomDistribution.kUniform, 1, scenario.control.policy_period)
        )
        builder.Connect(seed.get_output_port(), noise.GetInputPort("seed"))
        builder.Connect(rgb_port, noise.GetInputPort("rgb_image"))
        rgb_port = noise.GetOutputPort("rgb_image")
    if config.occlusion.enabled:
        camera = scenario.camera
        occlusion = builder.AddNamedSystem("occlusion", CameraOcclusion(camera.width, camera.height, config.occlusion))
        builder.Connect(rgb_port, occlusion.get_input_port())
        rgb_port, occluded = occlusion.GetOutputPort("rgb_image"), occlusion.GetOutputPort("occluded")
    else:
        occluded = builder.AddNamedSystem("no_occlusion", ConstantVectorSource([0.0])).get_output_port()
    if config.push.enabled:
        if not plant.HasBodyNamed(config.push.body):
            raise ValueError(f"perturbations.push.body {config.push.body!r}: no such body in the plant")
        body = plant.GetBodyByName(config.push.body).index()
        push = builder.AddNamedSystem("push", Push(body, config.push))
        period = config.push.period if config.push.period > 0 else 1.0
        noise = builder.AddNamedSystem("push_noise", RandomSource(RandomDistribution.kGaussian, 2, period))
        builder.Connect(noise.get_output_port(), push.GetInputPort("noise"))
        builder.Connect(push.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port())
        push_force = push.GetOutputPort("force")
    else:
        push_force = builder.AddNamedSystem("no_push", ConstantVectorSource([0.0, 0.0, 0.0])).get_output_port()
    return rgb_port, occluded, push_force


def add_sensor_noise(builder, scenario: Scenario, ft, proprio) -> dict:
    """The F/T and proprioception ports the policy and the recorder read: the sensors' own, or with
    the noise of ``scenario.perturbations.noise`` (the controllers always read the exact values)."""
    noise, add = scenario.perturbations.noise, builder.AddNamedSystem
    ports = {
        "ft.wrench": ft.GetOutputPort("wrench"),
        "ft.window": ft.GetOutputPort("window"),
        "robot.ee_pose": proprio.GetOutputPort("ee_pose"),
        "robot.ee_velocity": proprio.GetOutputPort("ee_velocity"),
    }
    if noise.enabled:
        noisy = add("ft_noise", ForceTorqueNoise(scenario.ft.period, scenario.ft.window, noise))
        source = add("ft_noise_source", RandomSource(RandomDistribution.kGaussian, 12, scenario.ft.period))
        builder.Connect(source.get_output_port(), noisy.GetInputPort("noise"))
        for name in ("wrench", "window"):
            builder.Connect(ports[f"ft.{name}"], noisy.GetInputPort(name))
            ports[f"ft.{name}"] = noisy.GetOutputPort(name)
    if noise.proprio_enabled:
        noisy = add("proprio_noise", ProprioceptionNoise(noise))
        period = scenario.control.control_period
        source = add("proprio_noise_source", RandomSource(RandomDistribution.kGaussian, 6, period))
        builder.Connect(source.get_output_port(), noisy.GetInputPort("noise"))
        for name in ("ee_pose", "ee_velocity"):
            builder.Connect(ports[f"robot.{name}"], noisy.GetInputPort(name))
            ports[f"robot.{name}"] = noisy.GetOutputPort(name)
    return ports


def scene_geometry(station: "Station") -> list[dict]:
    """The station's visual geometry as plain data, for a viewer that draws it on the bodies' frames (the
    recorder's ``/scene``): per geometry its body's name, ``shape`` (cylinder, sphere, box, or triangles for a
    convex shape: its hull, three vertices a triangle), ``size`` (m: the bounding box, a cylinder along z),
    ``pose`` in the body (x y z, quaternion w x y z) and ``rgba``."""
    from pydrake.geometry import Box, Convex, Cylinder, Sphere

    inspector = station.diagram.GetSubsystemByName("scene_graph").model_inspector()
    out = []
    for geometry in inspector.GetGeometryIds(GeometrySet(inspector.GetAllFrameIds()), Role.kIllustration):
        body = station.plant.GetBodyFromFrameId(inspector.GetFrameId(geometry))
        shape, X_BG = inspector.GetShape(geometry), inspector.GetPoseInFrame(geometry)
        colour = inspector.GetIllustrationProperties(geometry).GetPropertyOrDefault("phong", "diffuse", None)
        item = {
            "body": body.name(),
            "pose": [*X_BG.translation(), *X_BG.rotation().ToQuaternion().wxyz()],
            "rgba": [0.7, 0.7, 0.7, 1.0] if colour is None else [colour.r(), colour.g(), colour.b(), colour.a()],
        }
        if isinstance(shape, Cylinder):
            item |= {"shape": "cylinder", "size": [2 * shape.radius(), 2 * shape.radius(), shape.length()]}
        elif isinstance(shape, Sphere):
            item |= {"shape": "sphere", "size": [2 * shape.radius()] * 3}
        elif isinstance(shape, Box):
            item |= {"shape": "box", "size": [shape.width(), shape.depth(), shape.height()]}
        elif isinstance(shape, Convex):
            hull = shape.GetConvexHull()
            vertices = []
            for f in range(hull.num_faces()):
                face = hull.element(f)
                corners = [hull.vertex(face.vertex(k)) for k in range(face.num_vertices())]
                for k in range(1, len(corners) - 1):  # a fan of triangles over the convex polygon
                    vertices += [corners[0].tolist(), corners[k].tolist(), corners[k + 1].tolist()]
            item |= {"shape": "triangles", "vertices": vertices}
        else:
            raise ValueError(f"scene_geometry: no drawing for a {type(shape).__name__} ({inspector.GetName(geometry)})")
        out.append(item)
    return out


def safety_limits(scenario: Scenario) -> tuple[np.ndarray, float]:
    """The protective stop's joint-torque limits (N·m) and net contact-force limit (N); inf where off."""
    safety = scenario.safety
    if not safety.enabled:
        return np.full(7, np.inf), np.inf
    return np.asarray(safety.external_torque_limits, dtype=float), safety.max_contact_force or np.inf


def add_task_reward(builder: DiagramBuilder, world: World, scenario: Scenario) -> TaskReward:
    """``TaskReward`` (``task_reward``: the staged reward and the outcome stage, the plant's truth), wired to the
    plant; its ``step_contact_force`` input is the caller's (``EpisodeStatistics``')."""
    plant, arm, box = world.plant, world.arm, world.box
    reward = builder.AddNamedSystem(
        "task_reward",
        TaskReward(
            plant,
            arm.frame_E,
            box.frame_H,
            plant.GetCollisionGeometriesForBody(arm.peg_body),
            box.geometries,
            scenario.box.hole_depth,
            scenario.reward,
            scenario.control.control_period,
            R_HE_INSERTED,
            scenario.peg.clearance / 2,
        ),
    )
    builder.Connect(plant.get_body_poses_output_port(), reward.GetInputPort("body_poses"))
    builder.Connect(plant.get_contact_results_output_port(), reward.GetInputPort("contact_results"))
    builder.Connect(plant.get_body_spatial_velocities_output_port(), reward.GetInputPort("body_spatial_velocities"))
    builder.Connect(
        plant.get_generalized_contact_forces_output_port(arm.instance), reward.GetInputPort("contact_torque")
    )
    return reward


def add_plant_monitor(
    builder: DiagramBuilder, world: World, scenario: Scenario, saturation, external_torque=None
) -> PlantMonitor:
    """``PlantMonitor`` (``plant_monitor``: the wrist F/T sensor on the weld between sensor and peg, the peak
    forces and the protective stop, every plant step), wired to the plant and to ``saturation`` (an output
    port: the OSC's); the stop reads ``external_torque`` (an output port; default: the plant's generalized
    contact forces on the arm)."""
    plant, arm, control = world.plant, world.arm, scenario.control
    monitor = builder.AddNamedSystem(
        "plant_monitor",
        PlantMonitor(
            plant,
            arm.weld,
            scenario.ft.period,
            scenario.ft.window,
            plant.GetCollisionGeometriesForBody(arm.peg_body),
            scenario.plant_config.time_step,
            control.control_period,
            control.policy_period,
            *safety_limits(scenario),
        ),
    )
    builder.Connect(plant.get_reaction_forces_output_port(), monitor.GetInputPort("reaction_forces"))
    builder.Connect(plant.get_body_poses_output_port(), monitor.GetInputPort("body_poses"))
    builder.Connect(plant.get_contact_results_output_port(), monitor.GetInputPort("contact_results"))
    contact_torque = plant.get_generalized_contact_forces_output_port(arm.instance)
    builder.Connect(contact_torque, monitor.GetInputPort("contact_torque"))
    builder.Connect(external_torque or contact_torque, monitor.GetInputPort("external_torque"))
    builder.Connect(saturation, monitor.GetInputPort("saturation"))
    return monitor


def controller_model(scenario: Scenario, geometry: PegHoleGeometry) -> tuple[MultibodyPlant, Arm]:
    """The controllers' own model of the arm (arm, F/T sensor and peg welded; no environment), finalised."""
    plant = MultibodyPlant(0.0)
    arm = add_arm(plant, scenario, geometry)
    plant.Finalize()
    return plant, arm


def add_controllers(
    builder: DiagramBuilder, scenario: Scenario, controller_plant, controller_arm, proprio, joint_state
):
    """The trajectory interpolator, the Cartesian impedance and the OSC, wired to ``proprio`` (a system with
    ``ee_pose`` and ``ee_velocity`` outputs) and the ``joint_state`` output port; returns the three. The
    interpolator's ``action`` input and the OSC's ``torque`` output are left to the caller (the station's plant,
    or the hardware station's command)."""
    control = scenario.control
    add = builder.AddNamedSystem
    interpolator = add(
        "trajectory_interpolator",
        TrajectoryInterpolator(
            control.policy_period,
            control.max_action,
            control.smoothing_steps,
            control.max_lead,
            (control.workspace_min, control.workspace_max),
            action_port_name="policy.action",
        ),
    )
    impedance = add(
        "cartesian_impedance",
        CartesianImpedance(
            control.kp,
            control.kv,
            control.kp_rotation,
            control.kv_rotation,
            R_WE_desired(scenario),
            control.max_position_error,
        ),
    )
    osc = add(
        "operational_space_controller",
        OperationalSpaceController(
            controller_plant,
            controller_arm.frame_E,
            control.control_period,
            scenario.robot.q_nominal,
            control.kp_nullspace,
            control.kv_nullspace,
            control.decoupled_feedback,
        ),
    )
    builder.Connect(proprio.GetOutputPort("ee_pose"), interpolator.GetInputPort("ee_pose"))
    builder.Connect(interpolator.GetOutputPort("desired_state"), impedance.GetInputPort("desired_state"))
    builder.Connect(proprio.GetOutputPort("ee_pose"), impedance.GetInputPort("ee_pose"))
    builder.Connect(proprio.GetOutputPort("ee_velocity"), impedance.GetInputPort("ee_velocity"))
    builder.Connect(impedance.GetOutputPort("acceleration"), osc.GetInputPort("acceleration"))
    builder.Connect(impedance.GetOutputPort("blocked"), osc.GetInputPort("blocked"))
    builder.Connect(joint_state, osc.GetInputPort("joint_state"))
    return interpolator, impedance, osc


def build_station(scenario: Scenario, meshcat=None):
    """Builds the station Diagram for ``scenario`` (see the module docstring).

    With a ``Meshcat``, the scene is also drawn there (illustration geometry).
    """
    builder = DiagramBuilder()
    world = add_world(builder, scenario)
    plant, scene_graph, arm, box, geometry = world.plant, world.scene_graph, world.arm, world.box, world.geometry

    controller_plant, controller_arm = controller_model(scenario, geometry)
    proprio = builder.AddNamedSystem("proprioception", Proprioception(plant, arm.frame_E, R_WE_desired(scenario)))
    builder.Connect(plant.get_body_poses_output_port(), proprio.GetInputPort("body_poses"))
    builder.Connect(plant.get_body_spatial_velocities_output_port(), proprio.GetInputPort("body_spatial_velocities"))
    interpolator, impedance, osc = add_controllers(
        builder, scenario, controller_plant, controller_arm, proprio, plant.get_state_output_port(arm.instance)
    )
    builder.Connect(osc.GetOutputPort("torque"), plant.get_actuation_input_port(arm.instance))

    monitor = add_plant_monitor(builder, world, scenario, osc.GetOutputPort("saturation"))
    sensed = add_sensor_noise(builder, scenario, monitor, proprio)

    reward = add_task_reward(builder, world, scenario)
    builder.Connect(monitor.GetOutputPort("step_peak_contact_force"), reward.GetInputPort("step_contact_force"))

    camera, rgb = add_camera(builder, world, scenario.camera)
    rgb_port, occluded, push_force = add_perturbations(builder, plant, rgb.get_output_port(), scenario)

    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)

    builder.ExportInput(interpolator.GetInputPort("action"), "policy.action")
    exports = {
        "camera.rgb": rgb_port,
        "camera.depth": camera.depth_image_32F_output_port(),
        "camera.label": camera.label_image_output_port(),
        "ft.wrench": sensed["ft.wrench"],
        "ft.window": sensed["ft.window"],
        "robot.ee_pose": sensed["robot.ee_pose"],
        "robot.ee_velocity": sensed["robot.ee_velocity"],
        "robot.joint_state": plant.get_state_output_port(arm.instance),
        "task.reward": reward.GetOutputPort("reward"),
        "task.stage": reward.GetOutputPort("stage"),
        "task.peg_in_hole": reward.GetOutputPort("peg_in_hole"),
        "task.contact": reward.GetOutputPort("contact"),
        "task.peak_contact_force": monitor.GetOutputPort("peak_contact_force"),
        "task.peak_external_torque": monitor.GetOutputPort("peak_external_torque"),
        "task.step_peak_contact_force": monitor.GetOutputPort("step_peak_contact_force"),
        "task.protective_stop": monitor.GetOutputPort("protective_stop"),
        "control.desired_state": interpolator.GetOutputPort("desired_state"),
        "control.target": interpolator.GetOutputPort("target"),
        "control.acceleration": impedance.GetOutputPort("acceleration"),
        "control.torque": osc.GetOutputPort("torque"),
        "control.saturated": osc.GetOutputPort("saturation"),
        "control.saturation_share": monitor.GetOutputPort("saturation_share"),
        "plant.body_poses": plant.get_body_poses_output_port(),
        "plant.contact_results": plant.get_contact_results_output_port(),
        "perturbation.occluded": occluded,
        "perturbation.push_force": push_force,
    }
    assert list(exports) == STATION_PORTS["outputs"]
    for name, port in exports.items():
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name("station")
    return Station(diagram, scenario, plant, controller_plant, arm, controller_arm, box, geometry)
