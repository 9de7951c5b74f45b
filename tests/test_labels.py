"""Labels on synthetic cases with known answers, and on a recorded log."""

import numpy as np
import pytest
from pydrake.math import RigidTransform

from vt_drake.dataset.labels import (
    CONTACT_FORCE,
    CameraModel,
    contact_accuracy,
    contact_label,
    contact_within,
    optical_flow,
    warp_back,
)
from vt_drake.dataset.training import camera_images, labelled_episode
from vt_drake.recording.reader import open_log

F = 150.0
CAMERA = CameraModel(F, F, 63.5, 63.5, np.eye(4))  # C = W: looking along +z of W
IDENTITY = [0, 0, 0, 1, 0, 0, 0]


def plane(depth=1.0, body=5):
    return np.full((128, 128), depth, dtype=np.float32), np.full((128, 128), body, dtype=np.int16)


def test_translation_parallel_to_the_image_plane():
    depth, label = plane(2.0)
    flow, mask = optical_flow(depth, label, [IDENTITY], [[0.01, -0.02, 0, 1, 0, 0, 0]], [5], CAMERA)
    assert mask.all()
    np.testing.assert_allclose(flow[..., 0], F * 0.01 / 2.0, rtol=1e-6)  # f ΔX / Z
    np.testing.assert_allclose(flow[..., 1], F * -0.02 / 2.0, rtol=1e-6)


def test_translation_along_the_optical_axis():
    depth, label = plane(1.0)
    flow, _ = optical_flow(depth, label, [IDENTITY], [[0, 0, 0.5, 1, 0, 0, 0]], [5], CAMERA)
    columns = np.arange(128) - 63.5
    np.testing.assert_allclose(flow[0, :, 0], columns / 1.5 - columns, atol=1e-4)  # towards the centre


def test_rotation_about_the_optical_axis():
    depth, label = plane(1.0)
    angle = 0.05
    q = [np.cos(angle / 2), 0, 0, np.sin(angle / 2)]
    flow, _ = optical_flow(depth, label, [IDENTITY], [[0, 0, 0, *q]], [5], CAMERA)
    y, x = np.mgrid[0:128, 0:128] - 63.5
    np.testing.assert_allclose(flow[..., 0], np.cos(angle) * x - np.sin(angle) * y - x, atol=1e-4)
    np.testing.assert_allclose(flow[..., 1], np.sin(angle) * x + np.cos(angle) * y - y, atol=1e-4)


def test_static_bodies_background_and_invalid_depth_are_zero():
    depth, label = plane(1.0, body=3)
    label[:64] = 7
    depth[:, :10] = np.inf
    moved = [0.05, 0, 0, 1, 0, 0, 0]
    flow, mask = optical_flow(depth, label, [IDENTITY, IDENTITY], [IDENTITY, moved], [3, 7], CAMERA)
    assert not mask[64:].any() and np.all(flow[64:] == 0)  # body 3 did not move
    assert mask[:64, 10:].all() and not mask[:, :10].any()  # body 7 moved; no depth, no flow
    assert np.all(flow[:, :10] == 0)


def test_contact_heuristic_and_its_accuracy():
    ft = np.zeros((4, 50, 6))
    ft[1, 20, 2] = -(CONTACT_FORCE + 0.5)  # one sample above the threshold
    ft[2, :, 0] = CONTACT_FORCE - 0.5  # below, on every sample
    ft[3, :, 3] = 5.0  # torque alone does not count
    predicted = contact_label(ft)
    np.testing.assert_array_equal(predicted, [False, True, False, False])
    stats = contact_accuracy(predicted, [False, True, True, False])
    assert stats["accuracy"] == 0.75 and stats["precision"] == 1.0 and stats["recall"] == 0.5


@pytest.fixture(scope="module")
def episode(recorded):
    log = open_log(recorded[0])
    return log.load_episode(0), CameraModel.from_config(log.scenario.camera)


def test_contact_within_a_horizon_closed_form():
    contact = np.array([0, 0, 1, 0, 0, 0, 1], bool)
    within, defined = contact_within(contact, 3)
    np.testing.assert_array_equal(within, [1, 1, 1, 0, 1, 1, 1])
    np.testing.assert_array_equal(defined, [1, 1, 1, 1, 1, 0, 0])
    within, defined = contact_within(contact, 1)  # the paper's next-step label
    np.testing.assert_array_equal(within, contact)
    assert defined.all()
    with pytest.raises(ValueError, match="contact horizon 0"):
        contact_within(contact, 0)


