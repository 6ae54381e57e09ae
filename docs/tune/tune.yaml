study_name: drqn
storage: /work/runs/s10-study1000/study.journal
command: gh-harvest tune --out /work/runs/s10-study1000 --n-trials 8 --episodes 1000
  --eval-episodes 200 --n-evals 4 --timeout 1800
base_config:
  validation_max_collisions: null
  home_targets: false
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
  n_envs: 16
  algo: drqn
  device: cpu
  eval_episodes: 1000
  checkpoint_every: 2000
  frame_stack: 4
  previous_action_reward: false
  visit_targets: false
  validate_every: 0
  validate_from: 0
  validation_episodes: 200
  drqn:
    policy: LstmQPolicy
    gamma: 0.99
    exploration_initial_eps: 0.99
    exploration_final_eps: 0.0
    exploration_fraction: 0.8
    tau: 0.3
    target_update_interval: 1000
    learning_rate: 0.001
    buffer_size: 200000
    learning_starts: 2000
    batch_size: 64
    seq_len: 40
    burn_in: 20
    episode_windows: false
    n_steps: 3
    reward_scale: 0.01
    train_freq: 4
    gradient_steps: 1
    policy_kwargs:
      net_arch:
      - 64
      lstm_hidden_size: 64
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
space: "# The default search space of `gh-harvest tune` (override with --space FILE).\n\
  #\n# Each parameter is an Optuna distribution plus the config entry it sets: `target`\
  \ is a dotted\n# path into the training config (`env.<HarvestConfig field>` or `drqn.<DRQN\
  \ keyword>`, nested\n# mappings such as `drqn.policy_kwargs.lstm_hidden_size` included).\
  \ Trial 0 replays the base\n# config (the paper's Table I), so every base value\
  \ must lie inside its parameter's range.\n# Categorical choices may be lists or\
  \ mappings (layer sizes: `choices: [[64], [64, 64]]`); Optuna holds\n# them as their\
  \ JSON text.\n#\n# Rewards are searched relative to r_f (`relative_to: env.reward_fruit`,\
  \ which stays fixed at\n# the base config's 250): multiplying every reward by one\
  \ constant only rescales the Q-values,\n# so a free r_f would spend trials on the\
  \ scale and teach nothing new.\nparams:\n  # r_g / r_f: the reward for delivering\
  \ a full load at the base (Table I: 1000 / 250 = 4).\n  r_g/r_f: {target: env.reward_goal,\
  \ relative_to: env.reward_fruit, type: float, low: 1.0, high: 10.0, log: true}\n\
  \  # r_o / r_f: the collision penalty (Table I: -300 / 250 = -1.2).\n  r_o/r_f:\
  \ {target: env.reward_collision, relative_to: env.reward_fruit, type: float, low:\
  \ -4.0, high: -0.1}\n  # r_m / r_f: the cost of every step (Table I: -10 / 250 =\
  \ -0.04).\n  r_m/r_f: {target: env.reward_move, relative_to: env.reward_fruit, type:\
  \ float, low: -0.2, high: -0.004, log: false}\n  # The epsilon-greedy schedule over\
  \ training episodes (Table I starts at 0.99 and ends at 0).\n  eps_initial: {target:\
  \ drqn.exploration_initial_eps, type: float, low: 0.3, high: 1.0}\n  eps_final:\
  \ {target: drqn.exploration_final_eps, type: float, low: 0.0, high: 0.1}\n  eps_fraction:\
  \ {target: drqn.exploration_fraction, type: float, low: 0.1, high: 1.0}\n  eps_shape:\
  \ {target: drqn.exploration_decay, type: categorical, choices: [linear, exponential]}\n\
  \  # The optimiser's step size, and the paper's alpha (Eq. 6), which DRQN maps to\
  \ the target network's\n  # polyak coefficient tau: each target update moves it\
  \ alpha of the way toward the online network.\n  learning_rate: {target: drqn.learning_rate,\
  \ type: float, low: 1.0e-4, high: 3.0e-3, log: true}\n  alpha: {target: drqn.tau,\
  \ type: float, low: 0.05, high: 1.0}\n  # The recurrent network's structure (\"\
  structural-parametric synthesis\", the paper's conclusion).\n  lstm_hidden_size:\
  \ {target: drqn.policy_kwargs.lstm_hidden_size, type: categorical, choices: [32,\
  \ 64, 128, 256]}\n  n_lstm_layers: {target: drqn.policy_kwargs.n_lstm_layers, type:\
  \ int, low: 1, high: 2}\n  sequence_length: {target: drqn.seq_len, type: categorical,\
  \ choices: [20, 40, 80]}\n"
episodes: 1000
seeds: 1
n_evals: 4
eval_episodes: 200
eval_seed: 2000000
seed: 0
