"""What a model's inputs are: the observation the env gives, and what training put around it.

A model trained behind ``VecPreviousActionReward`` or ``VecFrameStack`` sees vectors a plain env does not give. The
model records how they were built in its ``inputs`` attribute, which SB3 saves in the zip's ``data`` as any other
setting::

    {"format": 1, "observation": {"shape": [3, 3, 3], "dtype": "uint8"}, "frame_stack": 1,
     "previous_action_reward": {"reward_scale": 0.001},  # or None
     "env": {...HarvestConfig fields...}}                  # or None for another env

``read_inputs`` gives that record, or for a zip saved before it existed, the same read back from the model's
observation space (``"source"`` says which). ``gh_harvest.agent.Agent``, ``evaluate`` and ``gh-harvest export``
build the model's inputs from it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecFrameStack

from gh_harvest.actions import action_names
from gh_harvest.config import HarvestConfig
from gh_harvest.env import HarvestEnv, observation_space
from gh_harvest.errors import UserError
from gh_harvest.vec_env import HarvestVecEnv
from gh_harvest.wrappers import (
    DEFAULT_REWARD_SCALE,
    PreviousActionReward,
    VecPreviousActionReward,
    augmented_space,
    is_augmented,
)

INPUTS_FORMAT = 1
RECORDED, INFERRED = "recorded in the model", "read from the observation space (a model saved without the record)"


def inputs_record(
    observation: spaces.Box, frame_stack: int, reward_scale: float | None, config: HarvestConfig | None
) -> dict[str, Any]:
    """The record of a model whose env gives ``observation``, stacked ``frame_stack`` times along the last axis,
    with the previous action and reward appended if ``reward_scale`` is not None (``gh_harvest.wrappers``)."""
    return {
        "format": INPUTS_FORMAT,
        "observation": {"shape": [int(d) for d in observation.shape], "dtype": np.dtype(observation.dtype).name},
        "frame_stack": int(frame_stack),
        "previous_action_reward": None if reward_scale is None else {"reward_scale": float(reward_scale)},
        "env": None if config is None else dataclasses.asdict(config),
    }


def model_space(inputs: dict[str, Any], action_space: spaces.Discrete) -> spaces.Box:
    """The observation space a model with these inputs sees (its own, up to SB3's transposition of images)."""
    raw = inputs["observation"]
    shape, dtype = tuple(raw["shape"]), np.dtype(raw["dtype"])
    low, high = (0, 255) if dtype == np.uint8 else (-np.inf, np.inf)
    stacked = spaces.Box(low, high, (*shape[:-1], shape[-1] * inputs["frame_stack"]), dtype)
    return stacked if inputs["previous_action_reward"] is None else augmented_space(stacked, action_space)


def describe_env(env: VecEnv) -> dict[str, Any] | None:
    """The record of what a model trained on ``env`` takes, read from its wrappers; None where it cannot be read."""
    frame_stack, reward_scale = 1, None
    while isinstance(env, VecEnvWrapper):
        if isinstance(env, VecPreviousActionReward):
            reward_scale = env.reward_scale
        elif isinstance(env, VecFrameStack):
            if env.stacked_obs.channels_first:
                return None  # stacked along the first axis: not what Agent and export rebuild
            frame_stack = env.stacked_obs.n_stack
        env = env.venv
    config = env.config if isinstance(env, HarvestVecEnv) else None
    raw = env.observation_space
    if isinstance(env, DummyVecEnv) and env.num_envs:
        inner: gym.Env = env.envs[0]
        while isinstance(inner, gym.Wrapper):
            if isinstance(inner, PreviousActionReward):
                reward_scale = inner.reward_scale
                raw = inner.env.observation_space
            inner = inner.env
        config = inner.config if isinstance(inner, HarvestEnv) else None
    if not isinstance(raw, spaces.Box):
        return None
    return inputs_record(raw, frame_stack, reward_scale, config)


def record_inputs(model: Any) -> None:
    """Set ``model.inputs`` from its env's wrappers, unless it has a record or no env; a record that does not give
    the model's own observation space (a wrapper this module does not know) is left out."""
    if getattr(model, "inputs", None) is not None or getattr(model, "env", None) is None:
        return
    inputs = describe_env(model.env)
    if inputs is not None and isinstance(model.action_space, spaces.Discrete):
        expected = model_space(inputs, model.action_space)
        if _untransposed_shape(model.observation_space) == expected.shape:
            model.inputs = inputs


def read_inputs(model: Any, config: HarvestConfig | None = None) -> dict[str, Any]:
    """The model's inputs record (``"source"`` added), or for a model without one, the record read back from its
    observation space on ``config``'s greenhouse (default: the default one); a ``UserError`` if the model's
    observations are not that greenhouse's (a record is checked against ``config`` when one is given)."""
    recorded = getattr(model, "inputs", None)
    if recorded is not None:
        shape = tuple(recorded["observation"]["shape"])
        if config is not None and shape != observation_space(config).shape:
            raise _other_observation(shape, observation_space(config), config)
        return {**recorded, "source": RECORDED}
    config = HarvestConfig() if config is None else config
    env_space = observation_space(config)
    space = model.observation_space
    shape = _untransposed_shape(space)
    if shape == env_space.shape:
        return {**inputs_record(env_space, 1, None, config), "source": INFERRED}
    if len(shape) == 3 and shape[:2] == env_space.shape[:2] and shape[2] % env_space.shape[2] == 0:
        return {**inputs_record(env_space, shape[2] // env_space.shape[2], None, config), "source": INFERRED}
    if is_augmented(space, env_space, spaces.Discrete(len(action_names(config)))):
        # Every model trained before the record used the wrappers' default scale.
        return {**inputs_record(env_space, 1, DEFAULT_REWARD_SCALE, config), "source": INFERRED}
    raise _other_observation(shape, env_space, config)


def wrapping(inputs: dict[str, Any]) -> dict[str, Any]:
    """``make_vec_env``'s wrapping that builds these inputs from the env: ``frame_stack`` and
    ``previous_action_reward``."""
    return {
        "frame_stack": inputs["frame_stack"],
        "previous_action_reward": inputs["previous_action_reward"] is not None,
    }


def _other_observation(shape: tuple[int, ...], env_space: spaces.Box, config: HarvestConfig) -> UserError:
    return UserError(
        f"the model was trained on observations of shape {shape}, but this greenhouse gives {env_space.shape} "
        f"(view_radius {config.view_radius}); evaluate it with the env settings it was trained with"
    )


def _untransposed_shape(space: spaces.Space) -> tuple[int, ...]:
    """``space``'s shape, turned back to (H, W, C) if SB3's ``VecTransposeImage`` made it (C, H, W)."""
    shape = tuple(space.shape)
    return (*shape[1:], shape[0]) if sb3_transposed(space) else shape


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


def refuse_plain_observation(model: Any, observation: Any) -> None:
    """Raise a one-line ``ValueError`` if ``observation`` is the plain env's window while the model takes more
    (the previous action and reward, stacked frames), saying what plays it instead; else nothing.

    ``predict`` cannot build those inputs: it is given neither the reward nor the steps before.
    """
    if isinstance(observation, dict):
        return
    shape, space = np.shape(observation), model.observation_space.shape
    if shape == space or shape[1:] == space:
        return
    try:
        inputs = read_inputs(model)
    except UserError:
        return  # another mismatch: SB3's own error names the shapes
    raw = tuple(inputs["observation"]["shape"])
    if shape != raw and shape[1:] != raw:
        return
    use = "play the plain env with gh_harvest.agent.Agent(model) or Agent.load(zip): agent.reset(), then "
    use += "action = agent.act(observation, reward) at every step"
    if inputs["previous_action_reward"] is not None:
        raise ValueError(
            f"this model takes the previous action and reward with each {raw} window (its inputs are {space} "
            f"vectors), which predict is not given: {use}; or wrap the env in gh_harvest.wrappers.PreviousActionReward"
        )
    raise ValueError(
        f"this model takes the last {inputs['frame_stack']} {raw} windows stacked along the last axis, which predict "
        f"is not given: {use}; or wrap the env in VecFrameStack(venv, {inputs['frame_stack']}, channels_order='last')"
    )


class RecordsInputs:
    """Mixin for an SB3 algorithm class: records its inputs (``record_inputs``) and refuses the plain env's
    observations in ``predict`` where it takes more (``refuse_plain_observation``)."""

    inputs: dict[str, Any] | None = None

    def _setup_model(self) -> None:
        super()._setup_model()  # type: ignore[misc]
        record_inputs(self)

    def predict(self, observation: Any, *args: Any, **kwargs: Any) -> Any:
        refuse_plain_observation(self, observation)
        return super().predict(observation, *args, **kwargs)  # type: ignore[misc]
