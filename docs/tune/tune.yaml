study_name: drqn
storage: study.journal
command: gh-harvest tune --out runs/tune-default --n-trials 20 --max-trials 40 --episodes
  5000 --eval-episodes 200 --n-evals 4
base_config:
  validation_max_collisions: 0.05
  home_targets: true
  validation_goal:
    success_rate: 0.97
    mean_return: 850
    collisions_per_episode: 0.02
  training_rewards:
    reward_move: -10.0
    reward_collision: -1000.0
    reward_fruit: 250.0
    reward_goal: 1000.0
  env_id: GreenhouseHarvest-v0
  env:
    height: 10
    width: 10
    min_fruits: 2
    max_fruits: 10
    min_obstacles: 5
    max_obstacles: 20
    capacity: 2
    max_steps: 200
    view_radius: 1
    reward_goal: 1000.0
    reward_fruit: 250.0
    reward_collision: -300.0
    reward_move: -10.0
    layout: null
    layout_kind: random
    persistent: false
    regrow_steps: 0
    staggered: false
    fruits_per_plant: 1
    pick_action: false
    ripeness_levels: 1
    ripen_prob: 0.1
  episodes: 20000
  seed: 0
  n_envs: 32
  algo: drqn
  device: cpu
  eval_episodes: 1000
  checkpoint_every: 2000
  frame_stack: 4
  previous_action_reward: true
  visit_targets: true
  validate_every: 1000
  validate_from: 8000
  validation_episodes: 1000
  drqn:
    policy: LstmQPolicy
    gamma: 0.99
    exploration_initial_eps: 0.99
    exploration_final_eps: 0.0
    exploration_fraction: 0.5
    tau: 0.3
    target_update_interval: 1000
    learning_rate: lin_0.003_0.0003
    buffer_size: 200000
    learning_starts: 2000
    batch_size: 32
    seq_len: 20
    burn_in: 10
    episode_windows: false
    n_steps: 3
    reward_scale: 0.01
    train_freq: 4
    gradient_steps: 1
    policy_kwargs:
      net_arch:
      - 64
      lstm_hidden_size: 64
      q_net_arch:
      - 64
    action_count_loss: 1.0
    exploration_decay: exponential
    auxiliary_loss: 1.0
    learner_thread: false
  recurrent-ppo:
    policy: MlpLstmPolicy
    gamma: 0.99
    n_steps: 128
    batch_size: 512
    n_epochs: 4
    learning_rate: 0.0003
    ent_coef: 0.01
    policy_kwargs:
      lstm_hidden_size: 64
  dqn:
    policy: MlpPolicy
    gamma: 0.99
    buffer_size: 100000
    learning_starts: 1000
    exploration_initial_eps: 0.99
    exploration_final_eps: 0.0
    exploration_fraction: 0.5
    learning_rate: 0.0005
    batch_size: 64
    train_freq: 1
    target_update_interval: 1000
    policy_kwargs:
      net_arch:
      - 128
      - 128
space: "# The default search space of `gh-harvest tune` (override with --space FILE):\
  \ the paper's open question,\n# Table I's rewards and epsilon schedule, on the default\
  \ recipe.\n#\n# Each parameter is an Optuna distribution plus the config entry it\
  \ sets: `target` is a dotted\n# path into the training config (`env.<HarvestConfig\
  \ field>`, `training_rewards.<reward>` or\n# `drqn.<DRQN keyword>`, nested mappings\
  \ such as `drqn.policy_kwargs.lstm_hidden_size` included).\n# Trial 0 replays the\
  \ base config and trial 1 Table I's rewards and schedule on it, so both must lie\n\
  # inside every range. Categorical choices may be lists or mappings (layer sizes:\
  \ `choices: [[64], [64, 64]]`);\n# Optuna holds them as their JSON text.\n#\n# The\
  \ rewards searched are those the learner is paid (`training_rewards`); every trial\
  \ is scored with\n# the task's (Table I). They are relative to r_f (`relative_to:\
  \ training_rewards.reward_fruit`, fixed at\n# 250): multiplying every reward by\
  \ one constant only rescales the Q-values, so a free r_f would spend\n# trials on\
  \ the scale and teach nothing new.\nparams:\n  # r_g / r_f: the reward for delivering\
  \ a full load at the base (Table I: 1000 / 250 = 4).\n  r_g/r_f: {target: training_rewards.reward_goal,\
  \ relative_to: training_rewards.reward_fruit, type: float,\n            low: 1.0,\
  \ high: 10.0, log: true}\n  # r_o / r_f: the collision penalty (Table I: -300 /\
  \ 250 = -1.2; the default recipe: -1000 / 250 = -4).\n  r_o/r_f: {target: training_rewards.reward_collision,\
  \ relative_to: training_rewards.reward_fruit, type: float,\n            low: -8.0,\
  \ high: -0.1}\n  # r_m / r_f: the cost of every step (Table I: -10 / 250 = -0.04).\n\
  \  r_m/r_f: {target: training_rewards.reward_move, relative_to: training_rewards.reward_fruit,\
  \ type: float,\n            low: -0.2, high: -0.004}\n  # The epsilon-greedy schedule\
  \ over training episodes (Table I: 0.99 to 0, linear over 80 %).\n  eps_initial:\
  \ {target: drqn.exploration_initial_eps, type: float, low: 0.3, high: 1.0}\n  eps_final:\
  \ {target: drqn.exploration_final_eps, type: float, low: 0.0, high: 0.1}\n  eps_fraction:\
  \ {target: drqn.exploration_fraction, type: float, low: 0.1, high: 1.0}\n  eps_shape:\
  \ {target: drqn.exploration_decay, type: categorical, choices: [linear, exponential]}\n"
episodes: 5000
seeds: 1
n_evals: 4
eval_episodes: 200
eval_seed: 2000000
seed: 0
sampler: tpe
pruner: median
