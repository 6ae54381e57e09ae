"""A study's results under ``--out``: ``best.yaml`` (a training config), ``report.md`` and its plots."""

from __future__ import annotations

import functools
import math
import os
import re
import warnings
from pathlib import Path
from typing import Any

import optuna
import yaml
from optuna.trial import FrozenTrial, TrialState

from gh_harvest.evaluation_report import format_metric
from tuning.storage import BASE_TRIAL_ATTR, FAIL_REASON_ATTR, RETRY_ATTR, TABLE_I_TRIAL_ATTR
from tuning.study import SETTINGS_ATTR

CONFIG_ATTR = "config"
METRICS_ATTR = "metrics"
PRUNED_REASON_ATTR = "pruned_reason"
SEEDS_ATTR = "seeds"
HISTORY_PNG = "optimization_history.png"
IMPORTANCE_PNG = "param_importances.png"
SLICE_PREFIX = "slice:"
METRIC_ROWS = {
    "mean_return": "mean return (base rewards)",
    "success_rate": "success rate",
    "collisions_per_episode": "collisions / episode",
    "fruits_per_100_steps": "fruits delivered / 100 steps",
    "steps_per_success": "steps / success",
}


def base_trial(study: optuna.Study, attr: str = BASE_TRIAL_ATTR) -> FrozenTrial | None:
    """The finished replay of the base config (trial 0, or its retry), if any; ``attr=TABLE_I_TRIAL_ATTR``: of
    Table I's rewards and schedule on it (trial 1)."""
    for trial in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        if trial.user_attrs.get(attr):
            return trial
    return None


def best_trial(study: optuna.Study) -> FrozenTrial | None:
    """The complete trial of highest objective, if any."""
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    return max(complete, key=lambda t: t.value) if complete else None


