"""Policies for ``gh_harvest.drqn.DRQN``, each declared in the ``gh_harvest.policies`` entry-point group."""

from policies.gru_q import GruQNetwork, GruQPolicy
from policies.lstm_q import LstmQNetwork, LstmQPolicy

__all__ = ["GruQNetwork", "GruQPolicy", "LstmQNetwork", "LstmQPolicy"]
