"""Deep Recurrent Q-Network (DRQN): DQN whose Q-network carries an LSTM state through each episode.

Paper: Hausknecht & Stone 2015 (https://arxiv.org/abs/1507.06527); stored states and burn-in from R2D2
(Kapturowski et al. 2019). The greenhouse paper's method (Section III-B, Eq. 6, Fig. 3) is this learner.
"""

from __future__ import annotations

import io
import math
import pathlib
from collections import deque
from copy import deepcopy
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common import callbacks as sb3_callbacks
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback, ProgressBarCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.save_util import load_from_pkl
from stable_baselines3.common.type_aliases import (
    GymEnv,
    MaybeCallback,
    RolloutReturn,
    Schedule,
    TrainFreq,
    TrainFrequencyUnit,
)
from stable_baselines3.common.utils import polyak_update, safe_mean, should_collect_more_steps
from stable_baselines3.common.vec_env import VecEnv, VecTransposeImage
from torch.nn import functional as F

from gh_harvest.drqn.arguments import check_arguments
from gh_harvest.drqn.background import BackgroundLearner
from gh_harvest.drqn.buffers import Extent, SequenceReplayBuffer, SequenceSamples
from gh_harvest.drqn.policy_registry import check_recurrent_q_policy, resolve_policy
from gh_harvest.model_inputs import record_inputs, refuse_plain_observation

SelfDRQN = TypeVar("SelfDRQN", bound="DRQN")

EXPLORATION_DECAYS = ("linear", "exponential")
_EXPONENTIAL_RATE = 5.0  # front-loaded: half the fall by 14 %
ACTION_COUNT_SCALE = 0.1  # count targets of order one