def write_results(study: optuna.Study, out: Path) -> list[Path]:
    """Write ``best.yaml`` (once a trial is complete), ``report.md`` and the PNGs; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    best = best_trial(study)
    if best is not None:
        written.append(_atomic_write(out / "best.yaml", best_yaml(study, best)))
    plots = _write_plots(study, out)
    written += [out / name for name in plots.values() if name]
    written.append(_atomic_write(out / "report.md", report_markdown(study, plots)))
    return written


def best_yaml(study: optuna.Study, best: FrozenTrial) -> str:
    """The best trial's training config at the base config's full length, with a header saying where it came from."""
    settings = study.user_attrs.get(SETTINGS_ATTR, {})
    config = dict(best.user_attrs[CONFIG_ATTR])
    config["episodes"] = settings.get("base_config", {}).get("episodes", config.get("episodes"))
    seeds = best.user_attrs.get(SEEDS_ATTR)
    trained = f" (seed(s) {', '.join(map(str, seeds))})" if seeds else ""
    header = (
        f"# Best trial {best.number} of study {study.study_name!r} (gh-harvest tune): objective "
        f"{best.value:.1f} = mean return with the base config's rewards on validation layouts.\n"
        f"# The trial trained {settings.get('episodes')} episodes per seed{trained}; this config trains "
        f"seed {config.get('seed')} for the base config's {config['episodes']}.\n"
        "# Train it with: gh-harvest train --config best.yaml\n"
    )
    return header + yaml.safe_dump(config, sort_keys=False)


def report_markdown(study: optuna.Study, plots: dict[str, str | None]) -> str:
    """``report.md``: the base config and the best trial side by side, every trial, and the plots."""
    settings = study.user_attrs.get(SETTINGS_ATTR, {})
    trials = study.get_trials(deepcopy=False)
    counts = {state.name.lower(): sum(t.state == state for t in trials) for state in TrialState}
    lines = [
        f"# Study `{study.study_name}`",
        "",
        "Objective: the mean return, with the task's rewards (Table I, whatever the learner is paid), "
        f"of the greedy agent on "
        f"{settings.get('eval_episodes')} validation layouts (episode k plays the layout of "
        f"`HarvestEnv.reset(seed={settings.get('eval_seed')} + k)`; the held-out layouts of "
        f"`gh-harvest evaluate` play no part), averaged over {settings.get('seeds')} "
        f"training seed(s); each trial trains {settings.get('episodes')} episodes per seed. "
        "The agent plays with its trial's rewards; each episode's return is recounted with the base config's.",
        "",
        "Trials: " + ", ".join(f"{n} {name}" for name, n in counts.items() if n) + ".",
        "",
    ]
    paper, table_i, best = base_trial(study), base_trial(study, TABLE_I_TRIAL_ATTR), best_trial(study)
    if best is None:
        lines += ["No trial has completed yet.", ""]
    else:
        lines += _side_by_side(paper, best, table_i)
    lines += [
        "## All trials",
        "",
        "| trial | state | objective | success rate | minutes | note |",
        "|---|---|---|---|---|---|",
    ]
    for trial in trials:
        metrics = trial.user_attrs.get(METRICS_ATTR, {})
        minutes = metrics["seconds"] / 60 if "seconds" in metrics else None
        value = trial.value if trial.state == TrialState.COMPLETE else None  # a pruned one's is intermediate
        lines.append(
            f"| {trial.number} | {trial.state.name.lower()} | {_number(value)} | "
            f"{format_metric('success_rate', metrics.get('success_rate'))} | "
            f"{'-' if minutes is None else f'{minutes:.1f}'} | {_note(trial)} |"
        )
    lines.append("")
    for title, key in (("Optimisation history", "history"), ("Parameter importances", "importance")):
        lines += [f"## {title}", ""]
        lines.append(f"![{title}]({plots[key]})" if plots.get(key) else f"(not drawn: {plots.get(key + '_why')})")
        lines.append("")
    slices = [key for key in plots if key.startswith(SLICE_PREFIX) and not key.endswith("_why")]
    if slices:
        lines += ["## Slices", "", "The objective of each complete trial against one parameter.", ""]
    for key in slices:
        name = key.removeprefix(SLICE_PREFIX)
        lines.append(f"![{name}]({plots[key]})" if plots[key] else f"{name}: (not drawn: {plots.get(key + '_why')})")
        lines.append("")
    return "\n".join(lines)


def _side_by_side(paper: FrozenTrial | None, best: FrozenTrial, table_i: FrozenTrial | None = None) -> list[str]:
    columns = [(f"base config, trial {paper.number}", paper)] if paper is not None else []
    if table_i is not None:
        columns.append((f"Table I, trial {table_i.number}", table_i))
    if best.number not in {trial.number for _, trial in columns}:
        columns.append((f"best, trial {best.number}", best))
    names = list(best.params)
    lines = ["## Base config and best trial", ""]
    lines.append("| | " + " | ".join(title for title, _ in columns) + " |")
    lines.append("|---" * (len(columns) + 1) + "|")
    lines.append("| **objective** | " + " | ".join(f"**{_number(t.value)}**" for _, t in columns) + " |")
    for key, label in METRIC_ROWS.items():
        figures = [format_metric(key, t.user_attrs.get(METRICS_ATTR, {}).get(key)) for _, t in columns]
        lines.append(f"| {label} | " + " | ".join(figures) + " |")
    for name in names:
        lines.append(f"| {name} | " + " | ".join(_number(t.params.get(name)) for _, t in columns) + " |")
    if paper is None:
        lines += ["", "(The base config's trial 0 has not completed yet.)"]
    return lines + [""]


def _note(trial: FrozenTrial) -> str:
    notes = []
    if trial.user_attrs.get(BASE_TRIAL_ATTR):
        notes.append("base config")
    if trial.user_attrs.get(TABLE_I_TRIAL_ATTR):
        notes.append("Table I's rewards and epsilon schedule")
    retried = trial.user_attrs.get(RETRY_ATTR, trial.system_attrs.get("failed_trial"))
    if retried is not None:
        notes.append(f"retry of trial {retried}")
    if trial.state == TrialState.PRUNED:
        notes.append(trial.user_attrs.get(PRUNED_REASON_ATTR, "pruned"))
    if trial.state == TrialState.FAIL:
        notes.append(trial.user_attrs.get(FAIL_REASON_ATTR, "failed"))
    return "; ".join(notes)


def _number(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if isinstance(value, int):
        return str(value)
    if not math.isfinite(value):
        return str(value)
    return f"{value:.1f}" if abs(value) >= 100 else f"{value:.4g}"


def _write_plots(study: optuna.Study, out: Path) -> dict[str, str | None]:
    """Save the optimisation history, the parameter importances and a slice per parameter as PNG; say why when one
    cannot be drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as optuna_plots

    result: dict[str, str | None] = {}
    complete = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    params = list(dict.fromkeys(name for trial in complete for name in trial.params))
    plots = [
        ("history", HISTORY_PNG, optuna_plots.plot_optimization_history, 1),
        ("importance", IMPORTANCE_PNG, optuna_plots.plot_param_importances, 2),
    ] + [(SLICE_PREFIX + name, slice_png(name), functools.partial(optuna_plots.plot_slice, params=[name]), 1)
         for name in params]  # fmt: skip
    for key, name, draw, needed in plots:
        result[key] = None
        if len(complete) < needed:
            result[key + "_why"] = f"needs {needed} complete trial(s), the study has {len(complete)}"
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # an experimental backend
                axes = draw(study)
            figure = axes.figure
            figure.set_size_inches(8, 5)
            figure.tight_layout()
            temporary = out / f".{name}.{os.getpid()}.png"
            figure.savefig(temporary, dpi=100)
            plt.close(figure)
            os.replace(temporary, out / name)
            result[key] = name
        except (RuntimeError, ValueError) as error:  # e.g. importances of equal trials
            result[key + "_why"] = str(error).splitlines()[0] if str(error) else type(error).__name__
    return result


def slice_png(param: str) -> str:
    """The file of ``param``'s slice plot: ``slice_r_g-r_f.png`` for ``r_g/r_f``."""
    return "slice_" + re.sub(r"[^A-Za-z0-9_.]+", "-", param) + ".png"


def _atomic_write(path: Path, text: str) -> Path:
    """Write ``path`` through a temporary file, so a reader (or a second worker) never sees half a file."""
    temporary = path.with_name(f".{path.name}.{os.getpid()}")
    temporary.write_text(text)
    os.replace(temporary, path)
    return path
