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


def plot_curves(episodes_csv: str | Path, png: str | Path, title: str = "", window: int = WINDOW) -> None:
    """Four panels against training episodes: accuracy (Fig. 4) and the max / min / mean return over
    the last ``window`` episodes (Figs. 5-7). Algorithms that log no ``train/accuracy`` get a note instead."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = read_episodes(episodes_csv)
    episodes = data.get("episode", np.array([]))
    returns = data.get("return", np.array([]))
    figure, axes = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    panels = [
        ("Fig. 4: accuracy", data.get("accuracy", np.array([])), None),
        (f"Fig. 5: max return (last {window} episodes)", returns, np.max),
        (f"Fig. 6: min return (last {window} episodes)", returns, np.min),
        (f"Fig. 7: mean return (last {window} episodes)", returns, np.mean),
    ]
    for axis, (name, values, reduce) in zip(axes.ravel(), panels, strict=True):
        axis.set_title(name, fontsize=10)
        axis.grid(alpha=0.3)
        shown = values if reduce is None else (rolling(values, window, reduce) if len(values) else values)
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
