# The paper's protocol (Table I). `gh-harvest train --config FILE.yaml` reads this same format: any key
# given there overrides the preset, and a run directory's config.yaml is a complete, re-runnable copy.
env_id: GreenhouseHarvest-v0
# HarvestConfig fields on top of the env id's registered settings. Empty: HarvestConfig's defaults are
# Table I (10x10 field, 2-10 fruits, 5-20 obstacles, capacity 2, 200 steps, r_g 1000, r_f 250, r_o -300,
# r_m -10), and a variant (--env-id) keeps its own registered settings. A run's config.yaml lists them all.
env: {}
episodes: 20000           # training length, counted in episodes as the paper does
seed: 0
n_envs: 16                # greenhouses stepped together in one HarvestVecEnv
algo: drqn
device: cpu
eval_episodes: 1000       # held-out layouts played at the end of training
checkpoint_every: 2000    # episodes between checkpoints (model, replay buffer, counters)
frame_stack: 4            # observations stacked for the memoryless dqn baseline (other algorithms: 1)
# Recurrent agents (drqn, recurrent-ppo) may also see their previous action and reward (R2D2's inputs; drqn
# feeds them to the LSTM past the encoder). Off: the paper's network sees the observation only.
previous_action_reward: false
# drqn only: the targets of drqn's auxiliary_loss, per step, whether the robot had stood on each neighbouring cell and
# on its own, tracked from its own view and moves (gh_harvest.visits.VecVisitTargets). Never part of the observation.
visit_targets: false
# With visit_targets: four more targets, whether the base lies above, below, left and right of the robot.
home_targets: false
# Keep the snapshot that plays best on validation layouts (reset(seed=2_000_000 + k), disjoint from training and
# evaluation), checked every validate_every episodes from validate_from on; 0 keeps the last weights.
validate_every: 0
validate_from: 0
validation_episodes: 200
# With a number: snapshots with at most this many collisions per validation episode are kept first (null: any).
validation_max_collisions: null

# Keyword arguments of each algorithm's constructor (``policy`` included).
drqn:                     # values owned by the DRQN developer; the constructor's defaults otherwise
  policy: LstmQPolicy
  gamma: 0.99                 # Table I
  exploration_initial_eps: 0.99   # Table I; decays to 0 by episodes
  exploration_final_eps: 0.0
  exploration_fraction: 0.8   # of the 20,000 episodes
  tau: 0.3                    # Table I's alpha = 0.3, as the target network's step toward the online one
  target_update_interval: 1000
  learning_rate: 0.001
  buffer_size: 200000
  learning_starts: 2000
  batch_size: 64              # windows per gradient step (32: 17.5 % held-out success in 10.4 min; 64: 37.3 % in 20.1 min)
  seq_len: 40
  burn_in: 20
  episode_windows: false
  n_steps: 3
  reward_scale: 0.01
  train_freq: 4
  gradient_steps: 1
  policy_kwargs:
    net_arch: [64]
    lstm_hidden_size: 64
recurrent-ppo:            # sb3-contrib RecurrentPPO, the recurrent on-policy baseline
  policy: MlpLstmPolicy
  gamma: 0.99
  n_steps: 128
  batch_size: 512
  n_epochs: 4
  learning_rate: 0.0003
  ent_coef: 0.01
  policy_kwargs:
    lstm_hidden_size: 64  # sb3-contrib's 256 is several times slower on a CPU, for a 3x3 view
dqn:                      # SB3 DQN on frame-stacked observations, the memoryless baseline
  policy: MlpPolicy
  gamma: 0.99
  buffer_size: 100000
  learning_starts: 1000
  exploration_initial_eps: 0.99
  exploration_final_eps: 0.0
  exploration_fraction: 0.5   # of the training episodes (EpisodicDQN decays epsilon by episodes)
  learning_rate: 0.0005
  batch_size: 64
  train_freq: 1               # one gradient step per n_envs transitions
  target_update_interval: 1000
  policy_kwargs:
    net_arch: [128, 128]
