"""The robot's controller: ``gh_harvest.deploy.OnnxAgent`` takes the torch model's actions on 1,000 held-out episodes
of every shipped model, runs without torch, and refuses what is not an exported policy in one line."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import onnx
import pytest
from deploy_helpers import assert_acts_alike

from gh_harvest.agent import Agent
from gh_harvest.deploy import OnnxAgent
from gh_harvest.equivalence import compare
from gh_harvest.errors import UserError
from gh_harvest.export import export_onnx

MODELS = Path(__file__).resolve().parents[1] / "models"
SHIPPED = ["drqn-visits", "drqn-odometry", "drqn-paper-network"]


@pytest.fixture(scope="module")
def exported(tmp_path_factory) -> dict[str, Path]:
    """Each shipped model exported once: name -> .onnx path."""
    root = tmp_path_factory.mktemp("onnx")
    paths = {}
    for name in SHIPPED:
        agent = Agent.load(MODELS / f"{name}.zip")
        paths[name] = root / f"{name}.onnx"
        export_onnx(agent.model, agent.inputs, paths[name], source=MODELS / f"{name}.zip")
    return paths


@pytest.mark.parametrize("name", SHIPPED)
def test_the_onnx_controller_takes_the_torch_model_s_actions_on_1000_held_out_episodes(name, exported):
    comparison = compare(Agent.load(MODELS / f"{name}.zip"), OnnxAgent(exported[name]), 1000)
    # Reported, not hidden: the episodes where a float near-tie flipped an action (see docs/results/deploy).
    print(f"{name}: {comparison.same_episodes} of 1000 alike; parted {list(comparison.parted)}; "
          f"max |dQ| {comparison.max_q_difference:.2g} of |Q| <= {comparison.max_abs_q:.3g}")  # fmt: skip
    assert_acts_alike(comparison)


def test_the_controller_runs_without_torch_or_stable_baselines3(exported):
    # A fresh interpreter where importing torch, SB3 or sb3-contrib fails: what a deploy-only install gives.
    script = textwrap.dedent("""
        import sys
        for blocked in ("torch", "stable_baselines3", "sb3_contrib", "onnx", "onnxscript"):
            sys.modules[blocked] = None  # import raises ImportError
        import gymnasium as gym
        from gh_harvest.deploy import OnnxAgent

        agent = OnnxAgent(sys.argv[1])
        env = gym.make("GreenhouseHarvest-v0")
        observation, _ = env.reset(seed=1_000_000)
        agent.reset()
        reward, steps, done = 0.0, 0, False
        while not done:
            observation, reward, terminated, truncated, info = env.step(agent.act(observation, reward))
            steps, done = steps + 1, terminated or truncated
        loaded = {name.split(".")[0] for name, module in sys.modules.items() if module is not None}
        assert not loaded & {"torch", "stable_baselines3", "sb3_contrib"}, loaded
        print(steps, info["is_success"])
    """)
    command = [sys.executable, "-c", script, str(exported["drqn-visits"])]
    run = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    steps, success = run.stdout.split()
    assert int(steps) > 0 and success == "True"


def test_the_controller_refuses_what_is_not_an_exported_policy_in_one_line(tmp_path):
    with pytest.raises(UserError, match=r"cannot load the ONNX policy .*none\.onnx") as error:
        OnnxAgent(tmp_path / "none.onnx")
    assert "\n" not in str(error.value)
    (tmp_path / "text.onnx").write_text("not a model")
    with pytest.raises(UserError, match=r"cannot load the ONNX policy"):
        OnnxAgent(tmp_path / "text.onnx")
    graph = onnx.helper.make_graph(
        [onnx.helper.make_node("Identity", ["x"], ["y"])], "plain",
        [onnx.helper.make_tensor_value_info("x", onnx.TensorProto.FLOAT, [1])],
        [onnx.helper.make_tensor_value_info("y", onnx.TensorProto.FLOAT, [1])],
    )  # fmt: skip
    onnx.save(onnx.helper.make_model(graph, opset_imports=[onnx.helper.make_opsetid("", 18)]), tmp_path / "plain.onnx")
    with pytest.raises(UserError, match=r"no 'gh_harvest' metadata.*gh-harvest export"):
        OnnxAgent(tmp_path / "plain.onnx")


def test_the_console_script_names_the_train_extra_when_it_is_missing(capsys, monkeypatch):
    import gh_harvest.script

    monkeypatch.setattr(gh_harvest.script, "find_spec", lambda name: None if name in ("torch", "typer") else 1)
    with pytest.raises(SystemExit) as exit_info:
        gh_harvest.script.main()
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and len(err.strip().splitlines()) == 1
    assert "torch, typer not installed" in err and "pip install 'gh-harvest[train]'" in err


def test_the_package_and_its_deploy_extra_declare_neither_torch_nor_stable_baselines3():
    # What pip resolves for `pip install 'gh-harvest[deploy]'` (checked in a fresh venv: see docs/deploy.md).
    from importlib.metadata import requires

    from packaging.requirements import Requirement

    declared = [Requirement(text) for text in requires("gh-harvest")]
    base = {r.name for r in declared if r.marker is None}
    deploy = {r.name for r in declared if r.marker is not None and r.marker.evaluate({"extra": "deploy"})}
    assert base == {"gymnasium", "numpy"} and deploy == {"onnxruntime"}
    train = {r.name for r in declared if r.marker is not None and r.marker.evaluate({"extra": "train"})}
    assert {"torch", "stable-baselines3", "sb3-contrib"} <= train
