"""LstmQPolicy and policy resolution through the ``gh_harvest.policies`` entry-point group."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecTransposeImage, is_vecenv_wrapped

from gh_harvest import HarvestEnv
from gh_harvest.drqn import DRQN
from gh_harvest.drqn.policy_registry import policy_entry_points
from gh_harvest.vec_env import HarvestVecEnv
from policies import GruQPolicy, LstmQPolicy

EXTERNAL_MODULE = '''
"""A policy shipped by another package: a GRU in place of the LSTM would look like this."""
from stable_baselines3.common.policies import BasePolicy

from policies import LstmQPolicy


class ExternalQPolicy(LstmQPolicy):
    """A policy gh_harvest knows nothing about, found only through its entry point."""


class NotAPolicy:
    pass


class SingleStatePolicy(LstmQPolicy):
    """A GRU-like state of h alone: DRQN carries (h, c), so this is refused when the model is built."""

    def initial_state(self, n_envs):
        return (super().initial_state(n_envs)[0],)


class Float64StatePolicy(LstmQPolicy):
    def initial_state(self, n_envs):
        return tuple(s.astype("float64") for s in super().initial_state(n_envs))


class NoPredictPolicy(LstmQPolicy):
    """A policy on SB3's own ``predict``, which returns the state it is given: evaluation would play memoryless."""

    predict = BasePolicy.predict


class NoActPolicy(LstmQPolicy):
    """A policy without the one-step ``act`` that DRQN's collection calls."""

    @property
    def act(self):
        raise AttributeError("act")
