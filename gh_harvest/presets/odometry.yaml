# The paper's protocol (everything of `paper`) with two additions that let the LSTM find the way home.
# The robot must return to a base it cannot see, so its state has to integrate the path since the base;
# trained on the observation alone it does not learn to (a linear probe of its state, fitted on other
# episodes, predicts its displacement from the base no better than the mean). Here it is fed what R2D2 feeds its recurrent core, and is
# asked to keep count of its own moves. See the README's "DRQN: measured" for what each changed.
extends: paper
previous_action_reward: true   # the one-hot previous action and the previous reward go to the LSTM
validate_every: 500            # keep the best snapshot on 200 validation layouts, checked from episode 10,000
validate_from: 10000
drqn:
  action_count_loss: 1.0       # self-supervised: the LSTM output predicts each action's count so far
  # Epsilon still falls from 0.99 to 0 over 80 % of the episodes, but fast at first: the same plateau sooner
  # and 2-3 minutes cheaper (fewer 200-step random episodes) than the linear decay; see the README.
  exploration_decay: exponential
