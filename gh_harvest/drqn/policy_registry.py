"""Finding DRQN's policy by name, and checking that it is a recurrent Q-policy DRQN can drive.

A name resolves through DRQN's ``policy_aliases``, then the ``gh_harvest.policies`` entry-point group.
"""

from __future__ import annotations

import re
from importlib.metadata import EntryPoint, distributions

import numpy as np
from stable_baselines3.common.policies import BasePolicy

POLICY_ENTRY_POINT_GROUP = "gh_harvest.policies"


def policy_declarations() -> dict[str, list[tuple[str, EntryPoint]]]:
    """Each name in the ``gh_harvest.policies`` group with its ``(package, entry point)`` declarations.

    They are in the order found, one per package (by its normalised name: ``gh_harvest`` is ``gh-harvest``).

    Walks all distributions rather than ``entry_points(group=...)``, which keeps only the first metadata found per
    distribution name: a stale ``*.egg-info`` in the working directory would hide the installed declarations of
    names it lacks. Of one package's metadata found twice, the first on the path counts, as Python imports it.
    """
    declared: dict[str, list[tuple[str, EntryPoint]]] = {}
    for dist in distributions():
        name = dist.metadata.get("Name")
        package = re.sub(r"[-_.]+", "-", name).lower() if name else f"(unnamed, at {dist.locate_file('')})"
        for entry_point in dist.entry_points:
            if entry_point.group == POLICY_ENTRY_POINT_GROUP:
                found = declared.setdefault(entry_point.name, [])
                if all(other != package for other, _ in found):
                    found.append((package, entry_point))
    return declared


def policy_entry_points() -> list[EntryPoint]:
    """Every entry point of the ``gh_harvest.policies`` group, the first found of each name."""
    return [found[0][1] for found in policy_declarations().values()]


def resolve_policy(name: str, aliases: dict[str, type[BasePolicy]]) -> type[BasePolicy]:
    """A policy class by name: the algorithm's ``policy_aliases`` first, then the ``gh_harvest.policies`` entry points.

    Another package adds a policy by declaring ``[project.entry-points."gh_harvest.policies"] MyPolicy = "pkg:Cls"``.
    A name two packages declare differently is refused rather than left to the install order.
    """
    if name in aliases:
        return aliases[name]
    declared = policy_declarations()
    if name not in declared:
        known = sorted(set(aliases) | set(declared))
        raise ValueError(
            f"unknown policy {name!r}; known policies: {', '.join(known)} "
            f"(add one through the {POLICY_ENTRY_POINT_GROUP!r} entry-point group, or pass the class)"
        )
    (package, entry_point), *others = declared[name]
    clashing = [f"{other} ({found.value})" for other, found in others if found.value != entry_point.value]
    if clashing:
        raise ValueError(
            f"policy {name!r} is declared by several packages: {package} ({entry_point.value}), "
            f"{', '.join(clashing)}; uninstall all but one, or pass the policy class itself"
        )
    where = f"entry point {entry_point.value} of the package {package}"
    try:
        policy_class = entry_point.load()
    except Exception as error:  # a plugin can fail in any way
        raise ValueError(
            f"policy {name!r} ({where}) cannot be imported: {type(error).__name__}: {error}; fix or reinstall {package}"
        ) from error  # the traceback, for the plugin's author
    if not (isinstance(policy_class, type) and issubclass(policy_class, BasePolicy)):
        raise ValueError(f"policy {name!r} ({where}) is not an SB3 BasePolicy subclass; fix {package}'s entry point")
    return policy_class


# What DRQN uses (docs/policies.md, "Writing a policy")
RECURRENT_Q_POLICY = ("q_net", "q_net_target", "optimizer", "initial_state", "act", "set_training_mode")
RECURRENT_Q_NETWORK = ("features", "q_head")


def check_recurrent_q_policy(policy: BasePolicy, n_envs: int) -> None:
    """Refuse, in one line, a policy that lacks what DRQN uses, or whose state is not the ``(h, c)`` pair it carries."""
    name = type(policy).__name__
    q_net = getattr(policy, "q_net", None)
    missing = [attr for attr in RECURRENT_Q_POLICY if not hasattr(policy, attr)]
    missing += [f"q_net.{attr}" for attr in RECURRENT_Q_NETWORK if q_net is not None and not hasattr(q_net, attr)]
    if type(policy).predict is BasePolicy.predict:  # SB3's ignores the state
        missing.append("predict of its own (BasePolicy's ignores the state)")
    if missing:
        # e.g. DRQN.load of another algorithm's zip
        raise ValueError(
            f"{name} is not a recurrent Q-policy for DRQN: it has no {', '.join(missing)} (see LstmQPolicy); "
            "a model of another algorithm loads with that algorithm's class"
        )
    state = policy.initial_state(n_envs)
    pair = isinstance(state, tuple) and len(state) == 2 and all(isinstance(s, np.ndarray) for s in state)
    if not (pair and state[0].ndim == 3 and state[0].shape[1] == n_envs and state[0].shape == state[1].shape):
        got = [getattr(s, "shape", type(s).__name__) for s in state] if isinstance(state, tuple) else type(state)
        raise ValueError(
            f"{name}.initial_state({n_envs}) must return (h, c), two numpy arrays of shape (layers, {n_envs}, hidden) "
            f"(a core without a cell state, such as a GRU, returns zeros of h's shape for c), got {got}"
        )
    if any(s.dtype != np.float32 for s in state):  # the buffer stores float32
        raise ValueError(f"{name}.initial_state must return float32 arrays, got {state[0].dtype} and {state[1].dtype}")
