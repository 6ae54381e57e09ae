"""``gh-harvest``: train, evaluate, tune and export greenhouse harvesting agents.

Every bad input ends in ``main`` as one line on stderr and exit status 2 (no traceback). ``tune`` is a command of
the ``gh_harvest.commands`` entry-point group, as another package's commands would be. A command imports its
torch and SB3 modules when it runs, so ``--help`` and a one-line error come without them.
"""

from __future__ import annotations

import importlib.util
import os
import shlex
import signal
import sys
from importlib.metadata import entry_points
from pathlib import Path
from typing import Annotated, Any, Self

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TaskID, TextColumn, TimeElapsedColumn
from rich.table import Table

from gh_harvest.config import ConfigError, HarvestConfig
from gh_harvest.console import console, say
from gh_harvest.errors import UserError
from gh_harvest.evaluation_report import METRICS, EvaluationResult, format_metric
from gh_harvest.layout import Layout, LayoutError
from gh_harvest.seeds import EVAL_SEED_START
from gh_harvest.stopping import exit_status, signal_of, stop_signals_interrupt

app = typer.Typer(
    help="Deep recurrent Q-learning for fruit-harvesting robots in partially observable greenhouses.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
BASELINES = ("random", "frontier", "oracle")
COMMAND_ENTRY_POINT_GROUP = "gh_harvest.commands"
# Measured on the 1,000 held-out layouts (docs/drqn.md): what each preset reaches, and in how long.
PRESET_HELP = (
    "Base settings. fast (the default for drqn; the baselines start from paper): DRQN with the visits losses, "
    "the base's direction, 32 envs and a tuned learner; held-out success 97.3-97.7 % on seeds 0-4, stopping at "
    "its validation goal after 14,000-17,000 episodes, 3.5-4.3 min on 2 cores. frontier-goal: fast with a goal "
    "relative to the frontier planner's return and a new-cell bonus, for any greenhouse (the default on Static); "
    "ripening, multifruit, rows: the defaults on those variants (docs/variants.md). visits: 20,000 episodes, "
    "95.0-99.1 % (8 seeds), 11.8-23.9 min. odometry: 88.6-95.0 %. paper: the paper's network and Table I, "
    "37.3 % in 20.1 min."
)
EXPORT_PACKAGES = ("onnx", "onnxscript", "onnxruntime")  # the export extra
# Float rounding's share of |Q| (measured: a few 1e-6 on the shipped models).
Q_TOLERANCE = 1e-4
_invocation: list[str] = []  # main's arguments, for command.txt
_interrupt_reported: list[bool] = []  # a command said how Ctrl-C stopped it


@app.command()
def train(
    algo: Annotated[str | None, typer.Option(help="drqn, recurrent-ppo or dqn (default: the config's, drqn).")] = None,
    preset: Annotated[str | None, typer.Option(help=PRESET_HELP)] = None,
    config: Annotated[Path | None, typer.Option(help="YAML file overriding any env or algorithm setting.")] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set",
            metavar="KEY=VALUE",
            help="KEY=VALUE over --config, repeatable: a dotted key into its sections (drqn.policy=GruQPolicy, "
            "drqn.policy_kwargs.lstm_hidden_size=96), a YAML value.",
        ),
    ] = None,
    episodes: Annotated[
        int | None,
        typer.Option(help="Training episodes (default: the preset's, 20,000; fast stops at its validation goal)."),
    ] = None,
    seed: Annotated[
        int | None, typer.Option(help="Seed of the envs and the learner, 0 to 2^32 - 1 (default 0).")
    ] = None,
    n_envs: Annotated[
        int | None,
        typer.Option(help="Greenhouses stepped together (HarvestVecEnv; default: the preset's, fast 32, others 16)."),
    ] = None,
    device: Annotated[str | None, typer.Option(help="torch device: cpu (default), cuda, cuda:N, mps or auto.")] = None,
    env_id: Annotated[str | None, typer.Option(help="A registered variant, e.g. GreenhouseHarvest-Static-v0.")] = None,
    run_dir: Annotated[Path | None, typer.Option(help="Output directory (default runs/ALGO-seedSEED).")] = None,
    resume: Annotated[
        Path | None,
        typer.Option(
            help="Continue the stopped run in this directory, with its own config; --episodes (to extend it), "
            "--device, --eval-episodes and --checkpoint-every may go with it."
        ),
    ] = None,
    force: Annotated[
        bool, typer.Option(help="Delete the run already in --run-dir (all of it) and train a new one there.")
    ] = False,
    eval_episodes: Annotated[
        int | None, typer.Option(help="Held-out layouts evaluated at the end (default 1,000).")
    ] = None,
    checkpoint_every: Annotated[int | None, typer.Option(help="Episodes between checkpoints (default 2,000).")] = None,
    progress: Annotated[bool, typer.Option(help="Show the progress bar.")] = True,
) -> None:
    """Train an agent for up to N episodes (the default recipe stops at its goal); the run directory gets the model,
    config, curves and an evaluation."""
    from gh_harvest import run_config
    from gh_harvest.overrides import merge, parse_settings
    from gh_harvest.training import train as run_training
    from gh_harvest.yaml_files import read_yaml

    flags = {"algo": algo, "episodes": episodes, "seed": seed, "n_envs": n_envs, "device": device, "env_id": env_id}
    flags |= {"eval_episodes": eval_episodes, "checkpoint_every": checkpoint_every}
    if resume is not None:
        changed = [
            f"--{key.replace('_', '-')}" for key in ("algo", "seed", "n_envs", "env_id") if flags[key] is not None
        ]
        changed += [
            flag
            for flag, value in (("--preset", preset), ("--config", config), ("--set", set_), ("--run-dir", run_dir))
            if value
        ]
        changed += ["--force"] if force else []
        if changed:
            raise UserError(f"--resume continues the run with its own config.yaml; drop {', '.join(changed)}")
        saved = resume / "config.yaml"
        if not saved.is_file():
            raise UserError(f"{resume} is not a run directory (no config.yaml); pass the directory of a stopped run")
        saved_settings = run_config.with_defaults(read_yaml(saved))  # an older run directory
        resolved = merge(saved_settings, {k: v for k, v in flags.items() if v is not None})
        run_config.validate(resolved)
        target = resume
    else:
        resolved = run_config.resolve(preset, config, flags, parse_settings(set_ or []))
        target = run_dir or Path("runs") / f"{resolved['algo']}-seed{resolved['seed']}"  # checked by training
    command = shlex.join(["gh-harvest", *(_invocation or sys.argv[1:])])

    with _progress() as bar:
        tasks: dict[str, Any] = {}  # added late: an early error stays one line
        evaluations: dict[str, Any] = {}

        def on_progress(status: dict[str, Any]) -> None:
            if "training" not in tasks:
                tasks["training"] = bar.add_task(f"{resolved['algo']} training", total=resolved["episodes"],
                                                 stats="", visible=progress)  # fmt: skip
            bar.update(tasks["training"], completed=status["episodes"], stats=_training_stats(status))

        def on_evaluation(name: str, n: int) -> None:
            if name not in evaluations:
                evaluations[name] = bar.add_task(f"evaluating {name}", total=resolved["eval_episodes"], stats="",
                                                 visible=progress)  # fmt: skip
            bar.advance(evaluations[name], n)

        result = run_training(
            resolved, target, command, force=force, resume=resume is not None,
            on_progress=on_progress, on_evaluation=on_evaluation,
        )  # fmt: skip
    _interrupt_reported[:] = [result.interrupted]
    by = "" if result.stop_signal == signal.SIGINT else f" by {signal.Signals(result.stop_signal).name}"
    if result.interrupted and result.episodes >= resolved["episodes"]:
        say(f"stopped{by} before the evaluation was written; finish it with: gh-harvest train --resume {target}")
        raise typer.Exit(exit_status(result.stop_signal))
    if result.interrupted:
        say(f"stopped{by} after {result.episodes} episodes; continue with: gh-harvest train --resume {target}")
        raise typer.Exit(exit_status(result.stop_signal))
    if result.ended_from_checkpoint:
        say(
            f"wrote the model of {target} from its last checkpoint ({result.episodes} episodes, trained before; "
            "it had stopped before saving it) and evaluated it"
        )
    elif result.evaluated_only:
        say(f"evaluated the model of {target} ({result.episodes} episodes, trained before)")
    else:
        goal = ", stopped at its validation goal" if result.goal_met else ""
        steps = f"{result.timesteps:,} steps{goal}"
        say(f"trained {result.episodes} episodes ({steps}) in {result.seconds:.0f} s -> {target}")
    _print_table(result.evaluation, f"held-out layouts ({resolved['eval_episodes']} episodes)")


