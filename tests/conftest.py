"""Shared test helpers: scripted episodes on text maps."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest
import torch

import gh_harvest

# One thread suits small networks (docs/drqn.md)
torch.set_num_threads(1)
os.environ.setdefault("MPLBACKEND", "Agg")

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3


def pytest_configure(config):
    """Give the Ctrl-C tests a terminal's SIGINT: a launcher without job control (``cmd &``) ignores it."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(autouse=True, scope="session")
def sb3_logs_in_one_folder(tmp_path_factory):
    """Put SB3's log folders in one folder of the session's, through ``SB3_LOGDIR``.

    Without a TensorBoard log, SB3 makes a new /tmp/SB3-<time> folder at every ``learn``.
    """
    os.environ.setdefault("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3-logs")))


@pytest.fixture
def play():
    """``play(map_text, actions, **config)`` -> (env, list of (obs, reward, terminated, truncated, info))."""

    def _play(text: str, actions: list[int], **kwargs):
        env = gh_harvest.HarvestEnv(**kwargs)
        env.reset(seed=0, options={"layout": text})
        return env, [env.step(a) for a in actions]

    return _play


def robot_cell(env) -> tuple[int, int]:
    world = env.world
    return world.to_row_col(world.position[0])


def assert_obs_equal(a: np.ndarray, b: np.ndarray) -> None:
    assert a.dtype == b.dtype and a.shape == b.shape
    np.testing.assert_array_equal(a, b)
