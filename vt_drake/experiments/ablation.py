"""The modality ablation of spec.md section 5: a sweep of the pipeline (``experiments.pipeline``) over
modality rows and training seeds.

For each of Full, No vision, No haptics and No vision No haptics (the model's ``PRESETS``), a
representation is trained with the masked model on the same collection and budget (or given, trained
elsewhere), a TRPO policy on it with the same budget, and the final policy (its mean action) is
evaluated on the same seeded episodes of ``evaluation_max_steps``. Row ``state`` is the
privileged-state oracle (``policies.observation``: no representation); row ``locator`` the hole
locator alone (observation ``located``: the tip from the located hole, its velocity, F/T; no z) with
``locator``'s checkpoint. Cells are ``out/<row>/`` (a row's training seeds listed in ``seeds``:
``out/<row>-seed<S>/``), each one pipeline; rerunning continues what is not done, with the same
settings only (a folder that holds a run with other settings is an error; rows and seeds may be added).

The table (``ablation.csv``) and figures: with one evaluation seed set and no extra clearances (the
paper's table), a line per row (normalised reward, the outcome shares, the training episodes at which
the periodic evaluation first completed 50 % and 80 %, peak contact force and saturation), the training
curves (``training_curves.png``) and stacked outcome bars (``outcomes.png``). With ``evaluation_sets``
seed sets (first seeds ``evaluation_seed + k·10⁶``) or ``clearances``, a line per cell and clearance
(its sets pooled, each set's completed share beside) and a line per row and clearance pooled over its
training seeds (``seed`` "pooled"), each share with its 95 % interval over episodes, and
``outcomes.png`` of the pooled lines. ``protocol`` (a name of ``rl.evaluation.PROTOCOLS``) takes the seed
sets, episodes and length from the evaluation protocol instead: ``report`` for a table.
"""

import dataclasses
import json
from pathlib import Path
from typing import ClassVar

import numpy as np

from vt_drake.experiments.figures import outcome_columns, outcomes_figure, training_curves_figure
from vt_drake.experiments.pipeline import Evaluation, Pipeline, run_cells, ship_inputs
from vt_drake.learning.checkpoint import load_checkpoint
from vt_drake.learning.model import PRESETS
from vt_drake.learning.train import TrainConfig
from vt_drake.reporting import read_csv, write_csv, write_text
from vt_drake.rl.evaluation import PROTOCOLS, evaluation_name, pool, t_interval
from vt_drake.rl.trpo import TrpoConfig
from vt_drake.run_config import COUNT, POSITIVE, SEED, check_limits, guard_run, load_presets

ORACLE, LOCATOR = "state", "locator"
ROWS = (*PRESETS, LOCATOR, ORACLE)
LABELS = {
    "full": "Full",
    "no_vision": "No vision",
    "no_haptics": "No haptics",
    "no_vision_no_haptics": "No vision No haptics",
    LOCATOR: "Locator alone",
    ORACLE: "Privileged state",
}
SET_SPACING = 10**6  # first seeds of the evaluation seed sets: evaluation_seed + k·SET_SPACING


@dataclasses.dataclass
class AblationConfig:
    collection: str = "logs/dataset"
    out: str = "logs/ablation"
    modalities: list[str] = dataclasses.field(default_factory=lambda: [*PRESETS, ORACLE])  # rows (ROWS)
    representation: TrainConfig = dataclasses.field(default_factory=TrainConfig)
    policy: TrpoConfig = dataclasses.field(default_factory=TrpoConfig)
    evaluation_episodes: int = 50  # final evaluation: the mean action, seeds evaluation_seed + i
    evaluation_max_steps: int = 500  # the paper's episode length, whatever the training episodes' length
    evaluation_seed: int = 2 * 10**6
    # Rows whose representation was trained elsewhere (row: checkpoint; its modalities must be the row's),
    # e.g. the shipped Full one: they are not retrained.
    representations: dict[str, str] = dataclasses.field(default_factory=dict)
    # A checkpoint with a hole locator (vt-train-locator) to attach to every trained row's representation
    # (a given one must carry its own), for the representation_located observation (masked per row as the
    # encoder is), and the locator row's; None: no locator.
    locator: str | None = None
    # Training seeds per row (row: seeds; folders <row>-seed<S>); a row not listed: the policy's seed,
    # folder <row>.
    seeds: dict[str, list[int]] = dataclasses.field(default_factory=dict)
    evaluation_sets: int = 1  # seed sets of evaluation_episodes each, pooled
    clearances: list[float] = dataclasses.field(default_factory=list)  # m: evaluated too, beside the scenario's
    evaluation_scenario: str | None = None  # None: the policy's (training) scenario
    # A name of rl.evaluation.PROTOCOLS (report: the tables' three sets; validation: the set recipes are chosen
    # on): its seed sets, episodes and length in place of the four evaluation_* settings above, its files
    # named as vt-evaluate --protocol names them; None: those settings (the runs before the protocol).
    protocol: str | None = None

    LIMITS: ClassVar[dict] = {
        **dict.fromkeys(("evaluation_episodes", "evaluation_max_steps", "evaluation_sets"), COUNT),
        **dict.fromkeys(("evaluation_seed", "seeds"), SEED),
        "clearances": POSITIVE,
        "modalities": ROWS,
        "protocol": tuple(PROTOCOLS),
    }