@app.command()
def evaluate(
    model: Annotated[Path | None, typer.Option(help="A run's model.zip (drqn, recurrent-ppo or dqn).")] = None,
    baseline: Annotated[str | None, typer.Option(help="Or a planner: random, frontier or oracle.")] = None,
    episodes: Annotated[int, typer.Option(help="Episodes (held-out layouts).")] = 1000,
    seed: Annotated[
        int, typer.Option(help="Episode k plays the layout of reset(seed=SEED + k); SEED must be >= 0.")
    ] = EVAL_SEED_START,
    layout: Annotated[Path | None, typer.Option(help="A text map (B F . #) played every episode.")] = None,
    env_id: Annotated[
        str | None, typer.Option(help="Env id (default: the model's run config, else GreenhouseHarvest-v0).")
    ] = None,
    json_path: Annotated[Path | None, typer.Option("--json", help="Write the figures as JSON here.")] = None,
    gif: Annotated[
        Path | None, typer.Option(help="Write the first episode as an animated GIF here (NAME.gif).")
    ] = None,
    force: Annotated[bool, typer.Option(help="Overwrite existing --json / --gif files.")] = False,
    compare: Annotated[bool, typer.Option(help="Add frontier and oracle rows on the same layouts.")] = True,
    device: Annotated[str, typer.Option(help="torch device for the model.")] = "cpu",
    progress: Annotated[bool, typer.Option(help="Show the progress bar.")] = True,
) -> None:
    """Measure a model or a planner on held-out layouts, beside the frontier and oracle planners."""
    import torch

    from gh_harvest.algorithms import detect_algorithm, load_model
    from gh_harvest.devices import check_device
    from gh_harvest.env_ids import model_env
    from gh_harvest.evaluation import episode_layouts
    from gh_harvest.evaluation import evaluate as run_evaluation
    from gh_harvest.evaluation_report import write_evaluation
    from gh_harvest.model_wrapping import observation_wrapping
    from gh_harvest.planners import make_planner

    torch.set_num_threads(1)
    if (model is None) == (baseline is None):
        raise UserError("pass exactly one of --model RUN/model.zip or --baseline random|frontier|oracle")
    if baseline is not None and baseline not in BASELINES:
        raise UserError(f"unknown baseline {baseline!r}; choose one of {', '.join(BASELINES)}")
    if episodes < 1:
        raise UserError(f"--episodes must be a positive number of episodes, got {episodes}")
    check_device(device)
    if seed < 0:
        raise UserError(f"--seed must be >= 0 (episode k plays the layout of reset(seed=SEED + k)), got {seed}")

    inputs = {"--model": model, "--layout": layout}
    for option, path, example in (("--json", json_path, "evaluation.json"), ("--gif", gif, "episode.gif")):
        if path is not None:
            _check_output_file(option, path, example, force, inputs)
    if json_path is not None and gif is not None and json_path.resolve() == gif.resolve():
        raise UserError(f"--json and --gif are both {gif}; give them different paths")
    command = shlex.join(["gh-harvest", *(_invocation or sys.argv[1:])])
    env_id, env_kwargs = model_env(model, env_id)
    if layout is not None:
        env_kwargs["layout"] = Layout.from_file(layout).to_string()
    harvest_config = HarvestConfig.from_kwargs(**env_kwargs)

    if model is not None:
        name, agent = detect_algorithm(model), load_model(model, device=device)
        observation_wrapping(agent, harvest_config)  # a model of other spaces fails here
    else:
        name, agent = baseline, make_planner(baseline, harvest_config, seed=seed)
    agents = {name: agent}
    if compare:
        agents |= {planner: make_planner(planner, harvest_config) for planner in ("frontier", "oracle")}

    rows: dict[str, EvaluationResult] = {}
    with _progress() as bar:
        for row, player in agents.items():
            task = bar.add_task(f"evaluating {row}", total=episodes, stats="", visible=progress)
            rows[row] = run_evaluation(player, episodes, seed=seed, env_kwargs=env_kwargs,
                                       on_episodes=lambda n, task=task: bar.advance(task, n))  # fmt: skip
    where = f"map {layout}" if layout else f"{env_id}, layouts reset(seed={seed} + k)"
    _print_table(rows, f"{episodes} episodes on {where}")
    if json_path is not None:
        try:
            write_evaluation(rows, json_path, None, env_id, seed=seed, layout_file=layout,
                             layout_map=harvest_config.layout, model=model, baseline=baseline,
                             command=command)  # fmt: skip
        except OSError as error:
            raise UserError(f"cannot write --json {json_path}: {error.strerror or error}") from None
        say(f"figures written to {json_path}")
    if gif is not None:
        from gh_harvest.animation import play_frames, write_gif

        wrapping = observation_wrapping(agent, harvest_config)  # the first episode, replayed
        first = episode_layouts(1, seed, **env_kwargs)[0]
        frames, info = play_frames(agent, first, env_kwargs, **wrapping, seed=seed)
        try:
            write_gif(frames, gif)
        except OSError as error:
            raise UserError(f"cannot write --gif {gif}: {error.strerror or error}") from None
        outcome = "success" if info["is_success"] else "no success"
        say(f"episode GIF ({len(frames) - 1} steps, {outcome}) written to {gif}")


