"""Generalisation and transfer over peg shapes and clearances (the paper's section on transfer).

One table over target shapes × clearances, three ways of getting a policy for a shape:

- ``trained``: a representation and a policy trained for the shape (its own collection);
- ``policy_transfer``: the source shape's (the paper's triangular peg) representation and policy, unchanged;
- ``representation_transfer``: the source's frozen representation, a new policy trained on the shape.

Each training is one pipeline (``experiments.pipeline``), a cell ``full`` (the ablation's Full row) of
its own run folder: the shape's own training on the shape's collection with a policy trained and
evaluated on the shape's scenario (folder ``out/<shape>/``), a representation transfer the same given
the source's representation (``out/<shape>-from-<source>/``); collections are made by ``vt-collect``'s
``collect`` (``states`` policy steps of the shape alone, seed ``collection_seed``) unless given. Every
policy is trained at the shipped scenario's clearance (2 mm) and evaluated, mean action, on the same
seeded episodes at every clearance of ``clearances`` (``out/evaluations/``; a policy's own shape at its
training clearance is the ablation row's evaluation). Stages run in the order that gives the paper's
headline first (the source's training, then policy transfer), each skipped when its output is there, so
a rerun continues; with ``max_minutes`` no stage starts after that long (a policy stage stops there and
continues on the rerun). The table (``transfer.csv``: outcome shares, normalised reward, peak force,
saturation, steps, and the budget and wall time that made each row's policy: the policy's own training
clock, ``progress.json``) and a stacked-outcome bar figure (``transfer.png``). A policy trained
elsewhere (the shipped square run) joins by copying its run folder to ``out/<shape>/full/policy`` with
``representations`` naming its checkpoint (runs are recognised by the representation's content); the
evaluation seeds are the ablation's, so that run's ``evaluation.json`` is the 2 mm cell.

Hole locators (``learning.locator``, what the ``representation_located`` observation reads) belong to the
shape whose representation they travel with: a shape's own training attaches a locator trained on that
shape's renders (``locator_training``, ``vt-train-locator``'s settings, a stage of its own, folder
``out/locators/<shape>/``) unless ``locators`` gives one, and a transfer carries the source's. The
shipped square locator places the triangular hole to 2.1 mm median (bias 1.5 mm) and the hexagonal to
1.5 mm, against 0.9 mm on the square's (300 renders each): one locator for every shape would mix a
perception error into the transfer.
"""

import csv
import dataclasses
import io
import json
import time
from pathlib import Path
from typing import ClassVar

from vt_drake.experiments.ablation import ABLATION_PRESETS
from vt_drake.experiments.figures import outcome_columns, outcomes_figure
from vt_drake.experiments.pipeline import Evaluation, Pipeline, run_cells, ship_inputs
from vt_drake.learning.locator_training import LocatorTrainConfig
from vt_drake.learning.train import TrainConfig
from vt_drake.reporting import append_csv, write_csv
from vt_drake.rl.trpo import TrpoConfig, export_policy
from vt_drake.run_config import COUNT, POSITIVE, SEED, guard_run, load_presets
from vt_drake.scenario import SHAPES

MODES = {"trained": "own", "policy_transfer": "policy tr.", "representation_transfer": "repr. tr."}  # short labels
ROW = "full"  # the ablation row each training runs


@dataclasses.dataclass
class TransferConfig:
    out: str = "logs/transfer"
    source: str = "triangular"  # the shape whose representation (and policy) transfer
    targets: list[str] = dataclasses.field(default_factory=lambda: ["hexagonal", "square"])
    clearances: list[float] = dataclasses.field(default_factory=lambda: [0.002, 0.001])  # m, evaluated
    # Collections per shape (shape: folder); a shape not given is collected into collection_root/<shape>.
    collections: dict[str, str] = dataclasses.field(default_factory=dict)
    collection_root: str = "logs/transfer"
    collection_states: int = 12000
    collection_seed: int = 1
    collection_max_steps: int = 500  # policy steps per collected episode
    # Representations trained elsewhere per shape (with a locator when ``locator`` is set), not retrained.
    representations: dict[str, str] = dataclasses.field(default_factory=dict)
    representation: TrainConfig = dataclasses.field(default_factory=lambda: ABLATION_PRESETS["cpu"].representation)
    policy: TrpoConfig = dataclasses.field(default_factory=lambda: ABLATION_PRESETS["cpu"].policy)
    # Hole locators per shape (shape: a checkpoint carrying one; the shipped one is the square's, trained
    # with vt-train-locator's defaults); a shape not given gets one trained on its renders with these
    # settings (scenario and out set per shape). locator_training None: shapes not given have no locator.
    locators: dict[str, str] = dataclasses.field(default_factory=lambda: {"square": ABLATION_PRESETS["cpu"].locator})
    locator_training: LocatorTrainConfig | None = dataclasses.field(default_factory=LocatorTrainConfig)
    evaluation_episodes: int = 50
    evaluation_max_steps: int = 500
    evaluation_seed: int = 2 * 10**6  # the ablation's: a square row is the ablation's Full row

    LIMITS: ClassVar[dict] = {
        **dict.fromkeys(
            ("collection_states", "collection_max_steps", "evaluation_episodes", "evaluation_max_steps"), COUNT
        ),
        **dict.fromkeys(("collection_seed", "evaluation_seed"), SEED),
        "clearances": POSITIVE,
        "source": SHAPES,
        "targets": SHAPES,
    }