ABLATION_PRESETS = load_presets(AblationConfig, "ablation")  # paper, cpu, safety, small (vt_drake/presets.yaml)


def first_reaching(curve: list[dict], share: float) -> float:
    """Training episodes at the first evaluation that completed at least ``share``; None: never."""
    return next((row["episodes"] for row in curve if row["completed"] >= share), None)


def _paper_table(config: AblationConfig) -> bool:
    return config.protocol is None and config.evaluation_sets == 1 and not config.clearances


def _check_protocol(config: AblationConfig) -> None:
    """A protocol sets the seeds, episodes and length: the evaluation_* settings beside it must be left alone."""
    if config.protocol is None:
        return
    defaults = AblationConfig()
    for name in ("evaluation_episodes", "evaluation_max_steps", "evaluation_seed", "evaluation_sets"):
        if getattr(config, name) != getattr(defaults, name):
            raise ValueError(f"ablation {name}: set by protocol {config.protocol!r}; leave it out")


def _evaluations(config: AblationConfig) -> list[Evaluation]:
    scenario = config.evaluation_scenario or config.policy.scenario
    if config.protocol is not None:
        protocol = PROTOCOLS[config.protocol]
        seeds, episodes, steps = list(protocol.seeds), protocol.episodes, protocol.max_steps
    else:
        seeds = [config.evaluation_seed + k * SET_SPACING for k in range(config.evaluation_sets)]
        episodes, steps = config.evaluation_episodes, config.evaluation_max_steps
    if _paper_table(config):
        return [Evaluation("evaluation", scenario, episodes, seeds, steps)]
    return [
        Evaluation(
            evaluation_name("policy", episodes, clearance=clearance, protocol=config.protocol),
            scenario,
            episodes,
            seeds,
            steps,
            clearance,
        )
        for clearance in [None, *config.clearances]
    ]


def cells(config: AblationConfig) -> dict[str, tuple[str, int, Pipeline]]:
    """The ablation's cells (folder: row, training seed, pipeline), paths relative to ``config.out``."""
    found = {}
    for row in config.modalities:
        seeds = config.seeds.get(row)
        for name, seed in [(row, config.policy.seed)] if seeds is None else [(f"{row}-seed{s}", s) for s in seeds]:
            policy = dataclasses.replace(config.policy, seed=seed, out=str(Path(name, "policy")))
            if row == ORACLE:
                pipeline = Pipeline(dataclasses.replace(policy, representation=None, observation=ORACLE))
            elif row == LOCATOR:
                pipeline = Pipeline(dataclasses.replace(policy, representation=config.locator, observation="located"))
            elif row in config.representations:
                pipeline = Pipeline(dataclasses.replace(policy, representation=config.representations[row]))
            else:
                representation = dataclasses.replace(
                    config.representation,
                    collection=config.collection,
                    out=str(Path(name, "representation")),
                    model=dataclasses.replace(config.representation.model, modalities=row),
                )
                pipeline = Pipeline(policy, representation, config.locator)
            found[name] = (row, seed, dataclasses.replace(pipeline, evaluations=_evaluations(config)))
    return found


def table_config(config: AblationConfig) -> AblationConfig:
    """``config`` with every row and training seed whose cell folder ``config.out`` holds, rows in ``ROWS``
    order: the table covers the cells that runs of other rows or seeds left beside this one (a folder holds
    one run's settings, ``guard_run``), whichever of them ran last."""
    rows, seeds = dict.fromkeys(config.modalities), {row: set(s) for row, s in config.seeds.items()}
    folders = [path.name for path in Path(config.out).iterdir() if path.is_dir()] if Path(config.out).is_dir() else []
    for name in folders:
        row, _, seed = name.partition("-seed")
        if row in ROWS and seed.isdigit():
            rows[row] = None
            seeds.setdefault(row, set()).add(int(seed))
        elif name in ROWS and name not in seeds:
            rows[name] = None
    ordered = [row for row in ROWS if row in rows]
    return dataclasses.replace(config, modalities=ordered, seeds={row: sorted(s) for row, s in seeds.items()})


