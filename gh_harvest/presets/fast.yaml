# The default recipe: the visits preset's network and losses (previous action and reward as LSTM inputs, the
# action-count and visit losses) with the base's direction as visit targets too, twice the greenhouses per
# training, half the windows per gradient step, each half as long, at three times the learning rate
# (annealed), epsilon down over half the episodes, a collision the learner pays more for, and a run that
# stops itself once its validation layouts meet the goal. docs/drqn.md has what each change did.
extends: visits
episodes: 20000                # a budget: the run stops at its validation goal when it meets it sooner
n_envs: 32                     # more fresh steps per gradient step: acting is cheap beside the learner
home_targets: true             # four more visit targets: is the base above, below, left, right of the robot
# The learner is paid -1,000 for a collision (Table I: -300); the agent's view, validation and evaluation keep
# Table I: without it, greedy policies bumped into obstacles in loops (0.08-0.10 collisions per episode).
training_rewards: {reward_collision: -1000}
validate_every: 1000           # 1,000 validation layouts take 2-4 s: few checks, late, where the best lies
validate_from: 8000
validation_episodes: 1000
validation_max_collisions: 0.05
# Stop at the first check that clears the held-out goal (95 % success, 700 return, 0.05 collisions) with room.
validation_goal: {success_rate: 0.97, mean_return: 850, collisions_per_episode: 0.02}
drqn:
  learning_rate: lin_0.003_0.0003
  batch_size: 32
  seq_len: 20                  # half the LSTM steps per gradient step: about half its cost
  burn_in: 10
  exploration_fraction: 0.5
  learner_thread: false         # here the thread contends with acting: a batched step took 10-25 % longer