TRANSFER_PRESETS = load_presets(TransferConfig, "transfer")  # cpu, small (vt_drake/presets.yaml)


def _locator(config: TransferConfig, shape: str) -> str | None:
    """The checkpoint whose hole locator the shape's representation carries (None: none)."""
    if shape in config.locators:
        return config.locators[shape]
    if config.locator_training is None:
        return None
    return str(Path(config.out, "locators", shape, "representation.pt"))


@dataclasses.dataclass
class Training:
    """A policy's training for a shape: the pipeline of the cell ``full`` in the run folder ``out``."""

    shape: str
    out: Path
    pipeline: Pipeline
    given: bool  # its representation was trained elsewhere

    def policy_folder(self) -> Path:
        return self.out / self.pipeline.policy.out


def _training(config: TransferConfig, shape: str, representation: str | None) -> Training:
    """The training of a policy for ``shape`` on a representation trained for the shape (``representation``
    None: with the shape's locator) or given (the source's)."""
    folder = shape if representation is None else f"{shape}-from-{config.source}"
    given = config.representations.get(shape) if representation is None else representation
    collection = config.collections.get(shape, str(Path(config.collection_root, shape)))
    policy = dataclasses.replace(config.policy, scenario=shape, out=str(Path(ROW, "policy")))
    evaluations = [
        Evaluation(
            "evaluation", shape, config.evaluation_episodes, [config.evaluation_seed], config.evaluation_max_steps
        )
    ]
    if given is not None:
        pipeline = Pipeline(dataclasses.replace(policy, representation=given), evaluations=evaluations)
    else:
        trained = dataclasses.replace(
            config.representation, collection=collection, out=str(Path(ROW, "representation"))
        )
        pipeline = Pipeline(policy, trained, _locator(config, shape), evaluations)
    return Training(shape, Path(config.out, folder), pipeline, given is not None)


def _source_representation(config: TransferConfig) -> str:
    if config.source in config.representations:
        return config.representations[config.source]
    source = _training(config, config.source, None)
    return str(source.out / source.pipeline.read())  # what its policy reads


def _cells(config: TransferConfig):
    """(mode, shape, clearance, the training of its policy), in the order they are run."""
    source = _training(config, config.source, None)
    cells = [("trained", config.source, c, source) for c in config.clearances]
    targets = [t for t in config.targets if t != config.source]
    cells += [("policy_transfer", t, c, source) for t in targets for c in config.clearances]
    transferred = {t: _training(config, t, _source_representation(config)) for t in targets}
    cells += [("representation_transfer", t, c, transferred[t]) for t in targets for c in config.clearances]
    cells += [("trained", t, c, _training(config, t, None)) for t in targets for c in config.clearances]
    return cells


def _export(training: Training) -> None:
    """A finished training's ``policy.pt`` (``trpo.export_policy``), its representation found from here."""
    policy = training.pipeline.policy_stage()
    if not training.given:  # the cell's own representation, inside its run folder
        policy = dataclasses.replace(policy, representation=str(training.out / policy.representation))
    export_policy(policy, training.policy_folder())


def _scenario(shape: str, clearance: float):
    from vt_drake.scenario import load_scenario, with_clearance

    return with_clearance(load_scenario(shape), clearance)


def _evaluation_file(config: TransferConfig, mode: str, shape: str, clearance: float, training) -> Path:
    from vt_drake.scenario import load_scenario

    if training.shape == shape and clearance == load_scenario(shape).peg.clearance:
        return training.policy_folder() / "evaluation.json"  # what the training's pipeline evaluated
    return Path(config.out, "evaluations", f"{mode}-{shape}-{clearance * 1000:g}mm.json")


def _walls(path: Path, key: str) -> dict[str, float]:
    """Seconds per ``key`` over a CSV of stages (``wall_s``): a resumed stage's runs add up."""
    walls = {}
    with open(path, newline="") if path.exists() else io.StringIO() as f:
        for line in csv.DictReader(f):
            walls[line[key]] = walls.get(line[key], 0.0) + float(line["wall_s"])
    return walls