def _check_inputs(config: AblationConfig, todo: dict[str, tuple[str, int, Pipeline]]) -> None:
    """The inputs of the cells with work left, named if wrong before anything runs."""
    rows = {row for row, _, _ in todo.values()}
    for row, given in config.representations.items():
        if row not in rows:
            continue
        trained = load_checkpoint(given)[0].config.modalities
        if trained != row:
            raise ValueError(f"ablation representations[{row!r}]: {given} is a {trained!r} representation")
    if any(pipeline.representation is not None for _, _, pipeline in todo.values()):
        if not Path(config.collection, "manifest.jsonl").is_file():
            raise FileNotFoundError(
                f"ablation collection {config.collection}: no manifest.jsonl (vt-collect makes one)"
            )
    if LOCATOR in rows and config.locator is None:
        raise ValueError("ablation row 'locator' needs a locator checkpoint (ablation locator)")
    given = {f"representations[{k!r}]": v for k, v in config.representations.items() if k in rows}
    for name, path in {"locator": config.locator, **given}.items():
        if config.locator is not None and load_checkpoint(path)[0].locator is None:
            raise ValueError(f"ablation {name}: {path} has no hole locator (vt-train-locator makes one)")


def run_ablation(
    config: AblationConfig, progress: bool = True, max_minutes: float | None = None, address: str | None = None
) -> list[dict]:
    """Trains and evaluates every cell (resuming what is done; ``pipeline.run_cells``: one Ray task of
    ``policy.envs`` CPUs a cell, ``stages.csv``); returns the table's lines, those done. With
    ``max_minutes`` a cell's policy stage stops that long after the run began (the rerun continues it), and
    a cell reached after that starts nothing; cells not finished are left out of the table."""
    check_limits(config)  # before cells() reads the rows
    _check_protocol(config)
    out = Path(config.out)
    every = cells(config)
    todo = {name: cell for name, cell in every.items() if not cell[2].done(out)}
    _check_inputs(config, todo)  # bad inputs are named before anything is written
    guard_run(out, config, "ablation", {"modalities", "seeds", "out"})
    shipped, links = ship_inputs({name: pipeline for name, (_, _, pipeline) in todo.items()})
    run_cells(out, shipped, links, progress, max_minutes, address)
    table = table_config(config)
    done = {name: cell for name, cell in cells(table).items() if cell[2].done(out)}
    lines = _paper_lines(table, done) if _paper_table(table) else _pooled_lines(table, done)
    if progress:
        for line in lines:
            shares = ", ".join(f"{k} {line[k]:.0%}" for k in outcome_columns([line]))
            print(f"[{line['modalities']} {line.get('seed', '')} {line.get('clearance_mm', '')}] {shares}", flush=True)
    return lines


def _result(path: Path) -> dict:
    """An evaluation file's summary (no episode list, nor what made it)."""
    return {k: v for k, v in json.loads(path.read_text()).items() if k not in ("per_episode", "args", "perturbed")}


def _paper_lines(config: AblationConfig, done: dict) -> list[dict]:
    lines, curves = [], {}
    for row, _, pipeline in done.values():
        policy = Path(config.out, pipeline.policy.out)
        curve = read_csv(policy / "curve.csv")
        lines.append(
            {
                "modalities": row,
                "episodes": config.evaluation_episodes,
                **_result(policy / "evaluation.json"),  # per episode: evaluation.json
                "episodes_to_50": first_reaching(curve, 0.5),
                "episodes_to_80": first_reaching(curve, 0.8),
            }
        )
        curves[row] = curve
    if lines:
        out = Path(config.out)
        if write_csv(out / "ablation.csv", lines) or not (out / "outcomes.png").exists():
            training_curves_figure(curves, out / "training_curves.png", LABELS)
            outcomes_figure(lines, out / "outcomes.png", [LABELS[line["modalities"]] for line in lines])
    return lines


