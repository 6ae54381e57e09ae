# The odometry preset (the paper's protocol, the previous action and reward as LSTM inputs, the action-count
# loss, exponential epsilon decay) plus a memory of where the robot has been. The odometry models' failures are
# mostly searches that cycle over a few cells; here the LSTM is also asked, per step, whether the robot has
# stood on each neighbouring cell and on its own before (tracked from its own view and moves, given to the learner
# only), and a hidden layer in the Q head reads its state. Measured in the README's "DRQN: measured".
extends: odometry
visit_targets: true            # VecVisitTargets gives the learner each step's visit targets (never the observation)
# Once epsilon is 0 the greedy policy's collisions creep up while its return may still rise: keep the best-return
# snapshot among those within the collision goal, judged on 1,000 validation layouts (on 200, 0.05 collisions per
# episode is ten collisions, too few to tell apart). About half a minute of validation per run.
validation_episodes: 1000
validation_max_collisions: 0.05
drqn:
  auxiliary_loss: 1.0          # binary cross-entropy of a read-out of the LSTM output against those targets
  policy_kwargs:
    q_net_arch: [64]           # without the visit targets this head alone did worse (seed 0: 86.4 %)
