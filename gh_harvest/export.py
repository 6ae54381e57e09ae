"""``gh-harvest export``: a DRQN model's Q-network as one ONNX step, the recurrent state an explicit input and output.

The graph maps what the robot has at a step to what it does (``batch`` robots at once, 1 on a robot):

    inputs   observation  uint8 (batch, 2r+1, 2r+1, 3)  the colour window, as the env gives it
             h [, c]      float32 (layers, batch, hidden)  the state the previous step returned; zeros to begin
             prev_action  int64 (batch,)     the action taken before, -1 on an episode's first step  } models that
             prev_reward  float32 (batch,)   its reward in the env's units (0 on the first step)      } take them
    outputs  action       int64 (batch,)     the greedy action
             q_values     float32 (batch, n_actions)
             next_h [, next_c]               the state to feed back at the next step

``c`` and ``next_c`` are the LSTM's cell state; a GRU has none. The file's metadata (key ``gh_harvest``, JSON) says
the rest, so that the file is usable alone: the observation's shape and palette, the actions, the rewards, what
resets the state, and which model zip it came from.
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import hashlib
import json
import logging
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import onnx
import torch as th
from torch import nn

from gh_harvest import __version__
from gh_harvest.actions import ACTION_MEANINGS, action_names
from gh_harvest.config import HarvestConfig
from gh_harvest.deploy import METADATA_KEY
from gh_harvest.errors import UserError
from gh_harvest.world import (
    GRAY,
    GREEN,
    RED,
    ROBOT_COLOR,
    ROBOT_FULL_COLOR,
    WHITE,
    fruit_colours,
)

# ONNX Runtime has run opset 18 since 1.14 (2023); torch's exporter writes 18 and newer only. The file is saved at IR
# version 9 rather than the exporter's newer one, which older runtimes refuse (onnxruntime 1.17 reads only up to 9).
OPSET = 18
IR_VERSION = 9
METADATA_FORMAT = 1


class OnnxStep(nn.Module):
    """One greedy step of a recurrent Q-network, from the robot's inputs: what ``export`` traces.

    :param q_net: the model's online network (``LstmQNetwork``, ``GruQNetwork`` or one like them).
    :param n_actions: its actions.
    :param reward_scale: the previous action and reward are inputs, the reward scaled by this inside the graph
        (as ``gh_harvest.wrappers.augment``); None for a network that sees the observation only.
    :param cell_state: the core carries a cell state ``c`` (an LSTM).
    """

    def __init__(self, q_net: nn.Module, n_actions: int, reward_scale: float | None, cell_state: bool):
        super().__init__()
        self.q_net = q_net
        self.reward_scale = reward_scale
        self.cell_state = cell_state
        self.register_buffer("action_ids", th.arange(n_actions))

    def forward(self, observation: th.Tensor, *inputs: th.Tensor) -> tuple[th.Tensor, ...]:
        h, rest = inputs[0], inputs[1:]
        c, rest = (rest[0], rest[1:]) if self.cell_state else (h, rest)  # a GRU passes c through unused
        x = observation
        if self.reward_scale is not None:
            prev_action, prev_reward = rest
            pixels = observation.reshape(observation.shape[0], -1).float() * (1.0 / 255.0)
            one_hot = (prev_action.unsqueeze(1) == self.action_ids).float()  # -1 matches none
            x = th.cat([pixels, one_hot, (prev_reward * self.reward_scale).unsqueeze(1)], dim=1)
        q_values, (next_h, next_c) = self.q_net.step(x, (h, c))
        outputs = (q_values.argmax(dim=1), q_values, next_h)
        return (*outputs, next_c) if self.cell_state else outputs


def recurrent_core(model: Any) -> tuple[str, nn.RNNBase]:
    """``("lstm" | "gru", its nn.LSTM | nn.GRU)``: a DRQN model's core as its network declares it
    (``recurrent_core()``, as LstmQPolicy's and GruQPolicy's do); a ``UserError`` for anything else."""
    q_net = getattr(getattr(model, "policy", None), "q_net", None)
    if _declares_its_step(type(q_net)):
        cell, layers = q_net.recurrent_core()
        if (cell, type(layers)) in (("lstm", nn.LSTM), ("gru", nn.GRU)):
            return cell, layers
    name = type(q_net).__name__ if q_net is not None else type(model).__name__
    raise UserError(
        f"export writes DRQN models whose network declares an LSTM or GRU core (LstmQPolicy, GruQPolicy: "
        f"recurrent_core()); this model has a {name}"
    )


def _declares_its_step(network: type) -> bool:
    """Whether ``network`` has ``step`` and a ``recurrent_core`` written with (or after) its step: a subclass that
    swaps ``step`` or ``step_core`` alone keeps a description that no longer holds."""

    def owner(name: str) -> type | None:
        return next((cls for cls in network.__mro__ if name in vars(cls)), None)

    core, steps = owner("recurrent_core"), [owner("step"), owner("step_core")]
    return core is not None and steps[0] is not None and all(issubclass(core, s) for s in steps if s is not None)


def export_onnx(model: Any, inputs: dict[str, Any], path: str | Path, source: str | Path | None = None) -> dict:
    """Write ``model`` (a DRQN) to ``path`` as one ONNX step with its metadata; returns the metadata.

    :param inputs: the model's inputs record (``gh_harvest.model_inputs.read_inputs``).
    :param source: the model zip it was loaded from (named, with its SHA-256, in the metadata).
    """
    cell, core = recurrent_core(model)
    if inputs["frame_stack"] != 1:
        raise UserError(f"export plays single windows; this model takes {inputs['frame_stack']} stacked ones")
    if inputs["observation"]["dtype"] != "uint8":
        raise UserError(f"export takes the greenhouse's uint8 window; this model's is {inputs['observation']['dtype']}")
    q_net = model.policy.q_net
    n_actions = int(model.action_space.n)
    previous = inputs["previous_action_reward"]
    scale = None if previous is None else previous["reward_scale"]
    step = OnnxStep(copy.deepcopy(q_net).cpu(), n_actions, scale, cell == "lstm").eval()  # the model stays as it is
    names = metadata_names(cell, previous is not None)
    batch = 2  # any size: the batch axis is dynamic
    state = th.zeros(core.num_layers, batch, core.hidden_size)
    args: list[th.Tensor] = [th.zeros(batch, *inputs["observation"]["shape"], dtype=th.uint8), state]
    args += [state.clone()] if cell == "lstm" else []
    args += [th.full((batch,), -1, dtype=th.int64), th.zeros(batch)] if previous is not None else []
    dim = th.export.Dim("batch")
    batch_axes = [{1: dim} if name in ("h", "c") else {0: dim} for name in names["inputs"]]
    dynamic = (batch_axes[0], tuple(batch_axes[1:]))  # forward's (observation, *inputs)
    with th.no_grad(), _quiet_exporter():
        program = th.onnx.export(step, tuple(args), dynamo=True, opset_version=OPSET, input_names=names["inputs"],
                                 output_names=names["outputs"], dynamic_shapes=dynamic, verbose=False)  # fmt: skip
    proto = program.model_proto
    metadata = describe_policy(model, inputs, source)
    onnx.helper.set_model_props(proto, {METADATA_KEY: json.dumps(metadata)})
    proto.doc_string = summary(metadata)
    proto.producer_name, proto.producer_version = "gh-harvest", __version__
    proto.ir_version = min(proto.ir_version, IR_VERSION)
    for value in [*proto.graph.input, *proto.graph.output]:
        value.doc_string = metadata["tensors"][value.name]
    onnx.checker.check_model(proto)
    onnx.save(proto, str(path))
    return metadata


def metadata_names(cell: str, previous: bool) -> dict[str, list[str]]:
    """The graph's input and output names, in order."""
    state_in, state_out = (["h", "c"], ["next_h", "next_c"]) if cell == "lstm" else (["h"], ["next_h"])
    extra = ["prev_action", "prev_reward"] if previous else []
    return {"inputs": ["observation", *state_in, *extra], "outputs": ["action", "q_values", *state_out]}


