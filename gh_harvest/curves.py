"""The paper's training curves (Figs. 4-7) from a run's episode log."""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

WINDOW = 100


def read_episodes(path: str | Path) -> dict[str, np.ndarray]:
    """The columns of ``episodes.csv`` as float arrays (empty cells are NaN)."""
    with open(path, newline="") as file:
        rows = list(csv.DictReader(file))
    columns = rows[0].keys() if rows else []
    return {name: np.array([float(row[name]) if row[name] != "" else np.nan for row in rows]) for name in columns}


def rolling(values: np.ndarray, window: int, reduce: Callable[[np.ndarray], float]) -> np.ndarray:
    """``reduce`` over the last ``window`` values at every index (fewer at the start)."""
    return np.array([reduce(values[max(0, i - window + 1) : i + 1]) for i in range(len(values))])


def _nanmean(values: np.ndarray) -> float:
    known = values[~np.isnan(values)]
    return float(known.mean()) if len(known) else float("nan")


def plot_curves(
    episodes_csv: str | Path, png: str | Path, title: str = "", window: int = WINDOW, logs_accuracy: bool = True
) -> None:
    """Draw ``draw_curves`` of a run's ``episodes.csv`` into ``png``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure = draw_curves(read_episodes(episodes_csv), title, window, logs_accuracy)
    figure.savefig(png, dpi=100)
    plt.close(figure)


def draw_curves(data: dict[str, np.ndarray], title: str = "", window: int = WINDOW, logs_accuracy: bool = True) -> Any:
    """A matplotlib figure of four panels against training episodes, each over the last ``window``
    episodes: the mean accuracy (Fig. 4, DRQN's ``train/accuracy``; for an algorithm that does not
    log it, ``logs_accuracy=False``, a note instead) and the max / min / mean return (Figs. 5-7)."""
    import matplotlib.pyplot as plt

    episodes = data.get("episode", np.array([]))
    returns = data.get("return", np.array([]))
    figure, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    # DRQN logs accuracy from its first gradient step on, so the episodes before it have none.
    no_accuracy = "no value yet (no gradient step before)" if logs_accuracy else "not logged by this algorithm"
    panels = [
        (f"Fig. 4: accuracy (mean of the last {window} episodes)", data.get("accuracy", []), _nanmean, no_accuracy),
        (f"Fig. 5: max return (last {window} episodes)", returns, np.max, "no episode yet"),
        (f"Fig. 6: min return (last {window} episodes)", returns, np.min, "no episode yet"),
        (f"Fig. 7: mean return (last {window} episodes)", returns, np.mean, "no episode yet"),
    ]
    for axis, (name, values, reduce, note) in zip(axes.ravel(), panels, strict=True):
        axis.set_title(name, fontsize=10)
        axis.grid(alpha=0.3)
        shown = rolling(values, window, reduce) if len(values) else np.array([])
        if len(shown) and not np.all(np.isnan(shown)):
            # A line needs two points: the first episodes of a run are drawn as dots.
            axis.plot(episodes, shown, lw=1, marker="." if len(shown) < 10 else None)
        else:
            axis.text(0.5, 0.5, note, ha="center", va="center", transform=axis.transAxes)
    for axis in axes[1]:
        axis.set_xlabel("training episode")
    figure.suptitle(title)
    figure.tight_layout()
    return figure
