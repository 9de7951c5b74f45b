"""ArmKinematics: every body's pose and spatial velocity from a measured joint state (hardware)."""

from pydrake.systems.framework import LeafSystem

from vt_drake.systems.plant_cache import declare_plant_context


class ArmKinematics(LeafSystem):
    """Forward kinematics of the controller's arm model (arm, F/T sensor and peg welded): what the simulated
    plant's body-pose and body-velocity ports give ``Proprioception``, from the joint encoders instead.

    | port                    | dir | size | units                 | frame  |
    |-------------------------|-----|------|-----------------------|--------|
    | joint_state             | in  | 14   | rad, rad/s (q, v)     | joints |
    | body_poses              | out | abstract (per-body RigidTransform, indexed by BodyIndex) | m | W |
    | body_spatial_velocities | out | abstract (per-body SpatialVelocity) | m/s, rad/s | W |
    """

    def __init__(self, plant):
        super().__init__()
        self._plant = plant
        self._state = self.DeclareVectorInputPort("joint_state", plant.num_multibody_states())
        self._plant_context = declare_plant_context(self, plant, self._state, "arm plant context")
        poses = plant.get_body_poses_output_port().Allocate()
        velocities = plant.get_body_spatial_velocities_output_port().Allocate()
        self.DeclareAbstractOutputPort("body_poses", lambda: poses.Clone(), self._calc_poses, {self._state.ticket()})
        self.DeclareAbstractOutputPort(
            "body_spatial_velocities", lambda: velocities.Clone(), self._calc_velocities, {self._state.ticket()}
        )

    def _calc_poses(self, context, output):
        output.set_value(self._plant.get_body_poses_output_port().Eval(self._plant_context.Eval(context)))

    def _calc_velocities(self, context, output):
        output.set_value(self._plant.get_body_spatial_velocities_output_port().Eval(self._plant_context.Eval(context)))