def test_camera_model_matches_drake(episode, scenario):
    _, camera = episode
    _, depth_camera = scenario.camera.MakeCameras()
    X_WC = RigidTransform(camera.X_WC)
    p_W = np.array([0.6, 0.0, 0.05])
    p_C = X_WC.inverse() @ p_W
    intrinsics = depth_camera.core().intrinsics()
    expected = intrinsics.intrinsic_matrix() @ p_C
    np.testing.assert_allclose(camera.project(p_C), expected[:2] / expected[2])


def test_warping_back_reproduces_the_image_on_moving_pixels(recorded, episode):
    data, _ = episode
    labelled = labelled_episode(recorded[0])  # the flow labels as the dataset computes them
    errors = []
    for k, (flow, mask) in enumerate(zip(labelled["flow"], labelled["flow_mask"], strict=True)):
        visible = mask & (warp_back(data["label"][k + 1].astype(np.float32), flow) == data["label"][k])
        image_t, image_t1 = data["image"][k].astype(float), data["image"][k + 1].astype(float)
        warped = np.abs(warp_back(data["image"][k + 1], flow) - image_t)[visible].mean()
        errors.append((np.abs(image_t1 - image_t)[visible].mean(), warped, mask.sum()))
    moving = sorted(errors, reverse=True)[:5]  # the steps where the image changes most
    for zero_flow_error, warped_error, moving_pixels in moving:
        assert moving_pixels > 500 and zero_flow_error > 3.0
        assert warped_error < 0.3 * zero_flow_error


def test_pure_translation_of_the_peg_gives_the_expected_shift(episode):
    data, camera = episode
    k = 5
    names = list(data["body_names"])
    peg = names.index("peg")
    pixels = np.argwhere(data["label"][k] == data["body_ids"][peg])
    row, column = pixels[len(pixels) // 2]
    z = float(data["depth"][k][row, column])
    delta = np.array([0.004, -0.003, 0.002])
    poses_t1 = data["body_poses"][k].copy()
    poses_t1[peg, :3] += delta
    flow, _ = optical_flow(
        data["depth"][k], data["label"][k], data["body_poses"][k], poses_t1, data["body_ids"], camera
    )
    # Independently: the point's world position, moved by delta, through Drake's transform and K.
    X_WC = RigidTransform(camera.X_WC)
    p_C = np.array([(column - camera.cx) * z / camera.fx, (row - camera.cy) * z / camera.fy, z])
    q_C = X_WC.inverse() @ (X_WC @ p_C + delta)
    expected = [camera.fx * q_C[0] / q_C[2] + camera.cx - column, camera.fy * q_C[1] / q_C[2] + camera.cy - row]
    np.testing.assert_allclose(flow[row, column], expected, atol=1e-4)
    assert np.linalg.norm(expected) > 0.5  # a visible shift, in pixels


def test_offline_depth_and_labels_equal_the_live_renders(recorded, recorded_default):
    """A log of what a robot senses (no depth, no labels: the default) gives the dataset the same depth,
    labels and flow as one that recorded the renders live: rendered offline at the logged /tf poses."""
    log = open_log(recorded[0])
    data = log.load_episode(0)
    live_depth, live_label = data.pop("depth"), data.pop("label")
    depth, label = camera_images(log, data)
    np.testing.assert_array_equal(depth, live_depth)  # bit for bit (inf where nothing is hit)
    np.testing.assert_array_equal(label, live_label)
    assert "/camera/depth" not in open_log(recorded_default[0]).topics()
    live, offline = labelled_episode(recorded[0]), labelled_episode(recorded_default[0])
    assert live.keys() == offline.keys()
    for name in live:
        np.testing.assert_array_equal(offline[name], live[name], err_msg=name)
    assert offline["flow_mask"].any(axis=(1, 2)).sum() > 10  # the flow moves on most steps


def test_kinematic_completion_is_the_first_sample_within_eps_bottom_of_the_bottom():
    from vt_drake.dataset.labels import BELOW_BOTTOM, kinematic_completion

    top, depth, eps = 0.04, 0.03, 0.003  # the bottom at 0.01 m, completed at or below 0.013 m
    times = np.arange(6) * 0.005
    assert kinematic_completion(times, [0.05, 0.04, 0.02, 0.0131, 0.013, 0.0105], top, depth, eps) == 0.02
    assert kinematic_completion(times, [0.05, 0.04, 0.03, 0.02, 0.015, 0.0131], top, depth, eps) is None  # not deep
    # Beside the box the tip reaches the table, lower than the hole's bottom: not a completion.
    beside = [0.05, 0.02, 0.012, 0.01 - BELOW_BOTTOM - 1e-4, 0.0, 0.0]
    assert kinematic_completion(times, beside, top, depth, eps) is None
    assert kinematic_completion(times, [0.05, 0.02, 0.012, 0.01 - BELOW_BOTTOM + 1e-4], top, depth, eps) == 0.01
    assert kinematic_completion([], [], top, depth, eps) is None
