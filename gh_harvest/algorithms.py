"""The three algorithms a run trains (``drqn``, ``recurrent-ppo``, ``dqn``): their classes, their arguments' checks,
building one from a run's config, and loading a saved model of any of them."""

from __future__ import annotations

import inspect
import numbers
import pickle
import re
import struct
import typing
import zipfile
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from sb3_contrib import RecurrentPPO
from stable_baselines3 import DQN
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.utils import get_device

from gh_harvest.config import HarvestConfig
from gh_harvest.drqn import DRQN
from gh_harvest.drqn.arguments import ARGUMENT_RANGES, check_arguments
from gh_harvest.drqn.drqn import wrap_env_in_its_layout
from gh_harvest.drqn.policy_registry import resolve_policy
from gh_harvest.errors import UserError
from gh_harvest.layout import Layout
from gh_harvest.memory import RunMemory, available_memory, greenhouses_memory, run_memory
from gh_harvest.model_inputs import RecordsInputs
from gh_harvest.plain_types import kind_mismatch
from gh_harvest.saved_data import saved_model_data
from gh_harvest.schedules import learning_rate
from gh_harvest.wrappers import extra_inputs


class EpisodicDQN(RecordsInputs, DQN):
    """SB3's DQN whose epsilon decays over training episodes instead of env steps (the paper counts episodes).

    ``total_episodes`` (set by the run) is the training length; with it unset this is plain DQN.
    """

    total_episodes: int | None = None
    # The env's (H, W, C) window, as DRQN: SB3 would transpose a wider one (5x5x3) but not a 3x3x3 one.
    _wrap_env = staticmethod(wrap_env_in_its_layout)

    def _on_step(self) -> None:
        super()._on_step()
        if self.total_episodes:
            self.exploration_rate = self.exploration_schedule(1.0 - min(1.0, self._episode_num / self.total_episodes))


class WindowRecurrentPPO(RecordsInputs, RecurrentPPO):
    """sb3-contrib's ``RecurrentPPO`` on the env's own (H, W, C) window at every view radius, as DRQN and dqn."""

    _wrap_env = staticmethod(wrap_env_in_its_layout)


# SB3's DQN and sb3-contrib's RecurrentPPO check few of their numbers: out of range, they train nonsense or fail
# inside learn, after the run directory is written (RecurrentPPO's batch_size 1 gives NaN logits, n_steps 0 an
# UnboundLocalError). The settings they share with DRQN mean the same, so they are checked alike.
_SHARED = (
    "learning_rate",
    "buffer_size",
    "learning_starts",
    "tau",
    "gamma",
    "train_freq",
    "gradient_steps",
    "target_update_interval",
    "exploration_initial_eps",
    "exploration_final_eps",
    "stats_window_size",
)
SB3_ARGUMENT_RANGES: dict[str, dict[str, tuple[Callable[[Any], bool], str]]] = {
    "dqn": {name: ARGUMENT_RANGES[name] for name in _SHARED}
    | {
        "batch_size": (lambda v: v >= 1, "a positive number of transitions"),
        "exploration_fraction": (lambda v: 0 < v <= 1, "in (0, 1]: the share of training epsilon falls over"),
    },
    "recurrent-ppo": {name: ARGUMENT_RANGES[name] for name in ("learning_rate", "gamma", "stats_window_size")}
    | {
        "n_steps": (lambda v: v >= 1, "a positive number of steps per env and rollout"),
        "batch_size": (lambda v: v >= 2, "2 or more steps (advantages are normalised over each batch)"),
        "n_epochs": (lambda v: v >= 1, "a positive number of passes over each rollout"),
        "gae_lambda": (lambda v: 0 <= v <= 1, "between 0 and 1"),
    },
}


def algorithm_class(algo: str) -> type[BaseAlgorithm]:
    """The class that trains ``algo`` (``drqn``, ``recurrent-ppo`` or ``dqn``)."""
    classes: dict[str, type[BaseAlgorithm]] = {"drqn": DRQN, "recurrent-ppo": WindowRecurrentPPO, "dqn": EpisodicDQN}
    if algo not in classes:
        raise UserError(f"unknown algorithm {algo!r}; choose one of drqn, recurrent-ppo, dqn")
    return classes[algo]


