"""LstmQPolicy and policy resolution through the ``gh_harvest.policies`` entry-point group."""

from __future__ import annotations

import importlib
import sys
import textwrap

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecTransposeImage, is_vecenv_wrapped

from gh_harvest import DRQN, HarvestEnv, HarvestVecEnv
from gh_harvest.drqn.drqn import policy_entry_points
from policies import LstmQPolicy

EXTERNAL_MODULE = '''
"""A policy shipped by another package: a GRU in place of the LSTM would look like this."""
from policies import LstmQPolicy


class ExternalQPolicy(LstmQPolicy):
    """A policy gh_harvest knows nothing about, found only through its entry point."""


class NotAPolicy:
    pass
'''


@pytest.fixture
def external_package(tmp_path, monkeypatch):
    """An installed distribution (a dist-info on sys.path) declaring two entry points in gh_harvest.policies."""
    (tmp_path / "external_policies.py").write_text(EXTERNAL_MODULE)
    dist_info = tmp_path / "external_policies-0.1.dist-info"
    dist_info.mkdir()
    (dist_info / "METADATA").write_text("Metadata-Version: 2.1\nName: external-policies\nVersion: 0.1\n")
    (dist_info / "entry_points.txt").write_text(
        textwrap.dedent("""
        [gh_harvest.policies]
        ExternalQPolicy = external_policies:ExternalQPolicy
        NotAPolicy = external_policies:NotAPolicy
        """)
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    importlib.invalidate_caches()
    yield
    sys.modules.pop("external_policies", None)


def test_lstm_q_policy_is_declared_in_the_entry_point_group():
    declared = {entry_point.name: entry_point.value for entry_point in policy_entry_points()}
    assert declared.get("LstmQPolicy") == "policies.lstm_q:LstmQPolicy"


def test_policy_by_alias_by_class_and_from_another_package(external_package):
    env = HarvestEnv()
    assert DRQN("LstmQPolicy", env).policy_class is LstmQPolicy
    assert DRQN(LstmQPolicy, env).policy_class is LstmQPolicy
    model = DRQN("ExternalQPolicy", env, learning_starts=10, batch_size=2, seq_len=4, burn_in=0)
    assert type(model.policy).__name__ == "ExternalQPolicy"
    assert type(model.policy).__module__ == "external_policies"
    model.learn(40)  # and it trains


def test_unknown_or_invalid_policies_are_clear_errors(external_package):
    with pytest.raises(ValueError, match=r"unknown policy 'GruPolicy'; known policies: .*ExternalQPolicy.*LstmQPolicy"):
        DRQN("GruPolicy", HarvestEnv())
    with pytest.raises(ValueError, match="not an SB3 BasePolicy"):
        DRQN("NotAPolicy", HarvestEnv())


def test_policy_works_on_plain_vector_observations():
    space = spaces.Box(-1.0, 1.0, (5,), np.float32)
    policy = LstmQPolicy(space, spaces.Discrete(3), lambda _: 1e-3, net_arch=[8, 8], lstm_hidden_size=6,
                         n_lstm_layers=2, q_net_arch=[7])  # fmt: skip
    obs = np.random.default_rng(0).uniform(-1, 1, (4, 5)).astype(np.float32)
    actions, (h, c) = policy.predict(obs)
    assert actions.shape == (4,) and h.shape == c.shape == (2, 4, 6)
    # The single-step path used for acting equals the sequence path used for training.
    sequence_q, _ = policy.q_net(th.as_tensor(obs)[None], tuple(th.zeros(2, 4, 6) for _ in range(2)))
    step_q, _ = policy.q_net.step(th.as_tensor(obs), tuple(th.zeros(2, 4, 6) for _ in range(2)))
    th.testing.assert_close(sequence_q[0], step_q)


def test_uint8_pixels_are_scaled_and_keep_the_env_layout():
    # SB3 reads a 3x3x3 uint8 window as a channel-first image, so it adds no VecTransposeImage: the buffer,
    # the network and predict all see the env's own (H, W, C) layout.
    model = DRQN("LstmQPolicy", HarvestVecEnv(2, seed=0), learning_starts=50, batch_size=2)
    assert not is_vecenv_wrapped(model.get_env(), VecTransposeImage) and model.policy.q_net.scale_uint8
    model.learn(20)
    np.testing.assert_array_equal(model.replay_buffer.observations[0], HarvestVecEnv(2, seed=0).reset())
    raw = HarvestEnv().reset(seed=3)[0]
    action, _ = model.predict(raw, deterministic=True)
    assert raw.dtype == np.uint8 and 0 <= int(action) < 4
    # Both paths see the pixels in [0, 1]: the same Q-values as the float window / 255 without scaling.
    q_net = model.policy.q_net
    zeros = tuple(th.zeros(1, 1, q_net.lstm.hidden_size) for _ in range(2))
    pixels = th.as_tensor(raw)[None, None]
    sequence_q, _ = q_net(pixels, zeros)
    step_q, _ = q_net.step(pixels[0], zeros)
    q_net.scale_uint8 = False
    unit_q, _ = q_net(pixels.float() / 255.0, zeros)
    th.testing.assert_close(sequence_q, unit_q)
    th.testing.assert_close(step_q, unit_q[0])


def test_policies_reject_unsupported_spaces():
    with pytest.raises(ValueError, match="Discrete action space"):
        LstmQPolicy(spaces.Box(0, 1, (2,)), spaces.Box(0, 1, (1,)), lambda _: 1e-3)
    with pytest.raises(ValueError, match="Box observation space"):
        LstmQPolicy(spaces.Discrete(3), spaces.Discrete(2), lambda _: 1e-3)


def test_the_policy_alone_saves_and_loads(tmp_path):
    from gh_harvest import DRQN, HarvestVecEnv

    policy = DRQN(
        "LstmQPolicy", HarvestVecEnv(2, seed=0), policy_kwargs={"net_arch": [8], "lstm_hidden_size": 8}
    ).policy
    policy.save(tmp_path / "policy.pth")
    loaded = type(policy).load(tmp_path / "policy.pth")
    for name, weights in policy.state_dict().items():
        th.testing.assert_close(loaded.state_dict()[name], weights, rtol=0, atol=0, msg=name)
    obs = HarvestVecEnv(2, seed=3).reset()
    _, q_values, (h, c), _ = policy.predict_with_q(obs, None, None)
    _, loaded_q, (loaded_h, loaded_c), _ = loaded.predict_with_q(obs, None, None)
    np.testing.assert_array_equal(loaded_q, q_values)
    np.testing.assert_array_equal(np.stack([loaded_h, loaded_c]), np.stack([h, c]))
    assert loaded.lstm_hidden_size == 8 and loaded.net_arch == [8]


def test_only_uint8_pixels_in_0_255_are_scaled():
    counts = spaces.Box(0, 10, (4,), np.uint8)
    pixels = spaces.Box(0, 255, (4,), np.uint8)
    schedule = lambda _: 1e-3  # noqa: E731
    assert not LstmQPolicy(counts, spaces.Discrete(2), schedule).q_net.scale_uint8
    assert LstmQPolicy(pixels, spaces.Discrete(2), schedule).q_net.scale_uint8


def test_calling_the_policy_steps_it_as_predict_does():
    model = DRQN("LstmQPolicy", HarvestVecEnv(2, seed=0), policy_kwargs={"net_arch": [8], "lstm_hidden_size": 8})
    obs = HarvestVecEnv(2, seed=4).reset()
    actions, state = model.predict(obs, deterministic=True)
    again, state = model.predict(obs, state=state, episode_start=np.zeros(2), deterministic=True)
    with th.no_grad():
        zero = tuple(th.as_tensor(s) for s in model.policy.initial_state(2))
        first, tensor_state = model.policy(th.as_tensor(obs), zero, th.ones(2))
        second, tensor_state = model.policy(th.as_tensor(obs), tensor_state, th.zeros(2))
    assert np.array_equal(first.numpy(), actions) and np.array_equal(second.numpy(), again)
    assert all(np.allclose(t.numpy(), s) for t, s in zip(tensor_state, state, strict=True))
