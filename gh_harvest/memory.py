"""What a run's replay memory, networks and training batches will take, measured against the memory this machine
has free, so that a size it cannot hold is refused in one line before anything is allocated.

numpy and torch fail only on an allocation larger than the machine could ever map; a smaller one that does not
fit is granted lazily and ends, hours into a run, in swapping or the kernel's OOM killer. The estimates count the
arrays each algorithm allocates (``tests/test_memory.py`` holds them to the real buffers' sizes).
"""

from __future__ import annotations

import inspect
import numbers
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from gh_harvest.errors import UserError

FLOAT = 4  # bytes of a float32
# Copies of each network weight in memory: the online weights, their gradients, Adam's two moments, the target's.
WEIGHT_COPIES = 5
_CGROUP_LIMITS = (  # cgroup v2, then v1: a container's limit, which /proc/meminfo does not show
    ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),
    ("/sys/fs/cgroup/memory/memory.limit_in_bytes", "/sys/fs/cgroup/memory/memory.usage_in_bytes"),
)


def available_memory() -> int | None:
    """Bytes this process can still allocate without swapping: ``MemAvailable``, or less under a cgroup limit;
    None where neither can be read."""
    free = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                free = int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    if free is None:
        try:
            free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (OSError, ValueError, AttributeError):
            return None
    for limit_file, usage_file in _CGROUP_LIMITS:
        try:
            limit, usage = int(Path(limit_file).read_text()), int(Path(usage_file).read_text())
        except (OSError, ValueError):  # absent, or "max": no limit
            continue
        free = min(free, max(0, limit - usage))
        break
    return free


def format_bytes(count: float) -> str:
    """``count`` bytes for people, in powers of 1000: ``616 B``, ``123 MB``, ``2.46 TB``."""
    units = ("B", "kB", "MB", "GB", "TB", "PB")
    power = 0
    while count >= 1000 and power < len(units) - 1:
        count /= 1000
        power += 1
    return f"{count:.3g} {units[power]}"


def _sizes(value: Any, default: Iterable[int]) -> list[int]:
    """Layer sizes from a ``net_arch``-like setting: its positive integers, the default if it is none of them."""
    if isinstance(value, dict):  # SB3's dict(pi=[...], vf=[...]): both branches
        return [size for branch in value.values() for size in _sizes(branch, [])]
    if not isinstance(value, (list, tuple)):
        return list(default)
    return [int(size) for size in value if _is_count(size) and size > 0]


def _count(value: Any, default: int) -> int:
    """A positive integer setting, the default where it is not one (the constructor refuses it then)."""
    return int(value) if _is_count(value) and value > 0 else default


def _is_count(value: Any) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def mlp_parameters(inputs: int, sizes: list[int], outputs: int) -> int:
    """Weights and biases of linear layers ``inputs -> sizes... -> outputs`` (no output layer if ``outputs`` is 0)."""
    widths = [inputs, *sizes, *([outputs] if outputs else [])]
    return sum((a + 1) * b for a, b in zip(widths, widths[1:], strict=False))


def lstm_parameters(inputs: int, hidden: int, layers: int) -> int:
    """Weights and biases of ``nn.LSTM(inputs, hidden, layers)``: four gates per layer, the first fed ``inputs``, the
    others ``hidden`` (counted without a loop: ``layers`` may be absurd)."""
    return 4 * hidden * (inputs + hidden + 2) + (layers - 1) * 4 * hidden * (2 * hidden + 2)


