"""The experiments' figures: training curves per row, and stacked bars of outcome categories."""

import numpy as np

from vt_drake.reporting import pyplot
from vt_drake.rl.trpo import plot_reward_curve
from vt_drake.systems.task_reward import OUTCOMES as ALL_OUTCOMES

OUTCOMES = list(ALL_OUTCOMES[:4])  # completed, inserted, touched, failed: every row has them


def outcome_columns(rows: list[dict]) -> list[str]:
    """The outcome columns of a table of evaluation rows: the four stages, and ``stopped`` when a row was
    evaluated under the protective stop (rows evaluated before it existed have no such key)."""
    return OUTCOMES + (["stopped"] if any("stopped" in row for row in rows) else [])


def training_curves_figure(curves: dict[str, list[dict]], path, labels: dict[str, str]) -> None:
    """Normalised evaluation reward (mean ± std) vs training episodes, one line per row (``labels``)."""
    plt = pyplot()
    figure, axis = plt.subplots(figsize=(6, 3.8))
    for row, curve in curves.items():
        plot_reward_curve(axis, curve, labels[row])
    axis.set_xlabel("training episodes")
    axis.grid(alpha=0.3)
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)


def outcomes_figure(rows: list[dict], path, labels: list[str]) -> None:
    """Stacked bars: the share of final evaluation episodes in each outcome category, a bar per row
    (``labels``: its name)."""
    plt = pyplot()
    figure, axis = plt.subplots(figsize=(max(6, 0.8 * len(rows)) + 1.2, 3.8))
    x = np.arange(len(rows))
    bottom = np.zeros(len(rows))
    for outcome in outcome_columns(rows):
        share = np.array([row.get(outcome, 0.0) for row in rows])
        axis.bar(x, share, bottom=bottom, label=outcome)
        bottom += share
    axis.set_xticks(x, labels, fontsize=8)
    axis.set_ylabel("share of episodes")
    axis.set_ylim(0, 1)
    axis.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1))  # beside the bars, never over one
    figure.tight_layout()
    figure.savefig(path, dpi=90)
    plt.close(figure)