@app.command()
def export(
    model: Annotated[Path, typer.Option(help="A DRQN model.zip (LstmQPolicy or GruQPolicy, any layers).")],
    out: Annotated[Path, typer.Option(help="The ONNX file to write (NAME.onnx).")],
    env_id: Annotated[
        str | None,
        typer.Option(help="Env of a zip saved without its inputs record (default: its run config, else the default)."),
    ] = None,
    check_episodes: Annotated[
        int, typer.Option(help="Held-out episodes the file and the model both play, to check they act alike (0: none).")
    ] = 100,
    force: Annotated[bool, typer.Option(help="Overwrite an existing --out file.")] = False,
) -> None:
    """Write a DRQN model as one ONNX step, its recurrent state an input and an output, for a robot's controller."""
    import torch

    from gh_harvest.env_ids import model_env

    torch.set_num_threads(1)
    missing = [package for package in EXPORT_PACKAGES if importlib.util.find_spec(package) is None]
    if missing:
        raise UserError(
            f"gh-harvest export needs {', '.join(missing)}, not installed: pip install 'gh-harvest[export]'"
        )
    if check_episodes < 0:
        raise UserError(f"--check-episodes must be 0 (no check) or a number of episodes, got {check_episodes}")
    _check_output_file("--out", out, "policy.onnx", force, {"--model": model})
    if out.suffix.lower() != ".onnx":
        raise UserError(f"--out {out} does not end in .onnx; name the ONNX file, e.g. {out.with_suffix('.onnx')}")
    from gh_harvest.agent import Agent
    from gh_harvest.algorithms import detect_algorithm
    from gh_harvest.deploy import OnnxAgent
    from gh_harvest.equivalence import compare
    from gh_harvest.export import export_onnx

    algo = detect_algorithm(model)
    if algo != "drqn":
        raise UserError(f"{model} is a {algo} model; export writes DRQN models (LstmQPolicy, GruQPolicy)")
    agent = Agent.load(model, env_kwargs=None if env_id is None else model_env(model, env_id)[1])
    partial = out.with_name(f".{out.name}.partial")
    try:
        metadata = export_onnx(agent.model, agent.inputs, partial, source=model)
        recurrent = metadata["recurrent"]
        described = (
            f"{recurrent['cell'].upper()} {recurrent['layers']}x{recurrent['hidden_size']}, opset {metadata['opset']}, "
            f"inputs {', '.join(metadata['inputs'])}"
        )
        checked = ""
        if check_episodes:
            env_kwargs = metadata["env"]
            comparison = compare(agent, OnnxAgent(partial), check_episodes, env_kwargs=env_kwargs)
            if comparison.max_q_difference > Q_TOLERANCE * max(1.0, comparison.max_abs_q):
                raise UserError(
                    f"the exported graph's Q-values differ from the model's by up to {comparison.max_q_difference:.3g} "
                    f"on {check_episodes} held-out episodes (more than float rounding); {out} was not written"
                )
            parted = [row["q_gap"] for row in comparison.parted if "q_gap" in row]
            ties = f"; {len(parted)} parted at near-ties (top-two Q gap <= {max(parted):.2g})" if parted else ""
            checked = (
                f"; checked on {check_episodes} held-out episodes: the same actions in {comparison.same_episodes}"
                f"{ties}, max |Q difference| {comparison.max_q_difference:.2g}"
            )
        os.replace(partial, out)
    finally:
        partial.unlink(missing_ok=True)
    say(f"wrote {out} ({described}){checked}")