def detect_algorithm(model_path: str | Path) -> str:
    """Which of the three algorithms saved ``model_path``, read from the zip's ``data`` record."""
    path = Path(model_path)
    try:
        found = path.is_file()
    except OSError as error:  # a name too long, say: the file system refuses to look it up
        raise UserError(f"cannot look up the model {path}: {error.strerror}; pass the model.zip of a run") from None
    if not found:
        raise UserError(f"no model file at {path}; pass the model.zip of a run (e.g. runs/NAME/model.zip)")
    data = saved_model_data(path)
    if data is None:
        raise UserError(f"{path} is not a Stable-Baselines3 model zip (corrupt or foreign); pass a run's model.zip")
    policy = data.get("policy_class")
    policy_module = str(policy.get("__module__", "")) if isinstance(policy, dict) else ""
    if "seq_len" in data and "burn_in" in data:
        return "drqn"
    if "gae_lambda" in data and policy_module.startswith("sb3_contrib.common.recurrent"):
        return "recurrent-ppo"
    if "exploration_schedule" in data and policy_module.startswith("stable_baselines3.dqn"):
        return "dqn"
    raise UserError(f"{path} holds a model of none of drqn, recurrent-ppo, dqn (policy from {policy_module!r})")


def load_model(model_path: str | Path, device: str = "cpu", env: Any = None) -> BaseAlgorithm:
    """Load a model of any of the three algorithms, with one-line errors for unreadable or damaged ones."""
    algo = detect_algorithm(model_path)
    check_saved_settings(model_path, algo)
    try:
        return algorithm_class(algo).load(model_path, env=env, device=device)
    except ModuleNotFoundError as error:  # the zip names its policy class by module: a plugin's, uninstalled
        raise UserError(
            f"cannot load {algo} model {model_path}: it needs the module {error.name!r}, which is not installed "
            "(the package of its policy plugin?); install it and retry"
        ) from None
    except MemoryError:  # its replay buffer, allocated on load: a size the zip's settings say
        raise UserError(
            f"cannot load {algo} model {model_path}: not enough memory for what its settings ask "
            "(buffer_size, the network's sizes); is it the model of this machine's run?"
        ) from None
    except _DAMAGED_MODEL as error:
        raise UserError(f"cannot load {algo} model {model_path}: {first_line(error)}") from None


# What SB3's load raises for a zip with damaged members or settings of the wrong kinds or sizes (it asserts some:
# a learning_rate of null).
_DAMAGED_MODEL = (ValueError, KeyError, RuntimeError, EOFError, zipfile.BadZipFile, pickle.PickleError, TypeError,
                  AttributeError, IndexError, OSError, zlib.error, NotImplementedError, AssertionError,
                  struct.error, ArithmeticError)  # fmt: skip


def check_saved_settings(model_path: str | Path, algo: str) -> None:
    """Refuse, in one line, a model zip whose ``data`` record holds a setting of a kind its algorithm's constructor
    does not take (``"seq_len": "forty"``): SB3's load would fail deep inside with a ``TypeError``."""
    try:
        hints = typing.get_type_hints(algorithm_class(algo).__init__)
    except (NameError, TypeError):
        hints = {}
    data = saved_model_data(model_path) or {}
    for key, value in data.items():
        expected = kind_mismatch(hints.get(key), value)
        if expected is None and key in _SAVED_STATE:
            kind, least = _SAVED_STATE[key]
            number = isinstance(value, (int, float) if kind is float else int) and not isinstance(value, bool)
            expected = (
                None if number and value >= least else f"{'an integer' if kind is int else 'a number'} >= {least}"
            )
        unset = value is None and key in _UNSET_UNTIL_LEARN
        serialised = isinstance(value, dict) and ":serialized:" in value
        if expected is None and key in _SAVED_OBJECTS and not (serialised or unset):
            expected = "an object SB3 serialised"
        if expected is not None:
            raise UserError(
                f"cannot load {algo} model {model_path}: its setting {key} must be {expected}, got {value!r} "
                "(a damaged or edited zip); restore it, or train the model again"
            )


# The state SB3 and DRQN save beside the constructor's arguments, which loading and resuming count on: numbers (their
# kind and least value), and objects SB3 writes serialised ({":type:": ..., ":serialized:": ...}).
_SAVED_STATE = {"n_envs": (int, 1), "num_timesteps": (int, 0), "_total_timesteps": (int, 0),
                "_num_timesteps_at_start": (int, 0), "_episode_num": (int, 0), "_n_updates": (int, 0),
                "_n_calls": (int, 0), "exploration_rate": (float, 0)}  # fmt: skip
_SAVED_OBJECTS = ("policy_class", "observation_space", "action_space", "train_freq", "lr_schedule", "ep_info_buffer",
                  "ep_success_buffer")  # fmt: skip