def run_transfer(
    config: TransferConfig, progress: bool = True, max_minutes: float | None = None, address: str | None = None
) -> list[dict]:
    """Runs the stages not yet done (see the module docstring); returns the table's rows, those done."""
    from vt_drake.cluster import connect
    from vt_drake.dataset.collect import collect
    from vt_drake.learning.locator_training import train_locator
    from vt_drake.rl.evaluation import evaluate_policy

    out = Path(config.out)
    guard_run(out, config, "transfer", {"out"})
    began = time.time()

    def left() -> float | None:
        return None if max_minutes is None else max_minutes - (time.time() - began) / 60

    def say(text):
        if progress:
            print(text, flush=True)

    def trained(training: Training) -> bool:
        pipeline = training.pipeline
        if pipeline.done(training.out):
            if not (training.policy_folder() / "policy.pt").exists():  # a fresh clone: not committed
                _export(training)
            return True
        if left() is not None and left() <= 0:
            return False
        shape = training.shape
        located = pipeline.locator is None or Path(pipeline.locator).exists()
        if not training.given and not located:  # the shape's locator, on its renders
            say(f"[{shape}] locator: {config.locator_training.samples} renders")
            start = time.perf_counter()
            connect(address)
            folder = Path(pipeline.locator).parent
            train_locator(dataclasses.replace(config.locator_training, scenario=shape, out=str(folder)), progress)
            append_csv(out / "locators.csv", [{"shape": shape, "wall_s": round(time.perf_counter() - start, 1)}])
            if left() is not None and left() <= 0:
                return False
        representation_done = (training.out / ROW / "representation" / "metrics.json").exists()
        if not (training.given or shape in config.collections or representation_done):  # ours (resumes)
            collection = pipeline.representation.collection
            say(f"[{shape}] collection: {config.collection_states} states into {collection}")
            start = time.perf_counter()
            collect(
                collection,
                states=config.collection_states,
                collection_seed=config.collection_seed,
                shapes=[shape],
                max_steps=config.collection_max_steps,
                progress=progress,
                address=address,
            )
            wall = {"shape": shape, "collection": collection, "wall_s": round(time.perf_counter() - start, 1)}
            append_csv(out / "collections.csv", [wall])
        say(f"training {training.out}")
        shipped, links = ship_inputs({ROW: pipeline})
        run_cells(training.out, shipped, links, progress=progress, max_minutes=left(), address=address)
        return pipeline.done(training.out)

    rows = []
    for mode, shape, clearance, training in _cells(config):
        file = _evaluation_file(config, mode, shape, clearance, training)
        if not file.exists() and not trained(training):
            continue
        if not file.exists():  # (a training writes its own shape's cell: that one is not evaluated again)
            if left() is not None and left() <= 0:
                continue
            say(f"[{mode}] evaluating on {shape} at {clearance * 1000:g} mm")
            start = time.perf_counter()
            result = evaluate_policy(
                training.policy_folder() / "policy.pt",
                _scenario(shape, clearance),
                config.evaluation_episodes,
                config.evaluation_seed,
                config.evaluation_max_steps,
                address=address,
            )
            file.parent.mkdir(parents=True, exist_ok=True)
            file.write_text(
                json.dumps({**result, "evaluation_wall_s": round(time.perf_counter() - start, 1)}, indent=1)
            )
        result = json.loads(file.read_text())
        walls, collected = _walls(training.out / "stages.csv", "stage"), _walls(out / "collections.csv", "shape")
        owner = config.source if mode != "trained" else shape  # whose representation (and locator) it reads
        rows.append(
            {
                "mode": mode,
                "shape": shape,
                "clearance_mm": clearance * 1000,
                "representation_of": owner,
                "locator_of": owner if _locator(config, owner) else None,
                "policy_trained_on": config.source if mode == "policy_transfer" else shape,
                "episodes": config.evaluation_episodes,
                **{
                    k: result[k]
                    for k in ("normalized_reward_mean", "normalized_reward_std", *outcome_columns([result]))
                },
                **{k: result[k] for k in ("peak_contact_force_median", "peak_contact_force_max")},
                **{k: result[k] for k in ("saturation_share", "completion_steps_mean")},
                "policy_episodes": training.pipeline.policy.episodes,
                "policy_max_steps": training.pipeline.policy.max_steps,
                "representation_epochs": None if training.given else training.pipeline.representation.epochs,
                "collection_wall_s": collected.get(shape) if mode == "trained" else None,
                "locator_wall_s": _walls(out / "locators.csv", "shape").get(shape) if mode == "trained" else None,
                "representation_wall_s": walls.get("representation"),
                "policy_wall_s": json.loads((training.policy_folder() / "progress.json").read_text())["seconds"],
            }
        )
    if rows:
        if write_csv(out / "transfer.csv", rows) or not (out / "transfer.png").exists():
            labels = [f"{r['shape'][:4]} {r['clearance_mm']:g} mm\n{MODES[r['mode']]}" for r in rows]
            outcomes_figure(rows, out / "transfer.png", labels)
    if len(rows) < len(_cells(config)):
        say(f"{len(rows)} of {len(_cells(config))} cells done: rerun the same command to continue")
    return rows
