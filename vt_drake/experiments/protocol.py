"""The protocol's table: every policy of the tables under the one evaluation protocol (``rl.evaluation``).

``python -m vt_drake.experiments.protocol`` writes ``results/protocol/table.md`` and ``table.json`` from the
committed evaluations that ``results/protocol/evaluate.sh`` makes (``results/protocol/<run>/``): per row
(a policy, its training seeds), hole and action mode, each training seed's completed share, the pooled
counts with the Wilson interval over episodes and the t-interval over training seeds, the stops (and how
many came after completing), the peak contact force, and two figures that say what the protocol changed:
the same episodes with a 1 s hold (``rl.evaluation.held``: a stop later than 1 s after the completion
unseen, as before the protocol) and the row's committed figure from before the protocol (the sets of
2-4 x 10^6, which recipes were chosen on, 1 s hold). A row not yet evaluated is listed as such.
"""

import dataclasses
import json
from pathlib import Path

from vt_drake.rl.evaluation import held, pool_training_seeds

ROOT = Path(__file__).resolve().parents[2]
SAFETY = "results/safety"
HOLE = "results/hole/policy-zhole-head-lead-slow8"


def _sets(folder: str, stem: str, suffix: str = "") -> str:
    return ",".join(f"{folder}/{stem}.evaluation-mean-50{suffix}-seed{s}.json" for s in (2000000, 3000000, 4000000))


def _hole(folder: str) -> dict:
    three = ",".join(f"{folder}/clone.evaluation-mean-50{s}.json" for s in ("", "-seeds3000000", "-seeds4000000"))
    return {"": three, "-1mm": f"{folder}/clone.evaluation-mean-50-1mm.json"}


def _cell(name: str) -> dict:
    folder = f"{SAFETY}/ablation/{name}/policy"
    return {"": f"{folder}/policy.evaluation-mean-50.json", "-1mm": f"{folder}/policy.evaluation-mean-50-1mm.json"}


@dataclasses.dataclass(frozen=True)
class Row:
    label: str
    runs: tuple[str, ...]  # folders under results/protocol, one per training seed
    stem: str  # the evaluated checkpoint's stem (or the policy's name)
    before: tuple[dict, ...] = ()  # per training seed: hole suffix ("", "-1mm") -> its old files, comma-joined


def _ablation(label: str, cell: str, seeds) -> Row:
    runs = tuple(f"ablation-{cell}-seed{s}" for s in seeds)
    return Row(label, runs, "policy", tuple(_cell(f"{cell}-seed{s}") for s in seeds))


ROWS = (
    Row(
        "shipped locator policy (`learned-locator`: z + render-trained locator, DAgger clone)",
        ("shipped",),
        "policy",
        (
            {
                "": _sets(f"{SAFETY}/full-dagger-clone", "clone"),
                "-1mm": _sets(f"{SAFETY}/full-dagger-clone", "clone", "-1mm"),
            },
        ),
    ),
    Row(
        "oracle (the plant's state, DAgger clone)",
        ("oracle",),
        "clone",
        (
            {
                "": _sets(f"{SAFETY}/oracle-dagger-clone", "clone"),
                "-1mm": _sets(f"{SAFETY}/oracle-dagger-clone", "clone", "-1mm"),
            },
        ),
    ),
    Row(
        "heuristic (told the hole)",
        ("heuristic",),
        "heuristic",
        (
            {
                "": _sets(f"{SAFETY}/heuristic-held-out", "heuristic"),
                "-1mm": _sets(f"{SAFETY}/heuristic-held-out", "heuristic", "-1mm"),
            },
        ),
    ),
    Row(
        "z's hole head + lead, slowing teacher (no locator; DAgger clone)",
        tuple(f"hole-head-lead-seed{s}" for s in (0, 1, 2)),
        "policy",
        tuple(_hole(HOLE + s) for s in ("", "-seed1", "-seed2")),
    ),
    Row(
        "self-supervised (`learned`: z's hole head, a teacher on its hole searching by touch; DAgger clone)",
        tuple(f"self-supervised-seed{s}" for s in (0, 1, 2)),
        "policy",
    ),
    _ablation("ablation: Full", "full", (0, 1, 2)),
    _ablation("ablation: No haptics", "no_haptics", (0, 1, 2)),
    _ablation("ablation: Locator alone (no z)", "locator", (0, 1)),
    _ablation("ablation: Privileged state", "state", (0, 1)),
    _ablation("ablation: No vision", "no_vision", (0, 1)),
    _ablation("ablation: No vision No haptics", "no_vision_no_haptics", (0, 1)),
)
HOLES = {"": "2 mm", "-1mm": "1 mm"}


def _load(paths: str) -> list[dict]:
    return [json.loads((ROOT / path).read_text()) for path in paths.split(",")]


