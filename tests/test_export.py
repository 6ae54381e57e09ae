"""``gh-harvest export``: LSTM and GRU policies, one and two layers, as one ONNX step with explicit state, that acts
as the torch model does; its metadata; and the command's one-line refusals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from cli_helpers import run_cli
from deploy_helpers import assert_acts_alike

from gh_harvest import HarvestEnv
from gh_harvest.agent import Agent
from gh_harvest.algorithms import EpisodicDQN
from gh_harvest.deploy import METADATA_KEY, OnnxAgent
from gh_harvest.drqn import DRQN
from gh_harvest.equivalence import Recorded, compare
from gh_harvest.errors import UserError
from gh_harvest.evaluation import episode_layouts, evaluate
from gh_harvest.export import OPSET, export_onnx
from gh_harvest.make import make_vec_env
from gh_harvest.model_inputs import read_inputs
from gh_harvest.seeds import EVAL_SEED_START

MODELS = Path(__file__).resolve().parents[1] / "models"
# (policy, layers, previous action and reward as inputs)
CORES = [("LstmQPolicy", 1, True), ("LstmQPolicy", 2, False), ("GruQPolicy", 1, False), ("GruQPolicy", 2, True)]


def tiny_model(policy: str, layers: int, previous: bool) -> DRQN:
    """A small DRQN trained a few hundred steps (weights away from their initial values)."""
    venv = make_vec_env(4, seed=0, previous_action_reward=previous)
    policy_kwargs = {"net_arch": [16], "lstm_hidden_size": 12, "n_lstm_layers": layers, "q_net_arch": [8]}
    if previous:
        policy_kwargs["lstm_only_inputs"] = 5
    model = DRQN(policy, venv, learning_starts=64, batch_size=4, seq_len=8, burn_in=4, train_freq=4, seed=0,
                 policy_kwargs=policy_kwargs)  # fmt: skip
    return model.learn(400)


@pytest.mark.parametrize(("policy", "layers", "previous"), CORES)
def test_lstm_and_gru_of_one_and_two_layers_export_with_explicit_state_and_act_as_the_model(
    tmp_path, policy, layers, previous
):
    model = tiny_model(policy, layers, previous)
    path = tmp_path / "policy.onnx"
    metadata = export_onnx(model, read_inputs(model), path)
    cell = "lstm" if policy == "LstmQPolicy" else "gru"
    state = ["h", "c"] if cell == "lstm" else ["h"]
    extra = ["prev_action", "prev_reward"] if previous else []
    proto = onnx.load(str(path))
    assert [i.name for i in proto.graph.input] == ["observation", *state, *extra]
    assert [o.name for o in proto.graph.output] == ["action", "q_values", *[f"next_{s}" for s in state]]
    assert [(op.domain, op.version) for op in proto.opset_import if op.domain in ("", "ai.onnx")] == [("", OPSET)]
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    shapes = {i.name: (i.type, i.shape) for i in session.get_inputs()}
    assert shapes["observation"] == ("tensor(uint8)", ["batch", 3, 3, 3])
    assert shapes["h"] == ("tensor(float)", [layers, "batch", 12])
    if previous:
        assert shapes["prev_action"] == ("tensor(int64)", ["batch"])
    assert metadata["recurrent"] == json.loads(session.get_modelmeta().custom_metadata_map[METADATA_KEY])["recurrent"]
    assert metadata["recurrent"]["cell"] == cell and metadata["recurrent"]["layers"] == layers
    comparison = compare(Agent(model), OnnxAgent(path), 300)
    assert comparison.steps_compared > 300
    assert_acts_alike(comparison)


def test_the_metadata_makes_the_file_usable_alone(tmp_path):
    """A controller written from the metadata and onnxruntime alone, as a robot's would be, plays as OnnxAgent."""
    model = tiny_model("LstmQPolicy", 1, True)
    path = tmp_path / "policy.onnx"
    export_onnx(model, read_inputs(model), path)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    meta = json.loads(session.get_modelmeta().custom_metadata_map[METADATA_KEY])
    assert meta["actions"][:4] == ["0 up: move to row - 1", "1 down: move to row + 1", "2 left: move to column - 1",
                                   "3 right: move to column + 1"]  # fmt: skip
    assert meta["observation"]["palette"]["plant with ripe fruit"] == [0, 255, 0]
    rewards = {event: meta["rewards"][event] for event in ("step", "bump", "pick", "delivery")}
    assert rewards == {"step": -10.0, "bump": -300.0, "pick": 250.0, "delivery": 1000.0}
    assert meta["previous_action_reward"] == {"reward_scale": 0.001} and "zeros" in meta["recurrent"]["reset"]
    assert set(meta["tensors"]) == {*meta["inputs"], *meta["outputs"]}
    layout = episode_layouts(1)[0]
    env = HarvestEnv()
    observation, _ = env.reset(seed=EVAL_SEED_START, options={"layout": layout})
    recurrent = meta["recurrent"]
    state = {name: np.zeros((recurrent["layers"], 1, recurrent["hidden_size"]), np.float32)
             for name in recurrent["inputs"]}  # fmt: skip
    action, reward, actions, done = -1, 0.0, [], False
    while not done:
        feed = {"observation": observation[None], **state}
        feed |= {"prev_action": np.array([action]), "prev_reward": np.array([reward], np.float32)}
        action_out, _, *next_state = session.run(["action", "q_values", *recurrent["outputs"]], feed)
        state = dict(zip(recurrent["inputs"], next_state, strict=True))
        action = int(action_out[0])
        actions.append(action)
        observation, reward, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
    recorded = Recorded(OnnxAgent(path))
    replayed = evaluate(recorded, 1)
    assert actions == [int(batch[0]) for batch in recorded.actions][: replayed.steps[0]]


