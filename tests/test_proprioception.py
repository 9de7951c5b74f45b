"""Proprioception against the closed form on fixed body poses and velocities."""

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.math import SpatialVelocity

from vt_drake.station import R_WE_desired
from vt_drake.systems.proprioception import Proprioception


def evaluate(station, X_WP, V_WP):
    plant, frame_E = station.plant, station.arm.frame_E
    system = Proprioception(plant, frame_E, R_WE_desired(station.scenario))
    context = system.CreateDefaultContext()
    body = int(frame_E.body().index())
    poses = [RigidTransform() for _ in range(plant.num_bodies())]
    velocities = [SpatialVelocity(np.zeros(3), np.zeros(3)) for _ in range(plant.num_bodies())]
    poses[body], velocities[body] = X_WP, V_WP
    system.GetInputPort("body_poses").FixValue(context, poses)
    system.GetInputPort("body_spatial_velocities").FixValue(context, velocities)
    return (
        system.GetOutputPort("ee_pose").Eval(context),
        system.GetOutputPort("ee_velocity").Eval(context),
        frame_E.GetFixedPoseInBodyFrame(),
    )


def test_pose_and_velocity_of_the_tip(station):
    X_WP = RigidTransform(RollPitchYaw(0.1, -0.2, 0.3), [0.5, -0.1, 0.2])
    w, v = np.array([0.3, -0.2, 0.5]), np.array([0.01, 0.02, -0.03])
    pose, velocity, X_PE = evaluate(station, X_WP, SpatialVelocity(w, v))
    X_WE = X_WP @ X_PE
    np.testing.assert_allclose(pose[:3], X_WE.translation(), atol=1e-12)
    R_WE = RotationMatrix(Quaternion(pose[3:]))
    np.testing.assert_allclose(R_WE.matrix(), X_WE.rotation().matrix(), atol=1e-12)
    p_PE_W = X_WP.rotation() @ X_PE.translation()
    np.testing.assert_allclose(velocity, np.concatenate([v + np.cross(w, p_PE_W), w]), atol=1e-12)


def test_quaternion_sign_is_continuous_through_the_held_orientation(station):
    """Tilting either way about the held, pointing-down orientation keeps q near +q_ref (no ± flip)."""
    R_WE_ref = R_WE_desired(station.scenario)
    q_ref = R_WE_ref.ToQuaternion().wxyz()
    _, _, X_PE = evaluate(station, RigidTransform(), SpatialVelocity(np.zeros(3), np.zeros(3)))
    for angle in (-0.05, -1e-6, 0.0, 1e-6, 0.05):
        for axis in (RotationMatrix.MakeXRotation, RotationMatrix.MakeYRotation, RotationMatrix.MakeZRotation):
            R_WE = axis(angle) @ R_WE_ref
            X_WP = RigidTransform(R_WE, [0.6, 0.0, 0.1]) @ X_PE.inverse()
            q = evaluate(station, X_WP, SpatialVelocity(np.zeros(3), np.zeros(3)))[0][3:]
            assert q @ q_ref > 0.99, (angle, q)
