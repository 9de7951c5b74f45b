"""CartesianImpedance against its closed form, through its ports."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RotationMatrix

from vt_drake.systems.cartesian_impedance import CartesianImpedance

R_DES = RotationMatrix.MakeYRotation(np.pi)


def evaluate(system, desired, pose, velocity):
    context = system.CreateDefaultContext()
    system.GetInputPort("desired_state").FixValue(context, desired)
    system.GetInputPort("ee_pose").FixValue(context, pose)
    system.GetInputPort("ee_velocity").FixValue(context, velocity)
    return system.GetOutputPort("acceleration").Eval(context)


def test_translation_is_the_pd_law():
    system = CartesianImpedance(400.0, 40.0, 100.0, 20.0, R_DES)
    x, v = np.array([0.6, 0.1, 0.2]), np.array([0.05, -0.02, 0.01])
    x_des, v_des, a_des = np.array([0.61, 0.09, 0.18]), np.array([0.0, 0.01, -0.03]), np.array([0.2, 0.0, -0.1])
    pose = np.concatenate([x, R_DES.ToQuaternion().wxyz()])
    out = evaluate(system, np.concatenate([x_des, v_des, a_des]), pose, np.concatenate([v, np.zeros(3)]))
    np.testing.assert_allclose(out[3:], a_des - 400.0 * (x - x_des) - 40.0 * (v - v_des), atol=1e-12)
    np.testing.assert_allclose(out[:3], 0.0, atol=1e-9)  # at the desired orientation, at rest


def test_orientation_pd_turns_back_to_the_desired_orientation():
    system = CartesianImpedance(400.0, 40.0, 100.0, 20.0, R_DES)
    axis = np.array([1.0, 2.0, -0.5]) / np.linalg.norm([1.0, 2.0, -0.5])
    theta, omega = 0.1, np.array([0.3, -0.1, 0.2])
    R_WE = RotationMatrix(AngleAxis(theta, axis)) @ R_DES  # rotated by theta about the world axis
    pose = np.concatenate([[0.6, 0.0, 0.2], R_WE.ToQuaternion().wxyz()])
    desired = np.concatenate([[0.6, 0.0, 0.2], np.zeros(6)])
    out = evaluate(system, desired, pose, np.concatenate([np.zeros(3), omega]))
    np.testing.assert_allclose(out[:3], -100.0 * theta * axis - 20.0 * omega, atol=1e-9)
    np.testing.assert_allclose(out[3:], 0.0, atol=1e-12)


def test_orientation_error_is_the_rotation_vector_for_either_quaternion_sign_and_large_angles():
    system = CartesianImpedance(400.0, 40.0, 1.0, 0.0, R_DES)
    desired = np.concatenate([[0.6, 0.0, 0.2], np.zeros(6)])
    axis = np.array([0.3, -1.0, 0.4]) / np.linalg.norm([0.3, -1.0, 0.4])
    for theta in (1e-9, 0.5, 2.0, 3.1):
        R_WE = RotationMatrix(AngleAxis(theta, axis)).inverse() @ R_DES  # R_DES · R_WEᵀ turns by +theta
        for sign in (1.0, -1.0):
            pose = np.concatenate([[0.6, 0.0, 0.2], sign * R_WE.ToQuaternion().wxyz()])
            out = evaluate(system, desired, pose, np.zeros(6))
            np.testing.assert_allclose(out[:3], theta * axis, atol=1e-9)


def test_an_axis_beyond_the_error_bound_is_a_saturated_spring_with_plain_damping():
    """z 5 mm behind its reference (contact holds it), x and y within 2 mm: z saturates, drops the
    reference's velocity and acceleration, and is reported as blocked; x and y keep the PD law."""
    system = CartesianImpedance(400.0, 40.0, 100.0, 20.0, R_DES, max_position_error=0.002)
    x, v = np.array([0.6, 0.1, 0.2]), np.array([0.01, -0.02, 0.003])
    x_des, v_des, a_des = np.array([0.601, 0.099, 0.195]), np.array([0.0, 0.01, -0.03]), np.array([0.2, 0.0, -0.1])
    pose = np.concatenate([x, R_DES.ToQuaternion().wxyz()])
    desired = np.concatenate([x_des, v_des, a_des])
    out = evaluate(system, desired, pose, np.concatenate([v, np.zeros(3)]))
    pd = a_des - 400.0 * (x - x_des) - 40.0 * (v - v_des)
    np.testing.assert_allclose(out[3:5], pd[:2], atol=1e-12)
    assert out[5] == pytest.approx(-400.0 * 0.002 - 40.0 * v[2])
    context = system.CreateDefaultContext()
    system.GetInputPort("desired_state").FixValue(context, desired)
    system.GetInputPort("ee_pose").FixValue(context, pose)
    system.GetInputPort("ee_velocity").FixValue(context, np.concatenate([v, np.zeros(3)]))
    np.testing.assert_allclose(system.GetOutputPort("blocked").Eval(context), [0, 0, 0, 0, 0, out[5]], atol=1e-12)
