# Best trial 22 of study 'drqn' (gh-harvest tune): objective 425.4 = mean return with the base config's rewards on validation layouts.
# The trial trained 5000 episodes per seed (seed(s) 0); this config trains seed 0 for the base config's 20000.
# Train it with: gh-harvest train --config best.yaml
validation_max_collisions: 0.05
home_targets: true
validation_goal:
  success_rate: 0.97
  mean_return: 850
  collisions_per_episode: 0.02
training_rewards:
  reward_move: -2.05129580175142
  reward_collision: -1324.3748471309682
  reward_fruit: 250.0
  reward_goal: 2299.1939393467455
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
  exploration_initial_eps: 0.956200463195283
  exploration_final_eps: 0.04312366349302812
  exploration_fraction: 0.19662842282434442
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
  exploration_decay: linear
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