def _check_output_file(option: str, path: Path, example: str, force: bool, inputs: dict[str, Path | None]) -> None:
    """Refuse, before anything runs, an output path that cannot be written or would replace a file unasked."""
    try:
        path.exists()
    except OSError as error:  # a name too long, say
        raise UserError(f"{option} {path}: {error.strerror}; choose another path") from None
    if path.is_dir():
        raise UserError(f"{option} {path} is a directory; pass a file path, e.g. {path / example}")
    if option == "--gif" and path.suffix.lower() != ".gif":
        raise UserError(f"--gif {path} does not end in .gif; name the GIF file, e.g. {path.with_suffix('.gif')}")
    if not path.parent.is_dir():
        raise UserError(f"{option} {path}: there is no directory {path.parent}; create it or choose another path")
    for source, given in inputs.items():
        if given is not None and path.exists() and given.exists() and path.samefile(given):
            raise UserError(f"{option} {path} is the {source} file; choose another path")
    if path.exists() and not force:
        raise UserError(f"{option} {path} exists already; pass --force to overwrite it, or choose another path")
    writable = path if path.exists() else path.parent  # to overwrite, or to create
    if not os.access(writable, os.W_OK):
        raise UserError(f"{option} {path}: {writable} is not writable; choose another path")


def _register_plugin_commands() -> None:
    """Add each command of the ``gh_harvest.commands`` entry-point group (``tune``, from the tuning package)."""
    for entry_point in entry_points(group=COMMAND_ENTRY_POINT_GROUP):
        try:
            command = entry_point.load()
        except ImportError as error:  # fail this command, not all
            _register_missing(entry_point.name, entry_point.value, str(error))
        else:
            app.command(entry_point.name)(command)


