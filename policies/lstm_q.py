"""``LstmQPolicy``: the paper's Fig. 3 network (encoder, LSTM, fully connected Q head) as an SB3 policy."""

from __future__ import annotations

import numbers
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

LstmState = tuple[np.ndarray, np.ndarray]


def layer_weights(rnn: nn.RNNBase, layer: int) -> list[th.Tensor]:
    """Layer ``layer``'s weights of ``nn.LSTM`` / ``nn.GRU``, in the order ``torch.lstm_cell`` and ``gru_cell`` take."""
    return [getattr(rnn, f"{name}_l{layer}") for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh")]


def _positive(size: Any) -> bool:
    """Whether ``size`` is a positive integer (a layer's width or count; a bool is none)."""
    return isinstance(size, numbers.Integral) and not isinstance(size, bool) and size > 0


class LstmQNetwork(nn.Module):
    """Observation -> MLP encoder -> LSTM -> MLP -> one Q-value per action, over a whole sequence at once.

    :param observation_space: any ``Box``; uint8 pixels (bounded 0-255) are scaled to [0, 1].
    :param n_actions: size of the ``Discrete`` action space.
    :param net_arch: hidden sizes of the encoder before the LSTM.
    :param lstm_hidden_size: units of each LSTM layer.
    :param n_lstm_layers: stacked LSTM layers.
    :param q_net_arch: hidden sizes of the Q head after the LSTM (empty: one linear layer).
    :param activation_fn: activation of the encoder and of the Q head.
    :param lstm_only_inputs: trailing entries of the flattened observation that skip the encoder and join the
        LSTM input directly (the previous action and reward of ``gh_harvest.wrappers``).
    :param action_count_head: add ``count_head``, a linear read-out of the LSTM output that DRQN's
        ``action_count_loss`` trains to tell how often each action was taken so far in the episode.
    :param auxiliary_targets: size of ``auxiliary_head``, a linear read-out of the LSTM output (logits) that
        DRQN's ``auxiliary_loss`` trains on the env's ``info["auxiliary_target"]`` (0: none).
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        n_actions: int,
        net_arch: list[int],
        lstm_hidden_size: int,
        n_lstm_layers: int,
        q_net_arch: list[int],
        activation_fn: type[nn.Module],
        lstm_only_inputs: int = 0,
        action_count_head: bool = False,
        auxiliary_targets: int = 0,
    ):
        super().__init__()
        # Zero width: Q would be the bias alone
        for name, sizes in (("net_arch", net_arch), ("q_net_arch", q_net_arch)):
            if not all(
                isinstance(size, numbers.Integral) and not isinstance(size, bool) and size > 0 for size in sizes
            ):
                raise ValueError(f"{name} must list positive layer sizes, got {list(sizes)}")
        for name, count in (("lstm_hidden_size", lstm_hidden_size), ("n_lstm_layers", n_lstm_layers)):
            if isinstance(count, bool) or not isinstance(count, numbers.Integral) or count < 1:
                raise ValueError(f"{name} must be a positive integer, got {count!r}")
        self.obs_shape = observation_space.shape
        # Pixels only, as SB3 normalises images
        self.scale_uint8 = bool(
            observation_space.dtype == np.uint8
            and np.all(observation_space.low == 0)
            and np.all(observation_space.high == 255)
        )
        self.lstm_only_inputs = lstm_only_inputs
        in_size = int(np.prod(self.obs_shape)) - lstm_only_inputs
        if in_size < 1 or lstm_only_inputs < 0:
            raise ValueError(f"lstm_only_inputs must be in [0, {in_size + lstm_only_inputs}), got {lstm_only_inputs}")
        encoder: list[nn.Module] = []
        for size in net_arch:
            encoder += [nn.Linear(in_size, size), activation_fn()]
            in_size = size
        self.encoder = nn.Sequential(*encoder)
        self.build_core(in_size + lstm_only_inputs, lstm_hidden_size, n_lstm_layers)
        head: list[nn.Module] = []
        in_size = lstm_hidden_size
        for size in q_net_arch:
            head += [nn.Linear(in_size, size), activation_fn()]
            in_size = size
        head.append(nn.Linear(in_size, n_actions))
        self.q_head = nn.Sequential(*head)
        self.count_head = nn.Linear(lstm_hidden_size, n_actions) if action_count_head else None
        self.auxiliary_head = nn.Linear(lstm_hidden_size, auxiliary_targets) if auxiliary_targets else None

    def forward(
        self, obs: th.Tensor, state: tuple[th.Tensor, th.Tensor]
    ) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """Q-values of a batch of sequences.

        :param obs: (seq_len, batch, *obs_shape) raw observations.
        :param state: (h, c), each (n_lstm_layers, batch, lstm_hidden_size): the state before the first step.
        :return: Q-values (seq_len, batch, n_actions) and the state after the last step.
        """
        out, state = self.features(obs, state)
        return self.q_head(out), state

    def features(
        self, obs: th.Tensor, state: tuple[th.Tensor, th.Tensor]
    ) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """The LSTM outputs (seq_len, batch, lstm_hidden_size) of a batch of sequences, and the final state."""
        seq_len, batch = obs.shape[:2]
        x = obs.reshape(seq_len, batch, -1).float()
        if self.scale_uint8:
            x = x / 255.0
        return self.run_core(self.encode(x), state)

    def encode(self, x: th.Tensor) -> th.Tensor:
        """The LSTM input of flat float observations ``(..., size)``: encoded features, then the LSTM-only entries."""
        if not self.lstm_only_inputs:
            return self.encoder(x)
        split = x.shape[-1] - self.lstm_only_inputs
        return th.cat([self.encoder(x[..., :split]), x[..., split:]], dim=-1)

    def step(self, obs: th.Tensor, state: tuple[th.Tensor, th.Tensor]) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """``forward`` for a single step, (batch, *obs_shape) -> (batch, n_actions), by the cell functions.

        Acting calls this once per env step; ``nn.LSTM``'s sequence machinery costs more than the math there.
        """
        x = obs.reshape(obs.shape[0], -1).float()
        if self.scale_uint8:
            x = x * (1.0 / 255.0)  # not in place: x may be the caller's
        out, state = self.step_core(self.encode(x), state)
        return self.q_head(out), state

    # --- the recurrent core (see policies.gru_q) ---

    def build_core(self, input_size: int, hidden_size: int, n_layers: int) -> None:
        """Create the recurrent layers (here ``self.lstm``), between the encoder and the Q head."""
        self.lstm = nn.LSTM(input_size, hidden_size, num_layers=n_layers)

    def run_core(
        self, x: th.Tensor, state: tuple[th.Tensor, th.Tensor]
    ) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """Outputs (seq_len, batch, hidden) of encoded inputs (seq_len, batch, size), and the final state."""
        # One fused call: no Python loop over time
        return self.lstm(x, state)

    def step_core(
        self, x: th.Tensor, state: tuple[th.Tensor, th.Tensor]
    ) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """``run_core`` for one step, (batch, size) -> (batch, hidden), by the cell functions."""
        if self.lstm.num_layers == 1:
            lstm = self.lstm
            h, c = th.lstm_cell(x, (state[0][0], state[1][0]), lstm.weight_ih_l0, lstm.weight_hh_l0, lstm.bias_ih_l0,
                                lstm.bias_hh_l0)  # fmt: skip
            return h, (h.unsqueeze(0), c.unsqueeze(0))
        hs, cs = [], []
        for layer in range(self.lstm.num_layers):
            x, c = th.lstm_cell(x, (state[0][layer], state[1][layer]), *layer_weights(self.lstm, layer))
            hs.append(x)
            cs.append(c)
        return x, (th.stack(hs), th.stack(cs))

    def recurrent_core(self) -> tuple[str, nn.RNNBase]:
        """The core's kind and layers, for ``gh-harvest export``: ``"lstm"``, whose state is ``(h, c)``."""
        return "lstm", self.lstm


class LstmQPolicy(BasePolicy):
    """A recurrent Q-policy for ``DRQN``: an online ``q_net``, its ``q_net_target`` copy and their optimiser.

    ``predict`` follows sb3-contrib's ``RecurrentPPO``: the state is ``(h, c)``, each a numpy array of shape
    ``(n_lstm_layers, n_envs, lstm_hidden_size)``, and ``episode_start`` zeroes it for the envs that begin anew.
    It always returns greedy actions; ``DRQN.predict`` adds the epsilon-greedy exploration.

    :param observation_space: any ``Box`` observation space.
    :param action_space: a ``Discrete`` action space.
    :param lr_schedule: learning rate schedule (from the algorithm).
    :param net_arch: encoder sizes before the LSTM (default ``[64]``).
    :param lstm_hidden_size: LSTM units.
    :param n_lstm_layers: stacked LSTM layers.
    :param q_net_arch: Q-head sizes after the LSTM (default ``[]``: linear head).
    :param activation_fn: activation function.
    :param lstm_only_inputs: trailing observation entries fed to the LSTM past the encoder (with
        ``gh_harvest.wrappers.VecPreviousActionReward``: ``n_actions + 1``, its previous action and reward).
    :param action_count_head: a read-out of the LSTM for DRQN's auxiliary ``action_count_loss``.
    :param auxiliary_targets: size of the read-out for DRQN's ``auxiliary_loss`` (0: none).
    :param optimizer_class: torch optimiser class.
    :param optimizer_kwargs: its keyword arguments besides the learning rate.
    """

    q_net: LstmQNetwork
    q_net_target: LstmQNetwork
    network_class: type[LstmQNetwork] = LstmQNetwork  # a subclass swaps the recurrent core

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Schedule,
        net_arch: list[int] | None = None,
        lstm_hidden_size: int = 64,
        n_lstm_layers: int = 1,
        q_net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        lstm_only_inputs: int = 0,
        action_count_head: bool = False,
        auxiliary_targets: int = 0,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        if not isinstance(observation_space, spaces.Box):
            raise ValueError(f"LstmQPolicy needs a Box observation space, got {type(observation_space).__name__}")
        if not isinstance(action_space, spaces.Discrete):
            raise ValueError(f"LstmQPolicy needs a Discrete action space, got {type(action_space).__name__}")
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=False,  # the network itself scales uint8 pixels
        )
        self.net_arch = [64] if net_arch is None else list(net_arch)
        self.lstm_hidden_size = lstm_hidden_size
        self.n_lstm_layers = n_lstm_layers
        self.q_net_arch = [] if q_net_arch is None else list(q_net_arch)
        self.activation_fn = activation_fn
        self.lstm_only_inputs = lstm_only_inputs
        self.action_count_head = action_count_head
        self.auxiliary_targets = auxiliary_targets
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        self.q_net = self.make_q_net()
        self.q_net_target = self.make_q_net()
        self.q_net_target.load_state_dict(self.q_net.state_dict())
        self.q_net_target.train(False)
        self.optimizer = self.optimizer_class(self.q_net.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def make_q_net(self) -> LstmQNetwork:
        """A fresh network with this policy's sizes."""
        assert isinstance(self.observation_space, spaces.Box) and isinstance(self.action_space, spaces.Discrete)
        return self.network_class(
            self.observation_space,
            int(self.action_space.n),
            self.net_arch,
            self.lstm_hidden_size,
            self.n_lstm_layers,
            self.q_net_arch,
            self.activation_fn,
            self.lstm_only_inputs,
            self.action_count_head,
            self.auxiliary_targets,
        ).to(self.device)

    @property
    def lstm_hidden_state_shape(self) -> tuple[int, int, int]:
        """Shape of h (and of c) for one env: ``(n_lstm_layers, 1, lstm_hidden_size)`` (as sb3-contrib's policies)."""
        return (self.n_lstm_layers, 1, self.lstm_hidden_size)

    def initial_state(self, n_envs: int) -> LstmState:
        """The zero state for ``n_envs`` envs, as numpy arrays."""
        zeros = np.zeros((self.n_lstm_layers, n_envs, self.lstm_hidden_size), dtype=np.float32)
        return zeros, zeros.copy()

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.pop("normalize_images", None)  # the network scales pixels itself
        data.update(
            lr_schedule=self._dummy_schedule,
            net_arch=self.net_arch,
            lstm_hidden_size=self.lstm_hidden_size,
            n_lstm_layers=self.n_lstm_layers,
            q_net_arch=self.q_net_arch,
            activation_fn=self.activation_fn,
            lstm_only_inputs=self.lstm_only_inputs,
            action_count_head=self.action_count_head,
            auxiliary_targets=self.auxiliary_targets,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        return data

    def set_training_mode(self, mode: bool) -> None:
        self.q_net.train(mode)
        self.training = mode

    def step_q_values(
        self, obs: th.Tensor, state: tuple[th.Tensor, th.Tensor], episode_start: th.Tensor
    ) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """Online Q-values (n_envs, n_actions) of one step for every env, zeroing the state where an episode starts."""
        keep = (1.0 - episode_start.float()).view(1, -1, 1)
        return self.q_net.step(obs, (state[0] * keep, state[1] * keep))

    def act(
        self, observation: np.ndarray, state: tuple[th.Tensor, th.Tensor]
    ) -> tuple[np.ndarray, tuple[th.Tensor, th.Tensor]]:
        """Greedy actions for a batch already in the policy's layout, the state kept in torch: the collection path.

        Runs in ``torch.inference_mode`` (cheaper than ``no_grad``): the returned state is an inference tensor,
        to be changed in place only inside inference mode (``DRQN._sample_action`` does so).
        """
        with th.inference_mode():
            q_values, state = self.q_net.step(th.as_tensor(observation, device=state[0].device), state)
        return q_values.argmax(dim=1).cpu().numpy(), state

    def forward(
        self, obs: th.Tensor, state: tuple[th.Tensor, th.Tensor], episode_start: th.Tensor
    ) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """Greedy actions and the next ``(h, c)`` of one step, tensors in and out (what an export traces).

        As in sb3-contrib's recurrent policies, the state and episode starts come beside the observation.
        """
        q_values, state = self.step_q_values(obs, state, episode_start)
        return q_values.argmax(dim=1), state

    def _predict(self, observation: th.Tensor, deterministic: bool = True) -> th.Tensor:
        # Zero state, for SB3 paths that drop it
        state = self.initial_state(observation.shape[0])
        start = th.ones(observation.shape[0], device=self.device)
        q_values, _ = self.step_q_values(observation, tuple(th.as_tensor(s, device=self.device) for s in state), start)
        return q_values.argmax(dim=1)

    def predict_with_q(
        self,
        observation: np.ndarray,
        state: LstmState | None = None,
        episode_start: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, LstmState, bool]:
        """Greedy actions, their Q-values (n_envs, n_actions), the next state, and whether the input was batched."""
        if self.training:
            self.set_training_mode(False)
        if isinstance(observation, np.ndarray) and observation.shape[1:] == self.observation_space.shape:
            # Already a batch: skip SB3's checks
            obs_tensor, vectorized = th.as_tensor(observation, device=self.device), True
        else:
            obs_tensor, vectorized = self.obs_to_tensor(observation)
        n_envs = obs_tensor.shape[0]
        if state is None:
            state = self.initial_state(n_envs)
        else:
            self._check_state(state, n_envs)
        if episode_start is None:
            episode_start = np.zeros(n_envs, dtype=bool)
        elif np.size(episode_start) != n_envs:
            raise ValueError(
                f"episode_start has {np.size(episode_start)} entries for {n_envs} observations; pass one per env"
            )
        device = obs_tensor.device  # BasePolicy.device walks the params
        with th.no_grad():
            h, c = (th.as_tensor(np.asarray(s), dtype=th.float32, device=device) for s in state)
            starts = th.as_tensor(np.asarray(episode_start).reshape(n_envs), dtype=th.float32, device=device)
            q_values, (h, c) = self.step_q_values(obs_tensor, (h, c), starts)
        actions = q_values.argmax(dim=1).cpu().numpy()
        return actions, q_values.cpu().numpy(), (h.cpu().numpy(), c.cpu().numpy()), vectorized

    def _check_state(self, state: Any, n_envs: int) -> None:
        """Refuse, in one line, a state that is not the ``(h, c)`` of ``n_envs`` envs (torch's errors name neither)."""
        if not (isinstance(state, (tuple, list)) and len(state) == 2):
            raise ValueError(
                f"state must be the (h, c) pair predict returned, or None to start anew, got {type(state)}"
            )
        layers, _, hidden = self.lstm_hidden_state_shape  # no zero arrays per predict
        expected = (layers, n_envs, hidden)
        for name, part in zip("hc", state, strict=True):
            if np.shape(part) != expected:
                raise ValueError(
                    f"state's {name} has shape {np.shape(part)}, and {n_envs} observations need {expected}: pass the "
                    "state predict returned for the same envs, or None to start anew"
                )

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Greedy actions and the next ``(h, c)`` state, as sb3-contrib's recurrent policies."""
        actions, _, state, vectorized = self.predict_with_q(observation, state, episode_start)  # type: ignore[arg-type]
        if not vectorized:
            actions = actions.squeeze(axis=0)
        return actions, state