def _line(row: str, seed, clearance_mm: float, result: dict) -> dict:
    outcomes = outcome_columns([result])
    return {
        "modalities": row,
        "seed": seed,
        "clearance_mm": clearance_mm,
        "episodes": result["episodes"],
        "normalized_reward_mean": result["normalized_reward_mean"],
        **{o: result[o] for o in outcomes},
        **{f"{o}_{end}": result[f"{o}_interval"][i] for o in ("completed", "stopped") for i, end in enumerate("lh")},
        "sets_completed": "/".join(f"{s['completed']:.2f}" for s in result["sets"]),
        **{k: result[k] for k in ("peak_contact_force_median", "peak_contact_force_max", "saturation_share")},
        "completion_steps_mean": result["completion_steps_mean"],
    }


def _pooled_lines(config: AblationConfig, done: dict) -> list[dict]:
    """A line per cell and clearance (its sets pooled), and per row and clearance over its seeds."""
    from vt_drake.scenario import load_scenario

    lines, pooled_lines = [], []
    default_mm = load_scenario(config.evaluation_scenario or config.policy.scenario).peg.clearance * 1000
    for evaluation in _evaluations(config):
        mm = default_mm if evaluation.clearance is None else evaluation.clearance * 1000
        for row in config.modalities:
            results, shares = [], []
            for cell_row, seed, pipeline in done.values():
                if cell_row == row:
                    result = json.loads(Path(config.out, pipeline.policy.out, evaluation.file()).read_text())
                    results.append(result)
                    lines.append(_line(row, seed, mm, result if "sets" in result else pool([result])))
                    shares.append(lines[-1]["completed"])
            if len(results) > 1:
                over_seeds = dict(zip(("completed_seeds_l", "completed_seeds_h"), t_interval(shares), strict=True))
                pooled_lines.append(_line(row, "pooled", mm, pool(results)) | over_seeds)
    if lines:
        out = Path(config.out)
        shown = _summary(pooled_lines, lines)
        written = write_text(out / "ablation.md", markdown_table(shown, lines))
        if write_csv(out / "ablation.csv", pooled_lines + lines) or written or not (out / "outcomes.png").exists():
            labels = [f"{LABELS[line['modalities']]}\n{line['clearance_mm']:g} mm" for line in shown]
            outcomes_figure(shown, out / "outcomes.png", labels)
    return pooled_lines + lines


def _summary(pooled_lines: list[dict], lines: list[dict]) -> list[dict]:
    """A line per row and clearance, in the lines' order: pooled over its seeds, or its one seed's."""
    pooled = {(line["modalities"], line["clearance_mm"]): line for line in pooled_lines}
    summary = {}
    for line in lines:
        key = (line["modalities"], line["clearance_mm"])
        summary.setdefault(key, pooled.get(key, line))
    return list(summary.values())


def markdown_table(summary: list[dict], lines: list[dict]) -> str:
    """The ablation's table (``ablation.md``): a line per row and clearance (``_summary``), each seed's
    completed share beside it, counts of episodes with the 95 % interval over episodes and (two seeds or
    more) the 95 % t-interval of the seeds' mean share over training seeds, protective stops, touched and
    failed, and the peak contact force's median and largest value."""
    rows = [
        "| row | hole | seeds (completed each) | completed (95 % interval over episodes) "
        "| over training seeds: mean (95 % t-interval) | stopped | touched / failed | peak force median / max |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for line in summary:
        key = (line["modalities"], line["clearance_mm"])
        seeds = [other for other in lines if (other["modalities"], other["clearance_mm"]) == key]
        n = line["episodes"]
        count = {o: round(line.get(o, 0.0) * n) for o in ("completed", "stopped", "touched", "failed")}
        each = ", ".join(str(other["seed"]) for other in seeds)
        shares = ", ".join(f"{other['completed']:.0%}" for other in seeds)
        over = "—"
        if "completed_seeds_l" in line:
            mean = np.mean([other["completed"] for other in seeds])
            over = f"{mean:.0%} ({line['completed_seeds_l']:.0%}-{line['completed_seeds_h']:.0%})"
        rows.append(
            f"| {LABELS[line['modalities']]} | {line['clearance_mm']:g} mm | {each} ({shares}) "
            f"| {count['completed']}/{n} ({line['completed_l']:.0%}-{line['completed_h']:.0%}) | {over} "
            f"| {count['stopped']} "
            f"| {count['touched']} / {count['failed']} "
            f"| {line['peak_contact_force_median']:.0f} / {line['peak_contact_force_max']:.0f} N |"
        )
    return "\n".join(rows) + "\n"