def describe_policy(model: Any, inputs: dict[str, Any], source: str | Path | None) -> dict[str, Any]:
    """The file's metadata: everything a robot's controller needs to feed the graph and read it."""
    config = HarvestConfig.from_kwargs(**(inputs["env"] or {}))
    cell, core = recurrent_core(model)
    layers, hidden = core.num_layers, core.hidden_size
    names = metadata_names(cell, inputs["previous_action_reward"] is not None)
    shape = inputs["observation"]["shape"]
    previous = inputs["previous_action_reward"]
    state_shape = f"float32 ({layers}, batch, {hidden})"
    tensors = {
        "observation": f"uint8 (batch, {', '.join(map(str, shape))}): the colour window around the robot (rows, "
        "columns, RGB; the robot at the centre), pixels 0-255 as the env gives them (see palette)",
        "h": f"{state_shape}: the hidden state next_h of the previous step; zeros at an episode's start",
        "c": f"{state_shape}: the cell state next_c of the previous step; zeros at an episode's start",
        "prev_action": "int64 (batch,): the action taken at the previous step; -1 at an episode's start",
        "prev_reward": "float32 (batch,): the reward of the previous step in the env's units (see rewards); 0 at an "
        f"episode's start; the graph multiplies it by {previous['reward_scale'] if previous else '-'}",
        "action": "int64 (batch,): the greedy action (see actions)",
        "q_values": f"float32 (batch, {len(action_names(config))}): the Q-value of each action, in the learner's "
        f"units (rewards x {getattr(model, 'reward_scale', 1.0)})",
        "next_h": f"{state_shape}: the hidden state to feed back as h at the next step",
        "next_c": f"{state_shape}: the cell state to feed back as c at the next step",
    }
    return {
        "format": METADATA_FORMAT,
        "gh_harvest_version": __version__,
        "opset": OPSET,
        "source": _source(model, source, inputs),
        "inputs": names["inputs"],
        "outputs": names["outputs"],
        "tensors": {name: tensors[name] for name in [*names["inputs"], *names["outputs"]]},
        "observation": {"shape": shape, "dtype": "uint8", "palette": palette(config)},
        "actions": [f"{i} {name}: {ACTION_MEANINGS[name]}" for i, name in enumerate(action_names(config))],
        "recurrent": {
            "cell": cell,
            "layers": layers,
            "hidden_size": hidden,
            "inputs": names["inputs"][1 : 3 if cell == "lstm" else 2],
            "outputs": names["outputs"][2:],
            "reset": "set the state to zeros (and prev_action to -1, prev_reward to 0) when an episode begins: the "
            "robot starts a new harvest from its base; feed next_* back as the inputs at every other step",
        },
        "previous_action_reward": previous,
        "rewards": {
            "step": config.reward_move,
            "bump": config.reward_collision,
            "pick": config.reward_fruit,
            "delivery": config.reward_goal,
            "rule": "a step's reward is step, plus bump if the robot hit an obstacle or the field's edge (and stayed), "
            f"plus pick if it collected a fruit, plus delivery if it entered the base carrying {config.capacity} "
            "fruits (which ends the episode)",
        },
        "env": dataclasses.asdict(config),
    }