'''


def write_distribution(root: Path, name: str, *entry_points: str) -> None:
    """An installed distribution ``name`` under ``root``: a dist-info declaring ``entry_points`` in the group."""
    dist_info = root / f"{name}-0.1.dist-info"
    dist_info.mkdir(parents=True)
    (dist_info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (dist_info / "entry_points.txt").write_text("\n".join(["[gh_harvest.policies]", *entry_points]) + "\n")


@pytest.fixture
def external_package(tmp_path, monkeypatch):
    """An installed distribution (a dist-info on sys.path) declaring entry points in gh_harvest.policies."""
    (tmp_path / "external_policies.py").write_text(EXTERNAL_MODULE)
    write_distribution(
        tmp_path,
        "external-policies",
        "ExternalQPolicy = external_policies:ExternalQPolicy",
        "NotAPolicy = external_policies:NotAPolicy",
        "SingleStatePolicy = external_policies:SingleStatePolicy",
        "NoActPolicy = external_policies:NoActPolicy",
        "NoPredictPolicy = external_policies:NoPredictPolicy",
        "Float64StatePolicy = external_policies:Float64StatePolicy",
        "MissingModule = no_such_module_of_a_plugin:Policy",
        "MissingClass = external_policies:NoSuchClass",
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
    with pytest.raises(ValueError, match=r"NotAPolicy' \(entry point external_policies:NotAPolicy of the package "
                       r"external-policies\) is not an SB3 BasePolicy subclass"):  # fmt: skip
        DRQN("NotAPolicy", HarvestEnv())


def test_a_plugin_that_fails_to_import_or_lacks_what_drqn_uses_is_refused_in_one_line(external_package):
    with pytest.raises(
        ValueError,
        match=r"'MissingModule' \(entry point no_such_module_of_a_plugin:Policy of the "
        r"package external-policies\) cannot be imported: ModuleNotFoundError.*reinstall external-p",
    ):
        DRQN("MissingModule", HarvestEnv())
    with pytest.raises(ValueError, match=r"'MissingClass' .* cannot be imported: AttributeError"):
        DRQN("MissingClass", HarvestEnv())
    with pytest.raises(ValueError, match=r"SingleStatePolicy.initial_state\(1\) must return \(h, c\), two numpy"):
        DRQN("SingleStatePolicy", HarvestEnv())
    with pytest.raises(ValueError, match="NoActPolicy is not a recurrent Q-policy for DRQN: it has no act "):
        DRQN("NoActPolicy", HarvestEnv())
    with pytest.raises(ValueError, match=r"NoPredictPolicy .* has no predict of its own \(BasePolicy's ignores"):
        DRQN("NoPredictPolicy", HarvestEnv())
    with pytest.raises(ValueError, match="Float64StatePolicy.initial_state must return float32 arrays, got float64"):
        DRQN("Float64StatePolicy", HarvestEnv())


def test_a_name_two_packages_declare_is_refused_not_left_to_the_install_order(external_package, tmp_path, monkeypatch):
    write_distribution(tmp_path / "other", "other-policies", "ExternalQPolicy = other_policies:Q")
    monkeypatch.setattr(sys, "path", [*sys.path, str(tmp_path / "other")])
    with pytest.raises(ValueError, match=r"'ExternalQPolicy' is declared by several packages: external-policies "
                       r"\(external_policies:ExternalQPolicy\), other-policies \(other_policies:Q\)"):  # fmt: skip
        DRQN("ExternalQPolicy", HarvestEnv())


def test_one_package_found_twice_is_no_clash_whatever_the_spelling_of_its_name(external_package, tmp_path, monkeypatch):
    # A second copy of external-policies' metadata, spelled with an underscore (a stale egg-info, say), later on the
    # path: the first found counts, as Python imports the first, instead of a "clash" no uninstall could clear.
    write_distribution(tmp_path / "stale", "External_Policies", "ExternalQPolicy = external_policies:Old")
    monkeypatch.setattr(sys, "path", [*sys.path, str(tmp_path / "stale")])
    assert DRQN("ExternalQPolicy", HarvestEnv()).policy_class.__name__ == "ExternalQPolicy"


def test_a_model_whose_plugin_is_gone_says_what_to_install(external_package, tmp_path, monkeypatch):
    from gh_harvest.algorithms import load_model
    from gh_harvest.errors import UserError

    model = DRQN("ExternalQPolicy", HarvestVecEnv(2, seed=0), policy_kwargs={"net_arch": [8], "lstm_hidden_size": 8})
    model.save(tmp_path / "model.zip")
    monkeypatch.setattr(sys, "path", [entry for entry in sys.path if entry != str(tmp_path)])
    sys.modules.pop("external_policies", None)
    importlib.invalidate_caches()
    with pytest.raises(UserError, match=r"needs the module 'external_policies', which is not installed"):
        load_model(tmp_path / "model.zip")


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
    from gh_harvest.drqn import DRQN
    from gh_harvest.vec_env import HarvestVecEnv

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


def test_the_gru_policy_is_a_plugin_of_the_group_and_trains_saves_and_loads(tmp_path):
    declared = {entry_point.name: entry_point.value for entry_point in policy_entry_points()}
    assert declared.get("GruQPolicy") == "policies.gru_q:GruQPolicy" and "GruQPolicy" not in DRQN.policy_aliases
    model = DRQN("GruQPolicy", HarvestVecEnv(2, seed=0), learning_starts=50, batch_size=4, seq_len=6, burn_in=2,
                 policy_kwargs={"net_arch": [8], "lstm_hidden_size": 8}, seed=0)  # fmt: skip
    assert type(model.policy) is GruQPolicy and not hasattr(model.q_net, "lstm")
    model.learn(300)
    model.save(tmp_path / "model.zip")
    loaded = DRQN.load(tmp_path / "model.zip")
    venv = HarvestVecEnv(2, seed=5)
    obs, state, loaded_state, starts = venv.reset(), None, None, np.ones(2, bool)
    for _ in range(30):
        actions, state = model.predict(obs, state, starts, deterministic=True)
        again, loaded_state = loaded.predict(obs, loaded_state, starts, deterministic=True)
        np.testing.assert_array_equal(actions, again)
        obs, _, starts, _ = venv.step(actions)
    assert not state[1].any(), "a GRU has no cell state: c stays zero"


@pytest.mark.parametrize("policy_class", [LstmQPolicy, GruQPolicy])
@pytest.mark.parametrize("n_layers", [1, 2])
def test_the_one_step_path_acts_as_the_sequence_path_learns(policy_class, n_layers):
    policy = policy_class(spaces.Box(-1.0, 1.0, (5,), np.float32), spaces.Discrete(3), lambda _: 1e-3,
                          net_arch=[8], lstm_hidden_size=6, n_lstm_layers=n_layers)  # fmt: skip
    obs = th.as_tensor(np.random.default_rng(0).uniform(-1, 1, (7, 4, 5)).astype(np.float32))
    state = tuple(th.as_tensor(s) for s in policy.initial_state(4))
    with th.no_grad():
        sequence_q, sequence_state = policy.q_net(obs, state)
        stepped = []
        for t in range(len(obs)):
            q_values, state = policy.q_net.step(obs[t], state)
            stepped.append(q_values)
    th.testing.assert_close(th.stack(stepped), sequence_q, rtol=1e-5, atol=1e-6)
    for a, b in zip(state, sequence_state, strict=True):
        th.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)


def test_a_state_or_episode_start_of_other_envs_is_refused_in_one_line():
    model = DRQN("LstmQPolicy", HarvestVecEnv(2, seed=0), policy_kwargs={"net_arch": [8], "lstm_hidden_size": 8})
    obs = HarvestVecEnv(3, seed=0).reset()
    _, two_envs = model.predict(obs[:2])
    with pytest.raises(ValueError, match=r"state's h has shape \(1, 2, 8\), and 3 observations need \(1, 3, 8\)"):
        model.predict(obs, state=two_envs)
    with pytest.raises(ValueError, match=r"state's h has shape \(1, 2, 8\), and 1 observations need \(1, 1, 8\)"):
        model.predict(obs[0], state=two_envs)  # unbatched
    with pytest.raises(ValueError, match="state must be the \\(h, c\\) pair predict returned"):
        model.predict(obs, state=(two_envs[0],))
    with pytest.raises(ValueError, match="episode_start has 2 entries for 3 observations; pass one per env"):
        model.predict(obs, episode_start=np.ones(2, bool))
    actions, state = model.predict(obs, state=None, episode_start=np.ones(3, bool))
    assert actions.shape == (3,) and state[0].shape == (1, 3, 8)


def test_a_policy_with_other_arguments_is_told_why_it_got_lstm_q_policys():
    from gh_harvest import run_config
    from gh_harvest.algorithms import build_algorithm
    from gh_harvest.errors import UserError
    from gh_harvest.make import make_vec_env

    class NarrowQPolicy(LstmQPolicy):
        def __init__(self, observation_space, action_space, lr_schedule, width: int = 8):
            super().__init__(observation_space, action_space, lr_schedule, lstm_hidden_size=width)

    config = run_config.resolve("paper", None, {"n_envs": 2})
    config["drqn"]["policy"] = NarrowQPolicy
    venv = make_vec_env(2, env_kwargs=config["env"])
    with pytest.raises(UserError, match=r"unexpected keyword argument 'net_arch' \(policy_kwargs merge into the "
                       r"preset's LstmQPolicy ones: accept that key, or set policy_kwargs: null\)"):  # fmt: skip
        build_algorithm(config, venv, 0)
    config["drqn"]["policy_kwargs"] = None
    assert type(build_algorithm(config, venv, 0).policy) is NarrowQPolicy
    # An argument gh-harvest adds for a run setting, even with policy_kwargs null: the policy must take it.
    config["previous_action_reward"] = True
    wrapped = make_vec_env(2, env_kwargs=config["env"], previous_action_reward=True)
    with pytest.raises(UserError, match=r"'lstm_only_inputs' \(gh-harvest passes lstm_only_inputs with "
                       r"previous_action_reward: the policy must accept it\)"):  # fmt: skip
        build_algorithm(config, wrapped, 0)
    # Not another algorithm's error, nor a key of the user's own: no hint then.
    config["drqn"]["policy_kwargs"] = {"width": 4, "colour": 1}
    config["previous_action_reward"] = False
    with pytest.raises(UserError, match=r"unexpected keyword argument 'colour'$"):
        build_algorithm(config, venv, 0)