def test_the_comparison_catches_a_controller_that_acts_otherwise():
    a, b = Agent(tiny_model("LstmQPolicy", 1, False)), Agent(tiny_model("GruQPolicy", 1, False))
    comparison = compare(a, b, 50)
    assert len(comparison.parted) > 10 and comparison.max_q_difference > 0.01
    with pytest.raises(AssertionError):
        assert_acts_alike(comparison)


def test_export_takes_the_core_a_network_declares_and_refuses_a_step_swapped_without_it(tmp_path):
    model = tiny_model("LstmQPolicy", 1, False)
    lstm = type(model.policy.q_net)

    class OwnStep(lstm):
        def step_core(self, x, state):
            return super().step_core(x, state)

    class OwnStepDeclared(OwnStep):
        def recurrent_core(self):
            return "lstm", self.lstm

    model.policy.q_net.__class__ = OwnStep  # its LSTM description may no longer hold
    with pytest.raises(UserError, match=r"declares an LSTM or GRU core .* has a OwnStep$"):
        export_onnx(model, read_inputs(model), tmp_path / "a.onnx")
    assert not (tmp_path / "a.onnx").exists()
    model.policy.q_net.__class__ = OwnStepDeclared
    assert export_onnx(model, read_inputs(model), tmp_path / "b.onnx")["recurrent"]["cell"] == "lstm"


@pytest.fixture(scope="module")
def tiny_zip(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("export") / "model.zip"
    tiny_model("GruQPolicy", 2, True).save(path)
    return path


def assert_one_line_error(code: int, err: str, *expected: str) -> None:
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and err.startswith("gh-harvest: error: "), err
    for text in expected:
        assert text in err, (text, err)


def test_gh_harvest_export_writes_the_file_and_checks_it_on_held_out_episodes(capsys, tiny_zip, tmp_path):
    out = tmp_path / "policy.onnx"
    code, _, err = run_cli(capsys, "export", "--model", tiny_zip, "--out", out, "--check-episodes", "20")
    assert code == 0, err
    assert "GRU 2x12, opset 18" in err and "checked on 20 held-out episodes: the same actions in 20" in err
    assert OnnxAgent(out).metadata["source"]["model"] == str(tiny_zip)
    code, _, err = run_cli(capsys, "export", "--model", tiny_zip, "--out", out)
    assert_one_line_error(code, err, "exists already", "--force")
    code, _, err = run_cli(capsys, "export", "--model", tiny_zip, "--out", out, "--force", "--check-episodes", "0")
    assert code == 0 and "checked" not in err


def test_gh_harvest_export_refuses_in_one_line(capsys, tiny_zip, tmp_path, monkeypatch):
    code, _, err = run_cli(capsys, "export", "--model", tiny_zip, "--out", tmp_path / "policy.txt")
    assert_one_line_error(code, err, "does not end in .onnx")
    code, _, err = run_cli(capsys, "export", "--model", tmp_path / "none.zip", "--out", tmp_path / "a.onnx")
    assert_one_line_error(code, err, "no model file")
    dqn = EpisodicDQN("MlpPolicy", make_vec_env(2, seed=0), seed=0, device="cpu", policy_kwargs={"net_arch": [8]})
    dqn.save(tmp_path / "dqn.zip")
    code, _, err = run_cli(capsys, "export", "--model", tmp_path / "dqn.zip", "--out", tmp_path / "a.onnx")
    assert_one_line_error(code, err, "is a dqn model", "DRQN")
    code, _, err = run_cli(capsys, "export", "--model", tiny_zip, "--out", tmp_path / "a.onnx", "--check-episodes",
                           "-1")  # fmt: skip
    assert_one_line_error(code, err, "--check-episodes")
    assert not (tmp_path / "a.onnx").exists()


def test_an_export_that_does_not_act_as_the_model_is_not_written(capsys, tiny_zip, tmp_path, monkeypatch):
    import gh_harvest.equivalence

    real = gh_harvest.equivalence.compare

    def off(reference, other, *args, **kwargs):
        result = real(reference, other, *args, **kwargs)
        return type(result)(**{**result.__dict__, "max_q_difference": 0.5})

    monkeypatch.setattr(gh_harvest.equivalence, "compare", off)
    out = tmp_path / "policy.onnx"
    code, _, err = run_cli(capsys, "export", "--model", tiny_zip, "--out", out, "--check-episodes", "5")
    assert_one_line_error(code, err, "differ from the model's by up to 0.5", "was not written")
    assert list(tmp_path.iterdir()) == []


def test_gh_harvest_export_names_the_extra_it_needs(capsys, tiny_zip, tmp_path, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "onnxscript" else real(name, *a))
    code, _, err = run_cli(capsys, "export", "--model", tiny_zip, "--out", tmp_path / "a.onnx")
    assert_one_line_error(code, err, "needs onnxscript", "pip install 'gh-harvest[export]'")