_UNSET_UNTIL_LEARN = ("ep_info_buffer", "ep_success_buffer")  # SB3 makes them in learn: None in an untrained zip


def first_line(error: BaseException) -> str:
    """The first line of ``error``'s message (torch's and numpy's run to several), or its type's name if it has none."""
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def saved_episodes(model_path: Path) -> int | None:
    """The episode count a saved model was trained for (its ``_episode_num``), None if there is no readable one."""
    try:
        return int((saved_model_data(model_path) or {})["_episode_num"])
    except (KeyError, ValueError, TypeError, OverflowError):
        return None


def run_wrapping(config: dict[str, Any]) -> dict[str, Any]:
    """``make_vec_env``'s wrapping for a run, from its config: frame stacking for dqn, the previous action and reward
    if asked (``model_wrapping.observation_wrapping`` reads the same back from a trained model's observation space),
    and SB3's ``VecMonitor`` for the two SB3 algorithms (DRQN counts its episodes itself)."""
    return {
        "frame_stack": config["frame_stack"] if config["algo"] == "dqn" else 1,
        "previous_action_reward": config["previous_action_reward"],
        "visit_targets": config["visit_targets"],
        "home_targets": config["home_targets"],
        "monitor": config["algo"] != "drqn",
        "training_rewards": config["training_rewards"],
    }


def build_algorithm(config: dict[str, Any], venv: Any, seed: int, tensorboard_log: str | None = None) -> BaseAlgorithm:
    """A fresh ``config["algo"]`` model on ``venv`` from the config's section for it (``train`` and ``tune``)."""
    algo = config["algo"]
    kwargs = dict(config.get(algo) or {})
    policy = kwargs.pop("policy")
    if "learning_rate" in kwargs:
        kwargs["learning_rate"] = learning_rate(kwargs["learning_rate"])
    if isinstance(kwargs.get("train_freq"), list):  # YAML has no tuples: [4, episode] is SB3's (4, "episode")
        frequency = kwargs["train_freq"] = tuple(kwargs["train_freq"])
        if len(frequency) != 2 or isinstance(frequency[0], bool) or not isinstance(frequency[0], int):
            raise UserError(f"{algo}.train_freq must be a number of steps or [N, step] / [N, episode], got {frequency}")
        if frequency[1] not in ("step", "episode"):
            raise UserError(f"{algo}.train_freq counts step or episode, got {frequency[1]!r}")
        if frequency[1] == "episode" and venv.num_envs > 1:  # SB3's DQN finds out only in learn
            raise UserError(f"{algo}.train_freq counts episodes, which needs n_envs 1; count it in steps instead")
    if algo == "recurrent-ppo" and kwargs.get("normalize_advantage", True):
        rollout, batch = kwargs.get("n_steps", 128) * venv.num_envs, kwargs.get("batch_size", 128)
        if isinstance(rollout, int) and isinstance(batch, int) and batch > 0 and rollout % batch == 1:
            # The rollout's last minibatch would hold one step, whose advantage normalises to NaN.
            raise UserError(
                f"recurrent-ppo: n_steps x n_envs = {rollout} leaves a last minibatch of one step for batch_size "
                f"{batch} (its advantage normalises to NaN); choose a batch_size that divides it"
            )
    kwargs = with_run_arguments(config, venv, kwargs)
    try:
        check_arguments(kwargs, SB3_ARGUMENT_RANGES.get(algo, {}))
        if algo != "drqn":  # DRQN's policies check their own sizes
            check_layer_sizes(kwargs.get("policy_kwargs"))
        check_run_memory(config, venv, kwargs)
        return algorithm_class(algo)(
            policy, venv, seed=seed, device=config["device"], tensorboard_log=tensorboard_log, **kwargs
        )
    # SB3 asserts some of its settings; torch raises RuntimeError (a negative size) and numpy MemoryError.
    except (TypeError, ValueError, KeyError, AssertionError, RuntimeError, MemoryError) as error:
        hint = _policy_hint(error, config) if algo == "drqn" else ""
        raise UserError(f"cannot build {algo} from the config's {algo} section: {first_line(error)}{hint}") from None


