"""The training view: a one-time cache of a collection, split by episode, and a torch Dataset.

``build_cache(collection)`` turns the MCAP logs listed in the manifest into
numpy memory maps (one file per field, ``cache/``), with the labels already
computed, and stamps the cache with a version (format, label constants, and
the size and time of every source log); a stale cache is rebuilt. The split
is by episode, seeded, disjoint (train / val / test), and saved with it.

``MultimodalDataset(collection, split)`` returns, per sample (policy step t
of an episode, t+1 inside it): image (3,128,128) float in [0,1], ft (32,6)
N and N·m, proprio (13,) [p_WE, quaternion, v_WE, ω_WE], action (3,) the next
action (m), all in SI units (the model standardises them with the training
split's per-channel mean and std, saved in the cache's stamp), flow (2,128,128)
in pixels and flow_mask (128,128), contact (the F/T heuristic for the next
step, float 0/1), contact_defined (1), and aligned (1 for time-aligned streams, 0 for a negative).
With ``contact_horizon`` H > 1 (the predictive objective, ``labels.contact_within``): action
(H,3) the next H actions (the episode's last one repeated past its end), contact the
contact within those H steps, contact_defined 0 where the horizon runs past the episode's
end (the loss and the metrics leave those samples out). With ``hole_labels`` ((N, 2) m, W, one per
cache state: ``experience_hole_labels``), hole (2,) the sample's.
Negatives (``negative_share`` of the samples, half by default; fewer when shifted, below),
chosen from (seed, epoch, index), always inside the sample's own split:

- ``negatives="shifted"`` (default, the paper's "randomly shifted" streams): the F/T
  window from the same episode, shifted by k policy steps with ``NEGATIVE_SHIFTS``
  [0] ≤ |k| ≤ [1] (never 0); image and proprio stay aligned. The shifted window must
  differ from the aligned one by more than ``NEGATIVE_FT_DIFFERENCE`` somewhere: in free
  space every window reads the same, and such a "negative" could not be told from a
  positive. A sample without such a shift (free space all along its episode's reach)
  stays aligned, so the share of negatives is below ``negative_share`` in collections
  with much free space (the chance baseline reported is the majority class).
- ``negatives="cross_episode"`` (the authors' code): F/T and proprio from another
  episode of the split (in a split of one episode, from a step at least
  ``NEGATIVE_SHIFT`` away where the tip moved over ``NEGATIVE_MOTION``; failing that,
  the step where it is farthest away).
"""

import hashlib
import json
import os
import shutil
from pathlib import Path

import numpy as np

from vt_drake.dataset.labels import (
    CONTACT_FORCE,
    CameraModel,
    contact_label,
    contact_within,
    kinematic_completion,
    optical_flow,
)
from vt_drake.dataset.manifest import read_manifest
from vt_drake.recording.reader import open_log
from vt_drake.scenario import dump_scenario
from vt_drake.station import CameraFromLog

FORMAT = 2
SPLITS = {"train": 0.8, "val": 0.1, "test": 0.1}
NEGATIVE_SHIFT = 10  # policy steps
NEGATIVE_MOTION = 0.01  # m
NEGATIVES = ("shifted", "cross_episode")
NEGATIVE_SHIFTS = (5, 40)  # policy steps (0.25-2 s): the range of |k| for shifted negatives
NEGATIVE_FT_DIFFERENCE = 1.0  # N (or N m): a shifted window this different somewhere is preferred
STD_FLOOR = 0.01  # per channel, in the channel's SI unit: a near-constant channel is not blown up into noise
FIELDS = {  # name: (dtype, per-sample shape)
    "image": (np.uint8, (128, 128, 3)),
    "ft": (np.float32, (32, 6)),
    "proprio": (np.float32, (13,)),
    "action": (np.float32, (3,)),
    "flow": (np.float16, (128, 128, 2)),
    "flow_mask": (np.bool_, (128, 128)),
    "contact": (np.bool_, ()),
    "contact_truth": (np.bool_, ()),
    "episode": (np.int32, ()),
    "step": (np.int32, ()),
}


