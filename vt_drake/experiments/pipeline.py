"""One pipeline, run in stages: a representation trained on a collection (or given), a hole locator
attached to it, a TRPO policy, and the policy's held-out evaluations. It is the unit every experiment
sweeps (``experiments.ablation``: modalities × training seeds; ``experiments.transfer``: shapes × ways of
getting a policy).

A pipeline is a cell of a run folder: its paths are relative to that folder and lie under the cell's
own folder (``<cell>/representation``, ``<cell>/policy``), but for its inputs (a collection, a given
representation, a locator), which ``ship_inputs`` makes travel. Each stage is skipped when its output is
there (the representation's ``metrics.json``, the locator-attached checkpoint, the policy run's own
progress, each evaluation's file), so a rerun continues, mid-policy included.

``run_cells`` runs the cells with work left as Ray tasks (``vt_drake.cluster``: this machine, or the
cluster at ``address``) of the policies' ``envs`` CPUs, all at once as far as the CPUs go. A task
carries its cell's folder both ways (no shared file system is assumed); the driver alone writes files:
each cell's files as its task returns them (only what changed), and ``stages.csv``, a line per stage run
(when it began, s after the run's start; wall time; node and host; CPUs; the worker's peak memory). With
a deadline a policy stage stops there (the rerun continues it) and a cell reached after it starts
nothing; a failed cell's work so far is still written, and the failures are raised after every cell has
returned.
"""

import dataclasses
import os
import time
from pathlib import Path

from vt_drake.learning.train import TrainConfig
from vt_drake.reporting import append_csv
from vt_drake.rl.trpo import TrpoConfig

LOCATED = "located.pt"  # a trained representation with the pipeline's locator attached


@dataclasses.dataclass
class Evaluation:
    """Held-out episodes of a cell's final policy, its mean action: ``episodes`` from each first seed of
    ``seeds`` (a seed set each), ``max_steps`` each, on ``scenario`` with the hole ``clearance`` larger
    than the peg (m; None: the scenario's). Written to the policy folder as ``<name>.json`` (one set) or
    ``<name>-pooled.json`` and ``<name>-seed<S>.json`` (``rl.evaluation.save_evaluations``)."""

    name: str
    scenario: str
    episodes: int
    seeds: list[int]
    max_steps: int
    clearance: float | None = None

    def file(self) -> str:
        """The file whose presence means this evaluation is done."""
        return f"{self.name}.json" if len(self.seeds) == 1 else f"{self.name}-pooled.json"


@dataclasses.dataclass
class Pipeline:
    """A cell's stages. ``representation`` None: ``policy.representation`` is given (or None: the
    privileged state); else trained (``learning.train``) into ``representation.out``, and with
    ``locator`` (a checkpoint carrying a hole locator) the policy reads it with that locator attached
    (``<representation.out>/located.pt``)."""

    policy: TrpoConfig
    representation: TrainConfig | None = None
    locator: str | None = None
    evaluations: list[Evaluation] = dataclasses.field(default_factory=list)

    def read(self) -> str | None:
        """The representation checkpoint the policy reads."""
        if self.representation is None:
            return self.policy.representation
        return str(Path(self.representation.out, LOCATED if self.locator else "last.pt"))

    def policy_stage(self) -> TrpoConfig:
        """The policy stage's settings, reading ``read()``."""
        return dataclasses.replace(self.policy, representation=self.read())

    def done(self, out: Path) -> bool:
        folder = Path(out, self.policy.out)
        return all((folder / evaluation.file()).exists() for evaluation in self.evaluations)


def ship_inputs(cells: dict[str, Pipeline]) -> tuple[dict[str, Pipeline], dict[str, str]]:
    """The cells with their inputs ready to travel. Tasks run in a temporary folder, maybe on another node,
    where the inputs must be at the same paths: an input given relative to the working directory (and not
    under a cell's folder) keeps its path and the task links it to where it is, so what a cell records
    names the user's path, not this machine's; other inputs become absolute. Returns the cells and the
    links (relative path: absolute path)."""
    links = {}

    def kept(path: str | None) -> str | None:
        if path is None:
            return None
        parts = Path(path).parts
        if Path(path).is_absolute() or ".." in parts or parts[0] in cells:  # (a cell's name: ambiguous there)
            return str(Path(path).resolve())
        links[str(Path(path))] = str(Path(path).resolve())
        return str(Path(path))

    shipped = {}
    for name, pipeline in cells.items():
        representation = pipeline.representation
        if representation is not None:
            representation = dataclasses.replace(representation, collection=kept(representation.collection))
        policy = pipeline.policy
        if pipeline.representation is None:
            policy = dataclasses.replace(policy, representation=kept(policy.representation))
        shipped[name] = dataclasses.replace(
            pipeline, policy=policy, representation=representation, locator=kept(pipeline.locator)
        )
    return shipped, links


