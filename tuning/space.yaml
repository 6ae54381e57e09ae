# The default search space of `gh-harvest tune` (override with --space FILE).
#
# Each parameter is an Optuna distribution plus the config entry it sets: `target` is a dotted
# path into the training config (`env.<HarvestConfig field>` or `drqn.<DRQN keyword>`, nested
# mappings such as `drqn.policy_kwargs.lstm_hidden_size` included). Trial 0 replays the base
# config (the paper's Table I), so every base value must lie inside its parameter's range.
# Categorical choices may be lists or mappings (layer sizes: `choices: [[64], [64, 64]]`); Optuna holds
# them as their JSON text.
#
# Rewards are searched relative to r_f (`relative_to: env.reward_fruit`, which stays fixed at
# the base config's 250): multiplying every reward by one constant only rescales the Q-values,
# so a free r_f would spend trials on the scale and teach nothing new.
params:
  # r_g / r_f: the reward for delivering a full load at the base (Table I: 1000 / 250 = 4).
  r_g/r_f: {target: env.reward_goal, relative_to: env.reward_fruit, type: float, low: 1.0, high: 10.0, log: true}
  # r_o / r_f: the collision penalty (Table I: -300 / 250 = -1.2).
  r_o/r_f: {target: env.reward_collision, relative_to: env.reward_fruit, type: float, low: -4.0, high: -0.1}
  # r_m / r_f: the cost of every step (Table I: -10 / 250 = -0.04).
  r_m/r_f: {target: env.reward_move, relative_to: env.reward_fruit, type: float, low: -0.2, high: -0.004, log: false}
  # The epsilon-greedy schedule over training episodes (Table I starts at 0.99 and ends at 0).
  eps_initial: {target: drqn.exploration_initial_eps, type: float, low: 0.3, high: 1.0}
  eps_final: {target: drqn.exploration_final_eps, type: float, low: 0.0, high: 0.1}
  eps_fraction: {target: drqn.exploration_fraction, type: float, low: 0.1, high: 1.0}
  eps_shape: {target: drqn.exploration_decay, type: categorical, choices: [linear, exponential]}
  # The optimiser's step size, and the paper's alpha (Eq. 6), which DRQN maps to the target network's
  # polyak coefficient tau: each target update moves it alpha of the way toward the online network.
  learning_rate: {target: drqn.learning_rate, type: float, low: 1.0e-4, high: 3.0e-3, log: true}
  alpha: {target: drqn.tau, type: float, low: 0.05, high: 1.0}
  # The recurrent network's structure ("structural-parametric synthesis", the paper's conclusion).
  lstm_hidden_size: {target: drqn.policy_kwargs.lstm_hidden_size, type: categorical, choices: [32, 64, 128, 256]}
  n_lstm_layers: {target: drqn.policy_kwargs.n_lstm_layers, type: int, low: 1, high: 2}
  sequence_length: {target: drqn.seq_len, type: categorical, choices: [20, 40, 80]}
