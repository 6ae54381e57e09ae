"""Per-step latency of the robot's controller: the exported ONNX policy on onnxruntime against the torch model.

Exports each model, then plays held-out episodes one robot at a time (batch 1, as on a robot), episode k three
ways in turn (so that the machine's load falls on all three alike), timing each call alone:

    onnx    OnnxAgent.act(window, reward): the exported file on onnxruntime, 1 thread
    torch   model.predict(observation, state, episode_start, deterministic=True) on the env behind the model's
            training wrappers (PreviousActionReward): SB3's way, torch 1 thread
    agent   gh_harvest.agent.Agent.act(window, reward): the same torch model as a controller

then ``ort-run``, onnxruntime's ``session.run`` alone on a fixed window with the state fed back (what ``act`` adds
is the rest). Prints the median and 99th percentile in microseconds, their ratios to onnx, and how many episodes the
ONNX controller played with the torch model's very actions (where not, the step, and the torch Q-values' top-two gap
there: a near-tie that float rounding flipped).

    python benchmarks/bench_deploy.py [--episodes 1000] [--models models/drqn-visits.zip ...]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from importlib import metadata
from pathlib import Path

import numpy as np
import torch as th
from script_args import ROOT, header_line, positive_int, user_errors_exit_2

from gh_harvest import HarvestEnv
from gh_harvest.agent import Agent
from gh_harvest.algorithms import detect_algorithm
from gh_harvest.deploy import OnnxAgent
from gh_harvest.errors import UserError
from gh_harvest.evaluation import episode_layouts
from gh_harvest.export import export_onnx
from gh_harvest.seeds import EVAL_SEED_START
from gh_harvest.wrappers import PreviousActionReward

SHIPPED = [ROOT / "models" / f"{name}.zip" for name in ("drqn-visits", "drqn-odometry", "drqn-paper-network")]
WAYS = ("onnx", "torch", "agent")
BARE_RUNS = 20_000


def play(
    choose: Callable[[np.ndarray, float, bool], int], env: object, layout: object, seed: int
) -> tuple[list[int], list[int]]:
    """One episode: ``choose(observation, reward, first)`` picks each action; its actions and call times (ns)."""
    observation, _ = env.reset(seed=seed, options={"layout": layout})  # type: ignore[attr-defined]
    actions, times, reward, first, done = [], [], 0.0, True, False
    while not done:
        start = time.perf_counter_ns()
        action = choose(observation, reward, first)
        times.append(time.perf_counter_ns() - start)
        actions.append(action)
        observation, reward, terminated, truncated, _ = env.step(action)  # type: ignore[attr-defined]
        first, done = False, terminated or truncated
    return actions, times


def measure(model_path: Path, episodes: int, onnx_path: Path) -> dict[str, object]:
    """Latencies of the three ways on ``episodes`` held-out episodes of one model, and how alike they played."""
    agent = Agent.load(model_path)
    export_start = time.perf_counter()
    export_onnx(agent.model, agent.inputs, onnx_path, source=model_path)
    export_seconds = time.perf_counter() - export_start
    onnx_agent = OnnxAgent(onnx_path)
    model = agent.model
    env_kwargs = agent.inputs["env"] or {}
    plain = HarvestEnv(**env_kwargs)
    wrapped = (
        PreviousActionReward(HarvestEnv(**env_kwargs)) if agent.reward_scale is not None else HarvestEnv(**env_kwargs)
    )
    torch_state: list[object] = [None]
    values: list[np.ndarray] = []

    def with_onnx(observation: np.ndarray, reward: float, first: bool) -> int:
        if first:
            onnx_agent.reset()
        return onnx_agent.act(observation, reward)

    def with_predict(observation: np.ndarray, reward: float, first: bool) -> int:
        action, torch_state[0] = model.predict(observation, state=None if first else torch_state[0],
                                               episode_start=np.array([first]), deterministic=True)  # fmt: skip
        return int(action)

    def with_agent(observation: np.ndarray, reward: float, first: bool) -> int:
        if first:
            agent.reset()
        action = agent.act(observation, reward)
        values.append(agent.q_values)
        return action

    times: dict[str, list[int]] = {way: [] for way in WAYS}
    parted, predict_differs = [], 0
    for k, layout in enumerate(episode_layouts(episodes, EVAL_SEED_START, **env_kwargs)):
        seed = EVAL_SEED_START + k
        onnx_actions, onnx_times = play(with_onnx, plain, layout, seed)
        torch_actions, torch_times = play(with_predict, wrapped, layout, seed)
        values.clear()
        agent_actions, agent_times = play(with_agent, plain, layout, seed)
        for way, timed in zip(WAYS, (onnx_times, torch_times, agent_times), strict=True):
            times[way] += timed
        predict_differs += agent_actions != torch_actions
        if onnx_actions != torch_actions:
            t = next((i for i, (a, b) in enumerate(zip(onnx_actions, torch_actions, strict=False)) if a != b), None)
            gap = None if t is None else float(values[t][torch_actions[t]] - values[t][onnx_actions[t]])
            parted.append({"episode": k, "step": t, "torch_q_gap": gap})
    times["ort-run"] = time_session_run(onnx_agent, BARE_RUNS)
    return {"export_seconds": export_seconds, "times": times, "parted": parted, "predict_differs": predict_differs}


def time_session_run(agent: OnnxAgent, calls: int) -> list[int]:
    """Call times (ns) of ``agent.session.run`` alone, one robot, the state of each call fed to the next."""
    metadata = agent.metadata
    recurrent = metadata["recurrent"]
    feed = {"observation": np.zeros((1, *metadata["observation"]["shape"]), np.uint8)}
    feed |= {name: np.zeros((recurrent["layers"], 1, recurrent["hidden_size"]), np.float32)
             for name in recurrent["inputs"]}  # fmt: skip
    if metadata["previous_action_reward"] is not None:
        feed |= {"prev_action": np.zeros(1, np.int64), "prev_reward": np.full(1, -10.0, np.float32)}
    outputs = ["action", "q_values", *recurrent["outputs"]]
    times = []
    for _ in range(calls):
        start = time.perf_counter_ns()
        _, _, *state = agent.session.run(outputs, feed)
        times.append(time.perf_counter_ns() - start)
        feed |= dict(zip(recurrent["inputs"], state, strict=True))
    return times


def microseconds(ns: list[int]) -> tuple[float, float]:
    """Median and 99th percentile of call times, in microseconds."""
    return float(np.median(ns)) / 1e3, float(np.percentile(ns, 99)) / 1e3


@user_errors_exit_2
def main(argv: Sequence[str] | None = None) -> int:
    """Measure and print the table; 2 on a bad option."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=positive_int, default=1000, help="held-out episodes per model (>= 1)")
    parser.add_argument("--models", nargs="+", type=Path, default=SHIPPED, help="DRQN model zips (default: shipped)")
    args = parser.parse_args(argv)
    for path in args.models:
        if detect_algorithm(path) != "drqn":  # a missing or foreign file: its own one-line error
            raise UserError(f"{path} is a {detect_algorithm(path)} model; the benchmark exports DRQN models")
    th.set_num_threads(1)
    print(header_line(__file__, argv, episodes=args.episodes, seed_start=EVAL_SEED_START), flush=True)
    versions = ", ".join(f"{package} {metadata.version(package)}" for package in ("onnxruntime", "onnx", "onnxscript"))
    print(f"# {versions}; torch threads {th.get_num_threads()}, onnxruntime intra-op threads 1; batch 1")
    print(f"{'model':22s} {'way':7s} {'steps':>7s} {'median us':>10s} {'p99 us':>8s} {'median / onnx':>14s} "
          f"{'p99 / onnx':>11s}")  # fmt: skip
    with tempfile.TemporaryDirectory() as scratch:
        for path in args.models:
            result = measure(path, args.episodes, Path(scratch) / f"{path.stem}.onnx")
            onnx_median, onnx_p99 = microseconds(result["times"]["onnx"])  # type: ignore[index]
            for way in (*WAYS, "ort-run"):
                median, p99 = microseconds(result["times"][way])  # type: ignore[index]
                steps = len(result["times"][way])  # type: ignore[index]
                print(f"{path.stem:22s} {way:7s} {steps:7d} {median:10.1f} {p99:8.1f} {median / onnx_median:14.2f} "
                      f"{p99 / onnx_p99:11.2f}")  # fmt: skip
            parted = result["parted"]
            print(f"  {path.stem}: export {result['export_seconds']:.1f} s; onnx played the torch model's actions in "
                  f"{args.episodes - len(parted)} of {args.episodes} episodes"  # type: ignore[arg-type]
                  + (f", parted in {parted}" if parted else "")
                  + f"; Agent.act and predict differed in {result['predict_differs']}")  # fmt: skip
    print(f"# load average (1 min) after: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
