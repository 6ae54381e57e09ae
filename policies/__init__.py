"""Policies for ``gh_harvest.DRQN``, each declared in the ``gh_harvest.policies`` entry-point group."""

from policies.lstm_q import LstmQNetwork, LstmQPolicy

__all__ = ["LstmQNetwork", "LstmQPolicy"]