class RunMemory:
    """The bytes one training of an algorithm allocates, by part: ``parts`` maps a part's name to (bytes, the
    setting that sizes it)."""

    def __init__(self, algo: str, parts: dict[str, tuple[int, str]]):
        self.algo = algo
        self.parts = parts

    @property
    def total(self) -> int:
        """All parts together."""
        return sum(size for size, _ in self.parts.values())

    def check(self, available: int | None) -> None:
        """Raise ``UserError`` if the parts do not fit in ``available`` bytes (None: unknown, nothing is checked)."""
        if available is None or self.total <= available:
            return
        parts = ", ".join(f"{name} {format_bytes(size)}" for name, (size, _) in self.parts.items() if size)
        biggest = max(self.parts.values())[1]
        raise UserError(
            f"this {self.algo} run needs about {format_bytes(self.total)} of memory ({parts}), but "
            f"{format_bytes(available)} is available; lower {biggest}"
        )


def _defaults(cls: Callable[..., Any]) -> dict[str, Any]:
    """The defaults of ``cls``'s keyword arguments."""
    return {
        name: parameter.default
        for name, parameter in inspect.signature(cls).parameters.items()
        if parameter.default is not inspect.Parameter.empty
    }


def run_memory(
    algo: str,
    algorithm: type,
    kwargs: dict[str, Any],
    observation_space: Any,
    n_actions: int,
    n_envs: int,
    networks_on_cpu: bool = True,
) -> RunMemory:
    """What ``algorithm(policy, env, **kwargs)`` (the run's ``algo``) allocates for ``n_envs`` envs, its replay
    buffer full (as it is once the run has filled it, or read it back from a checkpoint). ``networks_on_cpu`` False
    leaves out the networks and the training batches (they live on the GPU)."""
    settings = {**_defaults(algorithm), **kwargs}
    shape = _Shape(observation_space, n_actions, n_envs, settings.get("policy_kwargs") or {})
    parts = {"drqn": _drqn_parts, "dqn": _dqn_parts}.get(algo, _recurrent_ppo_parts)(settings, shape)
    named = {name: (size, f"{algo}.{setting}") for name, (size, setting) in parts.items()}
    if not networks_on_cpu:
        named = {name: part for name, part in named.items() if name.endswith(" buffer")}
    return RunMemory(algo, named)


class _Shape:
    """What the arrays of a run are sized by: its observation, actions, envs and policy settings."""

    def __init__(self, observation_space: Any, n_actions: int, n_envs: int, policy: dict[str, Any]):
        self.obs_size = int(np.prod(observation_space.shape))
        self.obs_bytes = self.obs_size * np.dtype(observation_space.dtype).itemsize
        self.n_actions = n_actions
        self.n_envs = n_envs
        self.policy = policy


