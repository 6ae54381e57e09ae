"""``OnnxAgent``: the controller that goes on the robot, an exported policy run by onnxruntime without torch.

    from gh_harvest.deploy import OnnxAgent

    agent = OnnxAgent("policy.onnx")   # written by ``gh-harvest export``
    agent.reset()                      # a new harvest: zero state, no previous action or reward
    action = agent.act(window, reward) # every step: the (3, 3, 3) uint8 camera window, the last step's reward

``pip install 'gh-harvest[deploy]'`` installs what this module needs (numpy, gymnasium, onnxruntime): neither torch
nor Stable-Baselines3. The file's metadata (``OnnxAgent.metadata``; ``gh_harvest.export``) describes its inputs.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from gh_harvest.controller import Controller
from gh_harvest.errors import UserError

METADATA_KEY = "gh_harvest"


def read_metadata(session: ort.InferenceSession, path: str | Path) -> dict[str, Any]:
    """The policy description ``gh-harvest export`` wrote into the file; a ``UserError`` for a file without one."""
    text = session.get_modelmeta().custom_metadata_map.get(METADATA_KEY)
    if text is None:
        raise UserError(f"{path} has no {METADATA_KEY!r} metadata: it was not written by gh-harvest export; export the "
                        "model zip with gh-harvest export --model ZIP --out FILE.onnx")  # fmt: skip
    return json.loads(text)


class OnnxAgent(Controller):
    """An exported policy as a controller: ``reset()``, then ``act(observation, reward)`` per step (``Controller``);
    ``q_values`` holds the last step's Q-values.

    :param path: the ``.onnx`` file of ``gh-harvest export``.
    :param threads: onnxruntime's intra-op threads (1: these small networks are fastest on one core).
    """

    def __init__(self, path: str | Path, threads: int = 1):
        options = ort.SessionOptions()
        options.intra_op_num_threads = threads
        options.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
        except Exception as error:  # onnxruntime raises its own classes for a missing or corrupt file
            message = str(error).splitlines()[0] if str(error) else type(error).__name__
            raise UserError(f"cannot load the ONNX policy {path}: {message}") from None
        self.metadata = read_metadata(self.session, path)
        observation = self.metadata["observation"]
        super().__init__(tuple(observation["shape"]), observation["dtype"], len(self.metadata["actions"]))
        recurrent = self.metadata["recurrent"]
        self._state_names = dict(zip(recurrent["inputs"], recurrent["outputs"], strict=True))
        self._layers, self._hidden = recurrent["layers"], recurrent["hidden_size"]
        self._previous = self.metadata["previous_action_reward"] is not None
        self._outputs = ["action", "q_values", *recurrent["outputs"]]
        self._state: dict[str, np.ndarray] = {}

    def _begin(self, n: int) -> None:
        self._state = {name: np.zeros((self._layers, n, self._hidden), np.float32) for name in self._state_names}

    def _step(
        self, observations: np.ndarray, prev_actions: np.ndarray, prev_rewards: np.ndarray, starts: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        if starts.any():
            for state in self._state.values():
                state[:, starts] = 0.0
        feed = {"observation": observations, **self._state}
        if self._previous:
            feed["prev_action"], feed["prev_reward"] = prev_actions, prev_rewards
        action, q_values, *next_state = self.session.run(self._outputs, feed)
        self._state = dict(zip(self._state_names, next_state, strict=True))
        return action, q_values
