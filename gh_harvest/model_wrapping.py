"""How a trained model saw the greenhouse, read back from its spaces: the ``make_vec_env`` wrapping to play it with
(frame stacking, the previous action and reward), and a one-line error for a model of another variant."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space

from gh_harvest.actions import action_names
from gh_harvest.config import HarvestConfig
from gh_harvest.env import VARIANTS, observation_space
from gh_harvest.env_ids import DEFAULT_ENV_ID
from gh_harvest.errors import UserError
from gh_harvest.wrappers import is_augmented


def observation_wrapping(agent: Any, config: HarvestConfig) -> dict[str, Any]:
    """The ``make_vec_env`` wrapping ``agent`` was trained with, from its observation space; error if none fits.

    ``{"frame_stack": k, "previous_action_reward": bool}``: k stacked observations (1 for none), and whether the
    observation carries the previous action and reward (``gh_harvest.wrappers``). An agent whose action space is
    not this greenhouse's (a model of another variant) is an error too (``check_action_space``).
    """
    check_action_space(agent, config)
    space = getattr(agent, "observation_space", None)
    env_space = observation_space(config)
    env_shape = env_space.shape
    if space is None or space.shape == env_shape:
        return {"frame_stack": 1, "previous_action_reward": False}
    shape = tuple(space.shape)
    if sb3_transposed(space):
        # A plain SB3 model's predict transposes (H, W, C) itself.
        shape = (*shape[1:], shape[0])
    if len(shape) == 3 and shape[:2] == env_shape[:2] and shape[2] % env_shape[2] == 0:
        return {"frame_stack": shape[2] // env_shape[2], "previous_action_reward": False}
    if is_augmented(space, env_space, spaces.Discrete(len(action_names(config)))):
        return {"frame_stack": 1, "previous_action_reward": True}
    raise UserError(
        f"the model was trained on observations of shape {shape}, but this greenhouse gives {env_shape} "
        f"(view_radius {config.view_radius}); evaluate it with the env settings it was trained with"
    )


def sb3_transposed(space: spaces.Space) -> bool:
    """Whether ``space`` is a window that SB3's ``VecTransposeImage`` turned from (H, W, C) to (C, H, W).

    SB3 takes a uint8 image's smallest axis for its channels and transposes one whose smallest axis is not the
    first. The models trained here keep the env's layout (``gh_harvest.drqn.drqn.wrap_env_in_its_layout``), plain
    SB3 ones do not; their predict transposes (H, W, C) observations for them (``maybe_transpose``). The windows
    are square, so no (H, W, C) shape reads as a transposed one.
    """
    if not isinstance(space, spaces.Box) or not is_image_space(space):
        return False
    channels, height, width = space.shape
    return int(np.argmin(space.shape)) == 0 and int(np.argmin((height, width, channels))) != 0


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
