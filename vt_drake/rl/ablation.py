"""The modality ablation of spec.md section 5: one representation and one policy per modality preset.

For each of Full, No vision, No haptics and No vision No haptics (the model's
``PRESETS``), the runner trains a representation with the masked model on the
same collection and budget, trains a TRPO policy on it with the same budget,
and evaluates the final policy (its mean action) on the same seeded episodes
of ``evaluation_max_steps``. The row ``state`` is the privileged-state oracle
(``policies.observation``): no representation, the same policy budget. Every
stage writes into ``out/<row>/`` and is skipped when its output is already
there; a policy stage stopped by ``max_minutes`` continues where it stopped,
so an interrupted run resumes (the same settings only: a folder that holds a
run with other settings is an error). At the end it writes the table
(``ablation.csv``: normalised reward, the four outcome shares, the training
episodes at which the periodic evaluation first completed 50 % and 80 %,
peak contact force and saturation) and the paper's two figures: training
curves per ablation (``training_curves.png``) and stacked bars of outcome
categories (``outcomes.png``).
"""

import dataclasses
import json
import os
import time
from pathlib import Path

import numpy as np

from vt_drake.learning.checkpoint import load_checkpoint
from vt_drake.learning.model import PRESETS
from vt_drake.learning.train import TRAIN_PRESETS, TrainConfig
from vt_drake.reporting import append_csv, pyplot, read_csv, write_csv
from vt_drake.rl.trpo import TRPO_PRESETS, TrpoConfig, plot_reward_curve
from vt_drake.systems.task_reward import OUTCOMES as ALL_OUTCOMES

OUTCOMES = list(ALL_OUTCOMES[:4])  # completed, inserted, touched, failed: every row has them


def outcome_columns(rows: list[dict]) -> list[str]:
    """The outcome columns of a table of evaluation rows: the four stages, and ``stopped`` when a row was
    evaluated under the protective stop (rows evaluated before it existed have no such key)."""
    return OUTCOMES + (["stopped"] if any("stopped" in row for row in rows) else [])


ORACLE = "state"
ROWS = (*PRESETS, ORACLE)
LABELS = {
    "full": "Full",
    "no_vision": "No vision",
    "no_haptics": "No haptics",
    "no_vision_no_haptics": "No vision No haptics",
    ORACLE: "Privileged state",
}


@dataclasses.dataclass
class AblationConfig:
    collection: str = "logs/dataset"
    out: str = "logs/ablation"
    modalities: list[str] = dataclasses.field(default_factory=lambda: list(ROWS))
    representation: TrainConfig = dataclasses.field(default_factory=lambda: TRAIN_PRESETS["quick"])
    policy: TrpoConfig = dataclasses.field(default_factory=lambda: TRPO_PRESETS["small"])
    evaluation_episodes: int = 50  # final evaluation: the mean action, seeds evaluation_seed + i
    evaluation_max_steps: int = 500  # the paper's episode length, whatever the training episodes' length
    evaluation_seed: int = 2 * 10**6
    # Rows whose representation was trained elsewhere (row: checkpoint; its modalities must be the row's),
    # e.g. the shipped Full one: they are not retrained.
    representations: dict[str, str] = dataclasses.field(default_factory=dict)
    # A checkpoint with a hole locator (vt-train-locator) to attach to every trained row's representation
    # (a given one must carry its own), for the representation_located observation (masked per row as the
    # encoder is); None: no locator.
    locator: str | None = None


ABLATION_PRESETS = {
    "paper": AblationConfig(representation=TRAIN_PRESETS["paper"], policy=TRPO_PRESETS["paper"]),
    # The shipped results' settings: representations as the shipped one (cpu preset), policies the zoo preset.
    "cpu": AblationConfig(
        representation=TRAIN_PRESETS["cpu"],
        policy=dataclasses.replace(TRPO_PRESETS["zoo"], observation="representation_located"),
        locator="models/pretrained/square-full/representation.pt",
    ),
    "small": AblationConfig(evaluation_episodes=20),
}


