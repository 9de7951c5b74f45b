"""Export to the authors' HDF5 layout and timing, for code written for their dataset.

Their loader (stanford-iprl-lab/multimodal_representation,
``dataloaders/MultimodalManipulationDataset.py``) defines what a file must hold:

- File names ``{prefix}{k}_1000.h5``, k = 0, 1, … unpadded: it strips ``_1000.h5``,
  parses k, and draws its "unpaired" (alignment-negative) F/T and proprio from another
  chunk k' of the same prefix (the highest k' ≤ 19 for k < 10, else the lowest), i.e.
  from the same episode at another time. Our prefix is ``{episode file stem}_``.
- Exactly 50 rows a file: it counts 49 samples per file and reads rows t and t+1 for
  t ≤ 48. An episode is cut into consecutive 50-row files; its tail (fewer than 50
  rows) goes into one more file made of its last 50 rows (so that file overlaps the one
  before it), and an episode of fewer than 50 labelled steps is not exported.
- Row t pairs ``image[t]`` and ``optical_flow[t]`` (the motion from t to t+1) with
  ``action[t + 1]`` and ``contact[t + 1]``, and takes the newest samples of
  ``ee_forces_continuous[t]`` as the F/T history seen with image t. So here:
    ee_forces_continuous[t] = the 50 F/T samples before t, [t − 50 ms, t) (zeros before
                              the episode starts, as our window reads), in S, N and N·m;
    contact[t]              = |f| > CONTACT_FORCE per sample of that row;
    action[t]               = [Δx (3), 0]: the action decided at t − 1, which moved the
                              scene from t − 1 to t (zeros at t = 0); the 4th column is their
                              yaw change, and our actions hold the yaw;
    proprio[t]              = [p_WE (3), yaw (1), v_WE (3), ω_z (1)]. Their loader reads
                              ``proprio[t + 1][:4]`` as "ee_yaw_next", the end-effector
                              position target of their MultiBench task, and their data has
                              an ``ee_yaw`` key and 4-d actions: position + yaw and their
                              rates is our reading; the authors do not document the columns.
  Other keys as in their data: image (uint8), depth_data (m), optical_flow (px), ee_pos,
  ee_ori (quaternion w x y z), ee_vel, ee_vel_ori, joint_pos, joint_vel (at t).
  Their ``ee_yaw`` and ``ee_yaw_delta`` keys are not written (their loader does not read them).
- With ``contact_horizon`` H, one more key their loader ignores: ``contact_within_{H}[t]`` = our
  predictive label of image t (``labels.contact_within``): 1 if there is contact on any of the H
  policy steps after t, 0 if not, and −1 where the horizon runs past the episode's end (no label).
"""

from pathlib import Path

import h5py
import numpy as np

from vt_drake.dataset.labels import CONTACT_FORCE, contact_within
from vt_drake.dataset.manifest import read_manifest
from vt_drake.dataset.training import labelled_episode

ROWS = 50  # rows per file, as their loader reads them
SUFFIX = "_1000.h5"  # their loader strips and re-appends exactly this


def _yaw(quaternions: np.ndarray) -> np.ndarray:
    """Rotation about W's z of the tip's x axis (rad), from w x y z quaternions."""
    w, x, y, z = quaternions.T
    return np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def _previous(rows: np.ndarray) -> np.ndarray:
    """rows shifted one step later: out[t] = rows[t − 1], zeros at t = 0."""
    return np.concatenate([np.zeros_like(rows[:1]), rows[:-1]])


def authors_arrays(labelled: dict, contact_horizon: int | None = None) -> dict[str, np.ndarray]:
    """An episode's rows in their layout and timing (see the module docstring)."""
    n = len(labelled["step"])
    extra = {}
    if contact_horizon is not None:
        within, defined = contact_within(labelled["contact"], contact_horizon)
        extra[f"contact_within_{contact_horizon}"] = np.where(defined, within, -1).astype(np.float32)
    proprio = labelled["proprio"]
    forces = _previous(labelled["ft_next"])
    position, velocity = proprio[:, :3], proprio[:, 7:10]
    return {
        "image": labelled["image"],
        "depth_data": labelled["depth"][..., None].astype(np.float32),
        "optical_flow": labelled["flow"].astype(np.float32),
        "ee_forces_continuous": forces.astype(np.float32),
        "contact": (np.linalg.norm(forces[..., :3], axis=-1) > CONTACT_FORCE).astype(np.float32),
        "proprio": np.column_stack([position, _yaw(proprio[:, 3:7]), velocity, proprio[:, 12]]).astype(np.float32),
        "action": np.column_stack([_previous(labelled["action"]), np.zeros(n)]).astype(np.float32),
        "ee_pos": position.astype(np.float32),
        "ee_ori": proprio[:, 3:7].astype(np.float32),
        "ee_vel": velocity.astype(np.float32),
        "ee_vel_ori": proprio[:, 10:13].astype(np.float32),
        "joint_pos": labelled["joints"][:, :7].astype(np.float32),
        "joint_vel": labelled["joints"][:, 7:].astype(np.float32),
        **extra,
    }


def file_starts(steps: int) -> list[int]:
    """First row of each 50-row file of an episode of ``steps`` labelled steps (the last may overlap)."""
    if steps < ROWS:
        return []
    starts = list(range(0, steps - ROWS + 1, ROWS))
    return starts if starts[-1] + ROWS == steps else [*starts, steps - ROWS]


def export_hdf5(collection, out_dir, contact_horizon: int | None = None) -> list[Path]:
    """Writes every episode of a collection (vt-collect folder) as 50-row HDF5 files in the authors'
    layout (with ``contact_horizon``, its ``contact_within_{H}`` key too); returns the paths written.
    Point their trainer's dataset folder at ``out_dir``."""
    collection, out_dir = Path(collection), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written, cameras = [], {}
    for row in sorted(read_manifest(collection), key=lambda r: r["episode"]):
        labelled = labelled_episode(collection / row["file"], cameras)
        if labelled is None:
            continue
        arrays = authors_arrays(labelled, contact_horizon)
        for k, start in enumerate(file_starts(len(labelled["step"]))):
            path = out_dir / f"{Path(row['file']).stem}_{k}{SUFFIX}"
            with h5py.File(path, "w") as f:
                for key, value in arrays.items():
                    f.create_dataset(key, data=value[start : start + ROWS])
            written.append(path)
    return written
