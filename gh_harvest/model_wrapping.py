"""How a trained model saw the greenhouse, from its inputs (``gh_harvest.model_inputs``): the ``make_vec_env``
wrapping to play it with (frame stacking, the previous action and reward), and a one-line error for a model of
another variant."""

from __future__ import annotations

from typing import Any

from gymnasium import spaces

from gh_harvest.actions import action_names
from gh_harvest.config import HarvestConfig
from gh_harvest.controller import Controller
from gh_harvest.env import VARIANTS
from gh_harvest.env_ids import DEFAULT_ENV_ID
from gh_harvest.errors import UserError
from gh_harvest.model_inputs import read_inputs, wrapping


def observation_wrapping(agent: Any, config: HarvestConfig) -> dict[str, Any]:
    """The ``make_vec_env`` wrapping ``agent`` was trained with, from its inputs record (``gh_harvest.model_inputs``)
    or, for a model saved without one, its observation space; error if none fits.

    ``{"frame_stack": k, "previous_action_reward": bool}``: k stacked observations (1 for none), and whether the
    observation carries the previous action and reward (``gh_harvest.wrappers``). An agent whose action space is
    not this greenhouse's (a model of another variant) is an error too (``check_action_space``). A planner or a
    ``Controller`` (which builds its inputs itself) plays the plain env.
    """
    check_action_space(agent, config)
    if getattr(agent, "observation_space", None) is None or isinstance(agent, Controller):
        return wrapping({"frame_stack": 1, "previous_action_reward": None})
    return wrapping(read_inputs(agent, config))


def check_action_space(agent: Any, config: HarvestConfig) -> None:
    """Error (one line) if ``agent`` has an action space and it is not this greenhouse's (planners have none)."""
    space = getattr(agent, "action_space", None)
    names = action_names(config)
    env_space = spaces.Discrete(len(names))
    if space is None or space == env_space:
        return
    n = getattr(space, "n", None)
    registered = {DEFAULT_ENV_ID: {}, **VARIANTS}
    variants = [
        env_id for env_id, kwargs in registered.items() if len(action_names(HarvestConfig.from_kwargs(**kwargs))) == n
    ]
    # Library and command-line users alike: name both.
    if len(variants) == 1:
        hint = f"the env settings of {variants[0]} ({_env_kwargs_of(variants[0])}; --env-id {variants[0]})"
    elif variants:
        default = f", none for {DEFAULT_ENV_ID}" if DEFAULT_ENV_ID in variants else ""
        hint = (
            f"the env settings of its variant, one of {', '.join(variants)} "
            f"(env_kwargs=gh_harvest.VARIANTS[<id>]{default}; --env-id <id>)"
        )
    else:
        hint = "the env settings it was trained with (env_kwargs; its run's env, or --env-id)"
    raise UserError(
        f"the model acts in {space}, but this greenhouse's action space is {env_space} ({', '.join(names)}): "
        f"it was trained on another variant or other env settings; evaluate it with {hint}"
    )


def _env_kwargs_of(env_id: str) -> str:
    """How the library spells a registered env's settings, for error messages."""
    return "no env_kwargs" if env_id == DEFAULT_ENV_ID else f"env_kwargs=gh_harvest.VARIANTS[{env_id!r}]"
