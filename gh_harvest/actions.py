"""The robot's actions: their numbers and names, and the checks that refuse anything else in one line.

0 up (row - 1), 1 down (row + 1), 2 left (col - 1), 3 right (col + 1); 4 pick, with ``pick_action``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gh_harvest.config import HarvestConfig

ACTION_NAMES = ("up", "down", "left", "right")
PICK = 4
MOVES = np.array([(-1, 0), (1, 0), (0, -1), (0, 1)])
# What each action does, for descriptions (an exported policy's metadata).
ACTION_MEANINGS = {
    "up": "move to row - 1",
    "down": "move to row + 1",
    "left": "move to column - 1",
    "right": "move to column + 1",
    "pick": "collect one fruit from the plant the robot stands on",
}


def action_names(config: HarvestConfig) -> tuple[str, ...]:
    """The names of the actions under ``config``, in action order."""
    return (*ACTION_NAMES, "pick") if config.pick_action else ACTION_NAMES


def check_actions(actions: np.ndarray, names: tuple[str, ...]) -> None:
    """Raise a ``ValueError`` naming the valid actions unless every action in int64 ``actions`` is one.

    A single vectorised bound check, cheap enough for every batched step: seen as unsigned, a
    negative action is huge, so one comparison catches both ends of the range.
    """
    if np.count_nonzero(actions.view(np.uint64) >= len(names)):
        flat = actions.ravel()
        where = np.flatnonzero((flat < 0) | (flat >= len(names)))
        env = f" (env {where[0]})" if flat.size > 1 else ""
        raise ValueError(f"action {flat[where[0]]}{env} is out of range: {describe_actions(names)}")


def describe_actions(names: tuple[str, ...]) -> str:
    """The valid actions, for error messages: ``the actions are 0 to 3 (0 up, 1 down, 2 left, 3 right)``."""
    valid = ", ".join(f"{i} {name}" for i, name in enumerate(names))
    return f"the actions are 0 to {len(names) - 1} ({valid})"


def non_integer_action(action: Any, dtype: np.dtype, names: tuple[str, ...], env: str = "") -> str:
    """The error message for an action of a non-integer array (``dtype``), in the words of ``check_actions``."""
    kind = f"{'an' if dtype.name[0] in 'aeiou' else 'a'} {dtype.name} array"
    return f"action {action!r}{env} is not an integer ({kind}): {describe_actions(names)}"


def as_action(action: Any, names: tuple[str, ...]) -> np.ndarray:
    """One action of the single env as the int64 batch of one the world steps, or a ``ValueError``.

    Takes a Python int, a numpy integer (SB3's ``DummyVecEnv`` passes ``np.int64`` scalars) or an
    integer array holding one action, of shape ``()`` or ``(1,)`` (as a policy's batch of one gives).
    Anything else is refused rather than converted: ``int(2.5)``, ``int("1")`` or ``int(True)`` would
    play an action nobody chose. A bool is refused although Python counts it an int.
    """
    if isinstance(action, (int, np.integer)) and not isinstance(action, bool):
        # Checked before the conversion: an int beyond int64 is out of range, not an OverflowError.
        if not 0 <= action < len(names):
            raise ValueError(f"action {action} is out of range: {describe_actions(names)}")
        return np.array([action], dtype=np.int64)
    if isinstance(action, np.ndarray):
        if action.shape not in ((), (1,)):
            raise ValueError(
                f"expected one action, an integer (or an integer array of shape () or (1,)), "
                f"got an array of shape {action.shape}"
            )
        if action.dtype.kind in "iu":
            return as_action(action.reshape(())[()], names)
        raise ValueError(non_integer_action(action.item(), action.dtype, names))
    raise ValueError(f"action {action!r} is a {type(action).__name__}, not an integer: {describe_actions(names)}")
