"""Self-supervised labels, derived deterministically from the logs (spec.md section 4).

Optical flow (action-conditional): for every pixel of image t that shows a
moving body (per-pixel body id from the label image), back-project it with
the depth and the camera intrinsics, move the point rigidly with its body's
pose change from t to t+1, and project it again; flow = new pixel − old
pixel, in pixels, (x = column, y = row). Pixels of static bodies or of no
body are 0 and left out of the mask.

Contact at the next control cycle: the heuristic the paper uses, a
threshold on the F/T force magnitude over the samples of the next policy
step (``CONTACT_FORCE``); ``contact_accuracy`` measures it against the
plant's ground truth recorded in ``/task/contact``.

Contact within the next H policy steps (``contact_within``, a predictive
contact objective, a departure from the paper): contact on any of the steps t .. t+H-1, under
the H actions to be taken; H = 1 is the paper's next-step label. Steps whose
horizon runs past the episode's end have no label (``defined`` False).
"""

import dataclasses

import numpy as np

# N: |f| above this on any F/T sample of the step counts as contact. Above the peg's own inertia (the
# sensor removes the peg's weight, not m·a): with the smoothed reference (after 168e432) a free-space
# step of the random policy peaks at 0.14-0.22 N (median) and 0.25-0.30 N (90th percentile). Against the
# plant's contact (benchmarks/contact_threshold.py, results/contact_threshold/): on 9473 steps of a
# square collection, precision / recall 0.998 / 0.997 at 0.5 N, 0.999 / 0.995 at 1.5 N, 0.999 / 0.992
# at 3 N; on 9580 steps of all five shapes 1.000 / 0.999 from 0.5 to 2 N. 1.5 N is five times the
# free-space reading and keeps the light touches. (Under the old stop-and-go reference free space read
# 1.5-2.1 N, and 3 N had precision 0.860.)
CONTACT_FORCE = 1.5
STATIC_TOLERANCE = 1e-9  # m (and rad): a body whose pose changes less is static


@dataclasses.dataclass(frozen=True)
class CameraModel:
    """Pinhole model of the depth camera D: pixel (x, y) = (f_x X/Z + c_x, f_y Y/Z + c_y)."""

    fx: float
    fy: float
    cx: float
    cy: float
    X_WC: np.ndarray  # 4×4 pose of the camera frame (z forward, x right, y down) in W

    @staticmethod
    def from_config(config) -> "CameraModel":
        """From a scenario's ``CameraConfig`` (the depth camera; the colour one shares it)."""
        _, depth = config.MakeCameras()
        intrinsics = depth.core().intrinsics()
        X_WC = config.X_PB.GetDeterministicValue() @ depth.core().sensor_pose_in_camera_body()
        return CameraModel(
            intrinsics.focal_x(),
            intrinsics.focal_y(),
            intrinsics.center_x(),
            intrinsics.center_y(),
            X_WC.GetAsMatrix4(),
        )

    def project(self, p_C: np.ndarray) -> np.ndarray:
        """(…, 3) points in C -> (…, 2) pixels."""
        return np.stack(
            [self.fx * p_C[..., 0] / p_C[..., 2] + self.cx, self.fy * p_C[..., 1] / p_C[..., 2] + self.cy], axis=-1
        )

    def back_project(self, pixels: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """(…, 2) pixels with their depths (m along z) -> (…, 3) points in C."""
        x = (pixels[..., 0] - self.cx) * depth / self.fx
        y = (pixels[..., 1] - self.cy) * depth / self.fy
        return np.stack([x, y, depth], axis=-1)


def pose_matrix(pose7) -> np.ndarray:
    """[x y z qw qx qy qz] -> 4×4 homogeneous transform."""
    x, y, z, w, qx, qy, qz = pose7
    n = np.sqrt(w * w + qx * qx + qy * qy + qz * qz)
    w, qx, qy, qz = w / n, qx / n, qy / n, qz / n
    R = np.array(
        [
            [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - w * qz), 2 * (qx * qz + w * qy)],
            [2 * (qx * qy + w * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - w * qx)],
            [2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)],
        ]
    )
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, [x, y, z]
    return T


