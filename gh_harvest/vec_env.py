"""``HarvestVecEnv``: many greenhouses stepped together with numpy, as a Stable-Baselines3 ``VecEnv``."""

from __future__ import annotations

import copy
import numbers
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from gh_harvest.actions import action_names, check_actions, non_integer_action
from gh_harvest.config import HarvestConfig
from gh_harvest.env import observation_space, reset_options
from gh_harvest.layout import Layout
from gh_harvest.render import render_rgb
from gh_harvest.world import World


def _plain_seed(seed: Any) -> Any:
    """A numpy integer seed as a Python int, which gymnasium's seeding requires; anything else as it is."""
    return int(seed) if isinstance(seed, numbers.Integral) and not isinstance(seed, bool) else seed


class HarvestVecEnv(VecEnv):
    """``n_envs`` copies of ``GreenhouseHarvest-v0`` in one batched world, with SB3's same-step autoreset.

    Env ``i`` of ``HarvestVecEnv(n, seed=s)`` plays exactly the episodes of a single
    ``HarvestEnv`` reset first with ``seed=s + i`` and then without a seed (as SB3's
    ``make_vec_env`` seeds). To keep ``step`` free of per-env Python work, the full ``info``
    dict (``is_success``, ``fruits_collected``, ...) is filled only on an episode's last step;
    the per-step counters are the arrays ``world.load``, ``world.collisions`` and so on.
    ``reset_infos[i]`` is the info of env ``i``'s current episode's first step, autoresets included.

    ``set_options([{"layout": ...}, ...])`` plays those maps at the next ``reset()`` only (checked as
    the ``layout`` setting is); they must all be of the env's shape (``height`` x ``width``, or the
    ``layout`` setting's). Actions outside the action space raise a ``ValueError``: ``n_envs`` integers
    (any integer dtype, any shape of that size), none converted from floats, bools or strings.
    ``seed([s_0, s_1, ...])`` seeds env ``i``'s next reset with ``s_i`` (``None``: it goes on with its
    generator), as gymnasium's ``SyncVectorEnv.reset(seed=[...])`` does.
    """

    def __init__(
        self,
        n_envs: int,
        seed: int | None = None,
        render_mode: str | None = None,
        **env_kwargs: Any,
    ):
        if isinstance(n_envs, bool) or not isinstance(n_envs, numbers.Integral) or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}")
        n_envs = int(n_envs)  # plain int for SB3 and the records
        if render_mode not in (None, "rgb_array"):
            raise ValueError(
                f"HarvestVecEnv renders rgb_array frames only (render_mode None or 'rgb_array'), got {render_mode!r}"
            )
        self.config = HarvestConfig.from_kwargs(**env_kwargs)
        self.render_mode = render_mode
        self._fixed_layout = Layout.from_string(self.config.layout) if self.config.layout else None
        shape = self._fixed_layout.shape if self._fixed_layout else (self.config.height, self.config.width)
        self.world = World(self.config, n_envs, *shape)
        seed = _plain_seed(seed)
        rngs = [seeding.np_random(None if seed is None else seed + i) for i in range(n_envs)]
        self._rngs = [rng for rng, _ in rngs]
        # gymnasium's np_random_seed, per env
        self.rng_seeds = [rng_seed for _, rng_seed in rngs]
        self._actions = np.zeros(n_envs, dtype=np.int64)
        none = np.zeros(n_envs, dtype=bool)
        self.last_events = (none, none, none)  # the last step's collisions, fruits collected, deliveries
        self._has_reset = False  # as HarvestEnv: before the first reset the world holds no episode to step
        self._action_names = action_names(self.config)
        super().__init__(n_envs, observation_space(self.config), spaces.Discrete(len(self._action_names)))

    def _new_episode(self, i: int, seed: int | None = None, layout: Layout | None = None) -> None:
        if seed is not None:
            self._rngs[i], self.rng_seeds[i] = seeding.np_random(_plain_seed(seed))
        fresh = seed is not None or layout is not None
        self.world.new_episode(i, self._rngs[i], self._fixed_layout if layout is None else layout, fresh=fresh)

    def _option_layout(self, i: int) -> Layout | None:
        """Env ``i``'s layout option for the next reset, checked as ``HarvestConfig`` checks its ``layout``."""
        option = self._options[i].get("layout")
        if option is None:
            return None
        layout = self.config.option_layout(option)
        if layout.shape != (self.world.height, self.world.width):
            raise ValueError(
                f"the layout option of env {i} is {layout.shape[0]}x{layout.shape[1]}, but HarvestVecEnv plays "
                f"greenhouses of one shape, {self.world.height}x{self.world.width}; give every env a map of it"
            )
        return layout

    def seed(self, seed: int | Sequence[int | None] | None = None) -> Sequence[int | None]:
        """Seed the next reset: env ``i`` with ``seed + i``, or with ``seed[i]`` given one seed per env.

        ``None`` draws a random base seed (as SB3's ``VecEnv.seed``); a ``None`` in a list leaves that
        env's generator as it is (as gymnasium's ``SyncVectorEnv``). Returns the seeds of the envs.
        """
        if seed is None or isinstance(seed, numbers.Integral):
            return super().seed(seed)
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"expected one seed per env, {self.num_envs}, got {len(seeds)}: {seeds!r}")
        self._seeds = seeds
        return seeds

    def set_options(self, options: list[dict] | dict | None = None) -> None:
        """Options for each env's next reset (``{"layout": ...}``; one dict for all, or one per env), checked now."""
        per_env = list(options) if isinstance(options, (list, tuple)) else [options] * self.num_envs
        if len(per_env) != self.num_envs:
            raise ValueError(f"expected one options dict per env, {self.num_envs}, got {len(per_env)}")
        self._options = copy.deepcopy([reset_options(env_options) for env_options in per_env])

    def reset(self) -> np.ndarray:
        """Start a new episode in every env, with the seeds and options set since the last reset.

        As in SB3's ``DummyVecEnv``, seeds and options apply to this reset only: the autoresets after
        it, and a later reset without new ones, use neither.
        """
        try:
            layouts = [self._option_layout(i) for i in range(self.num_envs)]  # all checked before any reset
            for i in range(self.num_envs):
                self._new_episode(i, self._seeds[i], layouts[i])
        finally:  # a failed reset leaves none pending
            self._reset_seeds()
            self._reset_options()
        self.reset_infos = [self.world.info(i, success=False) for i in range(self.num_envs)]
        self._has_reset = True
        return self.world.observe()

    def step_async(self, actions: np.ndarray) -> None:
        if not self._has_reset:
            raise ResetNeeded("call reset() before step(): the greenhouses have no episodes yet")
        actions = np.asarray(actions)
        # Refused, not truncated into an action nobody chose.
        if actions.dtype.kind not in "iu" or actions.size != self.num_envs:
            raise ValueError(self._bad_actions(actions))
        actions = actions.astype(np.int64, copy=False).reshape(self.num_envs)
        check_actions(actions, self._action_names)
        self._actions = actions

    def _bad_actions(self, actions: np.ndarray) -> str:
        """What is wrong with a batch of actions of the wrong size or a non-integer dtype."""
        n = self.num_envs
        if actions.size != n:
            return f"expected {n} action(s), one per env (shape ({n},)), got an array of shape {actions.shape}"
        flat = actions.ravel()
        # The first action that is no whole number (1.5 of [0., 1., 1.5]); else the first, as they are all floats.
        fractional = np.flatnonzero(flat != np.round(flat)) if actions.dtype.kind == "f" else []
        where = int(fractional[0]) if len(fractional) else 0
        bad = flat[where].item() if isinstance(flat[where], np.generic) else flat[where]  # 0.7, not np.float64(0.7)
        return non_integer_action(bad, actions.dtype, self._action_names, f" (env {where})" if n > 1 else "")

    def step_wait(self) -> VecEnvStepReturn:
        reward, terminated, truncated, collided, collected = self.world.step(self._actions)
        self.last_events = (collided, collected, terminated)  # for reward wrappers (VecTrainingRewards)
        obs = self.world.observe()
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done).tolist():
            infos[i] = self.world.info(i, success=bool(terminated[i]))
            infos[i]["terminal_observation"] = obs[i].copy()
            infos[i]["TimeLimit.truncated"] = bool(truncated[i])
            self._new_episode(i)  # autoreset: no seed, no option, as DummyVecEnv
            obs[i] = self.world.observe_one(i)
            self.reset_infos[i] = self.world.info(i, success=False)
        return obs, reward, done, infos

    def close(self) -> None:
        pass

    def get_images(self) -> Sequence[np.ndarray | None]:
        if not self._has_reset:
            raise ResetNeeded("call reset() before render(): the greenhouses have no episodes yet")
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        return [render_rgb(self.world, i) for i in range(self.num_envs)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the one batched object, so of every env: ``indices`` must name them all."""
        if sorted(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError(
                f"HarvestVecEnv holds one world for all {self.num_envs} envs, so set_attr({attr_name!r}) sets it for "
                "every env; pass indices=None"
            )
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        raise NotImplementedError(f"HarvestVecEnv runs no sub-env objects, so it has no per-env {method_name!r}")

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