def with_run_arguments(config: dict[str, Any], venv: Any, kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` with the arguments a run setting adds to DRQN's: the LSTM-only inputs of the previous action and
    reward, the size of the visit targets."""
    if config["algo"] != "drqn":
        return kwargs
    kwargs = dict(kwargs)
    if config["previous_action_reward"]:
        # The wrapper's one-hot action and reward go to the LSTM directly, as in R2D2.
        policy_kwargs = dict(kwargs.get("policy_kwargs") or {})
        policy_kwargs.setdefault("lstm_only_inputs", extra_inputs(venv.action_space))
        kwargs["policy_kwargs"] = policy_kwargs
    if config["visit_targets"]:
        kwargs.setdefault("auxiliary_targets", venv.n_targets)  # VecVisitTargets', under any wrapper above it
    return kwargs


def check_layer_sizes(policy_kwargs: Any) -> None:
    """Raise ``ValueError`` for a layer size of SB3's policies (``net_arch``, its ``pi``/``vf`` branches, the LSTM's
    units and layers) that is not a positive integer: SB3 builds a zero-width layer, whose output is its bias alone."""
    if not isinstance(policy_kwargs, dict):
        return
    arch = policy_kwargs.get("net_arch")
    branches = arch if isinstance(arch, dict) else {"": arch}
    for branch, sizes in branches.items():
        name = f"net_arch.{branch}" if branch else "net_arch"
        if isinstance(sizes, list) and not all(_positive_int(size) for size in sizes):
            raise ValueError(f"policy_kwargs.{name} must list positive layer sizes, got {sizes}")
    for name in ("lstm_hidden_size", "n_lstm_layers"):
        if name in policy_kwargs and not _positive_int(policy_kwargs[name]):
            raise ValueError(f"policy_kwargs.{name} must be a positive integer, got {policy_kwargs[name]!r}")


def _positive_int(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool) and value > 0


def check_run_memory(config: dict[str, Any], venv: Any, kwargs: dict[str, Any] | None = None) -> None:
    """Refuse (``UserError``) a run of ``config`` on ``venv`` that would not fit in the memory free now; ``kwargs``:
    its algorithm's arguments, if not the config's section as written."""
    config_memory(config, venv, kwargs).check(available_memory())


def check_greenhouses_memory(config: dict[str, Any]) -> None:
    """Refuse (``UserError``) a run whose ``n_envs`` greenhouses (with their stacked frames) would not fit in the
    memory free now: checked before they are built, as the model is."""
    harvest = HarvestConfig.from_kwargs(**config["env"])
    shape = Layout.from_string(harvest.layout).shape if harvest.layout else (harvest.height, harvest.width)
    frames = run_wrapping(config)["frame_stack"]
    greenhouses_memory(config["algo"], config["n_envs"], shape, harvest.view_radius, frames).check(available_memory())


def config_memory(config: dict[str, Any], venv: Any, kwargs: dict[str, Any] | None = None) -> RunMemory:
    """What a run of ``config`` on ``venv`` allocates (``memory.run_memory``); ``kwargs``: its algorithm's arguments,
    if not the config's section as written."""
    algo = config["algo"]
    kwargs = with_run_arguments(config, venv, config.get(algo) or {}) if kwargs is None else kwargs
    on_cpu = get_device(config["device"]).type == "cpu"
    return run_memory(algo, algorithm_class(algo), kwargs, venv.observation_space, int(venv.action_space.n),
                      venv.num_envs, networks_on_cpu=on_cpu)  # fmt: skip


# The policy arguments gh-harvest adds for a run setting, whatever the config's policy_kwargs.
_ADDED_POLICY_ARGUMENTS = {
    "lstm_only_inputs": "previous_action_reward",
    "auxiliary_targets": "visit_targets",
    "action_count_head": "action_count_loss",
}


def _policy_hint(error: Exception, config: dict[str, Any]) -> str:
    """Why a DRQN policy got an argument it does not take: gh-harvest added it for a run setting, or the config's
    policy_kwargs hold it (the preset's LstmQPolicy keys merge into a config's own)."""
    found = re.search(r"unexpected keyword argument '(\w+)'", str(error))
    if found is None:
        return ""
    key = found.group(1)
    if key in _ADDED_POLICY_ARGUMENTS:
        return f" (gh-harvest passes {key} with {_ADDED_POLICY_ARGUMENTS[key]}: the policy must accept it)"
    given = (config.get("drqn") or {}).get("policy_kwargs")
    if isinstance(given, dict) and key in given and key in _preset_policy_arguments():
        return " (policy_kwargs merge into the preset's LstmQPolicy ones: accept that key, or set policy_kwargs: null)"
    return ""


def _preset_policy_arguments() -> set[str]:
    """The arguments of the presets' DRQN policy, ``LstmQPolicy``, found as any plugin is (none if it is not)."""
    try:
        return set(inspect.signature(resolve_policy("LstmQPolicy", DRQN.policy_aliases)).parameters)
    except ValueError:
        return set()