def _replay_rows(settings: dict[str, Any], shape: _Shape) -> int:
    """Replay rows (steps of all envs): ``buffer_size`` split over the envs, as SB3 splits it."""
    return shape.n_envs * max(_count(settings.get("buffer_size"), 1) // shape.n_envs, 1)


def _drqn_parts(settings: dict[str, Any], shape: _Shape) -> dict[str, tuple[int, str]]:
    policy = shape.policy
    hidden, layers = _count(policy.get("lstm_hidden_size"), 64), _count(policy.get("n_lstm_layers"), 1)
    targets = _count(settings.get("auxiliary_targets"), 0)
    # SequenceReplayBuffer per step: observation and next one, action (int64), reward, two flags (bool), the
    # episode step (int64), the action counts, the auxiliary targets and the LSTM state (h and c) that acted.
    per_step = 2 * shape.obs_bytes + 8 + FLOAT + 2 + 8 + FLOAT * (shape.n_actions + targets + 2 * layers * hidden)
    encoder, head = _sizes(policy.get("net_arch"), [64]), _sizes(policy.get("q_net_arch"), [])
    extra = _count(policy.get("lstm_only_inputs"), 0)
    inputs = max(shape.obs_size - extra, 1)
    weights = mlp_parameters(inputs, encoder, 0) + mlp_parameters(hidden, head, shape.n_actions)
    weights += lstm_parameters((encoder[-1] if encoder else inputs) + extra, hidden, layers) + (hidden + 1) * targets
    if settings.get("action_count_loss"):
        weights += (hidden + 1) * shape.n_actions  # the count head
    burn_in = 0 if settings.get("episode_windows") else _count(settings.get("burn_in"), 0)
    window = _count(settings.get("seq_len"), 1) + burn_in + 1
    # Per window row of a batch: the raw and float observation, the encoder's, the LSTM's (four gates, cell and
    # output) and the head's activations, kept for the backward pass.
    activations = shape.obs_size + sum(encoder) + 6 * hidden * layers + sum(head) + shape.n_actions
    batch = _count(settings.get("batch_size"), 1) * window * (shape.obs_bytes + FLOAT * activations)
    return {
        "networks": (WEIGHT_COPIES * FLOAT * weights, "policy_kwargs (lstm_hidden_size, net_arch)"),
        "replay buffer": (_replay_rows(settings, shape) * per_step, "buffer_size"),
        "training batch": (batch, "batch_size"),
    }


def _dqn_parts(settings: dict[str, Any], shape: _Shape) -> dict[str, tuple[int, str]]:
    arch = _sizes(shape.policy.get("net_arch"), [64, 64])
    # SB3's ReplayBuffer per step: observation and next one, action (int64), reward, done and timeout (float32).
    per_step = 2 * shape.obs_bytes + 8 + 3 * FLOAT
    batch = _count(settings.get("batch_size"), 1) * 2 * FLOAT * (shape.obs_size + sum(arch) + shape.n_actions)
    return {
        "networks": (WEIGHT_COPIES * FLOAT * mlp_parameters(shape.obs_size, arch, shape.n_actions), "policy_kwargs"),
        "replay buffer": (_replay_rows(settings, shape) * per_step, "buffer_size"),
        "training batch": (batch, "batch_size"),
    }


def _recurrent_ppo_parts(settings: dict[str, Any], shape: _Shape) -> dict[str, tuple[int, str]]:
    policy = shape.policy
    hidden, layers = _count(policy.get("lstm_hidden_size"), 256), _count(policy.get("n_lstm_layers"), 1)
    arch = _sizes(policy.get("net_arch"), [64, 64, 64, 64])  # the actor's and the critic's
    weights = 2 * lstm_parameters(shape.obs_size, hidden, layers) + mlp_parameters(hidden, arch, 0)
    # RecurrentRolloutBuffer per step: observation, action (int64), six float32 figures and the four LSTM states.
    per_step = shape.obs_bytes + 8 + 6 * FLOAT + 4 * FLOAT * layers * hidden
    rollout = _count(settings.get("n_steps"), 1) * shape.n_envs * per_step
    batch = _count(settings.get("batch_size"), 1) * FLOAT * (shape.obs_size + 6 * hidden * layers)
    return {
        "networks": (WEIGHT_COPIES * FLOAT * weights, "policy_kwargs (lstm_hidden_size, net_arch)"),
        "rollout buffer": (rollout, "n_steps"),
        "training batch": (batch, "batch_size"),
    }


def greenhouses_memory(algo: str, n_envs: int, shape: tuple[int, int], view_radius: int, frame_stack: int) -> RunMemory:
    """What ``n_envs`` greenhouses of ``shape`` (height, width) allocate: the batched world (``World``) and, stacked,
    ``frame_stack`` observations of each; the envs are built before the model, so they are checked first."""
    padded = (shape[0] + 2 * view_radius) * (shape[1] + 2 * view_radius)
    window = 3 * (2 * view_radius + 1) ** 2
    # World per env: four arrays over its padded cells (uint8, int16, uint8, int32), nine counters (int64) and its
    # random generator (about 1 kB of Python objects); the frame stack keeps frame_stack windows of it.
    per_env = 8 * padded + 9 * 8 + 1000
    parts = {"greenhouses": (n_envs * per_env, "n_envs")}
    if frame_stack > 1:
        parts["frame stack"] = (n_envs * window * frame_stack, "frame_stack")
    return RunMemory(algo, parts)