def optical_flow(depth, label, poses_t, poses_t1, body_ids, camera: CameraModel):
    """Flow (H, W, 2) float32 in pixels and the mask (H, W) of moving-body pixels.

    ``poses_t``/``poses_t1``: (B, 7) body poses in W at t and t+1; ``body_ids``: (B,)
    their label ids.
    """
    height, width = depth.shape
    flow = np.zeros((height, width, 2), dtype=np.float32)
    mask = np.zeros((height, width), dtype=bool)
    valid = np.isfinite(depth) & (depth > 0)
    X_WC = camera.X_WC
    X_CW = np.linalg.inv(X_WC)
    rows, columns = np.mgrid[0:height, 0:width]
    for body_id, pose_t, pose_t1 in zip(body_ids, poses_t, poses_t1, strict=True):
        motion_W = pose_matrix(pose_t1) @ np.linalg.inv(pose_matrix(pose_t))  # X_W(t+1) X_W(t)^-1
        if np.abs(motion_W - np.eye(4)).max() < STATIC_TOLERANCE:
            continue
        pixels = valid & (label == body_id)
        if not pixels.any():
            continue
        uv = np.stack([columns[pixels], rows[pixels]], axis=-1).astype(float)
        p_C = camera.back_project(uv, depth[pixels].astype(float))
        transform = X_CW @ motion_W @ X_WC  # C at t -> C at t+1, for points fixed on the body
        p_C1 = p_C @ transform[:3, :3].T + transform[:3, 3]
        flow[pixels] = camera.project(p_C1) - uv
        mask[pixels] = True
    return flow, mask


def contact_label(ft_next: np.ndarray, threshold: float = CONTACT_FORCE) -> np.ndarray:
    """(N, S, 6) F/T samples of each next step -> (N,) bool: |f| > threshold on any sample."""
    return np.linalg.norm(ft_next[..., :3], axis=-1).max(axis=-1) > threshold


def contact_within(contact: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """(N,) next-step contact labels of one episode's steps -> (within, defined), both (N,) bool:
    within[t] = contact on any step t .. t+horizon-1; defined[t] = t + horizon <= N (the whole horizon
    lies inside the episode; ``within`` is computed over what is left where it does not)."""
    if horizon < 1:
        raise ValueError(f"contact horizon {horizon}: expected at least 1 policy step")
    contact = np.asarray(contact, bool)
    counts = np.concatenate([[0], np.cumsum(contact)])
    t = np.arange(len(contact))
    within = counts[np.minimum(t + horizon, len(contact))] > counts[t]
    return within, t + horizon <= len(contact)


def contact_accuracy(predicted: np.ndarray, truth: np.ndarray) -> dict:
    """Accuracy, precision, recall of the heuristic against the ground truth."""
    predicted, truth = np.asarray(predicted, bool), np.asarray(truth, bool)
    tp, fp = np.sum(predicted & truth), np.sum(predicted & ~truth)
    fn = np.sum(~predicted & truth)
    return {
        "accuracy": float(np.mean(predicted == truth)),
        "precision": float(tp / (tp + fp)) if tp + fp else float("nan"),
        "recall": float(tp / (tp + fn)) if tp + fn else float("nan"),
        "positives": int(truth.sum()),
        "samples": int(truth.size),
    }


def warp_back(image_t1: np.ndarray, flow: np.ndarray) -> np.ndarray:
    """Image t+1 sampled at p + flow(p): reproduces image t where the flow is right."""
    import cv2

    height, width = flow.shape[:2]
    rows, columns = np.mgrid[0:height, 0:width].astype(np.float32)
    return cv2.remap(image_t1, columns + flow[..., 0], rows + flow[..., 1], cv2.INTER_LINEAR)


# m: how far below the hole's bottom the tip may read and still be in the hole (the peg's and the box's
# compliance are hundredths of a millimetre); lower, the tip is beside the box, on the table.
BELOW_BOTTOM = 0.002


def kinematic_completion(times, tip_heights, box_top: float, hole_depth: float, eps_bottom: float):
    """When the robot's own kinematics say an insertion completed: the first sample (``times`` s,
    ``tip_heights`` m: p_WE's z from the joint encoders through the arm's model) with the tip within
    ``eps_bottom`` of the hole's bottom, ``hole_depth`` below the rim at ``box_top`` (a calibrated height),
    as the plant's completed stage asks of the tip's depth. Nowhere over the box but in the hole is the
    tip that low; an episode whose tip goes lower than ``BELOW_BOTTOM`` under the bottom went beside the
    box (the table is the box's bottom thickness lower) and did not complete. None: not completed."""
    heights = np.asarray(tip_heights, float)
    bottom = box_top - hole_depth
    if not len(heights) or heights.min() < bottom - BELOW_BOTTOM:
        return None
    reached = np.flatnonzero(heights <= bottom + eps_bottom)
    return float(np.asarray(times, float)[reached[0]]) if len(reached) else None