def cpus_of(pipeline: Pipeline) -> int:
    """CPUs a cell's task holds: its policy's training environments."""
    return max(1, pipeline.policy.envs)


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _cell(item) -> tuple[dict[str, bytes], list[dict], str | None]:
    """One cell, a Ray task: its stages not yet done, in a temporary copy of the cell's folder. Returns the
    folder's files, a record per stage run, and the error that stopped the cell (None: none)."""
    import platform
    import resource
    import tempfile

    import ray
    import torch

    from vt_drake.learning.locator_training import attach_locator
    from vt_drake.learning.train import train
    from vt_drake.rl.evaluation import evaluate_policy, save_evaluations
    from vt_drake.rl.trpo import train_policy
    from vt_drake.scenario import load_scenario, with_clearance

    name, pipeline, links, files, began_run, deadline = item
    # The task holds cpus_of CPUs; Ray reuses worker processes, and a task before may have left torch at
    # one thread.
    torch.set_num_threads(cpus_of(pipeline))
    node = ray.get_runtime_context().get_node_id()[:12] if ray.is_initialized() else "local"
    stages, previous = [], os.getcwd()

    def record(stage, began):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # of the worker process, so far
        stages.append(
            {
                "row": name,
                "stage": stage,
                "began_s": round(time.time() - began_run - (time.perf_counter() - began), 1),  # the node's clock
                "wall_s": round(time.perf_counter() - began, 1),
                "node": node,
                "host": platform.node(),
                "cpus": cpus_of(pipeline),
                "worker_peak_rss_mb": round(peak),
            }
        )

    with tempfile.TemporaryDirectory(prefix="vt-pipeline-") as root:
        for file, data in files.items():
            path = Path(root, name, file)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        for link, target in links.items():  # the inputs, at the paths the user gave (see ship_inputs)
            Path(root, link).parent.mkdir(parents=True, exist_ok=True)
            Path(root, link).symlink_to(target)
        os.chdir(root)
        error = None
        try:
            if deadline is not None and time.time() >= deadline:
                return _files(Path(root, name)), stages, None  # a cell reached after the deadline starts nothing
            representation, policy = pipeline.representation, pipeline.policy_stage()
            if representation is not None and not (Path(representation.out) / "metrics.json").exists():
                began = time.perf_counter()
                train(representation, progress=False)
                record("representation", began)
            if representation is not None and pipeline.locator is not None and not Path(policy.representation).exists():
                attach_locator(Path(representation.out, "last.pt"), pipeline.locator, policy.representation)
            left = None if deadline is None else (deadline - time.time()) / 60
            if left is None or left > 0:
                began = time.perf_counter()
                curve = train_policy(policy, progress=False, max_minutes=left)
                record("policy", began)
                if curve and curve[-1]["episodes"] >= policy.episodes:  # else stopped by the deadline
                    for evaluation in pipeline.evaluations:
                        if (Path(policy.out) / evaluation.file()).exists():
                            continue
                        began = time.perf_counter()
                        scenario = load_scenario(evaluation.scenario)
                        if evaluation.clearance is not None:
                            scenario = with_clearance(scenario, evaluation.clearance)
                        by_set = {
                            seed: {
                                "unperturbed": evaluate_policy(
                                    Path(policy.out).resolve() / "policy.pt",
                                    scenario,
                                    evaluation.episodes,
                                    seed,
                                    evaluation.max_steps,
                                )
                            }
                            for seed in evaluation.seeds
                        }
                        save_evaluations(policy.out, evaluation.name, by_set, dataclasses.asdict(evaluation))
                        record("evaluation", began)
        except Exception as failure:  # the cell's work so far still goes back to the driver
            error = f"{type(failure).__name__}: {failure}"
        finally:
            os.chdir(previous)
        return _files(Path(root, name)), stages, error


def run_cells(
    out,
    cells: dict[str, Pipeline],
    links: dict[str, str],
    progress: bool = True,
    max_minutes: float | None = None,
    address: str | None = None,
) -> None:
    """Runs the stages left of ``cells`` (name: pipeline, ``ship_inputs``'s) in the run folder ``out``,
    one Ray task a cell (see the module docstring)."""
    from vt_drake.cluster import connect, run

    out = Path(out)
    todo = {name: pipeline for name, pipeline in cells.items() if not pipeline.done(out)}
    if not todo:
        return
    cpus = max(cpus_of(p) for p in todo.values())
    connect(address)
    began = time.time()
    deadline = None if max_minutes is None else began + 60 * max_minutes
    items = [
        (name, pipeline, links, _files(out / name) if (out / name).exists() else {}, began, deadline)
        for name, pipeline in todo.items()
    ]
    if progress:
        print(f"cells {', '.join(todo)}: one task each ({cpus} CPU)", flush=True)
    failed = {}
    for (name, _, _, before, _, _), (files, stages, error) in run(_cell, items, len(items), cpus):
        for file, data in files.items():  # only what changed: a finished stage's files keep their times
            if before.get(file) != data:
                path = out / name / file
                path.parent.mkdir(parents=True, exist_ok=True)
                path.with_name(path.name + ".partial").write_bytes(data)
                os.replace(path.with_name(path.name + ".partial"), path)
        if stages:
            append_csv(out / "stages.csv", stages)
        if progress:
            for stage in stages:
                print(f"[{name}] {stage['stage']}: {stage['wall_s']:.0f} s on {stage['node']}", flush=True)
        if error:
            failed[name] = error
    if failed:  # after every cell has returned and been written: nothing done is lost
        raise RuntimeError("cells failed: " + "; ".join(f"{name}: {error}" for name, error in failed.items()))
