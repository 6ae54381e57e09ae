"""DRQN: a recurrent DQN on Stable-Baselines3's ``OffPolicyAlgorithm``, with a sequence replay buffer."""

from gh_harvest.drqn.buffers import SequenceReplayBuffer, SequenceSamples
from gh_harvest.drqn.drqn import DRQN
from gh_harvest.drqn.policy_registry import resolve_policy

__all__ = ["DRQN", "SequenceReplayBuffer", "SequenceSamples", "resolve_policy"]
