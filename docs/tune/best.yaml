# Best trial 6 of study 'drqn' (gh-harvest tune): objective -1755.0 = mean return with the base config's rewards on validation layouts.
# The trial trained 1000 episodes per seed (seed(s) 0); this config trains seed 0 for the base config's 20000.
# Train it with: gh-harvest train --config best.yaml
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
  reward_goal: 1402.3530222737286
  reward_fruit: 250.0
  reward_collision: -787.7159568368104
  reward_move: -10.0609474272303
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
  exploration_initial_eps: 0.6301580844792856
  exploration_final_eps: 0.042726725225244636
  exploration_fraction: 0.4417259124769806
  tau: 0.08909279492003827
  target_update_interval: 1000
  learning_rate: 0.0024697403668896612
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
    lstm_hidden_size: 128
    n_lstm_layers: 1
  exploration_decay: linear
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
