# The default recipe for any greenhouse (frontier-goal) on GreenhouseHarvest-Ripening-v0 (fruit ripens in four
# stages; only ripe fruit can be picked), with twice fast's episode budget: at 20,000 episodes one seed of three
# (seed 1) had 89.3 % of the frontier planner's return held out, its validation goal not yet met.
extends: frontier-goal
env_id: GreenhouseHarvest-Ripening-v0
episodes: 40000