def first_reaching(curve: list[dict], share: float) -> float:
    """Training episodes at the first evaluation that completed at least ``share``; None: never."""
    return next((row["episodes"] for row in curve if row["completed"] >= share), None)


LOCATED = "located.pt"  # a row's representation with the ablation's locator attached


def stage_configs(config: AblationConfig, modalities: str) -> tuple[TrainConfig | None, TrpoConfig]:
    """A row's stage settings, with paths relative to the ablation folder (what a row task runs in)."""
    folder = Path(modalities)
    if modalities == ORACLE:
        return None, dataclasses.replace(
            config.policy, representation=None, observation=ORACLE, out=str(folder / "policy")
        )
    if modalities in config.representations:  # with a locator, it must carry one (checked in _inputs)
        given = config.representations[modalities]
        return None, dataclasses.replace(config.policy, representation=given, out=str(folder / "policy"))
    representation = dataclasses.replace(
        config.representation,
        collection=config.collection,
        out=str(folder / "representation"),
        model=dataclasses.replace(config.representation.model, modalities=modalities),
    )
    read = folder / "representation" / (LOCATED if config.locator else "last.pt")
    policy = dataclasses.replace(config.policy, representation=str(read), out=str(folder / "policy"))
    return representation, policy


def _inputs(config: AblationConfig) -> tuple[AblationConfig, dict[str, str]]:
    """The run's inputs for its row tasks, checked before anything runs. Row tasks run in a temporary
    folder, maybe on another node, where the inputs must be at the same absolute paths; a relative input
    (inside the working directory, not under a row's folder) keeps its path, and the task links it to
    where it is, so what a row records names the user's path, not this machine's. Returns the config
    with the other inputs absolute, and the links (relative path: absolute path)."""
    for modalities, given in config.representations.items():
        trained = load_checkpoint(given)[0].config.modalities
        if trained != modalities:
            raise ValueError(f"ablation representations[{modalities!r}]: {given} is a {trained!r} representation")
    trains = [m for m in config.modalities if m != ORACLE and m not in config.representations]
    if trains and not Path(config.collection, "manifest.jsonl").is_file():
        raise FileNotFoundError(f"ablation collection {config.collection}: no manifest.jsonl (vt-collect makes one)")
    given = {f"representations[{k!r}]": v for k, v in config.representations.items()}
    for name, path in {"locator": config.locator, **given}.items():
        if config.locator is not None and load_checkpoint(path)[0].locator is None:
            raise ValueError(f"ablation {name}: {path} has no hole locator (vt-train-locator makes one)")
    links = {}

    def kept(path: str) -> str:
        parts = Path(path).parts
        if Path(path).is_absolute() or ".." in parts or parts[0] in ROWS:
            return str(Path(path).resolve())
        links[str(Path(path))] = str(Path(path).resolve())
        return str(Path(path))

    config = dataclasses.replace(
        config,
        collection=kept(config.collection),
        representations={k: kept(v) for k, v in config.representations.items()},
        locator=None if config.locator is None else kept(config.locator),
    )
    return config, links


