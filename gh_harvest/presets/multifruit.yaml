# The default recipe for any greenhouse (frontier-goal) on GreenhouseHarvest-MultiFruit-v0 (three fruits a plant,
# room for four, a pick action), with twice fast's episode budget: its validation return still rose at 20,000.
extends: frontier-goal
env_id: GreenhouseHarvest-MultiFruit-v0
episodes: 40000