def _register_missing(name: str, value: str, reason: str) -> None:
    @app.command(name)
    def missing() -> None:
        """Unavailable: its package failed to import."""
        raise UserError(f"gh-harvest {name} is unavailable here ({value}: {reason}); reinstall gh-harvest")


_register_plugin_commands()


class _ShownProgress(Progress):
    """rich's ``Progress``, on screen from its first visible task on: an error before one, or a run with
    ``--no-progress``, leaves no empty line where the bar would have been drawn."""

    def __enter__(self) -> Self:
        return self  # started by add_task

    def add_task(self, description: str, *args: Any, visible: bool = True, **kwargs: Any) -> TaskID:
        if visible and not self.live.is_started:
            self.start()
        return super().add_task(description, *args, visible=visible, **kwargs)

    def stop(self) -> None:
        if self.live.is_started:  # else rich prints an empty line
            super().stop()


def _progress() -> Progress:
    return _ShownProgress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("{task.fields[stats]}"),
        console=console,
        transient=False,
    )


def _training_stats(status: dict[str, Any]) -> str:
    epsilon = status["epsilon"]
    parts = [f"ε {epsilon:.2f}" if epsilon == epsilon else "ε -"]
    if status["mean"] == status["mean"]:
        parts.append(f"return mean {status['mean']:.0f} max {status['max']:.0f} min {status['min']:.0f}")
        parts.append(f"success {100 * status['success']:.0f} %")
    parts.append(f"{status['steps_per_s']:,.0f} steps/s")
    return " · ".join(parts)


def _print_table(rows: dict[str, EvaluationResult] | None, title: str) -> None:
    if not rows:
        return
    table = Table(title=title)
    table.add_column("agent", no_wrap=True)
    for label in METRICS.values():
        table.add_column(label, justify="right", no_wrap=True)
    for name, result in rows.items():
        table.add_row(name, *(format_metric(key, getattr(result, key)) for key in METRICS))
    Console(width=None if sys.stdout.isatty() else 130).print(table)


def main(argv: list[str] | None = None) -> None:
    """The console script: run the app; a user's mistake is one line on stderr and exit status 2."""
    _invocation[:] = sys.argv[1:] if argv is None else list(argv)
    _interrupt_reported.clear()
    try:
        with stop_signals_interrupt():  # SIGTERM and SIGHUP stop a command as Ctrl-C does, its work saved
            code = app(args=argv, prog_name="gh-harvest", standalone_mode=False)
    except (UserError, ConfigError, LayoutError) as error:
        print(f"gh-harvest: error: {error}", file=sys.stderr)
        sys.exit(2)
    except typer.TyperException as error:  # one line, not a usage panel
        if type(error).__name__ == "NoArgsIsHelpError":
            error.show()
            sys.exit(0)
        print(f"gh-harvest: error: {error.format_message()}", file=sys.stderr)
        sys.exit(getattr(error, "exit_code", 2) or 2)
    except typer.Abort as error:  # click's answer to a KeyboardInterrupt (or Stopped) that nothing caught
        signum = signal_of(error.__cause__)
        stopped = "interrupted" if signum == signal.SIGINT else f"stopped by {signal.Signals(signum).name}"
        print(f"gh-harvest: {stopped}", file=sys.stderr)
        sys.exit(exit_status(signum))
    except typer.Exit as error:
        sys.exit(error.exit_code)
    if code == 130 and not any(_interrupt_reported):  # typer's code for an uncaught Ctrl-C
        print("gh-harvest: interrupted", file=sys.stderr)
    sys.exit(code if isinstance(code, int) else 0)


if __name__ == "__main__":
    main()