def _stamp(folder: Path, rows) -> dict:
    sources = []
    for row in sorted(rows, key=lambda r: r["episode"]):
        stat = (folder / row["file"]).stat()
        sources.append([row["file"], stat.st_size, stat.st_mtime_ns])
    digest = hashlib.sha256(json.dumps(sources).encode()).hexdigest()[:16]
    return {"format": FORMAT, "contact_force": CONTACT_FORCE, "sources": digest, "episodes": len(sources)}


def split_episodes(episodes, seed: int) -> dict[str, list[int]]:
    """Seeded, disjoint split by episode (no episode in two splits)."""
    order = np.random.default_rng(seed).permutation(sorted(episodes)).tolist()
    n = len(order)
    n_val, n_test = (
        max(1, round(SPLITS["val"] * n)) if n >= 3 else 0,
        max(1, round(SPLITS["test"] * n)) if n >= 3 else 0,
    )
    return {
        "train": sorted(order[: n - n_val - n_test]),
        "val": sorted(order[n - n_val - n_test : n - n_test]),
        "test": sorted(order[n - n_test :]),
    }


def camera_images(log, data: dict, cameras: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Depth (N,H,W) float32 m and label (N,H,W) int16 of an episode's steps (``data``: ``load_episode``):
    the recorded ones where the log has them, else rendered offline at the logged poses
    (``station.CameraFromLog``, from the step's /tf body poses). ``cameras`` keeps one renderer
    per scenario across calls (a collection's episodes share a few scenarios)."""
    if "depth" in data and "label" in data:
        return data["depth"], data["label"]
    cameras = {} if cameras is None else cameras
    key = dump_scenario(log.scenario)
    if key not in cameras:
        cameras[key] = CameraFromLog(log.scenario)
    names = list(data["body_names"])
    images = [cameras[key].render(dict(zip(names, poses, strict=True))) for poses in data["body_poses"]]
    return np.stack([d for d, _ in images]), np.stack([label for _, label in images])


def labelled_episode(path, cameras: dict | None = None) -> dict | None:
    """Every sample of one logged episode with its labels: steps t = 0..N-2 (t+1 inside it).

    The fields of ``FIELDS`` (but ``episode``), plus what the HDF5 export needs:
    depth (m), ft_next (S,6) the F/T samples of the step, joints (14). Depth and labels are rendered
    offline when the log does not record them (``camera_images``, sharing ``cameras``).
    None when the episode has fewer than two steps.
    """
    log = open_log(path)
    data = log.load_episode(0)
    camera = CameraModel.from_config(log.scenario.camera)
    n = len(data["action"]) - 1  # the flow of step t needs t+1
    if n < 1:
        return None
    data["depth"], data["label"] = camera_images(log, data, cameras)
    flows = [
        optical_flow(
            data["depth"][k],
            data["label"][k],
            data["body_poses"][k],
            data["body_poses"][k + 1],
            data["body_ids"],
            camera,
        )
        for k in range(n)
    ]
    return {
        "image": data["image"][:n],
        "depth": data["depth"][:n],
        "ft": data["ft"][:n],
        "ft_next": data["ft_next"][:n],
        "proprio": data["proprio"][:n],
        "joints": data["joints"][:n],
        "action": data["action"][:n],
        "flow": np.stack([f for f, _ in flows]),
        "flow_mask": np.stack([m for _, m in flows]),
        "contact": contact_label(data["ft_next"][:n]),
        "contact_truth": data["contact_next"][:n],
        "step": np.arange(n),
    }


def build_cache(collection, split_seed: int = 0, force: bool = False) -> Path:
    """The cache of ``collection`` (a vt-collect folder), built if missing or stale."""
    folder = Path(collection)
    rows = read_manifest(folder)
    if not rows:
        raise ValueError(f"{folder}: no manifest rows; collect episodes first (vt-collect)")
    final = folder / "cache"
    stamp = {**_stamp(folder, rows), "split_seed": split_seed}

    def fresh() -> bool:
        return (final / "stamp.json").exists() and json.loads((final / "stamp.json").read_text()).get("stamp") == stamp

    if not force and fresh():
        return final
    # Built aside and moved into place whole, so that processes building it at once (two ablation rows on
    # one collection) never read each other's half-written files.
    cache = folder / f"cache.{os.getpid()}.partial"
    shutil.rmtree(cache, ignore_errors=True)
    cache.mkdir()
    # Written episode by episode into memory maps sized from the manifest (a log of N steps labels N − 1),
    # so that a collection need not fit in memory (100k states hold about 26 GB of labelled arrays).
    rows = sorted(rows, key=lambda r: r["episode"])
    counts = [max(row["steps"] - 1, 0) for row in rows]
    arrays = {
        name: np.lib.format.open_memmap(cache / f"{name}.npy", mode="w+", dtype=dtype, shape=(sum(counts), *shape))
        for name, (dtype, shape) in FIELDS.items()
    }
    offset, episodes, cameras = 0, [], {}
    for row, count in zip(rows, counts, strict=True):
        labelled = labelled_episode(folder / row["file"], cameras)
        n = 0 if labelled is None else len(labelled["step"])
        if n != count:
            del arrays
            shutil.rmtree(cache)
            raise ValueError(
                f"{folder / row['file']}: {n} labelled steps, but its manifest row says {row['steps']} steps"
            )
        if not n:
            continue
        labelled["episode"] = np.full(n, row["episode"])
        for name, (dtype, _) in FIELDS.items():
            arrays[name][offset : offset + n] = labelled[name].astype(dtype)
        offset, episodes = offset + n, [*episodes, int(row["episode"])]
    for array in arrays.values():
        array.flush()
    del arrays
    total = offset
    split = split_episodes(episodes, split_seed)
    episode_of = np.load(cache / "episode.npy")
    train = np.isin(episode_of, split["train"])
    normalisation = {}
    for name in ("ft", "proprio"):
        values = np.load(cache / f"{name}.npy", mmap_mode="r")[train]
        values = values.reshape(-1, values.shape[-1]).astype(np.float64)
        normalisation[f"{name}_mean"] = values.mean(axis=0).tolist()
        normalisation[f"{name}_std"] = np.maximum(values.std(axis=0), STD_FLOOR).tolist()
    (cache / "stamp.json").write_text(
        json.dumps({"stamp": stamp, "split": split, "normalisation": normalisation, "samples": total}, indent=1)
    )
    if not force and fresh():  # another process finished first: its cache is this one
        shutil.rmtree(cache)
        return final
    old = folder / f"cache.{os.getpid()}.old"
    if final.exists():
        os.replace(final, old)
    os.replace(cache, final)
    shutil.rmtree(old, ignore_errors=True)
    return final


def completion_labels(folder: Path, episode: np.ndarray) -> np.ndarray:
    """(N, 3) m, W, one per cache state of ``episode`` (N,): ``completion_label`` of each state's episode
    (NaN where it did not complete). No plant stage or pose is read."""
    label = np.full((len(episode), 3), np.nan, np.float32)
    for row in read_manifest(folder):
        tip = completion_label(open_log(folder / row["file"]))
        if tip is not None:
            label[episode == row["episode"]] = tip
    return label


def completion_label(log) -> np.ndarray | None:
    """(3,) m, W: where the robot measured the tip when episode 0 of ``log`` completed by the arm's own
    kinematics (``kinematic_completed``): p_WE of the last complete logged policy step at or before then.
    None: not completed."""
    done = kinematic_completed(log)
    if done is None:
        return None
    frames = log.load_episode(0)
    return frames["proprio"][frames["time"] <= done + 1e-9][-1, :3]


def kinematic_completed(log) -> float | None:
    """When episode 0 of ``log`` (an ``McapLog``) completed by the arm's kinematics: ``labels.
    kinematic_completion`` over every logged tip position (``/robot/ee``, the arm's forward kinematics of
    its joint positions, 200 Hz), against the box top and hole depth of the log's scenario (s from the
    episode's start; None: not completed)."""
    scenario = log.scenario
    episode = log.episodes()[0]
    start = episode.start_ns
    samples = [(t, ee["position"][2]) for _, t, ee in log.messages("/robot/ee", start_ns=start, end_ns=episode.end_ns)]
    times = np.array([t - start for t, _ in samples], float) / 1e9
    heights = np.array([z for _, z in samples])
    return kinematic_completion(times, heights, scenario.box.top, scenario.box.hole_depth, scenario.reward.eps_bottom)


def experience_hole_labels(collection, locator, split_seed: int = 0) -> np.ndarray:
    """(N, 2) m, W, one per state of the collection's cache, for the representation's hole objective
    (``TrainConfig.hole_locator``): the hole's xy as the robot knows it by experience. In an episode that
    completed, the tip where it completed (``completion_labels``); in any other, the median over the
    episode's frames of the experience-trained ``locator``'s estimates (a checkpoint path; the box does not
    move within an episode). No render and no plant truth; deterministic given the logs and the locator."""
    from vt_drake.learning.checkpoint import load_checkpoint
    from vt_drake.learning.locator import locate_all

    folder = Path(collection)
    model = load_checkpoint(locator)[0]
    if model.locator is None:
        raise ValueError(f"hole locator {locator}: no hole locator in it (vt-train-locator makes one)")
    cache = build_cache(folder, split_seed)
    episode = np.load(cache / "episode.npy")
    located = locate_all(model.locator, np.load(cache / "image.npy", mmap_mode="r"))[:, :2]
    labels = completion_labels(folder, episode)[:, :2]
    for number in np.unique(episode):
        rows = episode == number
        if np.isnan(labels[rows, 0]).any():
            labels[rows] = np.median(located[rows], axis=0)
    return labels


class MultimodalDataset:
    """torch-style Dataset over one split of a collection's cache (see the module docstring)."""

    def __init__(
        self,
        collection,
        split: str = "train",
        seed: int = 0,
        negative_share: float = 0.5,
        split_seed: int = 0,
        negatives: str = "shifted",
        contact_horizon: int = 1,
        hole_labels: np.ndarray | None = None,
    ):
        if split not in SPLITS:
            raise ValueError(f"split {split!r}: expected one of {sorted(SPLITS)}")
        if negatives not in NEGATIVES:
            raise ValueError(f"negatives {negatives!r}: expected one of {NEGATIVES}")
        self.negatives = negatives
        cache = build_cache(collection, split_seed)
        info = json.loads((cache / "stamp.json").read_text())
        self.split_episodes = info["split"]
        self._arrays = {name: np.load(cache / f"{name}.npy", mmap_mode="r") for name in FIELDS}
        self.indices = np.flatnonzero(np.isin(self._arrays["episode"], info["split"][split]))
        self.normalisation = info["normalisation"]
        self.seed, self.negative_share, self.epoch = seed, negative_share, 0
        episode = np.asarray(self._arrays["episode"])
        self._episode_last = np.searchsorted(episode, episode, side="right") - 1  # sorted by episode
        self._ft_in_memory = np.array(self._arrays["ft"]) if negatives == "shifted" else None
        self.contact_horizon = contact_horizon
        self.contact, self.contact_defined = horizon_labels(self._arrays["contact"], episode, contact_horizon)
        if hole_labels is not None and np.shape(hole_labels) != (len(episode), 2):
            raise ValueError(f"hole labels: shape {np.shape(hole_labels)}, expected ({len(episode)}, 2), one per state")
        self.hole_labels = None if hole_labels is None else np.asarray(hole_labels, np.float32)

    def __len__(self):
        return len(self.indices)

    def set_epoch(self, epoch: int):
        """Negatives are re-drawn per epoch (deterministically)."""
        self.epoch = epoch

    def _shifted(self, i: int, rng) -> int | None:
        """A step of i's episode shifted by NEGATIVE_SHIFTS whose F/T window differs from i's (see the
        module docstring); None when there is none."""
        first = i - int(self._arrays["step"][i])  # an episode's samples are contiguous, step 0 first
        last = int(self._episode_last[i])
        lo, hi = NEGATIVE_SHIFTS
        shifts = np.concatenate([np.arange(-hi, -lo + 1), np.arange(lo, hi + 1)])
        candidates = i + shifts[(i + shifts >= first) & (i + shifts <= last)]
        if not len(candidates):
            return None
        window = self._ft_in_memory[first : last + 1]  # the episode's windows, read once into memory
        distance = np.abs(window[candidates - first] - window[i - first]).max(axis=(1, 2))
        different = candidates[distance > NEGATIVE_FT_DIFFERENCE]
        return int(rng.choice(different)) if len(different) else None

    def _negative(self, i: int, rng) -> tuple[int, int] | None:
        """(the sample whose F/T window, and the one whose proprio, a negative of i takes); None: i has none."""
        if self.negatives == "shifted":
            j = self._shifted(i, rng)
            return None if j is None else (j, i)
        j = self._cross_episode(i, rng)
        return j, j

    def _cross_episode(self, i: int, rng) -> int:
        episode, proprio = self._arrays["episode"], self._arrays["proprio"]
        others = self.indices[episode[self.indices] != episode[i]]
        if len(others):
            return int(rng.choice(others))
        same = self.indices[
            (np.abs(self._arrays["step"][self.indices] - self._arrays["step"][i]) >= NEGATIVE_SHIFT)
            & (np.linalg.norm(proprio[self.indices, :3] - proprio[i, :3], axis=1) > NEGATIVE_MOTION)
        ]
        if len(same):
            return int(rng.choice(same))
        # A split of one short episode: the step whose tip is farthest away.
        candidates = self.indices[self.indices != i]
        if not len(candidates):
            raise ValueError("no negative for the alignment label: the split holds a single sample")
        return int(candidates[np.argmax(np.linalg.norm(proprio[candidates, :3] - proprio[i, :3], axis=1))])

    def __getitem__(self, n: int) -> dict:
        import torch

        i = int(self.indices[n])
        a = self._arrays
        if self.contact_horizon == 1:
            action = np.array(a["action"][i])
        else:  # the next H actions, the episode's last one repeated past its end
            action = np.array(a["action"][np.minimum(np.arange(i, i + self.contact_horizon), self._episode_last[i])])
        rng = np.random.default_rng([self.seed, self.epoch, i])
        negative = None if rng.random() >= self.negative_share else self._negative(i, rng)
        aligned = negative is None
        j, k = (i, i) if aligned else negative
        hole = {} if self.hole_labels is None else {"hole": torch.from_numpy(self.hole_labels[i])}
        return {
            **hole,
            "image": torch.from_numpy(np.ascontiguousarray(a["image"][i].transpose(2, 0, 1))).float() / 255.0,
            "ft": torch.from_numpy(np.array(a["ft"][j])),
            "proprio": torch.from_numpy(np.array(a["proprio"][k])),
            "action": torch.from_numpy(action),
            "flow": torch.from_numpy(a["flow"][i].astype(np.float32).transpose(2, 0, 1)),
            "flow_mask": torch.from_numpy(np.array(a["flow_mask"][i])),
            "contact": torch.tensor(float(self.contact[i])),
            "contact_defined": torch.tensor(float(self.contact_defined[i])),
            "aligned": torch.tensor(float(aligned)),
        }


def horizon_labels(contact, episode, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """``labels.contact_within`` of every episode of a cache's samples (``contact`` the next-step labels,
    ``episode`` sorted, each episode's samples contiguous from its step 0): (within, defined), (N,) bool."""
    contact, episode = np.asarray(contact, bool), np.asarray(episode)
    starts = np.flatnonzero(np.diff(episode, prepend=episode[:1] - 1))
    parts = [contact_within(c, horizon) for c in np.split(contact, starts[1:])]
    return np.concatenate([w for w, _ in parts]), np.concatenate([d for _, d in parts])


def seed_epoch(loader, epoch: int, seed: int = 0) -> None:
    """Prepares ``loader`` (from ``make_loader``) for ``epoch``: its negatives and its shuffle are
    functions of (seed, epoch) alone, so a run resumed at an epoch sees the same samples in the same
    order as one that never stopped."""
    loader.dataset.set_epoch(epoch)
    loader.generator.manual_seed(seed * 1_000_003 + epoch)


def make_loader(collection, split: str = "train", batch_size: int = 64, workers: int = 0, seed: int = 0, **kwargs):
    """A DataLoader over a split: shuffled (seeded; see ``seed_epoch``) for train, in order otherwise."""
    import torch

    dataset = MultimodalDataset(collection, split, seed=seed, **kwargs)
    generator = torch.Generator().manual_seed(seed)
    return torch.utils.data.DataLoader(
        dataset, batch_size=batch_size, shuffle=split == "train", num_workers=workers, generator=generator
    )