def palette(config: HarvestConfig) -> dict[str, Any]:
    """The observation's colours under ``config`` (``gh_harvest.world``)."""
    colours: dict[str, Any] = {
        "plant without fruit": list(WHITE),
        "plant with ripe fruit": list(GREEN),
        "base": list(GRAY),
        "obstacle": list(RED),
        "outside the field": list(RED),
    }
    if config.pick_action:
        colours["robot (centre)"] = (
            f"[red, 0, blue]: red = 128 x (ripe fruits under it) / {config.fruits_per_plant}, blue = 255 x (1 - load / "
            f"{config.capacity})"
        )
    else:
        colours["robot (centre)"] = list(ROBOT_COLOR)
        colours["robot at full load (centre)"] = list(ROBOT_FULL_COLOR)
    if config.fruits_per_plant > 1 or config.ripeness_levels > 1:
        shades = fruit_colours(config.ripeness_levels, config.fruits_per_plant)
        colours["plant shades [stages unripe][fruit count]"] = shades.tolist()
    return colours


def summary(metadata: dict[str, Any]) -> str:
    """The file's doc string: a few lines for a person opening it (Netron shows it)."""
    core = metadata["recurrent"]
    lines = [
        f"gh-harvest DRQN policy ({core['cell'].upper()} {core['layers']}x{core['hidden_size']}), one step per call.",
        f"Inputs: {', '.join(metadata['inputs'])}; outputs: {', '.join(metadata['outputs'])}.",
        f"Actions: {'; '.join(metadata['actions'])}.",
        f"State reset: {core['reset']}.",
        f"Full description: the '{METADATA_KEY}' metadata entry (JSON).",
    ]
    return "\n".join(lines)


def _source(model: Any, source: str | Path | None, inputs: dict[str, Any]) -> dict[str, Any]:
    described: dict[str, Any] = {
        "algorithm": "drqn",
        "policy": type(model.policy).__name__,
        "inputs_record": inputs.get("source"),
    }
    if source is not None:
        described["model"] = str(source)
        described["sha256"] = hashlib.sha256(Path(source).read_bytes()).hexdigest()
    return described


@contextlib.contextmanager
def _quiet_exporter() -> Iterator[None]:
    """Silence the exporter's notes on optional packages (torchvision) and its own deprecations: none concern this
    graph, and ``onnx.checker`` checks what it writes."""
    logger = logging.getLogger("torch.onnx")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        logger.setLevel(level)