def _row_cpus(config: AblationConfig) -> int:
    """CPUs a row's task holds: its policy's training environments."""
    return max(1, config.policy.envs)


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _row(item) -> tuple[dict[str, bytes], list[dict], str | None]:
    """One row of the ablation, a Ray task: its stages not yet done (representation, policy, evaluation)
    in a temporary copy of the row's folder, which travels both ways with the task (no shared file
    system). Returns the row folder's files, a record per stage run (wall time, node, memory), and the
    error that stopped the row (None: none): a failed row still returns what it had done."""
    import platform
    import resource
    import tempfile

    import ray
    import torch

    from vt_drake.learning.locator_training import attach_locator
    from vt_drake.learning.train import train
    from vt_drake.rl.evaluation import evaluate_policy
    from vt_drake.rl.trpo import train_policy
    from vt_drake.scenario import load_scenario

    config, links, modalities, files, began_run, deadline = item
    # The task holds _row_cpus CPUs; Ray reuses worker processes, and a task before may have left torch at
    # one thread (the No vision representation stage then ran on one thread, 11 min an epoch).
    torch.set_num_threads(_row_cpus(config))
    representation, policy = stage_configs(config, modalities)
    node = ray.get_runtime_context().get_node_id()[:12] if ray.is_initialized() else "local"
    stages, previous = [], os.getcwd()

    def record(stage, began):
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # of the worker process, so far
        stages.append(
            {
                "row": modalities,
                "stage": stage,
                "began_s": round(time.time() - began_run - (time.perf_counter() - began), 1),  # the node's clock
                "wall_s": round(time.perf_counter() - began, 1),
                "node": node,
                "host": platform.node(),
                "cpus": _row_cpus(config),
                "worker_peak_rss_mb": round(peak),
            }
        )

    with tempfile.TemporaryDirectory(prefix="vt-ablation-") as root:
        for name, data in files.items():
            path = Path(root, modalities, name)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
        for name, target in links.items():  # the inputs, at the paths the user gave (see _inputs)
            Path(root, name).parent.mkdir(parents=True, exist_ok=True)
            Path(root, name).symlink_to(target)
        os.chdir(root)
        error = None
        try:
            if deadline is not None and time.time() >= deadline:
                return _files(Path(root, modalities)), stages, None  # a row reached after the deadline starts nothing
            if representation is not None and not (Path(representation.out) / "metrics.json").exists():
                began = time.perf_counter()
                train(representation, progress=False)
                record("representation", began)
            if representation is not None and config.locator is not None and not Path(policy.representation).exists():
                attach_locator(Path(representation.out, "last.pt"), config.locator, policy.representation)
            evaluation_file = Path(policy.out) / "evaluation.json"
            left = None if deadline is None else (deadline - time.time()) / 60
            if left is None or left > 0:
                began = time.perf_counter()
                curve = train_policy(policy, progress=False, max_minutes=left)
                record("policy", began)
                if curve and curve[-1]["episodes"] >= policy.episodes:  # else stopped by the deadline
                    began = time.perf_counter()
                    result = evaluate_policy(
                        Path(policy.out).resolve() / "policy.pt",
                        load_scenario(policy.scenario),
                        config.evaluation_episodes,
                        config.evaluation_seed,
                        config.evaluation_max_steps,
                    )
                    evaluation_file.write_text(json.dumps(result, indent=1))
                    record("evaluation", began)
        except Exception as failure:  # the row's work so far still goes back to the driver
            error = f"{type(failure).__name__}: {failure}"
        finally:
            os.chdir(previous)
        return _files(Path(root, modalities)), stages, error


