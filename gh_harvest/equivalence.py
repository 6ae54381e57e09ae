"""Do two controllers take the same actions on held-out episodes? Where they part, by how much were they tied?

``compare(reference, other)`` plays the same held-out episodes (``evaluate``'s protocol) with each and compares
their actions step by step. Until an episode's first differing action both saw the same observations, so their
Q-values there score the same inputs: ``max_q_difference`` is the largest gap between them, the arithmetic's
disagreement (another runtime sums floats in another order). An episode that parts does so at a step where the
reference's values of the two actions were within ``q_gap`` of each other, at most twice that step's difference:
a near-tie that float rounding flipped.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from gh_harvest.controller import Controller
from gh_harvest.evaluation import evaluate
from gh_harvest.seeds import EVAL_SEED_START


@dataclass(frozen=True)
class Comparison:
    """Two controllers on the same ``episodes``: how many played alike, and each episode where they parted."""

    episodes: int
    same_episodes: int
    steps_compared: int  # steps both played from the same history: all of a same episode, up to the parting step
    max_q_difference: float  # the largest |Q_reference - Q_other| over those steps
    max_abs_q: float  # the largest |Q_reference| over them: the scale of the difference
    parted: tuple[dict[str, Any], ...]  # per parted episode: episode, step, actions, q_gap, q_difference

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures."""
        return asdict(self) | {"parted": list(self.parted)}


class Recorded(Controller):
    """A controller that plays as ``inner`` does and keeps every batch of actions and Q-values it returned."""

    def __init__(self, inner: Controller):
        super().__init__(inner.observation_shape, inner.observation_dtype, inner.n_actions)
        self.inner = inner
        self.actions: list[np.ndarray] = []
        self.values: list[np.ndarray] = []

    def reset(self, envs: Any = None) -> None:
        self.inner.reset(envs)

    def act(self, observation: Any, reward: Any = 0.0) -> int | np.ndarray:
        actions = self.inner.act(observation, reward)
        if self.inner.q_values is None:
            raise ValueError(f"{type(self.inner).__name__} gives no Q-values to compare")
        self.actions.append(np.array(actions, ndmin=1))
        self.values.append(np.array(self.inner.q_values, ndmin=2))
        return actions


def compare(
    reference: Controller,
    other: Controller,
    n_episodes: int = 1000,
    seed: int = EVAL_SEED_START,
    env_kwargs: dict[str, Any] | None = None,
) -> Comparison:
    """Play episodes ``seed + k``, k < ``n_episodes``, with both controllers (all at once, a batch each) and compare
    them step by step."""
    played = []
    for controller in (reference, other):
        recorded = Recorded(controller)
        result = evaluate(recorded, n_episodes, seed=seed, env_kwargs=env_kwargs, batch_size=n_episodes)
        played.append((np.stack(recorded.actions), np.stack(recorded.values), np.array(result.steps)))
    (actions_a, values_a, steps_a), (actions_b, values_b, steps_b) = played
    horizon = min(len(actions_a), len(actions_b))
    step = np.arange(horizon)[:, None]
    both = step < np.minimum(steps_a, steps_b)[None, :]  # steps each episode ran in both plays
    differs = both & (actions_a[:horizon] != actions_b[:horizon])
    parted_at = np.where(differs.any(axis=0), differs.argmax(axis=0), np.iinfo(np.int64).max)
    same_history = both & (step <= parted_at[None, :])  # up to and with the parting step: the same inputs
    difference = np.abs(values_a[:horizon] - values_b[:horizon]).max(axis=2)
    parted = []
    for k in np.flatnonzero(differs.any(axis=0) | (steps_a != steps_b)).tolist():
        t = int(parted_at[k]) if parted_at[k] < horizon else int(min(steps_a[k], steps_b[k]))
        row = {"episode": k, "step": t}
        if t < horizon and differs[t, k]:
            a, b = int(actions_a[t, k]), int(actions_b[t, k])
            row |= {"actions": [a, b], "q_gap": float(values_a[t, k, a] - values_a[t, k, b]),
                    "q_difference": float(difference[t, k])}  # fmt: skip
        parted.append(row)
    return Comparison(
        episodes=n_episodes,
        same_episodes=n_episodes - len(parted),
        steps_compared=int(same_history.sum()),
        max_q_difference=float(difference[same_history].max()),
        max_abs_q=float(np.abs(values_a[:horizon][same_history]).max()),
        parted=tuple(parted),
    )
