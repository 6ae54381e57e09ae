"""The paper's training curves (Figs. 4-7) from a run's episode log."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

WINDOW = 100


def read_episodes(path: str | Path) -> dict[str, np.ndarray]:
    """The columns of ``episodes.csv`` as float arrays (empty cells are NaN)."""
    with open(path, newline="") as file:
        rows = list(csv.DictReader(file))
    columns = rows[0].keys() if rows else []
    return {name: np.array([float(row[name]) if row[name] != "" else np.nan for row in rows]) for name in columns}


def rolling(values: np.ndarray, window: int, reduce) -> np.ndarray:
    """``reduce`` over the last ``window`` values at every index (fewer at the start)."""
    return np.array([reduce(values[max(0, i - window + 1) : i + 1]) for i in range(len(values))])


def _nanmean(values: np.ndarray) -> float:
    known = values[~np.isnan(values)]
    return float(known.mean()) if len(known) else float("nan")


def plot_curves(episodes_csv: str | Path, png: str | Path, title: str = "", window: int = WINDOW) -> None:
    """Four panels against training episodes, each over the last ``window`` episodes: the mean accuracy
    (Fig. 4, DRQN's ``train/accuracy``; other algorithms get a note instead) and the max / min / mean
    return (Figs. 5-7)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = read_episodes(episodes_csv)
    episodes = data.get("episode", np.array([]))
    returns = data.get("return", np.array([]))
    figure, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    panels = [
        (f"Fig. 4: accuracy (mean of the last {window} episodes)", data.get("accuracy", np.array([])), _nanmean),
        (f"Fig. 5: max return (last {window} episodes)", returns, np.max),
        (f"Fig. 6: min return (last {window} episodes)", returns, np.min),
        (f"Fig. 7: mean return (last {window} episodes)", returns, np.mean),
    ]
    for axis, (name, values, reduce) in zip(axes.ravel(), panels, strict=True):
        axis.set_title(name, fontsize=10)
        axis.grid(alpha=0.3)
        shown = rolling(values, window, reduce) if len(values) else values
        if len(shown) and not np.all(np.isnan(shown)):
            axis.plot(episodes, shown, lw=1)
        else:
            axis.text(0.5, 0.5, "not logged by this algorithm", ha="center", va="center", transform=axis.transAxes)
    for axis in axes[1]:
        axis.set_xlabel("training episode")
    figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(png, dpi=100)
    plt.close(figure)