def run_ablation(
    config: AblationConfig, progress: bool = True, max_minutes: float | None = None, address: str | None = None
) -> list[dict]:
    """Trains and evaluates every ablation (resuming what is done); returns the table's rows, those done.

    Each row not yet evaluated is one Ray task of ``policy.envs`` CPUs (``vt_drake.cluster``: this
    machine, or the cluster at ``address``), all rows at once as far as the CPUs go; the driver alone
    writes the folder: each row's files as its task returns them, and ``stages.csv``, a line per stage
    run (when it began, s after the run's start; its wall time; node and host; CPUs; the worker's peak
    memory). With ``max_minutes`` a row's policy stage stops
    that long after the run began (the rerun continues it), and a row reached after that starts nothing (a
    representation stage, once begun, runs to its end); rows not finished are left out of the table."""
    from vt_drake.cluster import connect, run

    unknown = sorted(set(config.modalities) - set(ROWS))
    if unknown:
        raise ValueError(f"ablation modalities {unknown}: expected some of {sorted(ROWS)}")
    out = Path(config.out)
    inputs, links = _inputs(config)  # bad inputs are named before anything is written
    out.mkdir(parents=True, exist_ok=True)
    saved, wanted = out / "config.json", json.loads(json.dumps(dataclasses.asdict(config)))
    if saved.exists():  # the same settings; rows (modalities) may be added or left out, they are independent
        before = json.loads(saved.read_text())
        changed = sorted(k for k, v in before.items() if wanted.get(k) != v and k not in ("modalities", "out"))
        if changed:
            settings = ", ".join(changed)
            raise ValueError(f"{out}: holds an ablation run with other settings ({settings}); use another --out")
    saved.write_text(json.dumps(wanted, indent=1))

    def evaluated(modalities):
        return out / stage_configs(config, modalities)[1].out / "evaluation.json"

    todo = [m for m in config.modalities if not evaluated(m).exists()]
    if todo:
        cpus = _row_cpus(config)
        connect(address)
        began = time.time()
        deadline = None if max_minutes is None else began + 60 * max_minutes
        items = [(inputs, links, m, _files(out / m) if (out / m).exists() else {}, began, deadline) for m in todo]
        if progress:
            print(f"rows {', '.join(todo)}: one task each ({cpus} CPU)", flush=True)
        failed = {}
        for (_, _, modalities, before, _, _), (files, stages, error) in run(_row, items, len(items), cpus):
            for name, data in files.items():  # only what changed: a finished stage's files keep their times
                if before.get(name) != data:
                    path = out / modalities / name
                    path.parent.mkdir(parents=True, exist_ok=True)
                    path.with_name(path.name + ".partial").write_bytes(data)
                    os.replace(path.with_name(path.name + ".partial"), path)
            if stages:
                append_csv(out / "stages.csv", stages)
            if progress:
                for stage in stages:
                    print(f"[{modalities}] {stage['stage']}: {stage['wall_s']:.0f} s on {stage['node']}", flush=True)
            if error:
                failed[modalities] = error
        if failed:  # after every row has returned and been written: nothing done is lost
            raise RuntimeError("ablation rows failed: " + "; ".join(f"{m}: {e}" for m, e in failed.items()))
    rows, curves = [], {}
    for modalities in config.modalities:
        if not evaluated(modalities).exists():
            continue
        result = json.loads(evaluated(modalities).read_text())
        curve = read_csv(evaluated(modalities).parent / "curve.csv")
        rows.append(
            {
                "modalities": modalities,
                "episodes": config.evaluation_episodes,
                **{k: v for k, v in result.items() if k != "per_episode"},  # per episode: evaluation.json
                "episodes_to_50": first_reaching(curve, 0.5),
                "episodes_to_80": first_reaching(curve, 0.8),
            }
        )
        curves[modalities] = curve
        if progress:
            print(f"[{modalities}] " + ", ".join(f"{k} {result[k]:.0%}" for k in outcome_columns([result])), flush=True)
    if not rows:
        return rows
    write_csv(out / "ablation.csv", rows)
    training_curves_figure(curves, out / "training_curves.png")
    outcomes_figure(rows, out / "outcomes.png")
    return rows


def training_curves_figure(curves: dict[str, list[dict]], path) -> None:
    """Normalised evaluation reward (mean ± std) vs training episodes, one line per ablation."""
    plt = pyplot()
    figure, axis = plt.subplots(figsize=(6, 3.8))
    for modalities, curve in curves.items():
        plot_reward_curve(axis, curve, LABELS[modalities])
    axis.set_xlabel("training episodes")
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)


def outcomes_figure(rows: list[dict], path, labels: list[str] | None = None) -> None:
    """Stacked bars: the share of final evaluation episodes in each outcome category, per ablation (or per
    ``labels``, a bar's name each)."""
    plt = pyplot()
    figure, axis = plt.subplots(figsize=(max(6, 0.8 * len(rows)) + 1.2, 3.8))
    x = np.arange(len(rows))
    bottom = np.zeros(len(rows))
    for outcome in outcome_columns(rows):
        share = np.array([row.get(outcome, 0.0) for row in rows])
        axis.bar(x, share, bottom=bottom, label=outcome)
        bottom += share
    axis.set_xticks(x, labels or [LABELS[row["modalities"]] for row in rows], fontsize=8)
    axis.set_ylabel("share of episodes")
    axis.set_ylim(0, 1)
    axis.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1))  # beside the bars, never over one
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