def wrap_env_in_its_layout(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
    """SB3's ``BaseAlgorithm._wrap_env`` without the ``VecTransposeImage`` it adds: the model sees the env's layout.

    SB3 takes an image's smallest axis for its channels and transposes what it reads as channel-last, so the
    greenhouse's (H, W, C) window would be kept at 3x3x3 (or a 5x5x12 frame stack) and turned to (C, H, W) at
    5x5x3: two layouts by window size, while evaluation, ``GreedyEpisode`` and the frame stacking along the last
    axis play the env's own. The networks here flatten the window, so the layout buys them nothing.
    """
    wrapped = BaseAlgorithm._wrap_env(env, verbose, monitor_wrapper)
    if isinstance(wrapped, VecTransposeImage) and wrapped is not env:
        return wrapped.venv  # ours; a caller's own stays
    return wrapped


def next_state_values(online_q: th.Tensor, target_q: th.Tensor, double_q: bool) -> th.Tensor:
    """The bootstrap value of each next state, (..., n_actions) -> (...).

    Double DQN: the online network picks the action and the target network values it; else the target's max.
    """
    if double_q:
        return target_q.gather(-1, online_q.argmax(dim=-1, keepdim=True)).squeeze(-1)
    return target_q.max(dim=-1).values


def sequence_priorities(q_values: th.Tensor, targets: th.Tensor, mask: th.Tensor, eta: float = 0.9) -> np.ndarray:
    """R2D2's priority of each window (batch,): ``eta * max + (1 - eta) * mean`` of its trained steps' |TD errors|."""
    errors = (q_values.detach() - targets).abs() * mask
    mean = errors.sum(dim=0) / mask.sum(dim=0).clamp(min=1.0)
    return (eta * errors.max(dim=0).values + (1.0 - eta) * mean).cpu().numpy()


def greedy_accuracy(q_values: th.Tensor, actions: th.Tensor, targets: th.Tensor, mask: th.Tensor) -> float:
    """Keras' accuracy of a Q-regression (the paper's Fig. 4), over the steps ``mask`` selects.

    The target vector is the prediction with the taken action's entry replaced by its TD target; a step is a
    hit when both vectors' argmax agree.
    """
    target_vector = q_values.scatter(-1, actions.unsqueeze(-1), targets.unsqueeze(-1))
    hits = (q_values.argmax(dim=-1) == target_vector.argmax(dim=-1)).float()
    return ((hits * mask).sum() / mask.sum().clamp(min=1.0)).item()


class EpisodeProgressBar(ProgressBarCallback):
    """SB3's progress bar counted in episodes, for ``learn(total_episodes=N, progress_bar=True)``.

    Counted in timesteps, of which ``total_timesteps`` is then only a bound, it would end far short of full.
    """

    def _on_training_start(self) -> None:
        total = self.model._total_episodes - self.model._episode_num
        self.pbar = sb3_callbacks.tqdm(total=total, unit="episode")

    def _on_step(self) -> bool:
        # DRQN counts episodes after callbacks
        self.pbar.update(min(int(np.sum(self.locals["dones"])), self.pbar.total - self.pbar.n))
        return True


class DRQN(OffPolicyAlgorithm):
    """Deep Recurrent Q-Network with stored-state sequence replay, Double-DQN targets and n-step returns.

    The shared settings mean what they mean in SB3's ``DQN``: ``train_freq`` counts steps of each env (batched
    steps of a ``VecEnv``), ``target_update_interval`` and ``learning_starts`` env steps over all envs;
    ``batch_size`` counts sampled *windows*, each of ``burn_in + seq_len`` steps.

    :param policy: ``"LstmQPolicy"``, another name in the ``gh_harvest.policies`` entry-point group, or a class.
    :param env: the environment (a gymnasium env, its id, or a ``VecEnv`` such as ``HarvestVecEnv``).
    :param learning_rate: optimiser learning rate (or schedule).
    :param buffer_size: transitions kept in replay, over all envs.
    :param learning_starts: env steps of uniformly random actions before learning begins.
    :param batch_size: windows per gradient step.
    :param tau: polyak coefficient of each target-network update (1 = hard copy): the share of the way the
        target moves toward the online network. The paper's alpha = 0.3 maps here (docs/drqn.md, "How the
        paper's alpha = 0.3 maps onto DRQN").
    :param gamma: discount factor.
    :param train_freq: collect this many env steps (per env) between trainings, or ``(n, "episode")``.
    :param gradient_steps: gradient steps per training (-1: as many as env steps collected).
    :param n_steps: n-step returns (1: plain one-step TD targets; default 3); a return never runs past its
        episode's end.
    :param target_update_interval: env steps between target-network updates.
    :param exploration_fraction: fraction of the training (of ``total_episodes`` when given to ``learn``,
        else of ``total_timesteps``) over which epsilon decays.
    :param exploration_initial_eps: initial epsilon (the paper: 0.99).
    :param exploration_final_eps: final epsilon (the paper: 0).
    :param exploration_decay: ``"linear"`` or ``"exponential"``.
    :param seq_len: trained steps per sampled window.
    :param burn_in: steps before each window's trained part that refresh its stored LSTM state (none with
        ``episode_windows``, whose windows start from the exact zero state).
    :param episode_windows: windows open at episode starts from the zero state instead of anywhere.
    :param double_q: Double-DQN target (the online network picks the next action, the target network values it).
    :param reward_scale: rewards are multiplied by this inside the learner (Q-values are in scaled units;
        default 0.01). Keep the scaled returns of order 1-10, where the Huber loss stays quadratic: returns of
        ~100 put it in its linear part (constant gradients).
    :param max_grad_norm: gradient clipping norm.
    :param action_count_loss: weight of an auxiliary, self-supervised loss (0: off): a linear read-out of the LSTM
        output predicts how often each action was taken so far in the episode. The agent knows its own actions,
        so this asks nothing of the env; on a grid those counts are the robot's displacement from the base,
        which the way home needs. The policy gets its ``count_head`` (``action_count_head=True``) automatically.
    :param auxiliary_loss: weight of a second self-supervised loss (0: off): a linear read-out of the LSTM output
        predicts, by binary cross-entropy, each step's ``info["auxiliary_target"]`` (``auxiliary_targets`` entries
        in [0, 1]). ``gh_harvest.visits.VecVisitTargets`` gives whether the robot has stood on each neighbouring
        cell and on its own before, tracked from its own view and moves: the memory of where it has been, which a
        searching robot needs.
    :param auxiliary_targets: entries of ``info["auxiliary_target"]``; the replay buffer stores them and the
        policy gets an ``auxiliary_head`` of that size.
    :param n_torch_threads: torch intra-op threads set when the model is built or loaded (None leaves torch's
        setting alone); the default 1 suits these small networks.
    :param priority_exponent: prioritized sequence replay (R2D2's; 0: uniform): a window's training start is
        drawn with probability proportional to its priority to this power, the priority being
        ``0.9 * max + 0.1 * mean`` of its last absolute TD errors; losses carry importance weights.
    :param importance_exponent: the exponent of those importance weights (1: unbiased; R2D2: 0.6).
    :param learner_thread: inside ``learn``, run each training's gradient steps on a second thread while the
        next ``train_freq`` env steps are collected (Ape-X's actor-learner split, on two cores): acting then
        uses the weights of one training earlier. Results still repeat from the seed. Needs ``train_freq``
        in steps; off, the two alternate as in SB3's DQN.
    """

    # All policies come from the entry-point group
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {}
    inputs: dict[str, Any] | None = None  # saved in the zip (see model_inputs)
    policy: BasePolicy
    q_net: th.nn.Module
    q_net_target: th.nn.Module
    replay_buffer: SequenceReplayBuffer

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        buffer_size: int = 100_000,
        learning_starts: int = 1000,
        batch_size: int = 16,
        tau: float = 1.0,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 16,
        gradient_steps: int = 1,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        n_steps: int = 3,
        target_update_interval: int = 2000,
        exploration_fraction: float = 0.8,
        exploration_initial_eps: float = 0.99,
        exploration_final_eps: float = 0.0,
        exploration_decay: str = "linear",
        seq_len: int = 40,
        burn_in: int = 20,
        episode_windows: bool = False,
        double_q: bool = True,
        reward_scale: float = 0.01,
        max_grad_norm: float = 10.0,
        action_count_loss: float = 0.0,
        auxiliary_loss: float = 0.0,
        auxiliary_targets: int = 0,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        n_torch_threads: int | None = 1,
        priority_exponent: float = 0.0,
        importance_exponent: float = 0.6,
        learner_thread: bool = True,
        _init_setup_model: bool = True,
    ) -> None:
        check_arguments(locals())
        if exploration_decay not in EXPLORATION_DECAYS:
            raise ValueError(f"exploration_decay must be one of {EXPLORATION_DECAYS}, got {exploration_decay!r}")
        if action_count_loss > 0:
            policy_kwargs = {"action_count_head": True, **(policy_kwargs or {})}
        if auxiliary_loss > 0 and auxiliary_targets < 1:
            raise ValueError(f"auxiliary_loss needs auxiliary_targets >= 1, got {auxiliary_targets}")
        if auxiliary_targets:
            policy_kwargs = {"auxiliary_targets": auxiliary_targets, **(policy_kwargs or {})}
            replay_buffer_kwargs = {"auxiliary_targets": auxiliary_targets, **(replay_buffer_kwargs or {})}
        if priority_exponent:
            priorities = {"priority_exponent": priority_exponent, "importance_exponent": importance_exponent}
            replay_buffer_kwargs = priorities | (replay_buffer_kwargs or {})
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=None,
            replay_buffer_class=SequenceReplayBuffer,
            replay_buffer_kwargs=replay_buffer_kwargs,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Discrete,),
            support_multi_env=True,
        )
        self.n_steps = n_steps
        self.target_update_interval = target_update_interval
        self.exploration_fraction = exploration_fraction
        self.exploration_initial_eps = exploration_initial_eps
        self.exploration_final_eps = exploration_final_eps
        self.exploration_decay = exploration_decay
        self.seq_len = seq_len
        self.burn_in = burn_in
        self.episode_windows = episode_windows
        self.double_q = double_q
        self.reward_scale = reward_scale
        self.max_grad_norm = max_grad_norm
        self.action_count_loss = action_count_loss
        self.auxiliary_loss = auxiliary_loss
        self.auxiliary_targets = auxiliary_targets
        self.n_torch_threads = n_torch_threads
        self.priority_exponent = priority_exponent
        self.importance_exponent = importance_exponent
        self.learner_thread = learner_thread
        self.exploration_rate = 0.0  # greedy until learn, as SB3's DQN
        self._n_calls = 0
        self._total_episodes: int | None = None  # learn's episode limit, if any
        self._target_updates_due = 0  # applied at the next training
        self._learner = BackgroundLearner()
        self._in_learn = False
        if _init_setup_model:
            self._setup_model()

    # Keep the env's (H, W, C) layout
    _wrap_env = staticmethod(wrap_env_in_its_layout)

    def _get_policy_from_name(self, policy_name: str) -> type[BasePolicy]:
        return resolve_policy(policy_name, self.policy_aliases)

    def _setup_model(self) -> None:
        # Not in __init__: load runs this with saved settings
        if self.n_torch_threads is not None:
            th.set_num_threads(self.n_torch_threads)
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        if not isinstance(self.observation_space, spaces.Box):  # the sequence buffer stores arrays
            raise ValueError(f"DRQN needs a Box observation space, got {type(self.observation_space).__name__}")
        if self.replay_buffer is None:
            self.replay_buffer = SequenceReplayBuffer(
                self.buffer_size,
                self.observation_space,
                self.action_space,
                device=self.device,
                n_envs=self.n_envs,
                **{"seq_len": self.seq_len, "burn_in": self.burn_in, "episode_windows": self.episode_windows}
                | {"seed": self.seed}
                | self.replay_buffer_kwargs,
            )
        self.policy = self.policy_class(
            self.observation_space, self.action_space, self.lr_schedule, **self.policy_kwargs
        )
        self.policy = self.policy.to(self.device)
        check_recurrent_q_policy(self.policy, self.n_envs)
        record_inputs(self)
        self._convert_train_freq()
        if self.n_envs > 1 and self.train_freq.unit.value != "step":  # as SB3, which finds out only in learn
            raise ValueError("train_freq in episodes needs a single env; count it in steps with several envs")
        self.q_net = self.policy.q_net
        self.q_net_target = self.policy.q_net_target
        # Acts while the learner thread trains
        self._acting_policy = deepcopy(self.policy) if self._threaded() else self.policy
        if self.action_count_loss > 0 and getattr(self.q_net, "count_head", None) is None:
            raise ValueError("action_count_loss needs a policy with a count_head (LstmQPolicy: action_count_head=True)")
        if self.auxiliary_loss > 0 and getattr(self.q_net, "auxiliary_head", None) is None:
            raise ValueError("auxiliary_loss needs a policy with an auxiliary_head (LstmQPolicy: auxiliary_targets=k)")
        self._reset_rollout_state()

    def _reset_rollout_state(self) -> None:
        """Per-env collection state: the LSTM state, the step within the episode, and episode statistics."""
        # Kept in torch: no conversion per step
        zeros = [th.as_tensor(s, device=self.device) for s in self.policy.initial_state(self.n_envs)]
        self._lstm_state = (zeros[0], zeros[1])
        self._acting_state = (zeros[0].clone(), zeros[1].clone())
        self._episode_step = np.zeros(self.n_envs, dtype=np.int64)
        self._episode_return = np.zeros(self.n_envs, dtype=np.float64)
        self._episode_collisions = np.zeros(self.n_envs, dtype=np.int64)
        self._ep_returns: deque[float] = deque(maxlen=self._stats_window_size)
        self._ep_lengths: deque[int] = deque(maxlen=self._stats_window_size)
        self._ep_collisions: deque[float] = deque(maxlen=self._stats_window_size)

    # --- exploration ---

    def _episodes_done_fraction(self) -> float:
        """The share of the episodes to train that are done (when ``learn`` got ``total_episodes``).

        Counted since the first ``learn``, as SB3 counts a continued learn's progress in timesteps.
        """
        assert self._total_episodes
        return self._episode_num / self._total_episodes

    def exploration_progress(self) -> float:
        """How far epsilon has decayed, 0 to 1: by episodes when ``learn`` got ``total_episodes``, else by steps."""
        if self.exploration_fraction == 0.0:
            return 1.0
        done = self._episodes_done_fraction() if self._total_episodes else 1.0 - self._current_progress_remaining
        return min(1.0, done / self.exploration_fraction)

    def _update_current_progress_remaining(self, num_timesteps: int, total_timesteps: int) -> None:
        """SB3's progress (1 to 0), which feeds ``learning_rate`` schedules: by episodes with ``total_episodes``.

        Counted in steps it would stop far from 0, since ``total_timesteps`` is then only an upper bound.
        """
        if self._total_episodes:
            self._current_progress_remaining = max(0.0, 1.0 - self._episodes_done_fraction())
        else:
            super()._update_current_progress_remaining(num_timesteps, total_timesteps)

    def epsilon(self, progress: float) -> float:
        """Epsilon after ``progress`` (0 to 1) of the decay, linear or exponential, ending at the final value."""
        start, end = self.exploration_initial_eps, self.exploration_final_eps
        if progress >= 1.0:
            return end
        if self.exploration_decay == "linear":
            return start + (end - start) * progress
        shrink = (math.exp(-_EXPONENTIAL_RATE * progress) - math.exp(-_EXPONENTIAL_RATE)) / (
            1.0 - math.exp(-_EXPONENTIAL_RATE)
        )
        return end + (start - end) * shrink

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Actions and the next ``(h, c)`` state; non-deterministic calls explore epsilon-greedily per env.

        The state advances on every call, whether the action taken is greedy or random. The plain env's window,
        for a model that takes the previous action and reward too, is refused in one line saying what plays it.
        """
        refuse_plain_observation(self, observation)
        self._wait_for_learner()  # the weights of every training so far
        actions, state = self.policy.predict(observation, state, episode_start, deterministic)
        if not deterministic and self.exploration_rate > 0.0:
            flat = np.atleast_1d(actions)
            explore = np.random.rand(len(flat)) < self.exploration_rate
            flat[explore] = np.random.randint(0, int(self.action_space.n), size=int(explore.sum()))
            actions = flat.reshape(np.shape(actions))
        return actions, state

    # --- collection ---

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        # This step's stored state: zero at episode starts
        h, c = self._lstm_state
        starts = np.flatnonzero(self._last_episode_starts)
        if len(starts):
            with th.inference_mode():  # policy.act's state is an inference tensor
                h[:, starts] = 0.0  # in place: the buffer has a copy
                c[:, starts] = 0.0
        self._acting_state = (h, c)
        actions, self._lstm_state = self._acting_policy.act(self._last_obs, self._acting_state)  # type: ignore[arg-type]
        rate = 1.0 if self.num_timesteps < learning_starts else self.exploration_rate
        if rate > 0.0:
            explore = np.flatnonzero(np.random.rand(n_envs) < rate)
            if len(explore):
                actions[explore] = np.random.randint(0, int(self.action_space.n), size=len(explore))
        return actions, actions

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        if self._vec_normalize_env is not None:
            new_obs_ = self._vec_normalize_env.get_original_obs()
            reward_ = self._vec_normalize_env.get_original_reward()
        else:
            self._last_original_obs, new_obs_, reward_ = self._last_obs, new_obs, reward
        next_obs = new_obs_  # copied only to patch terminal obs
        finished = np.flatnonzero(dones)
        if len(finished):
            next_obs = deepcopy(new_obs_)
        # Finished envs are reset: store terminal obs
        for i in finished:
            terminal = infos[i].get("terminal_observation")
            if terminal is not None:
                if self._vec_normalize_env is not None:
                    terminal = self._vec_normalize_env.unnormalize_obs(terminal)
                next_obs[i] = terminal  # type: ignore[index]
        replay_buffer.add(  # type: ignore[call-arg]
            self._last_original_obs,  # type: ignore[arg-type]
            next_obs,  # type: ignore[arg-type]
            buffer_action,
            reward_,
            dones,
            infos,
            state=(self._acting_state[0].cpu().numpy(), self._acting_state[1].cpu().numpy()),
            episode_step=self._episode_step,
        )
        self._last_obs = new_obs
        if self._vec_normalize_env is not None:
            self._last_original_obs = new_obs_
        self._last_episode_starts = np.asarray(dones, dtype=bool)
        self._episode_step = np.where(dones, 0, self._episode_step + 1)

    def _record_episode_ends(self, rewards: np.ndarray, dones: np.ndarray, infos: list[dict[str, Any]]) -> int:
        """Add this step to each env's running return; log the finished episodes. Returns how many finished."""
        if self._vec_normalize_env is not None:
            rewards = self._vec_normalize_env.get_original_reward()
        self._episode_return += rewards
        finished = np.flatnonzero(dones)
        for i in finished:
            self._ep_returns.append(float(self._episode_return[i]))
            self._ep_lengths.append(int(self._episode_step[i]) + 1)
            if "collisions" in infos[i]:
                self._ep_collisions.append(float(infos[i]["collisions"]))
        self._episode_return[finished] = 0.0
        return len(finished)

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: ActionNoise | None = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """SB3's collection loop, carrying the LSTM state and stopping after ``total_episodes``."""
        self.policy.set_training_mode(False)
        num_collected_steps, num_collected_episodes = 0, 0
        assert train_freq.frequency > 0, "Should at least collect one step or episode."
        callback.on_rollout_start()
        while should_collect_more_steps(train_freq, num_collected_steps, num_collected_episodes):
            actions, buffer_actions = self._sample_action(learning_starts, action_noise, env.num_envs)
            new_obs, rewards, dones, infos = env.step(actions)
            self.num_timesteps += env.num_envs
            num_collected_steps += 1
            callback.update_locals(locals())
            if not callback.on_step():
                return RolloutReturn(
                    num_collected_steps * env.num_envs, num_collected_episodes, continue_training=False
                )
            self._update_info_buffer(infos, dones)
            finished = self._record_episode_ends(rewards, dones, infos)
            self._store_transition(replay_buffer, buffer_actions, new_obs, rewards, dones, infos)  # type: ignore[arg-type]
            if finished:
                before = self._episode_num
                num_collected_episodes += finished
                self._episode_num += finished
                if log_interval is not None and self._episode_num // log_interval > before // log_interval:
                    self.dump_logs()
            # After the count: includes this step's episodes
            self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)
            self._on_step()
            if self._total_episodes and self._episode_num >= self._total_episodes:
                callback.on_rollout_end()
                return RolloutReturn(
                    num_collected_steps * env.num_envs, num_collected_episodes, continue_training=False
                )
        callback.on_rollout_end()
        return RolloutReturn(num_collected_steps * env.num_envs, num_collected_episodes, continue_training=True)

    def _on_step(self) -> None:
        """Count a target-network update every ``target_update_interval`` env steps, and update epsilon.

        The update itself waits for the next training: the online network changes only there, so it is
        the update SB3's DQN makes at this step, and it never races the learner thread.
        """
        self._n_calls += 1
        if self._n_calls % max(self.target_update_interval // self.n_envs, 1) == 0:
            self._target_updates_due += 1
        self.exploration_rate = self.epsilon(self.exploration_progress())
        self.logger.record("rollout/exploration_rate", self.exploration_rate)

    # --- learning ---

    def n_step_targets(self, data: SequenceSamples, next_values: th.Tensor) -> th.Tensor:
        """TD targets (window, batch): up to ``n_steps`` scaled rewards, then the discounted bootstrap value.

        ``next_values[j]`` is the value of the observation after step ``j``. A return stops early at its
        episode's end (bootstrapping only when the episode was truncated, not terminated) and at the last
        valid step of the window (the next observation of that step is stored, so it bootstraps there).

        Step j's target is ``r_j + gamma r_{j+1} + ... + gamma^k r_{j+k}``, k the first where its return stops
        (or ``n_steps - 1``), plus ``gamma^(k+1)`` times the value after step ``j + k``.
        """
        window, batch = data.rewards.shape
        rewards = data.rewards * self.reward_scale
        valid_next = th.cat([data.valid[1:], th.zeros(1, batch, dtype=th.bool, device=self.device)])
        stop = (data.episode_end | ~valid_next).float()

        def ahead(x: th.Tensor, k: int, fill: float) -> th.Tensor:
            # k past the window's end: all fill
            return th.cat([x[k:], th.full((min(k, window), batch), fill, device=self.device)]) if k else x

        targets = th.zeros_like(rewards)
        running = th.ones_like(rewards)  # 1 until step j's return stops
        discount = 1.0  # gamma^k
        # Past the window all have stopped: cap the loop
        for k in range(min(self.n_steps, window + 1)):
            targets += running * discount * ahead(rewards, k, 0.0)
            discount *= self.gamma  # gamma^(k+1)
            stops_here = running * (ahead(stop, k, 1.0) if k < self.n_steps - 1 else th.ones_like(stop))
            targets += stops_here * discount * (1.0 - ahead(data.terminated, k, 1.0)) * ahead(next_values, k, 0.0)
            running = running - stops_here
        return targets

    def train(self, gradient_steps: int, batch_size: int = 16) -> None:
        """``gradient_steps`` updates of the online network, each on ``batch_size`` windows from the replay buffer.

        Inside ``learn`` with ``learner_thread``, they start on the learner thread and this returns at once;
        their figures are logged at the next training. Elsewhere they run here, before this returns.
        """
        if not (self._in_learn and self._threaded()):
            self._update_learning_rate(self.policy.optimizer)
            self._log_training(self._gradient_steps(gradient_steps, batch_size, self._take_target_updates(), None))
            return
        self._wait_for_learner()
        self._update_learning_rate(self.policy.optimizer)
        self._sync_acting_policy()
        # Skip steps the next collection overwrites
        extent = self.replay_buffer.extent(reserve=self.train_freq.frequency)
        self._learner.submit(self._gradient_steps, gradient_steps, batch_size, self._take_target_updates(), extent)

    def _gradient_steps(
        self, gradient_steps: int, batch_size: int, target_updates: int, extent: Extent | None
    ) -> dict[str, Any]:
        """The owed target updates, then the gradient steps on windows of ``extent``; their figures, for the logger.

        Shapes (W the window's steps, B the windows, A the actions): the observations have W + 1 rows, the
        window's first observation then each step's next one, so one LSTM call per network gives Q-values of
        shape (W + 1, B, A) whose rows 0..W-1 score the steps taken and rows 1..W their next observations. The
        loss is the Huber TD error of the actions taken, over ``loss_mask`` (valid steps after the burn-in),
        plus the weighted auxiliary losses; ``train/loss`` is the TD part, as SB3's DQN logs its loss.
        """
        for _ in range(target_updates):
            polyak_update(self.q_net.parameters(), self.q_net_target.parameters(), self.tau)
        self.policy.set_training_mode(True)
        losses, accuracies, q_means, count_losses, auxiliary_losses = [], [], [], [], []
        for _ in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env, extent=extent)
            features, _ = self.q_net.features(data.observations, data.state)
            q_values = self.q_net.q_head(features)
            with th.no_grad():
                target_q, _ = self.q_net_target(data.observations, data.state)
                targets = self.n_step_targets(data, next_state_values(q_values[1:], target_q[1:], self.double_q))
            step_q = q_values[:-1]
            taken_q = step_q.gather(2, data.actions.unsqueeze(2)).squeeze(2)
            mask = data.loss_mask
            n_trained = mask.sum().clamp(min=1.0)
            td_errors = F.smooth_l1_loss(taken_q, targets, reduction="none") * mask
            if data.weights is not None:  # prioritized replay
                self.replay_buffer.update_priorities(data.starts, sequence_priorities(taken_q, targets, mask))
                td_errors = td_errors * data.weights
            td_loss = td_errors.sum() / n_trained
            loss = td_loss
            if self.action_count_loss > 0:
                # Row j predicts counts before action j
                predicted = self.q_net.count_head(features[:-1])
                counts = data.action_counts * ACTION_COUNT_SCALE
                count_error = F.smooth_l1_loss(predicted, counts, reduction="none").sum(dim=2)
                count_loss = (count_error * mask).sum() / n_trained
                count_losses.append(count_loss.item())
                loss = loss + self.action_count_loss * count_loss
            if self.auxiliary_loss > 0:
                assert data.auxiliary_targets is not None
                logits = self.q_net.auxiliary_head(features[:-1])
                bce = F.binary_cross_entropy_with_logits(logits, data.auxiliary_targets, reduction="none").sum(dim=2)
                auxiliary = (bce * mask).sum() / n_trained
                auxiliary_losses.append(auxiliary.item())
                loss = loss + self.auxiliary_loss * auxiliary

            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.q_net.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()

            with th.no_grad():
                accuracies.append(greedy_accuracy(step_q, data.actions, targets, mask))
                q_means.append(((taken_q.detach() * mask).sum() / n_trained).item())
            losses.append(td_loss.item())
        figures = {"loss": losses, "accuracy": accuracies, "q_mean": q_means}
        figures |= {"action_count_loss": count_losses, "auxiliary_loss": auxiliary_losses}
        return {"n_updates": gradient_steps} | {name: float(np.mean(v)) for name, v in figures.items() if v}

    def _log_training(self, figures: dict[str, Any] | None) -> None:
        """Count and log a finished training's gradient steps (``_gradient_steps``' figures)."""
        if not figures:
            return
        self._n_updates += figures.pop("n_updates")
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        for name, value in figures.items():
            self.logger.record(f"train/{name}", value)

    def _take_target_updates(self) -> int:
        """The target-network updates owed since the last training, now handed to the next one."""
        owed, self._target_updates_due = self._target_updates_due, 0
        return owed

    def _threaded(self) -> bool:
        """Whether ``learn`` trains on the learner thread (VecNormalize's statistics move during collection)."""
        return (
            self.learner_thread and self.train_freq.unit == TrainFrequencyUnit.STEP and self._vec_normalize_env is None
        )

    def _wait_for_learner(self) -> None:
        """Let the learner thread's training finish, and log it: the policy then holds every training so far."""
        self._log_training(self._learner.wait())

    def _sync_acting_policy(self) -> None:
        """Give the acting copy the online network's current weights."""
        if self._acting_policy is self.policy:
            return
        with th.no_grad():
            for acting, online in zip(
                self._acting_policy.q_net.state_dict().values(), self.q_net.state_dict().values(), strict=True
            ):
                acting.copy_(online)

    def learn(
        self: SelfDRQN,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "DRQN",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
        total_episodes: int | None = None,
    ) -> SelfDRQN:
        """Train for ``total_timesteps`` env steps or until ``total_episodes`` episodes finished, whichever is first.

        With ``total_episodes`` (the paper counts episodes), epsilon decays over
        ``exploration_fraction * total_episodes`` episodes; ``log_interval`` counts episodes, as in SB3. As SB3
        counts ``total_timesteps``, a continued learn (``reset_num_timesteps=False``) trains ``total_episodes`` more
        and its schedules (epsilon, the learning rate's) run over all the episodes since the first learn.
        """
        if total_episodes is not None and total_episodes < 1:
            raise ValueError(f"total_episodes must be a positive number of episodes, got {total_episodes}")
        # Continued learn: N more than done so far
        self._total_episodes = total_episodes
        if total_episodes is not None and not reset_num_timesteps:
            self._total_episodes = total_episodes + self._episode_num
        if reset_num_timesteps or self._last_obs is None:
            # SB3 resets the env: end stored episodes
            self.replay_buffer.truncate_last_steps()
            self._reset_rollout_state()
        if reset_num_timesteps:  # a continued learn keeps its rate
            self.exploration_rate = self.exploration_initial_eps
        self._sync_acting_policy()  # weights set since the last learn
        self._in_learn = True
        try:
            return super().learn(
                total_timesteps=total_timesteps,
                callback=callback,
                log_interval=log_interval,
                tb_log_name=tb_log_name,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )
        finally:
            self._in_learn = False
            self._wait_for_learner()

    def save(self, path: str | pathlib.Path | io.BufferedIOBase, *args: Any, **kwargs: Any) -> None:
        """SB3's ``save``, once the learner thread's training is done."""
        self._wait_for_learner()
        super().save(path, *args, **kwargs)

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """SB3's ``save_replay_buffer``, once the learner thread no longer reads the buffer."""
        self._wait_for_learner()
        super().save_replay_buffer(path)

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        """SB3's, with the progress bar counted in episodes when ``learn`` got ``total_episodes``."""
        if not (progress_bar and self._total_episodes):
            return super()._init_callback(callback, progress_bar)
        if callback is not None and not isinstance(callback, (list, BaseCallback)):
            callback = ConvertCallback(callback)
        callbacks = callback if isinstance(callback, list) else [] if callback is None else [callback]
        bar = CallbackList([*callbacks, EpisodeProgressBar()])
        bar.init_callback(self)
        return bar

    def load_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """Load a ``SequenceReplayBuffer`` saved by ``save_replay_buffer``.

        :param truncate_last_traj: end each env's newest stored episode there (as a truncation), since collection
            continues from a fresh reset; False only when the env's episodes really continue.
        """
        self._wait_for_learner()
        buffer = load_from_pkl(path, self.verbose)
        if not isinstance(buffer, SequenceReplayBuffer):
            raise TypeError(f"DRQN needs a SequenceReplayBuffer, {path} holds a {type(buffer).__name__}")
        if buffer.n_envs != self.n_envs:  # else the first sample fails
            raise ValueError(f"{path} holds the steps of {buffer.n_envs} envs; this model collects from {self.n_envs}")
        buffer.device = self.device
        if truncate_last_traj:
            buffer.truncate_last_steps()
            self._last_obs = None  # next learn resets the env
        self.replay_buffer = buffer

    def dump_logs(self) -> None:
        """SB3's rollout logs plus the paper's Figs. 5-7 (max, min, mean return) and collisions per episode."""
        if self._ep_returns:
            self.logger.record("rollout/ep_rew_mean", safe_mean(list(self._ep_returns)))
            self.logger.record("rollout/ep_rew_max", float(np.max(self._ep_returns)))
            self.logger.record("rollout/ep_rew_min", float(np.min(self._ep_returns)))
            self.logger.record("rollout/ep_len_mean", safe_mean(list(self._ep_lengths)))
        if self._ep_collisions:
            self.logger.record("rollout/ep_collisions_mean", safe_mean(list(self._ep_collisions)))
        # Hide Monitor's infos: SB3 keeps our ep_rew_mean
        saved = self.ep_info_buffer
        self.ep_info_buffer = deque(maxlen=1)
        try:
            super().dump_logs()
        finally:
            self.ep_info_buffer = saved

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            *("q_net", "q_net_target", "_lstm_state", "_acting_state", "_acting_policy", "_learner", "_in_learn"),
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer"], []
