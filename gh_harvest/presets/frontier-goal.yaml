# The default recipe for any greenhouse. The run stops once its validation layouts reach 97 % success, 0.02
# collisions per episode and 92 % of the frontier planner's mean return on the same layouts (the planner plays
# them once per run): fast's goal of 850 is a return on the base greenhouse's scale, and a variant's differ.
# The learner is also paid for each new cell it searches (nothing any figure counts): on MultiFruit, greedy
# robots with room left otherwise cycled over a few cells (seed 0 held out 94.3 % at 40,000 episodes, 96.5 %
# with it).
extends: fast
validation_goal:
  mean_return: 0               # replaces fast's 850: return_vs_frontier bounds it here
  return_vs_frontier: 0.92
training_rewards: {reward_new_cell: 8}
