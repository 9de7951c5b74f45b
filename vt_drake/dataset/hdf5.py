"""Export to the authors' HDF5 layout (50 steps a file), for code written for their dataset.

Per file (N = 50, fewer in an episode's last file), the keys and shapes of
their robot dataset:
  image (N,128,128,3) uint8 · depth_data (N,128,128,1) float32 m · optical_flow (N,128,128,2) float32 px
  ee_forces_continuous (N,50,6) the F/T samples of the step · contact (N,50) |f| > CONTACT_FORCE per sample
  proprio (N,8) [p_WE (3), v_WE (3), 0, 0] (their last two channels are not documented)
  action (N,4) [Δx (3), 0] (their fourth is the gripper) · ee_pos (N,3) · ee_ori (N,4) quaternion w x y z
  ee_vel (N,3) · ee_vel_ori (N,3) · joint_pos (N,7) · joint_vel (N,7)
Files are ``{episode file stem}_{chunk:03d}.h5``.
"""

from pathlib import Path

import h5py
import numpy as np

from vt_drake.dataset.collect import read_manifest
from vt_drake.dataset.labels import CONTACT_FORCE
from vt_drake.dataset.training import labelled_episode

CHUNK = 50


def authors_arrays(labelled: dict) -> dict[str, np.ndarray]:
    n = len(labelled["step"])
    proprio = labelled["proprio"]
    return {
        "image": labelled["image"],
        "depth_data": labelled["depth"][..., None].astype(np.float32),
        "optical_flow": labelled["flow"].astype(np.float32),
        "ee_forces_continuous": labelled["ft_next"].astype(np.float32),
        "contact": (np.linalg.norm(labelled["ft_next"][..., :3], axis=-1) > CONTACT_FORCE).astype(np.float32),
        "proprio": np.concatenate([proprio[:, :3], proprio[:, 7:10], np.zeros((n, 2))], axis=1).astype(np.float32),
        "action": np.concatenate([labelled["action"], np.zeros((n, 1))], axis=1).astype(np.float32),
        "ee_pos": proprio[:, :3].astype(np.float32),
        "ee_ori": proprio[:, 3:7].astype(np.float32),
        "ee_vel": proprio[:, 7:10].astype(np.float32),
        "ee_vel_ori": proprio[:, 10:13].astype(np.float32),
        "joint_pos": labelled["joints"][:, :7].astype(np.float32),
        "joint_vel": labelled["joints"][:, 7:].astype(np.float32),
    }


def export_hdf5(collection, out_dir) -> list[Path]:
    """Writes every episode of a collection (vt-collect folder) as 50-step HDF5 files."""
    collection, out_dir = Path(collection), Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for row in sorted(read_manifest(collection), key=lambda r: r["episode"]):
        labelled = labelled_episode(collection / row["file"])
        if labelled is None:
            continue
        arrays = authors_arrays(labelled)
        for chunk, start in enumerate(range(0, len(labelled["step"]), CHUNK)):
            path = out_dir / f"{Path(row['file']).stem}_{chunk:03d}.h5"
            with h5py.File(path, "w") as f:
                for key, value in arrays.items():
                    f.create_dataset(key, data=value[start : start + CHUNK])
            written.append(path)
    return written