def row_result(row: Row, suffix: str, mode: str, root: Path = ROOT) -> dict | None:
    """The row's pooled figures for one hole (``HOLES`` key) and mode (``mean``, ``stochastic``); None when
    some training seed is not evaluated yet."""
    files = [root / "results/protocol" / run / f"{row.stem}.report-{mode}{suffix}-pooled.json" for run in row.runs]
    if not all(f.exists() for f in files):
        return None
    pooled = pool_training_seeds({run: [json.loads(f.read_text())] for run, f in zip(row.runs, files, strict=True)})
    episodes = pooled["per_episode"]
    result = {
        "row": row.label,
        "hole": HOLES[suffix],
        "mode": mode,
        **{k: pooled[k] for k in ("episodes", "completed_interval", "stopped_interval", "stopped_stages")},
        "completed": sum(e["outcome"] == "completed" for e in episodes),
        "stopped": sum(e["outcome"] == "stopped" for e in episodes),
        "training_seeds": pooled["training_seeds"],
        "peak_contact_force_median": pooled["peak_contact_force_median"],
        "peak_contact_force_max": pooled["peak_contact_force_max"],
        # None where a stop after completing has no completion time in its record (made before records had it).
        "completed_with_1s_hold": None
        if any(e["outcome"] == "stopped" and e["stage"] == "completed" and "completion_time" not in e for e in episodes)
        else sum(held(e, 1.0) == "completed" for e in episodes),
    }
    if mode == "mean" and row.before and all(suffix in b for b in row.before):
        old = pool_training_seeds({i: _load(b[suffix]) for i, b in enumerate(row.before)})
        result["before_protocol"] = {
            "episodes": old["episodes"],
            "completed": sum(e["outcome"] == "completed" for e in old["per_episode"]),
            "stopped": sum(e["outcome"] == "stopped" for e in old["per_episode"]),
        }
    return result


def _percent(interval) -> str:
    return "—" if interval is None else f"{interval[0]:.0%}-{interval[1]:.0%}"


def markdown(results: list[dict], pending: list[str]) -> str:
    lines = [
        "| row | hole | mode | completed, each training seed | **completed** (over episodes; over seeds) "
        "| stopped (after completing) | completed with a 1 s hold, same episodes "
        "| before the protocol (sets 2-4 x 10^6, 1 s hold): completed, stopped | peak force median / max |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        seeds = r["training_seeds"]
        each = ", ".join(f"{s['completed']:.0%}" for s in seeds["seeds"].values())
        before = r.get("before_protocol")
        old = "—" if before is None else f"{before['completed']}/{before['episodes']}, {before['stopped']}"
        short = "—" if r["completed_with_1s_hold"] is None else r["completed_with_1s_hold"]
        lines.append(
            f"| {r['row']} | {r['hole']} | {r['mode']} | {each} | **{r['completed']}/{r['episodes']}** "
            f"({_percent(r['completed_interval'])}; {_percent(seeds['completed']['t_interval'])}) "
            f"| {r['stopped']} ({r['stopped_stages'].get('completed', 0)}) | {short} "
            f"| {old} | {r['peak_contact_force_median']:.0f} / {r['peak_contact_force_max']:.0f} N |"
        )
    lines += [f"| {p} | | | not yet evaluated | | | | | |" for p in pending]
    return "\n".join(lines) + "\n"


BEGIN, END = "<!-- protocol table: python -m vt_drake.experiments.protocol -->", "<!-- end of the protocol table -->"
PAGES = ("results/README.md", "results/protocol/README.md")  # the pages that show the table, between the markers


def show_table(text: str, page: Path) -> None:
    """Puts ``text`` (the table) between the markers of ``page``."""
    content = page.read_text()
    head, rest = content.split(BEGIN, 1)
    page.write_text(f"{head}{BEGIN}\n{text}{END}{rest.split(END, 1)[1]}")


def write_table(out: Path = ROOT / "results/protocol", root: Path = ROOT) -> tuple[list[dict], list[str]]:
    """Writes ``table.md`` and ``table.json`` in ``out`` (and the table into ``PAGES`` when ``out`` is the
    committed folder); returns (results, the rows still pending)."""
    results, pending = [], []
    for mode in ("mean", "stochastic"):
        for row in ROWS:
            for suffix, hole in HOLES.items():
                result = row_result(row, suffix, mode, root)
                if result is not None:
                    results.append(result)
                elif mode == "mean":
                    pending.append(f"{row.label}, {hole}")
    out.mkdir(parents=True, exist_ok=True)
    text = markdown(results, pending)
    (out / "table.md").write_text(text)
    (out / "table.json").write_text(json.dumps(results, indent=1))
    if out == root / "results/protocol":
        for page in PAGES:
            show_table(text, root / page)
    return results, pending


if __name__ == "__main__":
    results, pending = write_table()
    print(markdown(results, pending))
