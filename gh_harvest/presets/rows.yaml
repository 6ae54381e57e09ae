# The default recipe on GreenhouseHarvest-Rows-v0 (a 20x40 pipe-rail greenhouse, 800 steps an episode).
extends: frontier-goal
env_id: GreenhouseHarvest-Rows-v0
episodes: 10000
validate_every: 500            # a Rows episode is up to 800 steps: fewer, smaller checks, from earlier
validate_from: 1000
validation_episodes: 200
# In an aisle every sideways step hits a plant row: Table I's collision price, and a bonus for each new cell
# while the robot has room, against a greedy policy that waits at the base.
training_rewards: {reward_collision: -300, reward_new_cell: 8}
