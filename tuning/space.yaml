# The default search space of `gh-harvest tune` (override with --space FILE): the paper's open question,
# Table I's rewards and epsilon schedule, on the default recipe.
#
# Each parameter is an Optuna distribution plus the config entry it sets: `target` is a dotted
# path into the training config (`env.<HarvestConfig field>`, `training_rewards.<reward>` or
# `drqn.<DRQN keyword>`, nested mappings such as `drqn.policy_kwargs.lstm_hidden_size` included).
# Trial 0 replays the base config and trial 1 Table I's rewards and schedule on it, so both must lie
# inside every range. Categorical choices may be lists or mappings (layer sizes: `choices: [[64], [64, 64]]`);
# Optuna holds them as their JSON text.
#
# The rewards searched are those the learner is paid (`training_rewards`); every trial is scored with
# the task's (Table I). They are relative to r_f (`relative_to: training_rewards.reward_fruit`, fixed at
# 250): multiplying every reward by one constant only rescales the Q-values, so a free r_f would spend
# trials on the scale and teach nothing new.
params:
  # r_g / r_f: the reward for delivering a full load at the base (Table I: 1000 / 250 = 4).
  r_g/r_f: {target: training_rewards.reward_goal, relative_to: training_rewards.reward_fruit, type: float,
            low: 1.0, high: 10.0, log: true}
  # r_o / r_f: the collision penalty (Table I: -300 / 250 = -1.2; the default recipe: -1000 / 250 = -4).
  r_o/r_f: {target: training_rewards.reward_collision, relative_to: training_rewards.reward_fruit, type: float,
            low: -8.0, high: -0.1}
  # r_m / r_f: the cost of every step (Table I: -10 / 250 = -0.04).
  r_m/r_f: {target: training_rewards.reward_move, relative_to: training_rewards.reward_fruit, type: float,
            low: -0.2, high: -0.004}
  # The epsilon-greedy schedule over training episodes (Table I: 0.99 to 0, linear over 80 %).
  eps_initial: {target: drqn.exploration_initial_eps, type: float, low: 0.3, high: 1.0}
  eps_final: {target: drqn.exploration_final_eps, type: float, low: 0.0, high: 0.1}
  eps_fraction: {target: drqn.exploration_fraction, type: float, low: 0.1, high: 1.0}
  eps_shape: {target: drqn.exploration_decay, type: categorical, choices: [linear, exponential]}
