"""``GruQPolicy``: ``LstmQPolicy`` with a GRU for its recurrent core, found through the ``gh_harvest.policies`` group.

It is what a plugin that swaps the recurrent core looks like (see "Writing a policy" in docs/policies.md): a network
that overrides ``LstmQNetwork``'s four core methods and a policy that names it. DRQN, its replay buffer and
``predict`` carry a state pair ``(h, c)``; a GRU has no cell state, so ``c`` stays the zeros it starts as. The
sizes keep ``LstmQPolicy``'s names (``lstm_hidden_size``, ``n_lstm_layers``: the GRU's units and layers), so
configs and tuning spaces work unchanged.
"""

from __future__ import annotations

import torch as th
from torch import nn

from policies.lstm_q import LstmQNetwork, LstmQPolicy, layer_weights


class GruQNetwork(LstmQNetwork):
    """Observation -> MLP encoder -> GRU -> MLP -> one Q-value per action; ``LstmQNetwork``'s arguments."""

    def build_core(self, input_size: int, hidden_size: int, n_layers: int) -> None:
        """Create ``self.gru``."""
        self.gru = nn.GRU(input_size, hidden_size, num_layers=n_layers)

    def run_core(
        self, x: th.Tensor, state: tuple[th.Tensor, th.Tensor]
    ) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """One GRU call over the whole sequence; ``c`` passes through unchanged."""
        out, h = self.gru(x, state[0].contiguous())
        return out, (h, state[1])

    def step_core(
        self, x: th.Tensor, state: tuple[th.Tensor, th.Tensor]
    ) -> tuple[th.Tensor, tuple[th.Tensor, th.Tensor]]:
        """One step by ``torch.gru_cell``, layer by layer (cheaper than ``nn.GRU`` on a single step)."""
        hs = []
        for layer in range(self.gru.num_layers):
            x = th.gru_cell(x, state[0][layer], *layer_weights(self.gru, layer))
            hs.append(x)
        return x, (th.stack(hs), state[1])

    def recurrent_core(self) -> tuple[str, nn.RNNBase]:
        """``"gru"``: the state is ``h`` alone (``c`` passes through)."""
        return "gru", self.gru


class GruQPolicy(LstmQPolicy):
    """``LstmQPolicy`` on a ``GruQNetwork``: same arguments, ``lstm_hidden_size`` / ``n_lstm_layers`` size the GRU."""

    network_class = GruQNetwork
