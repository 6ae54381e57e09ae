# The default recipe for any greenhouse (frontier-goal) on GreenhouseHarvest-Rows-v0, a 20x40 pipe-rail greenhouse
# of 800-step episodes, learnt first on short rows. Trained on the full field from the start, greedy robots learnt
# to wait at the base (0 % success at 4,000-6,000 episodes, with or without the new-cell bonus, gamma 0.998 or a
# linear epsilon decay); on a 12-cell-wide field of the same rows they learn the aisles in a few thousand episodes,
# and the policy carries over to the long rows.
extends: frontier-goal
env_id: GreenhouseHarvest-Rows-v0
curriculum:
  - episodes: 5000
    env: {width: 12, max_steps: 200}
    drqn: {exploration_initial_eps: 0.99}
episodes: 20000                # a budget: the run stops at its validation goal when it meets it sooner
validate_every: 500
validate_from: 1000
# A Rows return varies widely from layout to layout: on 500 validation layouts the frontier planner's mean was
# 614, on the 1,000 held-out ones 661, so a run that met 92 % of it on validation held 88.6 % out. A margin.
validation_goal: {return_vs_frontier: 0.95}
# In an aisle every sideways step hits a plant row: Table I's price for a collision. No new-cell bonus: the short
# rows teach the search, and the bonus made a detour up the headland cheap (seed 2 learnt to search from the top
# aisle, 19 cells up: 106 steps per success, 66 % of the planner's return).
training_rewards: {reward_collision: -300, reward_new_cell: 0}
drqn:
  exploration_initial_eps: 0.3 # on the long rows, from the short rows' policy
